"""Posing a rigged scan: forward kinematics on the rig's own skeleton, then skinning (eq. 2)."""

from __future__ import annotations

import numpy as np

__all__ = ["pose_rig"]


def pose_rig(rig, pose, vertices, weights=None):
    """The scan posed by θ with the rig's skeleton and (or the given) skin weights.

    Parameters
    ----------
    rig : scapekit.rig.Rig
    pose : (n_joints, 3) float array
        θ: axis-angle per bone in its bind frame (``rig.bone_rotations``), as the fit uses it;
        zeros are the bind pose.
    vertices : (n_scan_verts, 3) float array
        The scan in its bind pose (the frame of ``rig.joints``).
    weights : (n_scan_verts, n_joints) float array or sparse matrix, optional
        Default ``rig.weights``; pass another method's weights to compare them on one pose.

    Returns
    -------
    vertices : (n_scan_verts, 3) float array
    joints : (n_joints, 3) float array
        Posed bone heads.
    """
    import jax.numpy as jnp

    from ..geometry import linear_blend_skinning
    from ..model import axis_angle_to_matrix, forward_kinematics

    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (len(rig.bone_names), 3):
        from ..errors import BadInputError

        raise BadInputError(f"pose should be ({len(rig.bone_names)}, 3) axis-angles, got {pose.shape}")
    R, t, heads = forward_kinematics(axis_angle_to_matrix(jnp.asarray(pose)), jnp.asarray(rig.bone_rotations),
                                     jnp.asarray(rig.joints), rig.parents)
    w = rig.weights if weights is None else weights
    posed = linear_blend_skinning(np.asarray(vertices, dtype=np.float64), np.asarray(w, dtype=np.float64),
                                  np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64))
    return posed, np.asarray(heads, dtype=np.float64)

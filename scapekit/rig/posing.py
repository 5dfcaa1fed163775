"""Posing a rigged scan: forward kinematics on the rig's own skeleton, then skinning (eq. 2)."""

from __future__ import annotations

import numpy as np

__all__ = ["pose_rig", "limb_pose"]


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
    from ..geometry import linear_blend_skinning
    from ..model import pose_skeleton

    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (len(rig.bone_names), 3):
        from ..errors import BadInputError

        raise BadInputError(f"pose should be ({len(rig.bone_names)}, 3) axis-angles, got {pose.shape}")
    R, t, heads = pose_skeleton(pose, rig.bone_rotations, rig.joints, rig.parents)
    w = rig.weights if weights is None else weights
    posed = linear_blend_skinning(np.asarray(vertices, dtype=np.float64), np.asarray(w, dtype=np.float64),
                                  np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64))
    return posed, np.asarray(heads, dtype=np.float64)


def limb_pose(rig, raise_arms, bend_elbows, bend_knee) -> np.ndarray:
    """θ (n_joints, 3) that raises both arms, bends both elbows and the left knee (radians).

    The test poses of notebook 04 and Fig. 8: ``raise_arms`` turns each upper arm about the
    model's forward axis (in its bind frame), the elbows and the left knee bend about their
    hinge axis (local X), the left thigh flexes by 0.7 of the knee angle.
    """
    names, frames = list(rig.bone_names), rig.bone_rotations  # a model-frame axis a is Rᵀa locally
    theta = np.zeros((len(names), 3))
    for side, sign in (("l", 1.0), ("r", -1.0)):
        j = names.index(f"upperarm_{side}")
        theta[j] = raise_arms * (frames[j].T @ np.array([0.0, 0.0, sign]))
        theta[names.index(f"lowerarm_{side}")] = [bend_elbows, 0.0, 0.0]
    j = names.index("thigh_l")
    theta[j] = bend_knee * 0.7 * (frames[j].T @ np.array([-1.0, 0.0, 0.0]))
    theta[names.index("calf_l")] = [bend_knee, 0.0, 0.0]
    return theta

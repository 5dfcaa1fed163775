"""Playing a clip: a rig's bones at each key (glTF forward kinematics) and the mesh they skin."""

from __future__ import annotations

import numpy as np

__all__ = ["pose_clip", "skin_clip"]


def pose_clip(clip, *, rest_frames, joints, parents, bone_names):
    """World bone frames and joint positions of a rig at each key of a clip (glTF FK).

    What a glTF viewer computes from the node hierarchy: bones the clip does not animate keep
    their rest local transform. Skinning with ``G = rotations[k] @ rest_framesᵀ`` and
    ``t = positions[k] - G @ joints`` (:func:`scapekit.geometry.linear_blend_skinning`)
    poses the mesh at key ``k``.

    Parameters
    ----------
    clip : dict
        An animation in :func:`write_glb`'s format (e.g. from :func:`walk_cycle`).
    rest_frames, joints, parents, bone_names
        The rig, as :func:`walk_cycle` takes it.

    Returns
    -------
    rotations : (n_keys, n_joints, 3, 3) float array
    positions : (n_keys, n_joints, 3) float array
    """
    from scipy.spatial.transform import Rotation

    rest_frames, joints = np.asarray(rest_frames, float), np.asarray(joints, float)
    parents = np.asarray(parents)
    n = len(clip["times"])
    R = np.empty((n, len(parents), 3, 3))
    P = np.empty((n, len(parents), 3))
    for j, bone in enumerate(bone_names):
        p = parents[j]
        rest_r = rest_frames[j] if p < 0 else rest_frames[p].T @ rest_frames[j]
        rest_t = joints[j] if p < 0 else (joints[j] - joints[p]) @ rest_frames[p]
        local_r = (Rotation.from_quat(clip["rotations"][bone]).as_matrix()
                   if bone in clip.get("rotations", {}) else np.broadcast_to(rest_r, (n, 3, 3)))
        local_t = np.asarray(clip.get("translations", {}).get(
            bone, np.broadcast_to(rest_t, (n, 3))))
        if p < 0:
            R[:, j], P[:, j] = local_r, local_t
        else:
            R[:, j] = R[:, p] @ local_r
            P[:, j] = P[:, p] + np.einsum("nab,nb->na", R[:, p], local_t)
    return R, P


def skin_clip(vertices, weights, clip, *, rest_frames, joints, parents, bone_names, keys=None):
    """The mesh posed at each key of a clip by linear blend skinning (eq. 2), as a viewer shows it.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Bind-pose positions (the frame ``joints`` are in).
    weights : (n_verts, n_joints) float array or sparse matrix
    clip : dict
        From :func:`walk_cycle` (called with the same ``joints``).
    keys : sequence of int, optional
        Which keys (default: all).

    Returns
    -------
    vertices : (n_keys, n_verts, 3) float array
    joints : (n_keys, n_joints, 3) float array
    """
    from ...geometry import linear_blend_skinning

    rest_frames = np.asarray(rest_frames, float)
    joints = np.asarray(joints, float)
    R, P = pose_clip(clip, rest_frames=rest_frames, joints=joints, parents=parents, bone_names=bone_names)
    keys = range(len(R)) if keys is None else keys
    out = []
    for k in keys:
        G = R[k] @ np.swapaxes(rest_frames, 1, 2)
        t = P[k] - np.einsum("jab,jb->ja", G, joints)
        out.append(linear_blend_skinning(vertices, weights, G, t))
    return np.stack(out), P[list(keys)]

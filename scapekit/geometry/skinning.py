"""Linear blend skinning (eq. 2), in NumPy, for checking and for export."""

from __future__ import annotations

import numpy as np

from .._checks import as_array, as_points, as_weights

__all__ = ["linear_blend_skinning"]


def linear_blend_skinning(vertices, weights, rotations, translations):
    """Skin vertices with per-bone rigid transforms: T(v) = Σ_l w_l (R_l v + t_l).

    Eq. 2 of Feng et al.: each bone's global transform (rest-relative, so the rest pose is the
    identity) moves the vertex, and the results are blended by the skin weights.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    weights : (n_verts, n_joints) float array or sparse matrix
        Rows sum to one.
    rotations : (n_joints, 3, 3) float array
    translations : (n_joints, 3) float array

    Returns
    -------
    (n_verts, 3) float array

    Examples
    --------
    >>> import numpy as np
    >>> v = np.random.default_rng(0).normal(size=(5, 3)); w = np.full((5, 2), 0.5)
    >>> R = np.stack([np.eye(3)[[1, 0, 2]] * [1, -1, 1]] * 2); t = np.ones((2, 3))
    >>> bool(np.allclose(linear_blend_skinning(v, w, R, t), v @ R[0].T + t[0]))
    True
    """
    vertices = as_points(vertices, "vertices", axis="n_verts")
    sizes = {}
    rotations = as_array(rotations, "rotations", ("n_joints", 3, 3), sizes)
    translations = as_array(translations, "translations", ("n_joints", 3), sizes)
    weights = as_weights(weights, len(vertices), n_joints=sizes["n_joints"], keep_sparse=True)
    return _linear_blend_skinning(vertices, weights, rotations, translations)


def _linear_blend_skinning(vertices, weights, rotations, translations):
    """:func:`linear_blend_skinning` without the input check."""
    transforms = np.concatenate([rotations, translations[:, :, None]], axis=2).reshape(len(rotations), 12)
    blended = np.asarray(weights @ transforms).reshape(-1, 3, 4)
    return np.einsum("vij,vj->vi", blended[:, :, :3], vertices) + blended[:, :, 3]

"""PCA over per-triangle deformation gradients, and the linear body map V'(β) it gives.

This is the model-building half of §4.1. Each database body is described by its deformation
gradients S_k relative to the template (9 numbers per triangle). PCA over them gives

    S(β) = S̄ + Σ_c β_c σ_c U_c,

with β in standard deviations (so the shape prior in fitting is simply ||β||²). Eq. 1 turns
S(β) into vertices by a Poisson solve, and because that solve is linear in S, V'(β) is affine
in β: V'(β) = V̄ + Σ_c β_c B_c, where B_c is the Poisson solution of one component. We solve
for V̄ and each B_c once at build time, so evaluating the body is a small matrix product — this
is what makes M(θ, β) cheap enough to evaluate thousands of times in fitting.
"""

from __future__ import annotations

import numpy as np

from ..geometry import PoissonReconstruction, triangle_areas, triangle_frames

__all__ = ["shape_features", "pca", "choose_components", "poisson_basis"]


def shape_features(template_vertices, faces, bodies, *, batch=64):
    """Area-weighted deformation-gradient features of bodies, for PCA.

    Feature block k is ``sqrt(area_k) · (S_k − I)`` flattened (9 numbers), so Euclidean
    distances between feature vectors are area-weighted L2 distances between gradient fields
    (a big triangle counts more than a small one).

    Parameters
    ----------
    template_vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
    bodies : (n_bodies, n_verts, 3) float array

    Returns
    -------
    (n_bodies, 9 * n_faces) float32 array
    """
    weight = np.sqrt(triangle_areas(template_vertices, faces))[:, None, None].astype(np.float32)
    inverse = np.linalg.inv(triangle_frames(template_vertices, faces)).astype(np.float32)
    eye = np.eye(3, dtype=np.float32)
    out = np.empty((len(bodies), 9 * len(faces)), dtype=np.float32)
    for start in range(0, len(bodies), batch):
        # float32 halves the memory traffic; S − I is stored in float32 anyway.
        frames = triangle_frames(np.asarray(bodies[start:start + batch], dtype=np.float32), faces)
        S = frames @ inverse
        out[start:start + batch] = ((S - eye) * weight).reshape(len(S), -1)
    return out


def pca(features):
    """PCA by the Gram matrix (n_bodies is far smaller than the feature count).

    Parameters
    ----------
    features : (n_bodies, n_features) float array

    Returns
    -------
    mean : (n_features,) float array
    components : (n_ranks, n_features) float32 array
        Orthonormal rows, by decreasing variance.
    variances : (n_ranks,) float array
        Variance along each component (divided by n_bodies - 1).
    """
    mean = features.mean(axis=0, dtype=np.float64)
    centred = features - mean.astype(features.dtype)
    gram = (centred @ centred.T).astype(np.float64)
    eigval, eigvec = np.linalg.eigh(gram)
    order = np.argsort(eigval)[::-1]
    eigval, eigvec = eigval[order], eigvec[:, order]
    keep = eigval > eigval[0] * 1e-10
    eigval, eigvec = eigval[keep], eigvec[:, keep]
    components = (eigvec.T.astype(features.dtype) @ centred) / np.sqrt(eigval)[:, None].astype(features.dtype)
    variances = eigval / max(len(features) - 1, 1)
    return mean, components.astype(np.float32), variances


def choose_components(variances, explained=0.9995, max_components=None):
    """The fewest leading components whose cumulative explained variance reaches ``explained``."""
    ratio = np.cumsum(variances) / np.sum(variances)
    n = int(np.searchsorted(ratio, explained) + 1)
    n = min(n, len(variances))
    return n if max_components is None else min(n, max_components)


def poisson_basis(template_vertices, faces, mean, components, scales, centroid,
                  solver: PoissonReconstruction | None = None):
    """V̄ and B_c of V'(β) = V̄ + Σ_c β_c B_c, by one Poisson solve each (eq. 1).

    Parameters
    ----------
    mean, components : feature-space mean (n_features,) and rows (n_components, n_features)
        As returned by :func:`pca` (area-weighted ``S − I`` features).
    scales : (n_components,) float array
        Standard deviation of each component (β is measured in these).
    centroid : (3,) float array
        Area-weighted centroid given to V̄ (the database's mean centroid).

    Returns
    -------
    mean_vertices : (n_verts, 3) float array
    basis : (n_components, n_verts, 3) float array
    """
    solver = solver or PoissonReconstruction(template_vertices, faces)
    weight = np.sqrt(triangle_areas(template_vertices, faces))[:, None, None]
    n_faces = len(faces)

    def gradients(feature):
        return np.asarray(feature, dtype=np.float64).reshape(n_faces, 3, 3) / weight

    mean_vertices = solver.solve(np.eye(3) + gradients(mean), centroid=centroid)
    basis = np.stack([solver.solve(s * gradients(c)) for c, s in zip(components, scales)])
    return mean_vertices, basis

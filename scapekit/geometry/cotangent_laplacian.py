"""The cotangent Laplacian of a triangle mesh."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._checks import as_mesh

__all__ = ["cotangent_laplacian"]


def cotangent_laplacian(vertices, faces):
    """The cotangent Laplacian ``L`` (positive semi-definite convention).

    ``L[i, j] = -(cot α_ij + cot β_ij) / 2`` for an edge (i, j), rows summing to zero, so
    ``x @ L @ x`` is the Dirichlet energy of x. Pinkall & Polthier 1993; Meyer et al. 2003.
    It equals ``Gᵀ M G`` with G the :func:`~scapekit.geometry.gradient_operator` and M the
    triangle areas.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Positions (cotangents have no unit, so neither does ``L``).
    faces : (n_faces, 3) int array
        Triangles, either orientation; degenerate ones should be left out first
        (:func:`~scapekit.geometry.usable_faces`).

    Returns
    -------
    (n_verts, n_verts) sparse CSR matrix, symmetric

    Examples
    --------
    A unit right triangle: the right angle (cotangent 0) adds nothing to the hypotenuse, each
    45° angle gives its opposite leg ``-cot(45°) / 2 = -0.5``.

    >>> cotangent_laplacian([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]).toarray().tolist()
    [[1.0, -0.5, -0.5], [-0.5, 0.5, 0.0], [-0.5, 0.0, 0.5]]
    """
    vertices, faces = as_mesh(vertices, faces)
    return _cotangent_laplacian(vertices, faces)


def _cotangent_laplacian(vertices, faces):
    """:func:`cotangent_laplacian` without the input check."""
    n = len(vertices)
    rows, cols, vals = [], [], []
    for corner in range(3):
        i, j, k = faces[:, corner], faces[:, (corner + 1) % 3], faces[:, (corner + 2) % 3]
        a, b = vertices[j] - vertices[i], vertices[k] - vertices[i]
        cot = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(np.cross(a, b), axis=1), 1e-300)
        # the angle at corner i is opposite edge (j, k)
        rows += [j, k]
        cols += [k, j]
        vals += [-0.5 * cot, -0.5 * cot]
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    off = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    return (off - sp.diags(np.asarray(off.sum(axis=1)).ravel())).tocsr()

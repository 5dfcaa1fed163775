"""Sparse differential operators on triangle meshes: gradient, mass, cotangent Laplacian."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .triangles import triangle_areas, triangle_normals

__all__ = ["gradient_operator", "cotangent_laplacian", "vertex_areas"]


def gradient_operator(vertices, faces):
    """The piecewise-constant gradient of piecewise-linear functions on a triangle mesh.

    Row ``3 k + c`` of ``G`` gives component ``c`` of the gradient, on triangle ``k``, of the
    function interpolating the values given at the vertices. For triangle (i, j, l) with unit
    normal N and area A, the hat function of vertex i has gradient N x (x_l - x_j) / (2 A).

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array

    Returns
    -------
    G : (3 * n_faces, n_verts) sparse CSR matrix

    Notes
    -----
    With the area mass ``M = diag(area_k)`` repeated over the three components,
    ``G.T @ M @ G`` is the cotangent Laplacian (see :func:`cotangent_laplacian`).
    """
    n_faces = len(faces)
    area = triangle_areas(vertices, faces)
    normal = triangle_normals(vertices, faces)
    rows, cols, vals = [], [], []
    for corner in range(3):
        j, l = faces[:, (corner + 1) % 3], faces[:, (corner + 2) % 3]
        grad = np.cross(normal, vertices[l] - vertices[j]) / (2.0 * np.maximum(area, 1e-300))[:, None]
        for c in range(3):
            rows.append(3 * np.arange(n_faces) + c)
            cols.append(faces[:, corner])
            vals.append(grad[:, c])
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(3 * n_faces, len(vertices)),
    )


def cotangent_laplacian(vertices, faces):
    """The cotangent Laplacian ``L`` (positive semi-definite convention).

    ``L[i, j] = -(cot α_ij + cot β_ij) / 2`` for an edge (i, j), rows summing to zero, so
    ``x @ L @ x`` is the Dirichlet energy of x. Pinkall & Polthier 1993; Meyer et al. 2003.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array

    Returns
    -------
    (n_verts, n_verts) sparse CSR matrix, symmetric
    """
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


def vertex_areas(vertices, faces):
    """Barycentric vertex areas: a third of the area of every triangle around each vertex."""
    area = triangle_areas(vertices, faces)
    return np.bincount(faces.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(vertices))

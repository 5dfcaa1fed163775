"""The gradient of piecewise-linear functions on a triangle mesh, as a sparse matrix."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._checks import as_mesh
from .triangle_areas import _triangle_areas
from .triangle_normals import _triangle_normals

__all__ = ["gradient_operator"]


def gradient_operator(vertices, faces):
    """The piecewise-constant gradient of piecewise-linear functions on a triangle mesh.

    Row ``3 k + c`` of ``G`` gives component ``c`` of the gradient, on triangle ``k``, of the
    function interpolating the values given at the vertices. For triangle (i, j, l) with unit
    normal N and area A, the hat function of vertex i has gradient N x (x_l - x_j) / (2 A).

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Positions, metres (gradients come per metre).
    faces : (n_faces, 3) int array
        Triangles; their order fixes the row blocks of ``G``.

    Returns
    -------
    G : (3 * n_faces, n_verts) sparse CSR matrix

    Notes
    -----
    With the area mass ``M = diag(area_k)`` repeated over the three components,
    ``G.T @ M @ G`` is the cotangent Laplacian (see
    :func:`~scapekit.geometry.cotangent_laplacian`).

    Examples
    --------
    On the unit right triangle the hat function of the right-angle corner falls by 1 along
    each leg:

    >>> G = gradient_operator([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> G.toarray()[:, 0].tolist()
    [-1.0, -1.0, 0.0]
    """
    vertices, faces = as_mesh(vertices, faces)
    return _gradient_operator(vertices, faces)


def _gradient_operator(vertices, faces):
    """:func:`gradient_operator` without the input check."""
    n_faces = len(faces)
    area = _triangle_areas(vertices, faces)
    normal = _triangle_normals(vertices, faces)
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

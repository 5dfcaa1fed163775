"""Unit normals of triangles."""

from __future__ import annotations

import numpy as np

from .._checks import as_mesh

__all__ = ["triangle_normals"]


def triangle_normals(vertices, faces):
    """Unit normals of triangles, by the right-hand rule on each face's vertex order.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Positions (any unit: unit normals have none).
    faces : (n_faces, 3) int array
        Triangles; a counter-clockwise corner order seen from outside gives outward normals.

    Returns
    -------
    (n_faces, 3) float array
        Zero for a triangle without area.

    Examples
    --------
    >>> import numpy as np
    >>> triangle_normals(np.eye(3), [[0, 1, 2]]).round(4).tolist()
    [[0.5774, 0.5774, 0.5774]]
    """
    return _triangle_normals(*as_mesh(vertices, faces))


def _cross_products(vertices, faces):
    """``(v1 - v0) x (v2 - v0)`` of each triangle: its normal direction, twice its area long.

    Unchecked (the kernels that call it check first); ``vertices`` may be a stack
    ``(..., n_verts, 3)``.
    """
    v0, v1, v2 = (vertices[..., faces[:, k], :] for k in range(3))
    return np.cross(v1 - v0, v2 - v0)


def _triangle_normals(vertices, faces):
    """:func:`triangle_normals` without the input check, for kernels that checked already."""
    n = _cross_products(vertices, faces)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

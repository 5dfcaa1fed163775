"""Areas of triangles."""

from __future__ import annotations

import numpy as np

from .._checks import as_mesh
from .triangle_normals import _cross_products

__all__ = ["triangle_areas"]


def triangle_areas(vertices, faces):
    """Areas of triangles.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Positions, in metres (or any unit: areas come in its square).
    faces : (n_faces, 3) int array

    Returns
    -------
    (n_faces,) float array

    Examples
    --------
    >>> triangle_areas([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]).tolist()
    [0.5]
    """
    return _triangle_areas(*as_mesh(vertices, faces))


def _triangle_areas(vertices, faces):
    """:func:`triangle_areas` without the input check, for kernels that checked already."""
    return 0.5 * np.linalg.norm(_cross_products(vertices, faces), axis=1)

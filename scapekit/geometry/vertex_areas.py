"""Barycentric vertex areas: the lumped mass matrix of a triangle mesh."""

from __future__ import annotations

import numpy as np

from .._checks import as_mesh
from .triangle_areas import _triangle_areas

__all__ = ["vertex_areas"]


def vertex_areas(vertices, faces):
    """Barycentric vertex areas: a third of the area of every triangle around each vertex.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Positions, metres (areas in square metres).
    faces : (n_faces, 3) int array
        Triangles, either orientation.

    Returns
    -------
    (n_verts,) float array
        Zero for vertices no face touches; sums to the surface area.

    Examples
    --------
    >>> vertex_areas([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], [[0, 1, 2]]).round(4).tolist()
    [0.1667, 0.1667, 0.1667, 0.0]
    """
    vertices, faces = as_mesh(vertices, faces)
    return _vertex_areas(vertices, faces)


def _vertex_areas(vertices, faces):
    """:func:`vertex_areas` without the input check."""
    area = _triangle_areas(vertices, faces)
    return np.bincount(faces.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(vertices))

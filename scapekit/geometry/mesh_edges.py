"""The undirected edges of a triangle mesh, each once, and which edge each triangle side is."""

from __future__ import annotations

import numpy as np

from .._checks import as_faces

__all__ = ["mesh_edges"]


def mesh_edges(faces, n_vertices: int):
    """Unique undirected edges of the triangles, the edge of each triangle side, and counts.

    An edge is one integer key ``lo · n + hi`` while they are made unique (``np.unique``
    along ``axis=0`` sorts rows as records, ~10× slower on a scan's 600K sides). Hole rims are
    the edges one triangle uses (``counts == 1``), non-manifold edges those three or more do.

    Parameters
    ----------
    faces : (n_faces, 3) int array
    n_vertices : int

    Returns
    -------
    edges : (n_edges, 2) int64 array
        ``lo < hi`` in every row, rows sorted by ``(lo, hi)``.
    face_edges : (n_faces, 3) int64 array
        ``face_edges[f, j]`` is the edge ``(F[f, j], F[f, (j + 1) % 3])``.
    counts : (n_edges,) int64 array
        The triangles using each edge.

    Examples
    --------
    >>> edges, face_edges, counts = mesh_edges([[0, 1, 2], [2, 1, 3]], 4)
    >>> edges.tolist(), face_edges.tolist(), counts.tolist()
    ([[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]], [[0, 2, 1], [2, 3, 4]], [1, 1, 2, 1, 1])
    """
    n = int(n_vertices)
    F = as_faces(faces, n, allow_empty=True)
    return _mesh_edges(F, n)


def _mesh_edges(F, n):
    """:func:`mesh_edges` on faces already checked (int64, indices below ``n``)."""
    a, b = F, np.roll(F, -1, axis=1)
    lo, hi = np.minimum(a, b).ravel(), np.maximum(a, b).ravel()
    base = np.int64(max(n, 1))
    keys, inverse, counts = np.unique(lo * base + hi, return_inverse=True, return_counts=True)
    edges = np.stack([keys // base, keys % base], axis=1)
    return edges, inverse.reshape(F.shape), counts

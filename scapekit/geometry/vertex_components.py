"""The connected pieces of a triangle mesh, as labels of its vertices."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .._checks import as_faces

__all__ = ["vertex_components"]


def vertex_components(faces, n_vertices: int):
    """Connected components of the graph of the triangles' edges.

    Two vertices are in one piece when a chain of triangles joins them; a vertex no triangle
    uses is a piece of its own. Pass the triangles that count (e.g. the usable ones,
    :func:`~scapekit.geometry.usable_faces`): harmonic weights and bone heat solve each piece
    on its own, the scan loader weighs the pieces by area.

    Parameters
    ----------
    faces : (n_faces, 3) int array
    n_vertices : int

    Returns
    -------
    n_pieces : int
    labels : (n_vertices,) int array
        The piece of each vertex, 0 .. n_pieces - 1.

    Examples
    --------
    >>> vertex_components([[0, 1, 2], [3, 4, 5]], 7)
    (3, array([0, 0, 0, 1, 1, 1, 2], dtype=int32))
    """
    n = int(n_vertices)
    F = as_faces(faces, n, allow_empty=True)
    rows = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
    cols = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    graph = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    return connected_components(graph, directed=False)

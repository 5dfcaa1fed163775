"""Area-weighted unit normals at the vertices of a triangle mesh."""

from __future__ import annotations

import numpy as np

from .._checks import as_array, as_mesh
from ..errors import BadInputError
from .triangle_normals import _cross_products

__all__ = ["vertex_normals"]


def vertex_normals(vertices, faces, *, fallback=None):
    """Unit vertex normals: area-weighted sums of the adjacent face normals.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
    fallback : (3,) float array, optional
        The direction (normalised here) of a vertex no triangle with area touches (a glTF file wants a unit normal
        everywhere, so its writer passes ``(0, 1, 0)``). Default: zero there.

    Returns
    -------
    (n_verts, 3) float array

    Examples
    --------
    The corner of a cube-like tetrahedron gets the mean of its three faces' directions:

    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> (vertex_normals(V, F)[0] * np.sqrt(3)).round(6).tolist()
    [-1.0, -1.0, -1.0]
    """
    vertices, faces = as_mesh(vertices, faces)
    if fallback is not None:
        fallback = as_array(fallback, "fallback", (3,))
        if not fallback.any():
            raise BadInputError("fallback should be a non-zero direction such as (0, 1, 0), got zeros")
        fallback = fallback / np.linalg.norm(fallback)
    return _vertex_normals(vertices, faces, fallback)


def _vertex_normals(vertices, faces, fallback=None):
    """:func:`vertex_normals` without the input check (``fallback`` already a unit vector).

    For loops inside the package that pass arrays they already checked (the fit recomputes
    the model's normals every round, the viewer on every slider move).
    """
    n = _cross_products(vertices, faces)  # length = 2 × area: area weighting for free
    corners = faces.ravel()
    out = np.stack([np.bincount(corners, np.repeat(n[:, k], 3), len(vertices)) for k in range(3)],
                   axis=1)
    length = np.linalg.norm(out, axis=1, keepdims=True)
    normals = np.divide(out, length, out=np.zeros_like(out), where=length > 0)
    if fallback is not None:
        normals[length[:, 0] <= 0] = fallback
    return normals

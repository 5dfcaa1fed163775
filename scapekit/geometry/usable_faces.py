"""Which triangles a cotangent Laplacian (or any per-triangle solve) can use."""

from __future__ import annotations

import numpy as np

from .._checks import as_mesh

__all__ = ["usable_faces", "DEGENERATE_QUALITY"]

#: a triangle counts as degenerate when 2·area / (longest edge)² is at most this (its smallest
#: angle is then below ~1e-10 rad, where cotangents stop meaning anything).
DEGENERATE_QUALITY = 1e-10


def usable_faces(vertices, faces):
    """Mask of triangles with distinct corners and non-negligible area.

    The one rule for this in scapekit: harmonic skin weights, bone heat and deformation
    transfer drop the other triangles from their Laplacians, and the scan loader leaves them
    out of the surface (and says how many).

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Positions (the test compares an area with a squared length: any unit).
    faces : (n_faces, 3) int array
        Triangles, as a scan file gives them (repeated corners allowed).

    Returns
    -------
    (n_faces,) bool array
        True where ``2 · area > DEGENERATE_QUALITY · (longest edge)²``, the longest edge is
        not zero and the three corner indices differ.

    Examples
    --------
    >>> usable_faces([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]],
    ...              [[0, 1, 2], [0, 1, 3], [0, 0, 2]]).tolist()
    [True, False, False]
    """
    return _usable_faces(*as_mesh(vertices, faces))


def _usable_faces(vertices, faces, cross=None):
    """:func:`usable_faces` without the input check; ``cross`` the triangles' edge cross
    products ``(v1 - v0) x (v2 - v0)`` when the caller has them."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    double_area = np.linalg.norm(np.cross(b - a, c - a) if cross is None else cross, axis=1)
    longest = np.max(np.stack([np.einsum("ij,ij->i", e, e) for e in (b - a, c - b, a - c)]), axis=0)
    distinct = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])
    return distinct & (double_area > DEGENERATE_QUALITY * longest) & (longest > 0)

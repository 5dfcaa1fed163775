"""Per-triangle deformation gradients between two meshes in one topology (SCAPE's S_k)."""

from __future__ import annotations

import numpy as np

from .._checks import as_faces, as_point_stack, as_points
from .triangle_frames import _triangle_frames

__all__ = ["deformation_gradients"]


def deformation_gradients(rest, deformed, faces):
    """Deformation gradient of every triangle from ``rest`` to ``deformed``.

    For triangle k with frames W_k (rest) and W'_k (deformed) built by
    :func:`~scapekit.geometry.triangle_frames`, the gradient is the 3x3 matrix
    S_k = W'_k W_k^-1: it maps the rest triangle's edges onto the deformed ones and its
    (scaled) normal onto the deformed normal. This is S_k of Anguelov et al. 2005 (SCAPE),
    the per-triangle shape deformation the paper's eq. 1 reconstructs a body from.

    Parameters
    ----------
    rest : (n_verts, 3) float array
    deformed : (..., n_verts, 3) float array
        One mesh or a stack of meshes.
    faces : (n_faces, 3) int array

    Returns
    -------
    (..., n_faces, 3, 3) float array

    Examples
    --------
    >>> import numpy as np
    >>> v = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]); f = np.array([[0, 1, 2]])
    >>> S = deformation_gradients(v, 2.0 * v, f)
    >>> bool(np.allclose(S[0], 2.0 * np.eye(3)))  # the frame's scaled normal grows like the edges
    True
    """
    rest = as_points(rest, "rest", axis="n_verts")
    deformed = as_point_stack(deformed, "deformed", n=len(rest))
    faces = as_faces(faces, len(rest))
    inverse = np.linalg.inv(_triangle_frames(rest, faces))
    return _triangle_frames(deformed, faces) @ inverse

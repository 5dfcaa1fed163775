"""The local frame of each triangle that SCAPE's deformation gradients are built on."""

from __future__ import annotations

import numpy as np

from .._checks import as_faces, as_point_stack

__all__ = ["triangle_frames"]


def triangle_frames(vertices, faces):
    """The 3x3 frame ``[v1 - v0, v2 - v0, n / sqrt(|n|)]`` of each triangle.

    Sumner & Popović (2004) add a fourth vertex off each triangle along its normal, scaled by
    the square root of the normal's length so the frame scales like the triangle's edges; the
    deformation gradient of a triangle is then ``frame' @ inv(frame)``.

    Parameters
    ----------
    vertices : (..., n_verts, 3) float array
        One mesh or a stack of meshes in the same topology. The float dtype is kept (a float32
        stack gives float32 frames).
    faces : (n_faces, 3) int array

    Returns
    -------
    (..., n_faces, 3, 3) float array
        Columns are the two edges and the scaled normal.

    Examples
    --------
    >>> triangle_frames([[0., 0, 0], [2, 0, 0], [0, 2, 0]], [[0, 1, 2]])[0].tolist()
    [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]
    """
    vertices = as_point_stack(vertices)
    return _triangle_frames(vertices, as_faces(faces, vertices.shape[-2]))


def _triangle_frames(vertices, faces):
    """:func:`triangle_frames` without the input check, for kernels that checked already."""
    v0, v1, v2 = (vertices[..., faces[:, k], :] for k in range(3))
    e1, e2 = v1 - v0, v2 - v0
    n = np.cross(e1, e2)
    n = n / np.sqrt(np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300))
    return np.stack([e1, e2, n], axis=-1)

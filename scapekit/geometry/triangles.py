"""Per-triangle quantities: areas, unit normals, and the local frames SCAPE builds on."""

from __future__ import annotations

import numpy as np

__all__ = ["triangle_areas", "triangle_normals", "triangle_frames", "vertex_normals"]


def _edges(vertices, faces):
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    return v1 - v0, v2 - v0


def triangle_areas(vertices, faces):
    """Areas of triangles.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array

    Returns
    -------
    (n_faces,) float array
    """
    e1, e2 = _edges(vertices, faces)
    return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)


def triangle_normals(vertices, faces):
    """Unit normals of triangles (right-hand rule on the face's vertex order)."""
    e1, e2 = _edges(vertices, faces)
    n = np.cross(e1, e2)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def triangle_frames(vertices, faces):
    """The 3x3 frame ``[v1 - v0, v2 - v0, n / sqrt(|n|)]`` of each triangle.

    Sumner & Popović (2004) add a fourth vertex off each triangle along its normal, scaled by
    the square root of the normal's length so the frame scales like the triangle's edges; the
    deformation gradient of a triangle is then ``frame' @ inv(frame)``.

    Parameters
    ----------
    vertices : (..., n_verts, 3) float array
        One mesh or a stack of meshes in the same topology.
    faces : (n_faces, 3) int array

    Returns
    -------
    (..., n_faces, 3, 3) float array
        Columns are the two edges and the scaled normal.
    """
    v0, v1, v2 = (vertices[..., faces[:, k], :] for k in range(3))
    e1, e2 = v1 - v0, v2 - v0
    n = np.cross(e1, e2)
    n = n / np.sqrt(np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300))
    return np.stack([e1, e2, n], axis=-1)


def vertex_normals(vertices, faces):
    """Unit vertex normals: area-weighted sums of the adjacent face normals.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array

    Returns
    -------
    (n_verts, 3) float array
        Zero for vertices no face touches.
    """
    n = np.cross(*_edges(vertices, faces))  # length = 2 × area: area weighting for free
    corners = np.asarray(faces).ravel()
    out = np.stack([np.bincount(corners, np.repeat(n[:, k], 3), len(vertices)) for k in range(3)],
                   axis=1)
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, length, out=np.zeros_like(out), where=length > 0)

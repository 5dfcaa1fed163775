"""Degradations: what makes a clean mesh look scanned — noise along the normals, holes, cut-off
soles."""

from __future__ import annotations

import numpy as np

from ..errors import BadInputError
from ..geometry import vertex_normals
from ..geometry.triangle_normals import _triangle_normals as _face_normals

__all__ = ["degrade"]


def degrade(vertices: np.ndarray, faces: np.ndarray, rng: np.random.Generator, *,
            noise_mm: float = 0.0, holes: int = 0, crop_soles_mm: float = 0.0,
            floor: float = 0.0, head: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Make a clean model-frame mesh look scanned: noise, holes, cut-off soles.

    Parameters
    ----------
    vertices : (n_scan_verts, 3) float array
        Metres, model frame (Y up).
    faces : (n_scan_faces, 3) int array
    rng : numpy.random.Generator
    noise_mm : float
        Std of Gaussian noise along the vertex normals, millimetres.
    holes : int
        Patches 2–5 cm in radius to remove, none within 20 cm of ``head``.
    crop_soles_mm : float
        Faces with a vertex below ``floor`` + this go.
    floor : float
        Height of the floor (the body's lowest point), metres.
    head : (3,) float array
        The head joint; required when ``holes`` > 0.

    Returns
    -------
    vertices, faces : the degraded mesh (unused vertices removed)
    """
    if noise_mm > 0:
        normals = vertex_normals(vertices, faces)
        vertices = vertices + normals * rng.normal(0.0, noise_mm * 1e-3, (len(vertices), 1))
    drop = np.zeros(len(faces), dtype=bool)
    if holes:
        if head is None:
            raise BadInputError("degrade needs the head joint (head=) to keep holes off the head")
        drop |= _hole_faces(vertices, faces, np.asarray(head, dtype=float), holes, rng)
    if crop_soles_mm > 0:
        drop |= (vertices[faces, 1] < floor + crop_soles_mm * 1e-3).any(axis=1)
    return _remove_faces(vertices, faces, drop) if drop.any() else (vertices, faces)




def _remove_faces(vertices: np.ndarray, faces: np.ndarray, drop: np.ndarray):
    """Drop faces, then the vertices no face uses; returns (vertices, faces)."""
    faces = faces[~drop]
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return vertices[used], remap[faces]


def _hole_faces(vertices: np.ndarray, faces: np.ndarray, head: np.ndarray, n_holes: int,
                rng: np.random.Generator) -> np.ndarray:
    """Faces to drop: ``n_holes`` patches within balls of radius 2–5 cm, away from the head.

    A patch holds the faces whose centroid is inside the ball and whose normal faces the same
    side as the centre's normal, so a hole never cuts a limb through.
    """
    centroids = vertices[faces].mean(axis=1)
    face_normals = _face_normals(vertices, faces)
    normals = vertex_normals(vertices, faces)
    head_centre = head + np.array([0.0, 0.07, 0.0])  # the head bone's head is at the neck
    allowed = np.flatnonzero(np.linalg.norm(vertices - head_centre, axis=1) > 0.2)
    drop = np.zeros(len(faces), dtype=bool)
    for centre in rng.choice(allowed, size=n_holes, replace=False):
        radius = rng.uniform(0.02, 0.05)
        near = np.linalg.norm(centroids - vertices[centre], axis=1) < radius
        drop |= near & (face_normals @ normals[centre] > 0.0)
    return drop

"""Scan hygiene: what is checked and worked around once the geometry is read.

Shapes and finite numbers checked, unusable texture data dropped, bit-identical vertices
welded for normals (STL corners, UV seams), zero-area and repeated triangles left out,
non-manifold edges and scanner dust reported, two people side by side refused, and a mesh
wound inside out told (its normals are turned outward; the file is not touched).
"""

from __future__ import annotations

import numpy as np

from ..errors import BadInputError
from ..geometry.triangle_normals import _cross_products
from ..geometry.usable_faces import _usable_faces
from ..geometry.vertex_components import vertex_components
from ..geometry.vertex_normals import _vertex_normals
from ._formats import _too_many_faces

MIN_FACES = 100  # below this a mesh cannot be a body scan (the template has 26,756)
MIN_POINTS = 100
_DUST_SHARE = 0.01  # a loose piece with less than this share of the surface is scanner dust
_FIGURE_SHARE = 0.2  # pieces with more than this share, apart and as long as the scan, are figures
_FLIPPED = -0.2  # normalised outwardness below this: the mesh is wound inside out


def _usable_texture(path, uvs, texture):
    """``(uvs, texture, warnings)``: texture coordinates that are not finite, and a texture
    image that cannot be decoded (PIL decodes on first use: the export would fail on it), are
    dropped with a warning; the scan loads untextured, as when its texture file is missing."""
    warnings = []
    if uvs is not None and (uvs.ndim != 2 or uvs.shape[1] != 2 or not np.isfinite(uvs).all()):
        what = (f"{int(np.count_nonzero(~np.isfinite(uvs).all(axis=1))):,} texture coordinates are "
                "NaN or infinite" if uvs.ndim == 2 and uvs.shape[1] == 2
                else f"its texture coordinates are not (u, v) pairs (shape {uvs.shape})")
        warnings.append(f"{path}: {what}; the scan is loaded without its texture (export it again "
                        "to keep the texture)")
        return None, None, warnings
    if texture is not None:
        try:
            texture.load()
        except Exception as exc:  # PIL's decoders raise OSError, SyntaxError, ValueError ... on bad data
            detail = " ".join(str(exc).split())[:120] or type(exc).__name__
            warnings.append(f"{path}: its texture image cannot be decoded ({detail}); the scan is "
                            "loaded without its texture (export it again to keep the texture)")
            texture = None
    return uvs, texture, warnings


def _check_geometry(path, points, faces, is_point_cloud, max_faces):
    if points.ndim != 2 or points.shape[1] != 3:
        raise BadInputError(
            f"{path}: its vertices are not 3D points (read as an array of shape {points.shape}); "
            "the file is corrupt or truncated; export the scan again"
        )
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise BadInputError(
            f"{path}: its faces are not triangles (read as an array of shape {faces.shape}); "
            "the file is corrupt or truncated; export the scan again"
        )
    if len(points) == 0:
        raise BadInputError(f"{path}: holds no vertices; export the scan again")
    bad = int(np.count_nonzero(~np.isfinite(points).all(axis=1)))
    if bad:
        raise BadInputError(
            f"{path}: {bad} of {len(points)} vertices have NaN or infinite coordinates; "
            "repair or export the scan again"
        )
    if len(faces) and (faces.min() < 0 or faces.max() >= len(points)):
        worst = int(faces.max()) if faces.max() >= len(points) else int(faces.min())
        raise BadInputError(
            f"{path}: a face refers to vertex {worst}, outside the vertex list (0 to "
            f"{len(points) - 1}); the file is corrupt; export the scan again"
        )
    if is_point_cloud:
        if len(points) < MIN_POINTS:
            raise BadInputError(
                f"{path}: {len(points)} points is too small to be a body scan "
                f"(at least {MIN_POINTS}); check that this is the right file"
            )
    elif len(faces) < MIN_FACES:
        raise BadInputError(
            f"{path}: {len(faces)} triangles is too small to be a body scan "
            f"(at least {MIN_FACES}); check that this is the right file"
        )
    if len(faces) > max_faces:
        raise _too_many_faces(path, len(faces), max_faces)
    if not np.ptp(points, axis=0).any():
        raise BadInputError(f"{path}: all {len(points)} vertices are at one point; not a body scan; check that this is the right file")


def _vertex_areas(points, faces, cross):
    """Surface weight of each vertex: a third of its triangles' areas (1 per point for clouds)."""
    if len(faces):
        third = np.linalg.norm(cross, axis=1) / 6.0
        weights = np.bincount(faces.ravel(), weights=np.repeat(third, 3), minlength=len(points))
        if weights.sum() > 0:
            return weights
    return np.ones(len(points))


def _weld(points):
    """``(inverse, n_unique)``: each vertex's index among the bit-identical positions."""
    bits = np.ascontiguousarray(points, dtype=np.float64).view(np.uint64).reshape(-1, 3)
    key = _mix(_mix(_mix(bits[:, 0]) ^ bits[:, 1]) ^ bits[:, 2])
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    if not np.array_equal(points[first[inverse]], points):  # a hash collision: exact path
        _, first, inverse = np.unique(points, axis=0, return_index=True, return_inverse=True)
    return inverse.ravel(), len(first)


def _mix(z):
    """splitmix64's finalizer: a well-spread 64-bit hash of each uint64 (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def _shared_normals(points, welded, faces, rotation):
    """Unit area-weighted vertex normals in the model frame, one per set of vertices at
    bit-identical positions (``welded`` is :func:`_weld`'s): the normals of the welded mesh.

    The positions are only turned (``rotation`` has exact 0/±1 entries), not scaled, so the
    face cross products are the file frame's, turned: normals do not depend on the unit.
    """
    inverse, n_unique = welded
    unique = np.empty((n_unique, 3))
    unique[inverse] = points
    # the loader checked points and faces already: the unchecked kernel
    return _vertex_normals(unique @ rotation.T, inverse[faces])[inverse]


def _surface(path, points, faces, welded, warn_duplicates):
    """``(faces, cross, warnings, figures)``: the triangles that make the surface, their edge
    cross products (``(v1 - v0) x (v2 - v0)``), one warning per defect worked around, and
    ``(piece, big)`` for :func:`_check_figures` (each returned face's connected piece, and the
    pieces holding more than a fifth of the surface).

    Zero-area triangles and repeats (the same three welded corners, in either winding) are
    left out of the returned faces (which normals and area weights use); duplicate
    vertices, non-manifold edges and loose specks are reported. The loader refuses several
    body-sized pieces side by side (two people) with :func:`_check_figures`, once a support
    (a floor is such a piece) is removed.
    """
    warnings = []
    inverse, n_unique = welded
    if warn_duplicates and n_unique < len(points):
        warnings.append(f"{path}: {len(points) - n_unique:,} vertices repeat others at the same "
                        "position (an unwelded mesh); each such set shares one normal")
    if not len(faces):
        return faces, np.zeros((0, 3)), warnings, (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    corners = inverse[faces]
    cross = _cross_products(points, faces)
    # the rig's rule (scapekit.geometry.usable_faces): no area, or two corners at one position
    # (then their edge is exactly zero, so the area test catches welded repeats too)
    flat = ~_usable_faces(points, faces, cross)
    if flat.any():
        warnings.append(f"{path}: {int(flat.sum()):,} triangles have zero area (a repeated corner or "
                        "three points in a line); they are ignored")
    good = np.flatnonzero(~flat)
    sorted_corners = np.sort(corners[good], axis=1)
    bits = sorted_corners.astype(np.uint64)
    _, first, again = np.unique(_mix(_mix(_mix(bits[:, 0]) ^ bits[:, 1]) ^ bits[:, 2]),
                                return_index=True, return_inverse=True)
    if not np.array_equal(sorted_corners[first[again.ravel()]], sorted_corners):  # a collision
        _, first = np.unique(sorted_corners, axis=0, return_index=True)
    keep = good[np.sort(first)]
    if len(keep) < len(good):
        warnings.append(f"{path}: {len(good) - len(keep):,} duplicate triangles (the same three "
                        "corners, in either winding); each is counted once")
    tri = corners[keep]
    pairs = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    _, uses = np.unique(pairs[:, 0] * n_unique + pairs[:, 1], return_counts=True)
    if (uses > 2).any():
        warnings.append(f"{path}: {int((uses > 2).sum()):,} edges are shared by more than two "
                        "triangles (non-manifold); fitting and rigging cope with them")

    _, labels = vertex_components(tri, n_unique)
    area = np.linalg.norm(cross[keep], axis=1)
    piece = labels[tri[:, 0]]
    share = np.bincount(piece, weights=area, minlength=labels.max() + 1) / max(area.sum(), 1e-300)
    pieces = np.unique(piece)
    specks = pieces[share[pieces] < _DUST_SHARE]
    if len(specks) and len(specks) < len(pieces):
        warnings.append(f"{path}: {len(specks):,} loose pieces apart from the body "
                        f"({100 * share[specks].sum():.2g}% of the surface): scanner dust? The fit "
                        "down-weights them; they stay in the mesh")
    figures = (piece, pieces[share[pieces] > _FIGURE_SHARE])
    return faces[keep], cross[keep], warnings, figures


def _check_figures(path, points, faces, piece, big):
    """Refuse two or more pieces that are each as long as the whole scan and stand apart.

    Apart: their surface centroids are more than 0.3 of the scan's length from each other
    (two people side by side), which clothing layered on a body, or a scan made of a front
    and a back shell, is not; the halves of a body cut in two by a hole are each shorter.
    """
    if len(big) < 2:
        return
    whole = np.ptp(points[faces.ravel()], axis=0).max()
    centres = []
    for label in big:
        corners = points[faces[piece == label].ravel()]
        if np.ptp(corners, axis=0).max() >= 0.7 * whole:
            centres.append(corners.mean(axis=0))
    if len(centres) < 2:
        return
    centres = np.asarray(centres)
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    np.fill_diagonal(gaps, np.inf)
    apart = int(np.count_nonzero(gaps.min(axis=1) > 0.3 * whole))
    if apart >= 2:
        raise BadInputError(
            f"{path}: holds {apart} separate pieces side by side, each as long as the whole "
            "scan (two people, or a person beside a big object?); crop the scan to one person"
        )


def _outwardness(points, faces, cross, weights):
    """How much the face normals point away from the surface's centre: +1 a sphere wound
    outward, -1 inside out (area-weighted cosine of normal and centre-to-face direction)."""
    if not len(faces):
        return 1.0
    away = (points[faces[:, 0]] + points[faces[:, 1]] + points[faces[:, 2]]) / 3.0
    away -= weights @ points / weights.sum()
    scale = np.sum(np.linalg.norm(cross, axis=1) * np.linalg.norm(away, axis=1))
    return float(np.einsum("ij,ij->", cross, away) / scale) if scale > 0 else 1.0

"""What a scanned person stands on — a floor, a turntable, a plinth — found and cut away.

Photogrammetry and turntable captures keep what was under the feet: a patch of floor, the
turntable's disc, a statue's plinth. No body explains it, so it is found geometrically and
removed before the unit, the frame and the fit are worked out (the person's height is then
the body's, not body plus plinth).

How it is found (with the scan standing along ``up``; lengths are fractions of the scan's
extent ``H`` along it, so the rule holds in any unit):

1. The support's top: faces lying flat and facing up (normal within 10° of up) in the lowest
   35 % of the scan, binned by height (bins of 0.5 % of ``H``). The bin with the most such area
   is the candidate top; it counts as a support when that area is at least 1 % of ``H²`` and
   spans at least 20 % of ``H`` horizontally. A standing body has no such face: its soles face
   down, the tops of its feet slope (on the 13 synthetic bench bodies, bare, T-posed, noisy
   and holed, the largest such bin holds under 0.1 % of ``H²``).
2. Support faces: faces wholly at or below the top (no corner more than 0.6 % of ``H`` above
   it) that either lie flat facing up (within 20°) at the top's level, or reach below it
   (the sides and bottom of a plinth or disc). Soles resting on the top face down, and the
   feet's sides rise above it: both stay with the body.
3. Support vertices: those whose every face is a support face (a vertex where feet join a
   plinth, shared by both, stays with the body); in a point cloud, points below the top.
4. Not a support: a piece of those faces holding none of the top's, joined to the body and
   reaching 10 % of ``H`` below the top is the body reaching past it — legs hanging in front
   of a seat. Nothing is removed then; the fit names the seat.

A floor wider than the person is tall makes a horizontal axis the scan's longest, which
fools the up-axis cue (:mod:`._frame`), so :func:`floor_up` looks first for a sheet: flat faces
at one end of an axis holding at least 5 % of the square of the scan's largest extent and
spanning half of it; their normal is then the up axis, pointing away from the sheet.

Its kind, from its shape: thinner than 1 % of ``H``, a floor; a round footprint (its convex
hull fills under 86 % of its bounding box), a turntable; else a plinth.
"""

from __future__ import annotations

import numpy as np

__all__ = ["find_support", "floor_up"]

_BAND = 0.35  # the top is searched in this lowest fraction of the extent
_BIN = 0.005  # height bins for the top, fraction of the extent
_MIN_AREA = 0.01  # flat upward area at the top, fraction of extent²
_MIN_SPAN = 0.20  # horizontal span of that area, fraction of the extent
_FLAT = np.cos(np.radians(10.0))  # finding the top
_FLAT_TOP = np.cos(np.radians(20.0))  # faces of the top once found
_ABOVE = 0.006  # a support face has no corner higher than this above the top
_THIN = 0.01  # thinner than this: a floor
_ROUND = 0.86  # convex hull / bounding box below this: a round footprint
_HANGING = 0.10  # a body piece reaching this far below the top (fraction of the extent): a seat


def find_support(points: np.ndarray, faces: np.ndarray, outward: float = 1.0):
    """The support under a standing scan, or None.

    Parameters
    ----------
    points : (n, 3) float array
        The scan turned upright (Y up), any unit.
    faces : (n_faces, 3) int array
        Its triangles ((0, 3) for a point cloud: a point cloud's support is not searched).
    outward : float
        +1 when the faces are wound outward, -1 when inside out: used only when the scan's
        upper part (above the lowest 35 %), whose winding decides, has no faces.

    Returns
    -------
    None or dict
        ``"vertices"`` (n,) bool mask of support vertices, ``"faces"`` (n_faces,) bool mask of
        support faces, ``"top"`` (height of its top, the points' unit), ``"kind"``
        (``"floor"``, ``"turntable"`` or ``"plinth"``).
    """
    if not len(faces):
        return None
    y = points[:, 1]
    low, extent = float(y.min()), float(np.ptp(y))
    if extent <= 0:
        return None
    corner_y = y[faces]
    # only faces low in the scan can be part of a support: the rest is not looked at
    lowest = np.minimum(np.minimum(corner_y[:, 0], corner_y[:, 1]), corner_y[:, 2])
    low_faces = np.flatnonzero(lowest < low + _BAND * extent)
    corner_y = corner_y[low_faces]
    tri = points[faces[low_faces]]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(cross, axis=1)
    area = 0.5 * length
    up = np.divide(cross[:, 1], length, out=np.zeros(len(low_faces)), where=length > 0)
    # which way a face points is told by the winding of the scan's upper part, all body
    up *= _winding(points, faces, y, low + _BAND * extent, outward)
    top = _top(tri, corner_y, area, up, low, extent)
    if top is None:
        return None
    above = corner_y.max(axis=1) <= top + _ABOVE * extent
    level = np.abs(corner_y - top).max(axis=1) <= _ABOVE * extent
    below = corner_y.min(axis=1) < top - _ABOVE * extent
    on_top = level & (up > _FLAT_TOP)
    support_face = np.zeros(len(faces), dtype=bool)
    support_face[low_faces] = above & (on_top | below)
    if not support_face.any():
        return None
    top_face = np.zeros(len(faces), dtype=bool)
    top_face[low_faces] = on_top
    if _hangs_below(points, faces, support_face, top_face, top, extent):
        return None
    body_uses = np.bincount(faces[~support_face].ravel(), minlength=len(points))
    support_uses = np.bincount(faces[support_face].ravel(), minlength=len(points))
    support_vertex = (support_uses > 0) & (body_uses == 0)
    if not support_vertex.any():
        return None
    return {"vertices": support_vertex, "faces": support_face, "top": top,
            "kind": _kind(points[support_vertex], top, extent)}


def _hangs_below(points, faces, support_face, top_face, top, extent) -> bool:
    """Whether the body reaches down past the top: a piece of the would-be support faces with
    none of the top's faces, joined to the body, reaching :data:`_HANGING` of the extent below
    the top — legs hanging in front of a seat. A person stands *on* a floor, disc or plinth; a
    seat with a body round it is left in (the fit names it: :func:`scapekit.fit.report.
    level_surface`)."""
    from ..geometry import vertex_components

    idx = np.flatnonzero(support_face)
    F = faces[idx]
    n = len(points)
    comp = vertex_components(F, n)[1][F[:, 0]]                 # the piece of each support face
    body_vertex = np.bincount(faces[~support_face].ravel(), minlength=n) > 0
    lowest = points[F, 1].min(axis=1)
    for c in np.unique(comp):
        mine = comp == c
        if top_face[idx[mine]].any() or not body_vertex[F[mine]].any():
            continue
        if lowest[mine].min() < top - _HANGING * extent:
            return True
    return False


def _winding(points, faces, y, above, fallback):
    """+1 when the faces wholly above ``above`` (the body) are wound outward, -1 inside out:
    the sign of the area-weighted cosine between face normals and the centroid-to-face
    direction (the loader's test, on the body alone: a big floor would swing it)."""
    body = faces[np.minimum(np.minimum(y[faces[:, 0]], y[faces[:, 1]]), y[faces[:, 2]]) > above]
    if not len(body):
        return fallback
    tri = points[body]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centres = tri.mean(axis=1)
    area = np.linalg.norm(cross, axis=1)
    away = centres - area @ centres / max(area.sum(), 1e-300)
    return 1.0 if np.einsum("ij,ij->", cross, away) >= 0 else -1.0


def _top(tri, corner_y, area, up, low, extent):
    """Height of the largest flat upward area low in the scan, when it is large enough."""
    flat = (up > _FLAT) & (corner_y.max(axis=1) < low + _BAND * extent)
    if not flat.any():
        return None
    centre = corner_y[flat].mean(axis=1)
    bins = np.floor((centre - low) / (_BIN * extent)).astype(np.int64)
    totals = np.bincount(bins, weights=area[flat])
    best = int(np.argmax(totals))
    near = np.abs(bins - best) <= 1
    if area[flat][near].sum() < _MIN_AREA * extent ** 2:
        return None
    corners = tri[flat][near].reshape(-1, 3)
    if np.ptp(corners[:, [0, 2]], axis=0).max() < _MIN_SPAN * extent:
        return None
    weights = area[flat][near]
    return float(weights @ centre[near] / weights.sum())


def _kind(points, top, extent) -> str:
    if top - points[:, 1].min() < _THIN * extent:
        return "floor"
    footprint = points[:, [0, 2]]
    box = np.prod(np.ptp(footprint, axis=0))
    if box <= 0 or len(footprint) < 3:
        return "plinth"
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(footprint).volume  # a 2-D hull's volume is its area
    except (QhullError, ValueError):
        return "plinth"
    return "turntable" if hull / box < _ROUND else "plinth"


_SHEET_AREA = 0.05  # a floor sheet's flat area, fraction of the largest extent squared
_SHEET_SPAN = 0.5  # and its span, fraction of the largest extent
_SHEET_END = 0.02  # it lies within this fraction of the axis's extent from one end


def floor_up(points: np.ndarray, faces: np.ndarray, cross: np.ndarray) -> str | None:
    """The up axis a floor sheet says (``"y"``, ``"-z"`` ...), or None when there is none.

    ``cross`` are the faces' edge cross products; the sheet's winding does not matter, only
    which end of its axis it lies at (the feet's end).
    """
    if not len(faces):
        return None
    length = np.linalg.norm(cross, axis=1)
    largest = float(np.ptp(points, axis=0).max())
    best = None
    for axis in range(3):
        flat = np.abs(cross[:, axis]) > _FLAT * length
        if not flat.any():
            continue
        coordinate = points[faces[flat], axis].mean(axis=1)
        low, high = points[:, axis].min(), points[:, axis].max()
        for end, near in (("low", coordinate < low + _SHEET_END * (high - low)),
                          ("high", coordinate > high - _SHEET_END * (high - low))):
            area = 0.5 * length[flat][near].sum()
            if area < _SHEET_AREA * largest * largest:  # float ** raises OverflowError on 1e200
                continue
            corners = points[faces[flat][near].ravel()]
            span = np.ptp(np.delete(corners, axis, axis=1), axis=0).max()
            if span >= _SHEET_SPAN * largest and (best is None or area > best[0]):
                best = (area, "xyz"[axis] if end == "low" else f"-{'xyz'[axis]}")
    return None if best is None else best[1]

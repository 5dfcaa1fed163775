"""Tape-measure geometry on a triangle mesh: plane sections, girths, enclosed volume, the floor
and the crown.

These are the primitives of the measurement set (:mod:`scapekit.reshape.measurements`); none
of them knows about bodies or landmarks, so each is tested on shapes with known answers (a
cylinder, an elliptic prism, a box, a sphere).

* :func:`plane_section` — where a plane cuts a mesh: one segment per crossed triangle.
* :func:`convex_girth` — what a tape around that section reads: the perimeter of the convex
  hull of the section's points in the plane (a tape spans concavities, as between the
  buttocks or under the breasts).
* :func:`enclosed_volume` — the divergence theorem, V = Σ_f (v₀ · (v₁ × v₂)) / 6 over
  outward-wound triangles; exact for a closed mesh.
* :func:`floor_plane` — the plane a standing body's soles rest on, found from the surface
  itself (it may be tilted, noisy or holed), and :func:`crown_height`, the highest point of
  the head above it; their difference is stature.

Examples
--------
A cylinder of radius 0.1 m: the tape reads 2π r, less the chord error of its 64 sides.

>>> import numpy as np, trimesh
>>> c = trimesh.creation.cylinder(radius=0.1, height=1.0, sections=64)
>>> g = convex_girth(plane_section(c.vertices, c.faces, [0, 0, 0.2], [0, 0, 1]), [0, 0, 1])
>>> round(g, 4), round(float(2 * 64 * 0.1 * np.sin(np.pi / 64)), 4)
(0.6281, 0.6281)
>>> round(enclosed_volume(c.vertices, c.faces) / (np.pi * 0.01), 3)
0.998
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial import ConvexHull, QhullError

from .._checks import as_array, as_faces, as_points
from ..errors import BadInputError
from ..geometry.mesh_edges import _mesh_edges

__all__ = ["plane_section", "section_loops", "convex_girth", "enclosed_volume", "boundary_edges", "floor_plane",
           "crown_height", "stature", "plane_basis"]

#: the floor may lean this far (degrees) from the given up axis.
MAX_TILT_DEG = 25.0
#: sole points within this height (metres) of a candidate floor plane count as resting on it.
CONTACT_BAND = 0.004
#: a leaning floor is taken only when the body stands this much straighter (degrees) on it
#: than on the level one: a body that leans a degree or two by its pose, not by the scan,
#: would otherwise flip between the two readings under a small change of shape.
LEAN_MARGIN_DEG = 1.0
#: the crown is fitted to the head points within this drop (metres) of the highest one ...
CROWN_DROP = 0.02
#: ... and this horizontal radius (metres) around it.
CROWN_RADIUS = 0.06


def _unit(vector, name) -> np.ndarray:
    v = as_array(vector, name, (3,)).astype(np.float64)
    norm = np.linalg.norm(v)
    if not np.isfinite(norm) or norm == 0:
        raise BadInputError(f"{name} should be a non-zero finite 3-vector, got {v.tolist()}")
    return v / norm


def plane_basis(normal) -> np.ndarray:
    """Two unit vectors spanning the plane normal to ``normal``: (2, 3), rows e₁, e₂ (e₁ × e₂ = n)."""
    n = np.asarray(normal, dtype=np.float64)
    # e1 = helper × n with helper the x axis (or y when n is near x), written out: np.cross's
    # generality costs more than the whole section on a small band
    if abs(n[0]) < 0.9:
        e1 = np.array([0.0, -n[2], n[1]])
    else:
        e1 = np.array([n[2], 0.0, -n[0]])
    e1 /= np.sqrt(e1 @ e1)
    e2 = np.array([n[1] * e1[2] - n[2] * e1[1], n[2] * e1[0] - n[0] * e1[2], n[0] * e1[1] - n[1] * e1[0]])
    return np.stack([e1, e2])


# --------------------------------------------------------------------------------------
# Sections and girths


def _section(V, F, origin, normal, keys=False):
    """Unchecked core of :func:`plane_section`: (m, 2, 3) segment end points; with ``keys``
    also (m, 2) ids of the crossed edges they lie on (shared by neighbouring segments)."""
    o = np.asarray(origin, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    ends, ids = _section_kernel(np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64),
                                o[0], o[1], o[2], n[0], n[1], n[2])
    return (ends, ids) if keys else ends


@njit(cache=True, nogil=True)
def _section_kernel(V, F, o0, o1, o2, n0, n1, n2):  # pragma: no cover - compiled
    """The section of :func:`_section`, compiled: the slider reads eight sections a step, and
    NumPy's dozen array passes per section cost more than the cut itself on a small band.

    A vertex with h = (v − o)·n ≥ 0 is above. A crossed triangle has one vertex alone on its
    side; its two edges leaving it hold the segment's ends, at t = h_a / (h_a − h_b)."""
    m = F.shape[0]
    nv = V.shape[0]
    h = np.empty(3)
    above = np.empty(3, np.bool_)
    crossed = np.zeros(m, np.bool_)
    count = 0
    for f in range(m):
        n_above = 0
        for c in range(3):
            v = F[f, c]
            h[c] = (V[v, 0] - o0) * n0 + (V[v, 1] - o1) * n1 + (V[v, 2] - o2) * n2
            if h[c] >= 0.0:
                n_above += 1
        if 0 < n_above < 3:
            crossed[f] = True
            count += 1
    ends = np.empty((count, 2, 3))
    ids = np.empty((count, 2), np.int64)
    r = 0
    for f in range(m):
        if not crossed[f]:
            continue
        n_above = 0
        for c in range(3):
            v = F[f, c]
            h[c] = (V[v, 0] - o0) * n0 + (V[v, 1] - o1) * n1 + (V[v, 2] - o2) * n2
            above[c] = h[c] >= 0.0
            if above[c]:
                n_above += 1
        lone = 0
        for c in range(3):           # the vertex alone on its side (the first, as np.argmax/argmin)
            if above[c] == (n_above == 1):
                lone = c
                break
        a = F[f, lone]
        for step in range(2):
            other = (lone + 1 + step) % 3
            b = F[f, other]
            t = h[lone] / (h[lone] - h[other])
            for d in range(3):
                ends[r, step, d] = V[a, d] + t * (V[b, d] - V[a, d])
            ids[r, step] = min(a, b) * nv + max(a, b)
        r += 1
    return ends, ids


def section_loops(keys) -> np.ndarray:
    """The connected piece (loop, or open curve where the mesh has a hole) of each section
    segment: (m,) labels 0..k−1, from the crossed-edge ids of :func:`_section` (segments
    sharing a crossed edge are joined; union–find, compiled)."""
    keys = np.ascontiguousarray(keys, dtype=np.int64)
    if len(keys) == 0:
        return np.zeros(0, np.int64)
    return _loop_labels(keys.reshape(-1, 2))


@njit(cache=True, nogil=True)
def _loop_labels(keys):  # pragma: no cover - compiled
    m = keys.shape[0]
    flat = keys.ravel()
    order = np.argsort(flat)
    node = np.empty(2 * m, np.int64)
    k = -1
    for r in range(2 * m):
        i = order[r]
        if r == 0 or flat[i] != flat[order[r - 1]]:
            k += 1
        node[i] = k
    parent = np.arange(k + 1)
    for s in range(m):
        a, b = node[2 * s], node[2 * s + 1]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a != b:
            parent[max(a, b)] = min(a, b)
    label = np.full(k + 1, -1, np.int64)
    out = np.empty(m, np.int64)
    n_labels = 0
    for s in range(m):
        a = node[2 * s]
        while parent[a] != a:
            a = parent[a]
        if label[a] < 0:
            label[a] = n_labels
            n_labels += 1
        out[s] = label[a]
    return out


def plane_section(vertices, faces, origin, normal, *, subset=None) -> np.ndarray:
    """Where the plane through ``origin`` normal to ``normal`` cuts a triangle mesh.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
    origin : (3,) float array
        A point of the plane (the vertices' units).
    normal : (3,) float array
        Its normal (any length but zero).
    subset : int or bool array, optional
        Only these faces are cut (e.g. the torso's, so arms are left out).

    Returns
    -------
    (m, 2, 3) float array
        One segment per crossed triangle, its two end points on the triangle's crossed edges.
        A vertex exactly on the plane counts as above it, so a crossed triangle has exactly two
        crossed edges and no segment is counted twice.
    """
    V = as_points(vertices, "vertices")
    F = as_faces(faces, len(V), allow_empty=True)
    if subset is not None:
        F = F[np.asarray(subset)]
    return _section(V, F, as_array(origin, "origin", (3,)).astype(float), _unit(normal, "normal"))


def _hull_perimeter(points2d) -> float:
    """Perimeter of the 2-D points' convex hull; twice their extent when they lie on a line
    (the tape doubles back along it); 0 for fewer than three points."""
    P = np.ascontiguousarray(points2d, dtype=np.float64)
    if len(P) < 3:
        return 0.0
    hull = hull_2d(P)
    return float(_closed_length(P[hull]))


def hull_2d(points2d) -> np.ndarray:
    """Indices of the 2-D points' convex hull, counter-clockwise, without collinear points
    (Andrew's monotone chain; two indices when all lie on a line).

    Written out, compiled, rather than :class:`scipy.spatial.ConvexHull`: the slider's readout
    takes a dozen hulls of a few hundred points a step, and qhull's set-up per call is most
    of each (the tests compare the two).
    """
    P = np.ascontiguousarray(points2d, dtype=np.float64)
    if len(P) == 0:
        return np.zeros(0, np.int64)
    return _monotone_chain(P)


@njit(cache=True, nogil=True)
def _monotone_chain(P):  # pragma: no cover - compiled
    by_y = np.argsort(P[:, 1], kind="mergesort")
    order = by_y[np.argsort(P[by_y, 0], kind="mergesort")]      # by x, then y
    n = len(order)
    if n < 3:
        return order.copy()
    chain = np.empty(2 * n, np.int64)
    k = 0
    for sweep in range(2):
        start = k
        for r in range(n):
            i = order[r] if sweep == 0 else order[n - 1 - r]
            while k >= start + 2:
                a, b = chain[k - 2], chain[k - 1]
                cross = ((P[b, 0] - P[a, 0]) * (P[i, 1] - P[a, 1])
                         - (P[b, 1] - P[a, 1]) * (P[i, 0] - P[a, 0]))
                if cross > 0.0:
                    break
                k -= 1
            chain[k] = i
            k += 1
        k -= 1                                  # the last point of each half starts the other
    if k < 2:                                   # every point the same
        return chain[:1].copy()
    return chain[:k].copy()


@njit(cache=True, nogil=True)
def _closed_length(Q):  # pragma: no cover - compiled
    total = 0.0
    n = len(Q)
    for i in range(n):
        j = (i + 1) % n
        total += np.sqrt((Q[j, 0] - Q[i, 0]) ** 2 + (Q[j, 1] - Q[i, 1]) ** 2)
    return total


def hull_contains(polygon, points, tol=1e-9) -> np.ndarray:
    """Which 2-D ``points`` lie inside (or within ``tol`` of) a counter-clockwise convex
    ``polygon`` (:func:`hull_2d`'s vertices, in order); none when it has under three."""
    Q = np.asarray(polygon, dtype=np.float64)
    q = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(Q) < 3:
        return np.zeros(len(q), bool)
    edge = np.roll(Q, -1, axis=0) - Q
    rel = q[:, None, :] - Q[None]
    cross = edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]
    return (cross >= -tol * np.linalg.norm(edge, axis=1)).all(axis=1)


def convex_girth(section, normal) -> float:
    """What a tape around a section reads: the perimeter of its points' convex hull in the plane.

    Parameters
    ----------
    section : (m, 2, 3) float array or (m, 3) float array
        Section segments (:func:`plane_section`) or points, all in one plane.
    normal : (3,) float array
        The plane's normal.

    Returns
    -------
    float
        Perimeter, the points' units; 0 for fewer than three points.
    """
    P = np.asarray(section, dtype=np.float64).reshape(-1, 3)
    if len(P) < 3:
        return 0.0
    return _hull_perimeter(P @ plane_basis(_unit(normal, "normal")).T)


# --------------------------------------------------------------------------------------
# Volume, boundary


def enclosed_volume(vertices, faces, *, origin=None) -> float:
    """The volume a triangle mesh encloses, by the divergence theorem.

    ``V = Σ_f (v₀ − o) · ((v₁ − o) × (v₂ − o)) / 6`` over faces wound outward (counter-clockwise
    seen from outside). Exact for a closed mesh, whatever ``o``; for an open one it is the
    volume of the cones from ``o`` over the surface (each hole closed by the cone from ``o``
    over its rim), so close its holes first (:func:`scapekit.reshape.measure` does, with the
    fitted body).

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
    origin : (3,) float array, optional
        Default: the vertex centroid (so the result does not depend on where the mesh is).

    Returns
    -------
    float
        Cubic units of the vertices (m³ for metres); negative when the mesh is wound inward.
    """
    V = as_points(vertices, "vertices")
    F = as_faces(faces, len(V))
    o = V.mean(axis=0) if origin is None else as_array(origin, "origin", (3,)).astype(float)
    return _volume(V, F, o)


def _volume(V, F, o) -> float:
    """Unchecked core of :func:`enclosed_volume` (compiled: ~1 ms for 200K triangles)."""
    return float(_volume_kernel(np.ascontiguousarray(V, dtype=np.float64),
                                np.ascontiguousarray(F, dtype=np.int64), float(o[0]), float(o[1]), float(o[2])))


@njit(cache=True, nogil=True)
def _volume_kernel(V, F, o0, o1, o2):  # pragma: no cover - compiled
    total = 0.0
    for f in range(F.shape[0]):
        i, j, k = F[f, 0], F[f, 1], F[f, 2]
        ax, ay, az = V[i, 0] - o0, V[i, 1] - o1, V[i, 2] - o2
        bx, by, bz = V[j, 0] - o0, V[j, 1] - o1, V[j, 2] - o2
        cx, cy, cz = V[k, 0] - o0, V[k, 1] - o1, V[k, 2] - o2
        total += ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    return total / 6.0


def boundary_edges(faces) -> np.ndarray:
    """The edges used by exactly one triangle (the rims of holes): (n_edges, 2) vertex pairs."""
    F = np.asarray(faces, dtype=np.int64)
    if F.size == 0:
        return np.zeros((0, 2), np.int64)
    edges, _, counts = _mesh_edges(F.reshape(-1, 3), int(F.max()) + 1)
    return edges[counts == 1]


# --------------------------------------------------------------------------------------
# Floor and crown


def _quadric_design(xy):
    x, y = xy[:, 0], xy[:, 1]
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=1)


def _quadric_extreme(xy, h, sign):
    """Denoised extreme of a height field near its extreme: a least-squares quadric
    h ≈ q(x, y) over the points, then the extreme (``sign`` = +1 max, −1 min) of q over the
    points' footprint (its stationary point when that lies inside their bounding box)."""
    if len(h) < 8:
        return float(np.max(sign * h) * sign)
    centre = xy.mean(axis=0)
    local = xy - centre
    A = _quadric_design(local)
    coef, *_ = np.linalg.lstsq(A, h, rcond=None)
    values = A @ coef
    best = float(np.max(sign * values) * sign)
    H = np.array([[2 * coef[3], coef[4]], [coef[4], 2 * coef[5]]])
    try:
        stationary = np.linalg.solve(H, -coef[1:3])
    except np.linalg.LinAlgError:
        return best
    eig = np.linalg.eigvalsh(H)
    curved = np.all(sign * eig < 0)                       # a cap (max) or a cup (min)
    lo, hi = local.min(axis=0), local.max(axis=0)
    if curved and np.all(stationary >= lo) and np.all(stationary <= hi):
        value = float((_quadric_design(stationary[None]) @ coef)[0])
        best = max(best, value) if sign > 0 else min(best, value)
    return best


def _local_fits(xy, t, centers, support, radius):
    """Moving least squares: at each centre, the height of a least-squares quadric through the
    support points within ``radius`` of it (in the plane). Returns (n_centres,) heights, NaN
    where fewer than 8 points were near. ``centers`` and ``support`` index ``xy`` / ``t``."""
    from scipy.spatial import cKDTree

    lists = cKDTree(xy[support]).query_ball_point(xy[centers], radius)
    counts = np.fromiter((len(x) for x in lists), np.int64, len(lists))
    out = np.full(len(centers), np.nan)
    if counts.sum() == 0:
        return out
    row = np.repeat(np.arange(len(centers)), counts)
    col = support[np.concatenate([np.asarray(x, np.int64) for x in lists if len(x)])]
    d = xy[col] - xy[centers[row]]
    A = _quadric_design(d)
    AtA = np.zeros((len(centers), 6, 6))
    Ath = np.zeros((len(centers), 6))
    np.add.at(AtA, row, A[:, :, None] * A[:, None, :])
    np.add.at(Ath, row, A * t[col][:, None])
    ok = counts >= 8
    AtA[ok] += 1e-12 * np.eye(6)
    try:
        coef = np.linalg.solve(AtA[ok], Ath[ok][..., None])[..., 0]
    except np.linalg.LinAlgError:
        return out
    out[ok] = coef[:, 0]
    return out


#: the floor's height is smoothed over this radius (metres) of the sole ...
SOLE_RADIUS = 0.015
#: ... around each of this many of its lowest points.
SOLE_CENTRES = 100


def _floor_offset(P, n, candidates, smooth_from=None):
    """The lowest point of the soles along ``n``, denoised: over the :data:`SOLE_CENTRES`
    lowest sole points, the height of a local quadric through each one's neighbours within
    :data:`SOLE_RADIUS` (moving least squares), and of those the :data:`SOLE_RANK`-th lowest.
    A minimum over noisy points would sit 2–3 standard deviations of the noise too low.
    Points from index ``smooth_from`` on are a fitted body's over the scan's holes (a cropped
    sole): noise-free, so their lowest counts as it is — the rank would lift the floor by the
    spacing of the body's vertices. Returns the offset (``n · x`` on the floor)."""
    t = P[candidates] @ n
    lo = t.min()
    centers = np.argpartition(t, min(SOLE_CENTRES, len(t)) - 1)[:SOLE_CENTRES]
    support = np.flatnonzero(t < lo + 0.012)
    xy = P[candidates] @ plane_basis(n).T
    heights = _local_fits(xy, t, centers, support, SOLE_RADIUS)
    offset = _lowest(heights[np.isfinite(heights)], lo)
    if smooth_from is not None and (np.asarray(candidates) >= smooth_from).any():
        offset = min(offset, float(t[np.asarray(candidates) >= smooth_from].min()))
    return offset


#: the floor is the this-th lowest of the soles' denoised heights (not the lowest: each is an
#: estimate, and the lowest of a hundred estimates is biased low by their spread).
SOLE_RANK = 5


def _lowest(heights, fallback) -> float:
    if len(heights) == 0:
        return float(fallback)
    k = min(SOLE_RANK, len(heights)) - 1
    return float(np.partition(heights, k)[k])


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


def _lean(P, n) -> float:
    """How far (degrees) a body leans from standing straight up along ``n``: the angle
    between ``n`` and the line from its feet (the middle of its lowest 5 % along ``n``) to its
    head (the middle of its top 10 %)."""
    h = P @ n
    lo, H = h.min(), np.ptp(h)
    axis = P[h > lo + 0.9 * H].mean(axis=0) - P[h < lo + 0.05 * H].mean(axis=0)
    return _angle(axis / np.linalg.norm(axis), n)


def floor_plane(points, *, up=(0.0, 1.0, 0.0), normals=None, max_tilt=MAX_TILT_DEG, smooth_from=None):
    """The plane a standing body's soles rest on, found from its surface.

    Parameters
    ----------
    points : (n, 3) float array
        The body's surface points (a scan's vertices, metres), feet included.
    up : (3,) float array
        Which way is up as the scan says; the floor may lean up to ``max_tilt`` degrees from it.
    normals : (n, 3) float array, optional
        Outward unit normals: only downward-facing points then count as soles.
    smooth_from : int, optional
        The points from this index on are a fitted body's, closing the scan's holes: free of
        scanner noise, so the lowest of them is taken as it is (see :func:`_floor_offset`).

    Returns
    -------
    normal : (3,) float array
        The floor's unit normal, pointing up (into the body).
    offset : float
        ``normal · x = offset`` on the floor.
    info : dict
        ``tilt_deg`` (the floor's angle from ``up``), ``leaning`` (True when the scan's floor
        was found to lean from ``up``), ``candidates`` (indices of the sole points used).

    Notes
    -----
    The floor is a *supporting* plane of the body: every point is on or above it, so it is a
    facet plane of the convex hull of the body's lowest points. Among the hull facets that
    face down within ``max_tilt`` of ``up``, the one the most sole points lie within
    :data:`CONTACT_BAND` of is where the soles rest flat. A scan's up axis is what the scanner
    measured as vertical, so the floor takes that facet's tilt only when the soles rest on it
    at least twice as fully as on a level floor and it agrees better than ``up`` with the
    body's own axis (the body stands straighter on it, by :data:`LEAN_MARGIN_DEG` and a
    quarter of the tilt: :func:`_lean`): a scan tilted as a
    whole leans both ways at once, whereas a foot lifted or pitched by a bent knee tilts its
    sole but not the body. The height is then the soles' lowest point
    along that normal, denoised by local quadric fits (:func:`_floor_offset`), so 1 mm of
    scanner noise does not lower the floor by the 2 mm a minimum would.
    """
    P = as_points(points, "points")
    u = _unit(up, "up")
    h = P @ u
    lo, H = h.min(), np.ptp(h)
    if H == 0:
        raise BadInputError("the points are flat along the up axis; no body stands there")
    low = h < lo + 0.15 * H
    bottom = np.flatnonzero(low)
    soles = bottom
    if normals is not None:
        N = as_points(normals, "normals", n=len(P))
        down = np.flatnonzero(low & ((N @ u) < -0.2))
        if len(down) >= 8:
            soles = down
    n, leaning = u, False
    try:
        hull = ConvexHull(P[bottom])
    except QhullError:
        hull = None
    if hull is not None:
        eq = hull.equations                                      # outward: n·x + d <= 0 inside
        cand = np.flatnonzero((-eq[:, :3]) @ u > np.cos(np.radians(max_tilt)))
        Ps = P[soles][h[soles] < lo + 0.08 * H]
        if len(cand) and len(Ps):
            ups, offsets = -eq[cand, :3], eq[cand, 3]            # ups · x = offset on each plane
            best, best_score = 0, -1
            for chunk in np.array_split(np.arange(len(cand)), max(1, len(cand) // 256)):
                t = Ps @ ups[chunk].T - offsets[chunk]
                score = ((t > -1e-9) & (t < CONTACT_BAND)).sum(axis=0)
                k = int(np.argmax(score))
                if score[k] > best_score:
                    best, best_score = int(chunk[k]), int(score[k])
            facet = ups[best] / np.linalg.norm(ups[best])
            tilt = _angle(facet, u)
            hu = Ps @ u
            level = int((hu < hu.min() + CONTACT_BAND).sum())        # soles resting on a level floor
            if (tilt > 0.2 and best_score >= 2 * level
                    and _lean(P, facet) + 0.25 * tilt + LEAN_MARGIN_DEG < _lean(P, u)):
                n, leaning = facet, True
    offset = _floor_offset(P, n, soles, smooth_from)
    tilt = float(np.degrees(np.arccos(np.clip(n @ u, -1.0, 1.0))))
    return n, offset, {"tilt_deg": tilt, "leaning": leaning, "candidates": soles}


def crown_height(points, normal, offset, *, normals=None) -> float:
    """Height of the crown (the highest point of the head) above a plane ``normal · x = offset``.

    The highest point alone is what a noisy scan reads too high (its noise's maximum); the
    crown is instead the top of a least-squares quadric through the points within
    :data:`CROWN_DROP` of the highest and :data:`CROWN_RADIUS` of it horizontally (those
    facing up, when ``normals`` are given) — for a round head the cap of a paraboloid, for a
    flat top the plane's height.

    Parameters
    ----------
    points : (n, 3) float array
    normal : (3,) float array
        Unit normal of the floor, pointing up.
    offset : float
    normals : (n, 3) float array, optional

    Returns
    -------
    float
        Metres (the points' units).
    """
    P = as_points(points, "points")
    n = _unit(normal, "normal")
    t = P @ n - float(offset)
    top = int(np.argmax(t))
    basis = plane_basis(n)
    xy = (P - P[top]) @ basis.T
    near = (t > t[top] - CROWN_DROP) & (np.einsum("ij,ij->i", xy, xy) < CROWN_RADIUS**2)
    if normals is not None:
        facing = as_points(normals, "normals", n=len(P)) @ n > 0.5
        if (near & facing).sum() >= 8:
            near &= facing
    return _quadric_extreme(xy[near], t[near], +1)


def stature(vertices, faces=None, *, up=(0.0, 1.0, 0.0)) -> float:
    """Floor-to-crown height of a standing body (metres): :func:`floor_plane` then
    :func:`crown_height`, along the floor's normal.

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box([0.4, 1.8, 0.3])
    >>> round(stature(box.vertices, box.faces), 6)
    1.8
    """
    V = as_points(vertices, "vertices")
    normals = None
    if faces is not None and np.size(faces):
        from ..geometry import vertex_normals

        normals = vertex_normals(V, as_faces(faces, len(V)))
    n, offset, _ = floor_plane(V, up=up, normals=normals)
    return crown_height(V, n, offset, normals=normals)

"""Bone-heat skin weights (Baran & Popović 2007), the automatic weights of Pinocchio and Blender.

The baseline rig transfer is compared against: it needs only the scan and a skeleton placed
inside it, not the fitted model. Each bone j is a segment head → tail. A scan vertex v
receives heat from the nearest bone segment *visible* from it (the segment from v to the
closest point of the bone crosses no triangle of the scan), and the weight of bone j is the
equilibrium temperature of the surface heated by bone j alone,

    (−Δ + H) w_j = H p_j                                      (Baran & Popović 2007, §4)

with Δ the cotangent Laplace–Beltrami operator, ``p_j(v) = 1`` when bone j is v's nearest
visible bone (``1/k`` for a k-way tie, as Blender does), and ``H_vv = c / d(v)²``, d(v) the
distance to that bone (c = 1, as in both Pinocchio and Blender); ``H_vv = 0`` for a vertex
that sees no bone. With scapekit's positive semi-definite Laplacian ``L`` and the barycentric
vertex areas ``M``, ``Δ = −M⁻¹ L``, and the system is solved in its symmetric form

    (L + M H) w_j = M H p_j,

one sparse Cholesky factorisation for every bone (the bones are the columns of one
right-hand side). The temperatures are clipped to [0, 1] and each row normalised.

Visibility is one segment cast per (vertex, candidate bone) against the scan's own triangles
(libigl's AABB tree): the nearest ``n_candidates`` bones are tried in order of distance, and
the first one whose segment is clear wins. The segment starts ``tolerance`` inside the
surface and stops ``tolerance`` short of the bone, so the vertex's own triangles, noise
bumps of the order of the scanner's noise and a bone end that pokes through a thin part (a
finger tip, a toe) do not hide the bone.

Scans as real scanners produce them are handled as in :mod:`scapekit.rig.harmonic`:
degenerate triangles are left out of the Laplacian, a tiny multiple of the mass matrix keeps
the system positive definite, and a connected component in which no vertex sees a bone (a
loose island, a vertex in no triangle) has no heat source: it gets the barycentric weights of
the fitted model when one is given, else all its weight on its nearest bone. That is where
Blender gives up with "bone heat weighting failed".
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..errors import BadInputError
from ..geometry import cotangent_laplacian, vertex_areas
from ..geometry.sparse_solve import MASS_REGULARIZATION, spd_solver, usable_faces
from .transfer import _faces, _points, _weights, barycentric_weights, normalize_rows

__all__ = ["BoneHeatWeights", "bone_heat_weights", "segment_distances"]

#: relative distance within which two bones count as equally near (Blender's DISTANCE_EPSILON).
TIE_EPSILON = 1e-4

SOURCE_HEATED, SOURCE_DIFFUSED, SOURCE_FALLBACK = 0, 1, 2


def segment_distances(points, heads, tails):
    """Distance from every point to every segment, and the closest point's parameter.

    Parameters
    ----------
    points : (n, 3) float array
    heads, tails : (n_bones, 3) float arrays
        Segment ends; a zero-length segment is its head.

    Returns
    -------
    distance : (n, n_bones) float array
    t : (n, n_bones) float array
        In [0, 1]: the closest point of segment b to point i is ``heads[b] + t[i, b] *
        (tails[b] - heads[b])``.

    Examples
    --------
    >>> import numpy as np
    >>> d, t = segment_distances(np.array([[0.5, 1.0, 0.0], [2.0, 0, 0]]),
    ...                          np.zeros((1, 3)), np.array([[1.0, 0, 0]]))
    >>> bool(np.allclose(d[:, 0], [1.0, 1.0]) and np.allclose(t[:, 0], [0.5, 1.0]))
    True
    """
    points = np.asarray(points, dtype=float)
    heads, tails = np.asarray(heads, dtype=float), np.asarray(tails, dtype=float)
    distance = np.empty((len(points), len(heads)))
    t = np.empty_like(distance)
    for b, (h, e) in enumerate(zip(heads, tails - heads)):
        length2 = float(e @ e)
        tb = np.clip((points - h) @ e / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(points))
        t[:, b] = tb
        distance[:, b] = np.linalg.norm(points - h - tb[:, None] * e, axis=1)
    return distance, t


@dataclass(frozen=True)
class BoneHeatWeights:
    """Bone-heat skin weights of a scan.

    Attributes
    ----------
    weights : (n_scan_verts, n_joints) float array
        In [0, 1], rows summing to one; zero columns for bones left out (``deform``).
    nearest_bone : (n_scan_verts,) int array
        Each vertex's nearest visible bone (its heat source), -1 where none is visible.
    heat : (n_scan_verts,) float array
        H_vv = c / d(v)², 1/m²; 0 where no bone is visible.
    source : (n_scan_verts,) int8 array
        0: heated (sees a bone), 1: no bone visible, weights diffused from its neighbours,
        2: fallback (a component with no heat: barycentric, or nearest bone).
    report : dict
        ``n_visible`` (vertices that see a bone), ``n_rays`` (segments cast), ``n_islands``,
        ``n_islands_without_heat``, ``n_fallback``, ``n_degenerate_faces``,
        ``factorization``, ``visibility_seconds``, ``factor_seconds``, ``solve_seconds``
        (factor + solve), ``seconds`` (everything).
    """

    weights: np.ndarray
    nearest_bone: np.ndarray = field(repr=False)
    heat: np.ndarray = field(repr=False)
    source: np.ndarray = field(repr=False)
    report: dict = field(default_factory=dict)


def _visible_sources(vertices, faces, distance, t, heads, tails, *, n_candidates, tolerance):
    """p (n, n_bones) heat-source shares and d (n,) distance to the nearest visible bone."""
    import igl

    n, n_bones = distance.shape
    k = int(min(n_candidates, n_bones))
    order = np.argsort(distance, axis=1)[:, :k]
    rows = np.arange(n)
    tree = igl.AABB()
    tree.init(vertices, faces)
    best = np.full(n, np.inf)
    p = np.zeros((n, n_bones))
    n_rays = 0
    for rank in range(k):
        bone = order[:, rank]
        d = distance[rows, bone]
        # still looking, or found and this bone ties with the one found
        todo = np.flatnonzero(np.isinf(best) | (d <= best * (1.0 + TIE_EPSILON)))
        if len(todo) == 0:
            break
        target = heads[bone[todo]] + t[todo, bone[todo], None] * (tails - heads)[bone[todo]]
        ray = target - vertices[todo]
        length = np.linalg.norm(ray, axis=1)
        short = length <= 2 * tolerance  # the bone touches the surface here: visible
        unit = ray / np.maximum(length, 1e-300)[:, None]
        origin = vertices[todo] + tolerance * unit
        direction = np.ascontiguousarray(np.where(short[:, None], unit, ray - 2 * tolerance * unit))
        hit = np.zeros(len(todo), bool)
        cast = ~short
        if cast.any():
            face, _, _ = tree.intersect_ray_first(vertices, faces, np.ascontiguousarray(origin[cast]),
                                                  np.ascontiguousarray(direction[cast]), min_t=1.0)
            hit[cast] = np.asarray(face) >= 0
            n_rays += int(cast.sum())
        seen = todo[~hit]
        best[seen] = np.minimum(best[seen], distance[seen, bone[seen]])
        p[seen, bone[seen]] = 1.0
    found = np.isfinite(best)
    p[found] /= p[found].sum(axis=1, keepdims=True)
    return p, best, n_rays


def bone_heat_weights(vertices, faces, heads, tails, *, deform=None, heat_constant=1.0,
                      n_candidates=8, tolerance=None, model_vertices=None, model_faces=None,
                      model_weights=None, factorization="auto"):
    """Skin weights by bone heat (Baran & Popović 2007; Blender's "automatic weights").

    Parameters
    ----------
    vertices : (n_scan_verts, 3) float array
        The scan, metres (any frame the bones are in).
    faces : (n_scan_faces, 3) int array
        Its triangles. Islands, non-manifold edges and zero-area triangles are allowed.
    heads, tails : (n_joints, 3) float arrays
        Bone segments (``Rig.joints`` are the heads).
    deform : (n_joints,) bool array, optional
        Bones that take weight (default all); the others (a skinless root) get zero columns
        and are not heat sources.
    heat_constant : float
        c of H_vv = c / d(v)²; 1 in Pinocchio and Blender. Larger makes weights follow the
        nearest bone more closely (sharper joints).
    n_candidates : int
        Nearest bones tried, in order, for visibility at each vertex.
    tolerance : float, optional
        Metres each visibility segment is shortened by at both ends (default 0.2% of the
        scan's bounding-box diagonal, ~4 mm on a body: above scanner noise).
    model_vertices, model_faces, model_weights : arrays, optional
        The fitted model M' and its skin weights (n_verts, n_joints): the barycentric
        fallback for components that see no bone. Without them such a component gets all its
        weight on its nearest bone.
    factorization : {"auto", "cholespy", "splu"}
        See :class:`scapekit.rig.HarmonicSolver`.

    Returns
    -------
    BoneHeatWeights

    Examples
    --------
    A tube around one bone, split in the middle between two bones: each half follows its
    bone and the weights blend across the middle.

    >>> import numpy as np, trimesh
    >>> tube = trimesh.creation.cylinder(radius=0.05, height=1.0, sections=24)
    >>> tube = tube.subdivide().subdivide()
    >>> heads = np.array([[0, 0, -0.5], [0, 0, 0.0]]); tails = np.array([[0, 0, 0.0], [0, 0, 0.5]])
    >>> w = bone_heat_weights(tube.vertices, tube.faces, heads, tails).weights
    >>> z = tube.vertices[:, 2]
    >>> bool(w[z < -0.2, 0].min() > 0.9 and w[z > 0.2, 1].min() > 0.9 and np.allclose(w.sum(1), 1))
    True
    """
    t_start = time.perf_counter()
    vertices = _points(vertices, "vertices", "n_scan_verts")
    faces = _faces(faces, len(vertices))
    heads = _points(heads, "heads", "n_joints")
    tails = _points(tails, "tails", "n_joints")
    if heads.shape != tails.shape:
        raise BadInputError(f"heads and tails should have the same shape, got {heads.shape} and {tails.shape}")
    n, n_joints = len(vertices), len(heads)
    deform = np.ones(n_joints, bool) if deform is None else np.asarray(deform, bool).ravel()
    if deform.shape != (n_joints,) or not deform.any():
        raise BadInputError(f"deform should be a ({n_joints},) bool array with some bone True")
    if heat_constant <= 0:
        raise BadInputError(f"heat_constant should be positive, got {heat_constant}")
    fallback_model = model_vertices is not None
    if fallback_model:
        model_vertices = _points(model_vertices, "model_vertices", "n_verts")
        model_faces = _faces(model_faces, len(model_vertices), "model_faces")
        model_weights = _weights(model_weights, len(model_vertices))
        if model_weights.shape[1] != n_joints:
            raise BadInputError(f"model_weights should have {n_joints} columns (one per bone), "
                                f"got {model_weights.shape[1]}")
    if tolerance is None:
        tolerance = 2e-3 * float(np.linalg.norm(np.ptp(vertices, axis=0)))

    good = usable_faces(vertices, faces)
    kept = faces[good]
    bones = np.flatnonzero(deform)

    tic = time.perf_counter()
    distance, t = segment_distances(vertices, heads[bones], tails[bones])
    p, best, n_rays = _visible_sources(vertices, kept, distance, t, heads[bones], tails[bones],
                                       n_candidates=n_candidates, tolerance=tolerance)
    visibility_seconds = time.perf_counter() - tic
    visible = np.isfinite(best)
    heat = np.zeros(n)
    heat[visible] = heat_constant / np.maximum(best[visible], 1e-4) ** 2  # Blender's 0.1 mm floor
    mass = vertex_areas(vertices, kept)
    heated = visible & (mass > 0)

    rows = np.concatenate([kept[:, 0], kept[:, 1], kept[:, 2]])
    cols = np.concatenate([kept[:, 1], kept[:, 2], kept[:, 0]])
    graph = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    n_islands, labels = connected_components(graph, directed=False)
    has_heat = np.zeros(n_islands, bool)
    has_heat[labels[heated]] = True
    solvable = np.flatnonzero(has_heat[labels] & (mass > 0))

    tic = time.perf_counter()
    factor_seconds, used = 0.0, "none"
    temperature = np.zeros((n, len(bones)))
    if len(solvable):
        L = cotangent_laplacian(vertices, kept)
        delta = MASS_REGULARIZATION * np.abs(L.diagonal()[mass > 0]).mean() / mass[mass > 0].mean()
        A = (L + sp.diags(mass * heat + delta * mass)).tocsr()[solvable][:, solvable].tocsc()
        solve, used = spd_solver(A, factorization)
        factor_seconds = time.perf_counter() - tic
        rhs = (mass * heat)[solvable, None] * p[solvable]
        temperature[solvable] = solve(np.ascontiguousarray(rhs))
    solve_seconds = time.perf_counter() - tic

    weights = np.zeros((n, n_joints))
    weights[:, bones] = normalize_rows(temperature)
    source = np.where(heated, SOURCE_HEATED, SOURCE_DIFFUSED).astype(np.int8)
    fallback = weights.sum(axis=1) <= 0
    if fallback.any():
        if fallback_model:
            weights[fallback] = barycentric_weights(vertices[fallback], model_vertices, model_faces,
                                                    model_weights)
        else:
            weights[fallback] = 0.0
            weights[np.flatnonzero(fallback), bones[np.argmin(distance[fallback], axis=1)]] = 1.0
        source[fallback] = SOURCE_FALLBACK
    nearest = np.full(n, -1)
    nearest[visible] = bones[np.argmax(p[visible], axis=1)]
    report = {
        "n_visible": int(visible.sum()),
        "n_rays": n_rays,
        "n_islands": int(n_islands),
        "n_islands_without_heat": int((~has_heat).sum()),
        "n_fallback": int(fallback.sum()),
        "n_degenerate_faces": int((~good).sum()),
        "factorization": used,
        "visibility_seconds": visibility_seconds,
        "factor_seconds": factor_seconds,
        "solve_seconds": solve_seconds,
        "seconds": time.perf_counter() - t_start,
    }
    return BoneHeatWeights(weights=weights, nearest_bone=nearest, heat=heat, source=source,
                           report=report)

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

Two ways to call it, as :class:`~scapekit.rig.HarmonicSolver` / :func:`~scapekit.rig.harmonic_weights`:
:class:`BoneHeatSolver` prepares the scan once (usable triangles, Laplacian, vertex areas,
islands, the ray-casting tree) and :meth:`BoneHeatSolver.solve` weights it for a skeleton
(visibility, heat, one factorisation), so several skeletons or heat constants on one scan share
the preparation; :func:`bone_heat_weights` builds the solver and solves once.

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

from .._checks import as_choice, as_faces, as_points, as_positive, as_weights
from ..errors import BadInputError
from ..geometry import cotangent_laplacian, spd_solver, usable_faces, vertex_areas, vertex_components
from ..geometry.sparse_solve import MASS_REGULARIZATION
from .transfer import barycentric_weights, normalize_rows

__all__ = ["BoneHeatSolver", "BoneHeatWeights", "bone_heat_weights", "segment_distances"]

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


def _visible_sources(tree, vertices, faces, distance, t, heads, tails, *, n_candidates,
                     tolerance):
    """p (n, n_bones) heat-source shares and d (n,) distance to the nearest visible bone.

    ``tree`` is libigl's AABB tree of (``vertices``, ``faces``).
    """
    n, n_bones = distance.shape
    k = int(min(n_candidates, n_bones))
    order = np.argsort(distance, axis=1)[:, :k]
    rows = np.arange(n)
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


class BoneHeatSolver:
    """Bone-heat skin weights on one scan, prepared once (Baran & Popović 2007).

    Builds what depends on the scan alone: the usable triangles, the cotangent Laplacian
    ``L``, the barycentric vertex areas ``M``, the islands (connected components of usable
    triangles) and libigl's AABB tree for the visibility segments. :meth:`solve` then weights
    the scan for a skeleton: visibility, heat ``H``, one factorisation of ``L + M H``.

    Parameters
    ----------
    vertices : (n_scan_verts, 3) float array
        The scan, metres (any frame the bones will be in).
    faces : (n_scan_faces, 3) int array
        Its triangles. Islands, non-manifold edges and zero-area triangles are allowed.
    tolerance : float, optional
        Metres each visibility segment is shortened by at both ends (default 0.2% of the
        scan's bounding-box diagonal, ~4 mm on a body: above scanner noise).
    factorization : {"auto", "cholespy", "splu"}
        See :class:`scapekit.rig.HarmonicSolver`.

    Attributes
    ----------
    n_islands : int
    n_degenerate_faces : int
    setup_seconds : float

    Examples
    --------
    One tube, two skeletons: the split point follows the joint.

    >>> import numpy as np, trimesh
    >>> tube = trimesh.creation.cylinder(radius=0.05, height=1.0, sections=24)
    >>> tube = tube.subdivide().subdivide()
    >>> solver = BoneHeatSolver(tube.vertices, tube.faces)
    >>> z = tube.vertices[:, 2]
    >>> for joint in (-0.2, 0.2):
    ...     heads = np.array([[0, 0, -0.5], [0, 0, joint]]); tails = np.array([[0, 0, joint], [0, 0, 0.5]])
    ...     w = solver.solve(heads, tails).weights
    ...     print(round(float(z[np.argmin(np.abs(w[:, 0] - 0.5))]), 1))
    -0.2
    0.2
    """

    def __init__(self, vertices, faces, *, tolerance=None, factorization="auto"):
        import igl

        tic = time.perf_counter()
        self.vertices = as_points(vertices, "vertices", axis="n_scan_verts")
        self.faces = as_faces(faces, len(self.vertices))
        self.factorization = as_choice(factorization, ("auto", "cholespy", "splu"), "factorization")
        self.tolerance = (2e-3 * float(np.linalg.norm(np.ptp(self.vertices, axis=0)))
                          if tolerance is None else as_positive(tolerance, "tolerance"))
        good = usable_faces(self.vertices, self.faces)
        self.n_degenerate_faces = int((~good).sum())
        self.kept = self.faces[good]
        self.mass = vertex_areas(self.vertices, self.kept)
        self.laplacian = cotangent_laplacian(self.vertices, self.kept)
        self.n_islands, self.labels = vertex_components(self.kept, len(self.vertices))
        self.tree = igl.AABB()
        self.tree.init(self.vertices, self.kept)
        self.setup_seconds = time.perf_counter() - tic

    def solve(self, heads, tails, *, deform=None, heat_constant=1.0, n_candidates=8,
              model_vertices=None, model_faces=None, model_weights=None):
        """Bone-heat weights of the scan for one skeleton.

        Parameters
        ----------
        heads, tails : (n_joints, 3) float arrays
            Bone segments (``Rig.joints`` are the heads), in the scan's frame.
        deform : (n_joints,) bool array, optional
            Bones that take weight (default all); the others (a skinless root) get zero
            columns and are not heat sources.
        heat_constant : float
            c of H_vv = c / d(v)²; 1 in Pinocchio and Blender. Larger makes weights follow the
            nearest bone more closely (sharper joints).
        n_candidates : int
            Nearest bones tried, in order, for visibility at each vertex.
        model_vertices, model_faces, model_weights : arrays, optional
            The fitted model M' and its skin weights (n_verts, n_joints): the barycentric
            fallback for components that see no bone. Without them such a component gets all
            its weight on its nearest bone.

        Returns
        -------
        BoneHeatWeights
            ``report["seconds"]`` counts this solve only (``setup_seconds`` the preparation).
        """
        t_start = time.perf_counter()
        heads, tails, deform = self._skeleton(heads, tails, deform)
        heat_constant = as_positive(heat_constant, "heat_constant")
        fallback_model = self._fallback_model(model_vertices, model_faces, model_weights, len(heads))
        vertices, n, bones = self.vertices, len(self.vertices), np.flatnonzero(deform)

        tic = time.perf_counter()
        distance, t = segment_distances(vertices, heads[bones], tails[bones])
        p, best, n_rays = _visible_sources(self.tree, vertices, self.kept, distance, t,
                                           heads[bones], tails[bones], n_candidates=n_candidates,
                                           tolerance=self.tolerance)
        visibility_seconds = time.perf_counter() - tic
        visible = np.isfinite(best)
        heat = np.zeros(n)
        heat[visible] = heat_constant / np.maximum(best[visible], 1e-4) ** 2  # Blender's 0.1 mm floor
        heated = visible & (self.mass > 0)
        has_heat = np.zeros(self.n_islands, bool)
        has_heat[self.labels[heated]] = True
        tic = time.perf_counter()
        temperature, factor_seconds, used = self._temperature(heat, p, has_heat)
        solve_seconds = time.perf_counter() - tic

        weights = np.zeros((n, len(heads)))
        weights[:, bones] = normalize_rows(temperature)
        source = np.where(heated, SOURCE_HEATED, SOURCE_DIFFUSED).astype(np.int8)
        fallback = weights.sum(axis=1) <= 0
        if fallback.any():
            weights[fallback] = self._fallback_weights(fallback, fallback_model, bones, len(heads),
                                                        distance)
            source[fallback] = SOURCE_FALLBACK
        nearest = np.full(n, -1)
        nearest[visible] = bones[np.argmax(p[visible], axis=1)]
        report = {
            "n_visible": int(visible.sum()), "n_rays": n_rays, "n_islands": int(self.n_islands),
            "n_islands_without_heat": int((~has_heat).sum()), "n_fallback": int(fallback.sum()),
            "n_degenerate_faces": self.n_degenerate_faces, "factorization": used,
            "visibility_seconds": visibility_seconds, "factor_seconds": factor_seconds,
            "solve_seconds": solve_seconds, "seconds": time.perf_counter() - t_start,
        }
        return BoneHeatWeights(weights=weights, nearest_bone=nearest, heat=heat, source=source,
                               report=report)

    def _skeleton(self, heads, tails, deform):
        """Checked ``(heads, tails, deform)``."""
        heads = as_points(heads, "heads", axis="n_joints")
        tails = as_points(tails, "tails", axis="n_joints")
        if heads.shape != tails.shape:
            raise BadInputError(f"heads and tails should have the same shape, got {heads.shape} "
                                f"and {tails.shape}")
        n_joints = len(heads)
        deform = np.ones(n_joints, bool) if deform is None else np.asarray(deform, bool).ravel()
        if deform.shape != (n_joints,) or not deform.any():
            raise BadInputError(f"deform should be a ({n_joints},) bool array with some bone True")
        return heads, tails, deform

    @staticmethod
    def _fallback_model(model_vertices, model_faces, model_weights, n_joints):
        """The fitted model for the barycentric fallback, checked, or None."""
        if model_vertices is None:
            return None
        model_vertices = as_points(model_vertices, "model_vertices", axis="n_verts")
        model_faces = as_faces(model_faces, len(model_vertices), "model_faces")
        model_weights = as_weights(model_weights, len(model_vertices), "model_weights",
                                   n_joints=n_joints)
        return model_vertices, model_faces, model_weights

    def _temperature(self, heat, p, has_heat):
        """Solve (L + M H) w = M H p on the islands with heat: (n, n_bones) temperatures,
        factorisation seconds, what factorised."""
        mass, L = self.mass, self.laplacian
        temperature = np.zeros(p.shape)
        solvable = np.flatnonzero(has_heat[self.labels] & (mass > 0))
        if not len(solvable):
            return temperature, 0.0, "none"
        tic = time.perf_counter()
        delta = MASS_REGULARIZATION * np.abs(L.diagonal()[mass > 0]).mean() / mass[mass > 0].mean()
        A = (L + sp.diags(mass * heat + delta * mass)).tocsr()[solvable][:, solvable].tocsc()
        solve, used = spd_solver(A, self.factorization)
        factor_seconds = time.perf_counter() - tic
        rhs = (mass * heat)[solvable, None] * p[solvable]
        temperature[solvable] = solve(np.ascontiguousarray(rhs))
        return temperature, factor_seconds, used

    def _fallback_weights(self, fallback, fallback_model, bones, n_joints, distance):
        """Weights of the vertices no heat reached: barycentric from the fitted model, else
        all on the nearest deforming bone."""
        if fallback_model is not None:
            return barycentric_weights(self.vertices[fallback], *fallback_model)
        out = np.zeros((int(fallback.sum()), n_joints))
        out[np.arange(len(out)), bones[np.argmin(distance[fallback], axis=1)]] = 1.0
        return out


def bone_heat_weights(vertices, faces, heads, tails, *, deform=None, heat_constant=1.0,
                      n_candidates=8, tolerance=None, model_vertices=None, model_faces=None,
                      model_weights=None, factorization="auto"):
    """Skin weights by bone heat (Baran & Popović 2007; Blender's "automatic weights").

    ``BoneHeatSolver(vertices, faces, tolerance=..., factorization=...).solve(heads, tails,
    ...)``; build the solver yourself to weight one scan for several skeletons.

    Parameters
    ----------
    vertices : (n_scan_verts, 3) float array
    faces : (n_scan_faces, 3) int array
    heads, tails : (n_joints, 3) float arrays
    deform, heat_constant, n_candidates, model_vertices, model_faces, model_weights
        As :meth:`BoneHeatSolver.solve` takes them.
    tolerance, factorization
        As :class:`BoneHeatSolver` takes them.

    Returns
    -------
    BoneHeatWeights
        ``report["seconds"]`` counts everything, preparation included.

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
    solver = BoneHeatSolver(vertices, faces, tolerance=tolerance, factorization=factorization)
    result = solver.solve(heads, tails, deform=deform, heat_constant=heat_constant,
                          n_candidates=n_candidates, model_vertices=model_vertices,
                          model_faces=model_faces, model_weights=model_weights)
    result.report["seconds"] = time.perf_counter() - t_start
    return result

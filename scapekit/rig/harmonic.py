"""Harmonic skin weights on the scan (eq. 7), robust to the meshes real scanners produce.

Feng, Casas & Shapiro §5.2, after Zayer et al. 2005. Every vertex v_a of the fitted model M'
is paired with its closest *compatible* scan vertex z_b (normals within ``max_angle``, closer
than ``max_distance``), and w(z_b) = w(v_a) (the mean, when several model vertices pick the
same z_b). The other scan vertices get the harmonic interpolation of those values,

    L h = 0   on the free vertices,   h = w on the paired ones                      (eq. 7)

with L the cotangent Laplace–Beltrami operator of the scan. One sparse Cholesky factorisation
serves every bone: the bones are the columns of one right-hand side.

Which scan vertices are paired (``pairing``)
--------------------------------------------
``pairing="model"`` is eq. 7 as printed: only the ~13K scan vertices some model vertex picks
are fixed, and the ~90K others of a 100K-vertex scan are interpolated. Measured on the rig
benchmark (``bench/bench_rig.py``, 13 synthetic scans with true weights), that loses to the
barycentric baseline (mean ½·L1 0.054 vs 0.053): harmonic interpolation between sparse
paired vertices is not the model's piecewise-linear weights, and it is worst exactly in the
transition bands where the weights change.

``pairing="scan"`` (what :func:`scapekit.rig.rig_scan` uses) pairs from the scan side, with
the same compatibility test: every scan vertex z_i is projected onto its closest point of M'
whose triangle normal is within ``max_angle`` of z_i's normal, closer than ``max_distance``
(:func:`compatible_projection`), and takes the model's weights interpolated there. Those are
the Dirichlet values of eq. 7; the Laplace solve fills the vertices with no compatible point
(surfaces M' does not explain: props, hair, a badly fitted hand). Where the closest point of
M' is compatible this is the barycentric weight, exact wherever the fit is; where it is not
(the inside of a thigh whose closest model point lies on the other thigh, under the chin, an
armpit, a foot posed into the floor) the compatible point on the right body part is taken
instead of the wrong one. Measured on the benchmark: ½·L1 0.0524 vs 0.0529 for barycentric
(it wins or ties on every case, most on mild-3 0.0456 vs 0.0488 and mild-4 0.0743 vs
0.0766). Things tried that did not help and were left out: freeing vertices far from M'
(> 8–30 mm) or near projection jumps (scan edges whose projections stretch > 3×), a
mutual-closest-point test, and heat-flow smoothing of the barycentric weights — each
changed the mean by < 0.0003, or made the noisy scans worse. What remains is the fit's own
misregistration (on the T-pose scan the fitted model's vertices sit a median 11 mm from
their true places, sliding the knee and elbow transitions along the limb), which no weight
transfer from M' can undo.

Real scans are not clean manifolds: loose islands (a plinth, floating noise), duplicated
vertices (unwelded seams), non-manifold edges and zero-area triangles, the inputs on which
Blender's automatic weights fail with "bone heat weighting failed". Here

* triangles of (numerically) zero area are left out of the Laplacian (their cotangents are
  undefined), which is also how repeated-index faces vanish;
* a tiny multiple of the mass matrix is added, ``L + δ M`` with δ = 1e-8 · mean(L_ii) /
  mean(M_ii), so the system stays positive definite when a cotangent row is degenerate; it
  moves the weights by ~1e-8, far below anything visible;
* connected components with no paired vertex (and vertices in no triangle) have no boundary
  condition: they get the barycentric baseline (closest triangle of M') instead, so every
  vertex ends with weights in [0, 1] summing to one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .._checks import as_array, as_choice, as_mesh, as_points, as_weights
from ..errors import BadInputError
from ..geometry import (cotangent_laplacian, spd_solver, triangle_normals, usable_faces, vertex_areas,
                        vertex_normals)
from ..geometry.sparse_solve import MASS_REGULARIZATION
from .transfer import barycentric_weights, closest_triangle_barycentrics, normalize_rows

__all__ = ["HarmonicSolver", "HarmonicWeights", "harmonic_weights", "compatible_boundary",
           "compatible_projection"]

_PAIRINGS = ("model", "scan")

SOURCE_BOUNDARY, SOURCE_HARMONIC, SOURCE_BARYCENTRIC = 0, 1, 2


class HarmonicSolver:
    """Harmonic interpolation on a triangle mesh with fixed Dirichlet vertices, factored once.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
        May contain degenerate triangles, non-manifold edges and several components.
    boundary : (n_boundary,) int array
        Distinct vertices whose values are prescribed; :meth:`solve` takes their values in
        this order.
    factorization : {"auto", "cholespy", "splu"}
        ``"auto"``: CHOLMOD through cholespy (measured fastest: ~3× faster to factor and
        ~10× faster to solve 53 columns than SuperLU at 100K–200K vertices), SuperLU if
        cholespy is missing or fails.

    Attributes
    ----------
    solvable : (n_verts,) bool array
        Vertices the solve defines: boundary vertices, and free vertices in a connected
        component that contains a boundary vertex.
    n_islands : int
        Connected components (vertices in no usable triangle count as one each).
    n_islands_without_boundary : int
    factor_seconds : float
    factorization : str
        What was used.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]])
    >>> F = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    >>> h = HarmonicSolver(V, F, [0, 3, 2, 5]).solve(np.array([0., 0, 1, 1]))
    >>> bool(np.allclose(h[[1, 4]], 0.5, atol=1e-6))
    True
    """

    def __init__(self, vertices, faces, boundary, *, factorization="auto"):
        vertices, faces = as_mesh(vertices, faces)
        n = len(vertices)
        boundary = as_array(np.ravel(boundary), "boundary", ("n_boundary",), integer=True)
        if len(boundary) and (boundary.min() < 0 or boundary.max() >= n):
            raise BadInputError(f"boundary indices should lie in 0..{n - 1}")
        if len(np.unique(boundary)) != len(boundary):
            raise BadInputError("boundary indices should be distinct")
        as_choice(factorization, ("auto", "cholespy", "splu"), "factorization")
        self.n_verts = n
        self.boundary = boundary
        good = usable_faces(vertices, faces)
        self.n_degenerate_faces = int((~good).sum())
        kept = faces[good]

        # components of the graph of usable triangles; unused vertices are singletons
        rows = np.concatenate([kept[:, 0], kept[:, 1], kept[:, 2]])
        cols = np.concatenate([kept[:, 1], kept[:, 2], kept[:, 0]])
        graph = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        self.n_islands, labels = connected_components(graph, directed=False)
        has_boundary = np.zeros(self.n_islands, bool)
        has_boundary[labels[boundary]] = True
        self.n_islands_without_boundary = int((~has_boundary).sum())
        is_boundary = np.zeros(n, bool)
        is_boundary[boundary] = True
        self.solvable = has_boundary[labels]
        self.free = np.flatnonzero(self.solvable & ~is_boundary)

        t0 = time.perf_counter()
        self.factorization = "none"
        self._solve_free = None
        if len(self.free):
            L = cotangent_laplacian(vertices, kept)
            mass = vertex_areas(vertices, kept)
            diag = L.diagonal()
            used = mass > 0
            delta = MASS_REGULARIZATION * np.abs(diag[used]).mean() / mass[used].mean()
            A = (L + sp.diags(delta * mass)).tocsr()
            self._L_fb = A[self.free][:, boundary].tocsr()
            A_ff = A[self.free][:, self.free].tocsc()
            self._solve_free, self.factorization = spd_solver(A_ff, factorization)
        self.factor_seconds = time.perf_counter() - t0

    def solve(self, values):
        """Harmonic extension of boundary values.

        Parameters
        ----------
        values : (n_boundary,) or (n_boundary, k) float array
            Values at ``self.boundary`` (in its order), one column per function (bone).

        Returns
        -------
        (n_verts,) or (n_verts, k) float array
            The values on the boundary, the harmonic interpolation on the free vertices of
            components with a boundary, NaN where ``~self.solvable``.
        """
        vector = np.ndim(values) == 1
        values = as_array(np.reshape(values, (-1, 1)) if vector else values, "values",
                          (len(self.boundary), "k"))
        out = np.full((self.n_verts, values.shape[1]), np.nan)
        out[self.boundary] = values
        if self._solve_free is not None:
            rhs = -np.asarray(self._L_fb @ values)
            out[self.free] = self._solve_free(np.ascontiguousarray(rhs))
        return out[:, 0] if vector else out


@dataclass(frozen=True)
class HarmonicWeights:
    """Skin weights of the scan (eq. 7), the stage value rig transfer produces.

    Attributes
    ----------
    weights : (n_scan_verts, n_joints) float array
        In [0, 1], every row summing to one.
    boundary : (n_boundary,) int array
        Scan vertices paired with model vertices (sorted).
    boundary_values : (n_boundary, n_joints) float array
        Their prescribed weights: the mean of the paired model vertices' weights.
    source : (n_scan_verts,) int8 array
        0: boundary vertex, 1: harmonic interpolation, 2: barycentric baseline (an island
        with no paired vertex, or a vertex in no usable triangle).
    report : dict
        ``n_boundary``, ``n_pairs`` (model vertices that found a compatible scan vertex),
        ``n_islands``, ``n_islands_without_boundary``, ``n_barycentric``,
        ``n_degenerate_faces``, ``factorization``, ``factor_seconds``, ``solve_seconds``
        (factor + solve), ``seconds`` (everything).
    """

    weights: np.ndarray
    boundary: np.ndarray
    boundary_values: np.ndarray = field(repr=False)
    source: np.ndarray = field(repr=False)
    report: dict = field(default_factory=dict)


def compatible_boundary(scan_vertices, scan_normals, model_vertices, model_normals, *,
                        max_angle=60.0, max_distance=0.05, n_candidates=16):
    """Each model vertex's closest compatible scan vertex (the pairs C^{M'} of §5.2).

    Parameters
    ----------
    scan_vertices, scan_normals : (n_scan_verts, 3) float arrays
        Unit normals; a zero normal (a vertex in no triangle) is compatible with nothing.
    model_vertices, model_normals : (n_verts, 3) float arrays
    max_angle : float
        Largest angle between the two normals, degrees.
    max_distance : float
        Largest pair distance, metres.
    n_candidates : int
        Nearest scan vertices examined per model vertex; the closest compatible one among
        them is taken (none: the model vertex gives no boundary condition).

    Returns
    -------
    model_index, scan_index : (n_pairs,) int arrays
    """
    k = int(min(n_candidates, len(scan_vertices)))
    dist, near = cKDTree(scan_vertices).query(model_vertices, k=k, distance_upper_bound=max_distance)
    dist, near = dist.reshape(len(model_vertices), k), near.reshape(len(model_vertices), k)
    found = np.isfinite(dist)
    safe = np.where(found, near, 0)
    cos = np.einsum("mkd,md->mk", scan_normals[safe], model_normals)
    ok = found & (cos >= np.cos(np.radians(max_angle)) - 1e-12) & (np.linalg.norm(scan_normals[safe], axis=2) > 0)
    has = ok.any(axis=1)
    first = np.argmax(ok, axis=1)  # candidates come sorted by distance
    model_index = np.flatnonzero(has)
    return model_index, safe[model_index, first[model_index]]


def _closest_points_on_triangles(points, a, b, c):
    """Barycentrics of the closest point of triangles (a, b, c) to points, and the distance.

    All arrays broadcast together, (..., 3). Ericson, *Real-Time Collision Detection*, §5.1.5:
    the Voronoi region of each corner and edge, else the face; degenerate triangles end on a
    corner or an edge.
    """
    dot = lambda x, y: np.einsum("...i,...i->...", x, y)  # noqa: E731
    ab, ac = b - a, c - a
    ap, bp, cp = points - a, points - b, points - c
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        bary = np.stack([va / denom, vb / denom, vc / denom], axis=-1)
        t_ab, t_ac = d1 / (d1 - d3), d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    zero = np.zeros_like(d1)
    # later regions win: face, then edges, then corners (Ericson's order, reversed)
    regions = [
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), (zero, 1 - t_bc, t_bc)),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), (1 - t_ac, zero, t_ac)),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), (1 - t_ab, t_ab, zero)),
        ((d6 >= 0) & (d5 <= d6), (zero, zero, zero + 1)),
        ((d3 >= 0) & (d4 <= d3), (zero, zero + 1, zero)),
        ((d1 <= 0) & (d2 <= 0), (zero + 1, zero, zero)),
    ]
    for mask, coords in regions:
        bary = np.where(mask[..., None], np.stack(coords, axis=-1), bary)
    bary = np.clip(np.nan_to_num(bary), 0.0, 1.0)
    total = bary.sum(axis=-1, keepdims=True)
    bary = np.where(total > 0, bary / np.where(total > 0, total, 1.0), [1.0, 0.0, 0.0])
    closest = bary[..., 0:1] * a + bary[..., 1:2] * b + bary[..., 2:3] * c
    return bary, np.linalg.norm(points - closest, axis=-1)


def compatible_projection(points, normals, vertices, faces, *, max_angle=60.0, max_distance=0.05,
                          n_candidates=64):
    """Each point's closest point on the triangles of a mesh whose normal is compatible with its own.

    The scan-side pairing of ``harmonic_weights(..., pairing="scan")``: the closest point of M'
    when its triangle faces the same way as the scan vertex (within ``max_angle``), else the
    closest point among the ``n_candidates`` nearest triangles (by centroid) that do.

    Parameters
    ----------
    points, normals : (n, 3) float arrays
        Unit normals; a zero normal is compatible with nothing.
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
    max_angle : float
        Degrees.
    max_distance : float
        Metres; a farther compatible point is no pair.
    n_candidates : int
        Nearest triangles examined when the closest one is incompatible.

    Returns
    -------
    face_index : (n,) int array
        -1 where no compatible triangle lies within ``max_distance`` among the candidates.
    bary : (n, 3) float array
        Barycentrics of the compatible point (rows sum to one; zeros where unpaired).
    distance : (n,) float array
        Metres; inf where unpaired.

    Examples
    --------
    Two parallel sheets facing each other: a point just above the lower one, facing up, takes
    the lower sheet, even where the upper one is nearer.

    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0.05], [0, 1, 0.05], [1, 0, 0.05]])
    >>> F = np.array([[0, 1, 2], [3, 4, 5]])  # lower sheet faces +z, upper faces -z
    >>> f, b, d = compatible_projection(np.array([[0.2, 0.2, 0.03]]), np.array([[0., 0, 1]]), V, F)
    >>> bool(f[0] == 0 and np.isclose(d[0], 0.03) and np.allclose(b @ V[F[0]], [[0.2, 0.2, 0]]))
    True
    """
    points = as_points(points, "points")
    normals = as_points(normals, "normals", n=len(points), rows="one per point")
    vertices, faces = as_mesh(vertices, faces)
    n = len(points)
    min_cos = np.cos(np.radians(max_angle)) - 1e-12
    face_normals = triangle_normals(vertices, faces)
    face_index, bary, distance = closest_triangle_barycentrics(points, vertices, faces)
    unit = np.linalg.norm(normals, axis=1) > 0
    cos = np.einsum("ij,ij->i", normals, face_normals[face_index])
    retry = np.flatnonzero(unit & (cos < min_cos) & (distance <= max_distance))
    face_index, distance = face_index.copy(), distance.copy()
    distance[~(unit & (cos >= min_cos))] = np.inf
    if len(retry):
        k = int(min(n_candidates, len(faces)))
        tree = cKDTree(vertices[faces].mean(axis=1))
        for start in range(0, len(retry), 8192):  # bounded memory: 8192 × k triangles at a time
            rows = retry[start:start + 8192]
            _, cand = tree.query(points[rows], k=k)
            cand = cand.reshape(len(rows), k)
            corners = vertices[faces[cand]]  # (m, k, 3 corners, 3)
            b, d = _closest_points_on_triangles(points[rows, None, :], corners[:, :, 0], corners[:, :, 1],
                                                corners[:, :, 2])
            ok = np.einsum("mkd,md->mk", face_normals[cand], normals[rows]) >= min_cos
            d = np.where(ok, d, np.inf)
            best = np.argmin(d, axis=1)
            r = np.arange(len(rows))
            face_index[rows], bary[rows], distance[rows] = cand[r, best], b[r, best], d[r, best]
    unpaired = ~(distance <= max_distance)
    face_index[unpaired], bary[unpaired], distance[unpaired] = -1, 0.0, np.inf
    return face_index, bary, distance


def harmonic_weights(scan_vertices, scan_faces, model_vertices, model_faces, model_weights, *,
                     pairing="model", max_angle=60.0, max_distance=0.05, n_candidates=None,
                     factorization="auto"):
    """Smooth skin weights on the scan by harmonic interpolation (eq. 7, Fig. 6 right).

    Parameters
    ----------
    scan_vertices : (n_scan_verts, 3) float array
        The scan Z in the model frame (aligned with M'), metres.
    scan_faces : (n_scan_faces, 3) int array
        Its triangles, outward winding. Islands, duplicate vertices, non-manifold edges and
        zero-area triangles are allowed.
    model_vertices : (n_verts, 3) float array
        The fitted model M' (``Fit.vertices``).
    model_faces : (n_faces, 3) int array
    model_weights : (n_verts, n_joints) float array or sparse matrix
        Skin weights of M', rows summing to one.
    pairing : {"model", "scan"}
        Which scan vertices are fixed (see the module docstring). ``"model"``: eq. 7 as
        printed, each model vertex's closest compatible scan vertex takes its weights.
        ``"scan"``: each scan vertex with a compatible point on M' (:func:`compatible_projection`)
        takes the weights interpolated there; measured closer to the true weights.
    max_angle : float
        Largest angle between the normals of a model vertex and its scan vertex, degrees
        (60, as the fit's correspondences): the front of one limb never takes the weights of
        the back of another.
    max_distance : float
        Largest model–scan distance of a pair, metres. 5 cm: well beyond the residual of a
        converged fit, short of a neighbouring limb.
    n_candidates : int, optional
        ``"model"``: nearest scan vertices examined for each model vertex (default 16);
        ``"scan"``: nearest model triangles examined when a scan vertex's closest one is
        incompatible (default 64).
    factorization : {"auto", "cholespy", "splu"}
        See :class:`HarmonicSolver`.

    Returns
    -------
    HarmonicWeights
        ``.weights`` (n_scan_verts, n_joints), in [0, 1], rows summing to one on every
        vertex; ``.report`` with counts and timings (``n_pairs``: model vertices paired, or
        for ``"scan"`` scan vertices paired; ``pairing``).

    Notes
    -----
    The harmonic values lie in [0, 1] and sum to one already where the cotangent weights are
    positive (maximum principle, and the all-ones vector is harmonic); obtuse triangles can
    overshoot slightly, hence the final clip and renormalisation, which leaves boundary
    vertices untouched.
    """
    t_start = time.perf_counter()
    scan_vertices, scan_faces = as_mesh(scan_vertices, scan_faces, names=("scan_vertices", "scan_faces"))
    model_vertices, model_faces = as_mesh(model_vertices, model_faces,
                                          names=("model_vertices", "model_faces"))
    weights_in = as_weights(model_weights, len(model_vertices), "model_weights")
    as_choice(pairing, _PAIRINGS, "pairing")

    scan_normals = vertex_normals(scan_vertices, scan_faces)
    boundary, values, n_pairs = _boundary_values(
        pairing, scan_vertices, scan_normals, model_vertices, model_faces, weights_in,
        max_angle=max_angle, max_distance=max_distance, n_candidates=n_candidates)

    solver = HarmonicSolver(scan_vertices, scan_faces, boundary, factorization=factorization)
    t0 = time.perf_counter()
    h = solver.solve(values)
    solve_only = time.perf_counter() - t0

    weights, source = _scan_weights(h, solver.solvable, boundary, values, scan_vertices,
                                    model_vertices, model_faces, weights_in)
    report = {
        "n_boundary": int(len(boundary)),
        "n_pairs": int(n_pairs),
        "pairing": pairing,
        "n_islands": int(solver.n_islands),
        "n_islands_without_boundary": int(solver.n_islands_without_boundary),
        "n_barycentric": int((source == SOURCE_BARYCENTRIC).sum()),
        "n_degenerate_faces": int(solver.n_degenerate_faces),
        "factorization": solver.factorization,
        "factor_seconds": solver.factor_seconds,
        "solve_seconds": solver.factor_seconds + solve_only,
        "seconds": time.perf_counter() - t_start,
    }
    return HarmonicWeights(weights=weights, boundary=boundary, boundary_values=values,
                           source=source, report=report)


def _boundary_values(pairing, scan_vertices, scan_normals, model_vertices, model_faces, weights_in,
                     *, max_angle, max_distance, n_candidates):
    """The fixed scan vertices of eq. 7 and their weights: ``(boundary, values, n_pairs)``.

    ``"model"``: each model vertex's closest compatible scan vertex takes its weights (a scan
    vertex several model vertices chose takes their mean). ``"scan"``: each scan vertex with a
    compatible point on M' takes the weights interpolated there.
    """
    n_joints = weights_in.shape[1]
    if pairing == "model":
        model_index, scan_index = compatible_boundary(
            scan_vertices, scan_normals, model_vertices, vertex_normals(model_vertices, model_faces),
            max_angle=max_angle, max_distance=max_distance,
            n_candidates=16 if n_candidates is None else n_candidates)
        boundary, inverse, counts = np.unique(scan_index, return_inverse=True, return_counts=True)
        values = np.zeros((len(boundary), n_joints))
        np.add.at(values, inverse, weights_in[model_index])
        values /= counts[:, None]
        return boundary, values, len(model_index)
    face_index, bary, _ = compatible_projection(
        scan_vertices, scan_normals, model_vertices, model_faces, max_angle=max_angle,
        max_distance=max_distance, n_candidates=64 if n_candidates is None else n_candidates)
    boundary = np.flatnonzero(face_index >= 0)
    corners = model_faces[face_index[boundary]]
    values = normalize_rows(np.einsum("bk,bkj->bj", bary[boundary], weights_in[corners]))
    return boundary, values, len(boundary)


def _scan_weights(h, solvable, boundary, values, scan_vertices, model_vertices, model_faces,
                  weights_in):
    """``(weights, source)``: the harmonic solution clipped and renormalised, the boundary's
    values exactly, and the barycentric baseline where the solve defines nothing."""
    n_scan, n_joints = len(scan_vertices), weights_in.shape[1]
    source = np.full(n_scan, SOURCE_HARMONIC, dtype=np.int8)
    source[boundary] = SOURCE_BOUNDARY
    weights = np.zeros((n_scan, n_joints))
    weights[solvable] = normalize_rows(h[solvable])
    weights[boundary] = values  # exact, untouched by rounding in the normalisation
    fallback = ~solvable | (weights.sum(axis=1) <= 0)
    if fallback.any():
        weights[fallback] = barycentric_weights(scan_vertices[fallback], model_vertices,
                                                model_faces, weights_in)
        source[fallback] = SOURCE_BARYCENTRIC
    return weights, source

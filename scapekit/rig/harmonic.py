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

Garments and hair (``scan_labels``, the fit's :attr:`scapekit.fit.Fit.scan_labels`)
---------------------------------------------------------------------------------
A garment vertex should take the weights of the body *under* it, and where the garment leaves
the body (a skirt bridging the legs, a loose sleeve, long hair on the shoulders) no body point
is under it and the closest one is a guess — the left thigh for a point of a skirt right of
the centre line. So a garment or hair vertex is a Dirichlet vertex only when its compatible
point on M' is (1) within ``cloth_distance`` (15 cm), (2) *under* it — the direction from the
body point to the vertex within ``under_angle`` (45°) of the vertex's own normal, which the
oblique projection of a bridging skirt point onto a leg fails — and (3) consistent with its
neighbours' — no scan edge between two such vertices whose body points lie more than
``jump_ratio`` (3×) its length apart (the seam where the nearest leg changes); hair vertices
are pinned only to the head and neck (their body point's weights mostly ``head`` /
``neck_01``), as hair moves with the head. The vertices that fail, grown by ``free_rings``
rings inside the garment, are solved by eq. 7 from the pinned ones around them: a skirt's
front blends the two legs smoothly instead of jumping from one to the other, and a hair
curtain lying on the upper back takes the head's weights from its roots. Skin vertices are
paired exactly as without labels.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .._checks import as_array, as_choice, as_mesh, as_weights
from ..errors import BadInputError
from ..geometry import (cotangent_laplacian, spd_solver, usable_faces, vertex_areas, vertex_components,
                        vertex_normals)
from ..geometry.sparse_solve import MASS_REGULARIZATION
from .boundary import _boundary_values, compatible_boundary, compatible_projection  # noqa: F401
from .transfer import barycentric_weights, normalize_rows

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
        self.n_islands, labels = vertex_components(kept, n)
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


def harmonic_weights(scan_vertices, scan_faces, model_vertices, model_faces, model_weights, *,
                     pairing="model", max_angle=60.0, max_distance=0.05, n_candidates=None,
                     factorization="auto", scan_labels=None, head_joints=None, cloth_distance=0.15,
                     under_angle=45.0, jump_ratio=3.0, free_rings=2, closest=None):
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
    scan_labels : (n_scan_verts,) int array, optional
        0 skin, 1 garment, 2 hair per scan vertex (``"scan"`` pairing only; module docstring).
    head_joints : sequence of int, optional
        Joints hair may be pinned to (default: none, so hair is pinned like a garment).
    cloth_distance, under_angle, jump_ratio, free_rings :
        The garment pinning tests (module docstring): metres, degrees, a ratio, rings.
    closest : tuple, optional
        ``"scan"`` pairing: ``closest_triangle_barycentrics(scan_vertices, model_vertices,
        model_faces)``, if the caller has it (:func:`scapekit.rig.rig_scan` does).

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
    labels = None
    if scan_labels is not None and pairing == "scan":
        labels = as_array(np.ravel(scan_labels), "scan_labels", (len(scan_vertices),), integer=True)
        if not (labels > 0).any():
            labels = None
    cloth = None if labels is None else dict(labels=labels, faces=scan_faces, head_joints=head_joints,
                                             reach=cloth_distance, under_angle=under_angle,
                                             jump_ratio=jump_ratio, rings=free_rings)
    boundary, values, n_pairs = _boundary_values(
        pairing, scan_vertices, scan_normals, model_vertices, model_faces, weights_in,
        max_angle=max_angle, max_distance=max_distance, n_candidates=n_candidates, cloth=cloth,
        closest=closest)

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

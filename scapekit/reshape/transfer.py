"""Deformation transfer from the fitted model onto the scan (Sumner & Popović 2004).

Feng, Casas & Shapiro §5.1: the reshaped model M* = M(θ', β*) differs from the fit
M' = M(θ', β') by a per-triangle deformation; that deformation is carried to the *scan*, whose
own vertices, faces, UVs and colours are kept. Each scan triangle s is matched to a triangle
c(s) of M' (closest compatible triangle); the deformation of c(s) is applied to s's gradient;
the scan vertices are the least-squares (Poisson) solution

    min_X  Σ_s a_s ‖∇_s X − ∇_s X₀ Q_c(s)ᵀ‖²      ⇔      (Gᵀ A G) X = Gᵀ A T(M*)

with G the scan's gradient operator, A its triangle areas, X₀ the scan as it is. The system
matrix is the scan's cotangent Laplacian; it depends on the scan only, so it is factorised
once per scan and every reshape is one back-substitution.

**Why the deformation is written by hand, and linear.** Sumner & Popović build Q from a fourth
vertex along the deformed normal, which makes Q non-linear in M*. Here
``Q_c = J_c + n'_c n'_cᵀ``: J_c = D*_c E'_c⁺ is the exact in-plane map of triangle c
(D*, E' the edge matrices of M* and M'), and the normal direction is left unchanged. Scan
triangles lie almost in the plane of their model triangle (the fit is millimetres away), so
the normal part hardly acts, and in exchange T is *linear* in M*. M* is itself affine in β
when θ' is fixed (rotations do not depend on shape; joint positions do, linearly), so the
reshaped scan is an exactly affine function of β: a slider over a few attribute directions
is a sum of precomputed scan-sized arrays (:meth:`DeformationTransfer.basis`), not an
approximation of the solve.

The solve fixes what gradients leave free: each connected component keeps its mean position
(a 1e-8 multiple of the mass matrix, as in :mod:`scapekit.rig.harmonic`), then the whole scan
is shifted so its soles (vertices within ``floor_band`` of the lowest point) stay where they
were: the feet stay on the floor. Scan triangles farther than ``max_distance`` from M'
(plinths, dust) or with no compatible model triangle move rigidly with their component.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .._checks import as_array, as_faces, as_mesh, as_points
from ..errors import BadInputError
from ..geometry import (gradient_operator, spd_solver, triangle_areas, triangle_normals, usable_faces,
                        vertex_areas)
from ..geometry.sparse_solve import MASS_REGULARIZATION

__all__ = ["DeformationTransfer", "triangle_correspondence"]

#: a scan triangle whose closest model triangle is farther than this (metres) is not deformed.
MAX_DISTANCE = 0.05
#: model triangles whose normal makes more than this angle (degrees) with the scan's are not
#: compatible.
MAX_ANGLE = 60.0
#: candidates tried (nearest model triangle centroids) when the closest one is not compatible.
CANDIDATES = 8


def triangle_correspondence(scan_vertices, scan_faces, model_vertices, model_faces, *,
                            max_distance=MAX_DISTANCE, max_angle=MAX_ANGLE):
    """The model triangle matched to each scan triangle: nearest compatible centroid, or -1.

    Sumner & Popović's correspondence: among the ``CANDIDATES`` model triangles whose
    centroids are nearest the scan triangle's centroid (a k-d tree), the nearest whose normal
    is within ``max_angle`` of the scan triangle's (so an arm touching the torso, or the
    inside of a thigh, takes its own side's deformation); if none is, the nearest one.

    Returns
    -------
    match : (n_scan_faces,) int array
        Index into ``model_faces``, or -1 for a scan triangle farther than ``max_distance``
        from every model centroid (a plinth, dust): it is then moved rigidly.
    """
    scan_vertices, scan_faces = as_mesh(scan_vertices, scan_faces, names=("scan_vertices", "scan_faces"))
    model_vertices, model_faces = as_mesh(model_vertices, model_faces,
                                          names=("model_vertices", "model_faces"))
    centroids = scan_vertices[scan_faces].mean(axis=1)
    scan_n = triangle_normals(scan_vertices, scan_faces)
    model_n = triangle_normals(model_vertices, model_faces)
    model_c = model_vertices[model_faces].mean(axis=1)
    dist, cand = cKDTree(model_c).query(centroids, k=CANDIDATES)
    ok = np.einsum("ikj,ij->ik", model_n[cand], scan_n) >= np.cos(np.radians(max_angle))
    first = np.where(ok.any(axis=1), np.argmax(ok, axis=1), 0)
    rows = np.arange(len(first))
    match = cand[rows, first].astype(np.int64)
    match[dist[rows, first] > max_distance] = -1
    return match


class DeformationTransfer:
    """The change M' → M* carried onto a scan, factorised once per scan.

    Parameters
    ----------
    scan_vertices : (n_scan_verts, 3) float array
        The scan, metres, in the model frame (where ``model_vertices`` lie).
    scan_faces : (n_scan_faces, 3) int array
    model_vertices : (n_verts, 3) float array
        M', the fitted model.
    model_faces : (n_faces, 3) int array
    floor_band : float
        Scan vertices within this height (metres) of the lowest one are the soles, kept in
        place.

    Attributes
    ----------
    match : (n_scan_faces,) int array
        Model triangle of each scan triangle (-1: moved rigidly).
    report : dict
        Timings (``correspondence_s``, ``factor_s``), the share of matched triangles, the
        factorisation used.

    Examples
    --------
    The identity change gives the scan back:

    >>> import trimesh
    >>> s = trimesh.creation.icosphere(2)
    >>> dt = DeformationTransfer(s.vertices, s.faces, s.vertices, s.faces)
    >>> bool(np.allclose(dt.apply(s.vertices), s.vertices, atol=1e-9))
    True
    """

    def __init__(self, scan_vertices, scan_faces, model_vertices, model_faces, *,
                 floor_band=0.01, max_distance=MAX_DISTANCE, max_angle=MAX_ANGLE):
        X0 = as_points(scan_vertices, "scan_vertices", axis="n_scan_verts")
        if np.size(scan_faces) == 0:
            raise BadInputError("deformation transfer needs a scan with faces; a point cloud "
                                "cannot be reshaped this way (mesh it first, e.g. Poisson surface "
                                "reconstruction)")
        F = as_faces(scan_faces, len(X0), "scan_faces")
        V, FM = as_mesh(model_vertices, model_faces, names=("model_vertices", "model_faces"))
        tic = time.perf_counter()
        good = usable_faces(X0, F)
        F = F[good]
        self.n_scan_verts, self.n_model_verts = len(X0), len(V)
        self.scan_vertices = X0
        self.match = np.full(len(good), -1, dtype=np.int64)
        match = triangle_correspondence(X0, F, V, FM, max_distance=max_distance, max_angle=max_angle)
        self.match[good] = match
        correspondence_s = time.perf_counter() - tic

        # Per model triangle: E'⁺ (2×3) and the unit normal n'.
        a, b, c = (V[FM[:, k]] for k in range(3))
        E = np.stack([b - a, c - a], axis=2)                                  # (m, 3, 2)
        pinv = np.linalg.solve(np.einsum("mki,mkj->mij", E, E), np.swapaxes(E, 1, 2))  # (m, 2, 3)
        n_model = triangle_normals(V, FM)

        # Scan gradients Γ_s = ∇_s X₀ (3×3, rows: gradient direction, columns: coordinate).
        G = gradient_operator(X0, F)
        area = triangle_areas(X0, F)
        Gamma = (G @ X0).reshape(-1, 3, 3)
        matched = match >= 0
        s = np.flatnonzero(matched)
        cm = match[matched]
        # T_s = Γ_s Q_cᵀ = (Γ_s E'⁺ᵀ) D*ᵀ + (Γ_s n) nᵀ, D*ᵀ rows e1* = v_j − v_i, e2* = v_l − v_i.
        K = np.einsum("sgk,sjk->sgj", Gamma[s], pinv[cm])                     # (ns, 3, 2)
        rows = (3 * s[:, None] + np.arange(3)[None]).ravel()                  # (ns·3,)
        i, j, l = (np.repeat(FM[cm, k], 3) for k in range(3))
        k0, k1 = K[:, :, 0].ravel(), K[:, :, 1].ravel()
        Kmat = sp.csr_matrix(
            (np.concatenate([-k0 - k1, k0, k1]), (np.tile(rows, 3), np.concatenate([i, j, l]))),
            shape=(3 * len(F), len(V)))
        C = Gamma.copy()                                                       # unmatched: Q = I
        Gn = np.einsum("sgk,sk->sg", Gamma[s], n_model[cm])
        C[s] = Gn[:, :, None] * n_model[cm][:, None, :]
        GtA = (G.T @ sp.diags(np.repeat(area, 3))).tocsr()
        L = (GtA @ G).tocsc()
        mass = vertex_areas(X0, F)
        used = mass > 0
        delta = MASS_REGULARIZATION * np.abs(L.diagonal()[used]).mean() / max(mass[used].mean(), 1e-300)
        # Vertices in no usable triangle: pinned where they are (identity rows).
        pin = np.where(used, delta * mass, 1.0)
        self._rhs_model = (GtA @ Kmat).tocsr()                                 # (n_scan, n_model)
        self._rhs_const = GtA @ C.reshape(-1, 3) + pin[:, None] * X0
        t1 = time.perf_counter()
        self._solve, factorization = spd_solver((L + sp.diags(pin)).tocsc())
        factor_s = time.perf_counter() - t1
        low = X0[:, 1] <= X0[:, 1].min() + floor_band
        self.soles = np.flatnonzero(low)
        self.report = {"correspondence_s": correspondence_s, "factor_s": factor_s,
                       "setup_s": time.perf_counter() - tic, "factorization": factorization,
                       "matched_faces": float(matched.mean()),
                       "degenerate_faces": int((~good).sum())}

    def _fix_floor(self, X, reference):
        return X + (reference[self.soles] - X[self.soles]).mean(axis=0)

    def apply(self, reshaped_model_vertices):
        """The scan carried along M' → M*, (n_scan_verts, 3) metres (the full solve)."""
        M = as_points(reshaped_model_vertices, "reshaped_model_vertices", n=self.n_model_verts,
                      rows="the model's vertex count")
        X = self._solve(self._rhs_model @ M + self._rhs_const)
        return self._fix_floor(X, self.scan_vertices)

    def displacement(self, model_displacements):
        """Scan displacements for model displacements ΔM* (linear; stacks of them too).

        Parameters
        ----------
        model_displacements : (n_verts, 3) or (k, n_verts, 3) float array

        Returns
        -------
        (n_scan_verts, 3) or (k, n_scan_verts, 3) float array
            ``apply(M' + ΔM) − scan`` for each, from one solve with 3k right-hand sides.
        """
        single = np.ndim(model_displacements) == 2
        D = as_array(np.asarray(model_displacements)[None] if single else model_displacements,
                     "model_displacements", ("k", self.n_model_verts, 3))
        rhs = self._rhs_model @ np.concatenate(list(D), axis=1)                # (n_scan, 3k)
        X = self._solve(rhs).reshape(self.n_scan_verts, len(D), 3).transpose(1, 0, 2)
        X = X - X[:, self.soles].mean(axis=1, keepdims=True)
        return X[0] if single else X


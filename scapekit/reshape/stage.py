"""Reshaping a fitted, rigged scan by semantic attributes (§5.1), and the stage value it returns.

:class:`Reshaper` is set up once per scan (triangle correspondence, one factorisation, the
landmarks carried onto the scan, the attribute directions); after that

* :meth:`Reshaper.preview` gives the reshaped scan for attribute changes as a sum of six
  precomputed scan-sized arrays — the slider path, exact for the linear map it uses because the
  reshaped scan is affine in β (see :mod:`scapekit.reshape.transfer`);
* :meth:`Reshaper.reshape` solves for β* so the *scan* measures what was asked (changes or
  absolute targets, centimetres), re-measuring the full solve each iteration.

The attribute directions are the regression's, A (f(γ) = β, :mod:`.regression`), calibrated
on this scan: J, the change of the scan's own measurements per unit step along each column of
A, is measured once, and B = A J⁻¹, so a step of B Δγ changes the scan's attributes by Δγ to
first order. The skeleton follows from the rig's eq. 6 coordinates; the weights are kept.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._stage import Stage
from ..errors import BadInputError, ScapekitError
from .measure import ATTRIBUTES

#: 1: the layout :class:`scapekit._stage.Stage` writes is the one the hand-written save wrote
SCHEMA_VERSION = 1

__all__ = ["PosedBody", "Reshaper", "Reshape", "reshape_scan"]

#: how far past the database's range (as a share of that range) a requested attribute may go.
RANGE_MARGIN = 0.1


class PosedBody:
    """M(θ', β) of a fit for any β, in NumPy: the fit's pose and placement held fixed.

    With θ' fixed the bone rotations are fixed and the joints affine in β, so the posed body is
    affine in β: ``posed(β) = Σ_j w_vj (R_j V'(β)_v + t_j(β))``, placed by the fit's similarity.
    """

    def __init__(self, model, fit):
        import jax.numpy as jnp

        from ..model import axis_angle_to_matrix

        self.model, self.fit = model, fit
        self._local = axis_angle_to_matrix(jnp.asarray(fit.pose))
        self._rest_frames = jnp.asarray(model.rest_frames)
        R, _, _ = self._kinematics(model.joints(fit.betas))
        self.rotations = R
        self._blend = np.einsum("vj,jab->vab", model.weights, R)

    def _kinematics(self, heads):
        """The shared forward kinematics (:func:`scapekit.model.forward_kinematics`) for rest joints."""
        import jax.numpy as jnp

        from ..model import forward_kinematics

        out = forward_kinematics(self._local, self._rest_frames, jnp.asarray(heads), self.model.parents)
        return tuple(np.asarray(a, dtype=np.float64) for a in out)

    def __call__(self, betas):
        """Posed, placed vertices (n_verts, 3) and joints (n_joints, 3) for β."""
        m, f = self.model, self.fit
        rest = m.body(betas)
        _, t, posed_heads = self._kinematics(m.joints(betas))
        posed = np.einsum("vab,vb->va", self._blend, rest) + m.weights @ t
        return f.scale * posed @ f.rotation.T + f.translation, f.scale * posed_heads @ f.rotation.T + f.translation


@dataclass(frozen=True)
class Reshape(Stage, stage="reshape", schema=SCHEMA_VERSION):
    """A reshaped scan: same vertices (count, order), faces, UVs and texture; new positions.

    Attributes
    ----------
    betas : (n_components,) float array
        β*.
    vertices : (n_scan_verts, 3) float array
        The reshaped scan, metres, model frame.
    joints : (n_joints, 3) float array
        The skeleton re-placed by the rig's eq. 6 coordinates.
    before, requested, achieved : dict of str -> float
        The scan's attributes (cm) before, asked for, and measured on the result.
    report : dict
        Iterations, timings, warnings.

    ``save(path)`` / ``Reshape.load(path)`` store every field (:class:`scapekit._stage.Stage`).
    """

    betas: np.ndarray
    vertices: np.ndarray = field(repr=False)
    joints: np.ndarray = field(repr=False)
    before: dict = field(default_factory=dict)
    requested: dict = field(default_factory=dict)
    achieved: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict, repr=False)

    def error_cm(self) -> dict:
        return {k: self.achieved[k] - self.requested[k] for k in self.requested}


class Reshaper:
    """Per-scan reshaping machinery: set up once, then cheap per change.

    Parameters
    ----------
    scan : scapekit.scan.Scan
        With faces (a point cloud cannot carry a deformation).
    fit : scapekit.fit.Fit
    model : scapekit.model.ShapeModel
    regression : AttributeRegression
    rig : scapekit.rig.Rig, optional
        When given, :meth:`preview` and :meth:`reshape` also re-place its joints.
    throw : bool
        A fit that failed its quality check raises :class:`~scapekit.errors.QualityError`
        (default); ``throw=False`` reshapes it anyway (``--force``).
    """

    def __init__(self, scan, fit, model, regression, rig=None, *, throw=True):
        from .measure import landmarks_on_scan, measure_attributes, template_landmarks
        from .transfer import DeformationTransfer

        if throw:
            fit.raise_if_failed("the scan is not reshaped")
        if tuple(regression.names) != tuple(ATTRIBUTES):
            raise BadInputError("the regression's attributes do not match this scapekit version; rebuild it")
        tic = time.perf_counter()
        self.scan, self.fit, self.model, self.regression, self.rig = scan, fit, model, regression, rig
        self.names = tuple(ATTRIBUTES)
        self.body = PosedBody(model, fit)
        self.transfer = DeformationTransfer(scan.vertices, scan.faces, fit.vertices, model.faces)
        self.landmarks = template_landmarks()
        self.scan_landmarks = landmarks_on_scan(self.landmarks, fit.vertices, scan.vertices, scan.faces)
        self._measure = lambda X: measure_attributes(np.asarray(X)[None], self.scan_landmarks)[0]
        self.vertices0 = np.asarray(scan.vertices, dtype=np.float64)
        self.before = self._measure(self.vertices0)
        self.rest_before = measure_attributes(model.body(fit.betas)[None], self.landmarks)[0]

        # Regression directions on this scan, then the calibration J (scan cm per unit step).
        A = regression.coef
        M0, _ = self.body(fit.betas)
        dM = np.stack([self.body(fit.betas + A[:, a])[0] - M0 for a in range(A.shape[1])])
        dX = self.transfer.displacement(dM)                                  # (6, n_scan, 3)
        J = np.stack([(self._measure(self.vertices0 + dX[a]) - self._measure(self.vertices0 - dX[a])) / 2
                      for a in range(len(dX))], axis=1)
        if np.linalg.cond(J) > 1e6:
            raise ScapekitError("the attribute directions are degenerate on this scan (its landmarks may "
                                "have fallen on holes); reshaping is not possible")
        Jinv = np.linalg.inv(J)
        self.calibration = J
        self.directions = A @ Jinv                                          # B: β per scan cm
        self.basis = np.einsum("avd,ab->bvd", dX, Jinv)                     # scan per scan cm
        self._flat_basis = np.ascontiguousarray(self.basis.reshape(len(self.basis), -1))
        self._flat0 = self.vertices0.ravel()
        self._joint_basis = None
        if rig is not None:
            coords = np.asarray(rig.coordinates, dtype=np.float64)
            self._joint_basis = np.einsum("jv,bvd->bjd", coords, self.basis).reshape(len(self.basis), -1)
        self.report = {"setup_s": time.perf_counter() - tic, **{f"transfer_{k}": v for k, v in
                                                                  self.transfer.report.items()}}

    # ---------------------------------------------------------------- requests
    def _vector(self, values: dict | None, what: str) -> tuple[np.ndarray, np.ndarray]:
        vec, given = np.zeros(len(self.names)), np.zeros(len(self.names), bool)
        for k, v in (values or {}).items():
            if k not in self.names:
                raise BadInputError(f"unknown attribute {k!r} in {what}; valid attributes: {', '.join(self.names)}")
            if not np.isfinite(float(v)):
                raise BadInputError(f"{what} {k}={v} is not a finite number of centimetres")
            i = self.names.index(k)
            vec[i], given[i] = float(v), True
        return vec, given

    def requested_change(self, deltas=None, targets=None, *, correlated=False) -> np.ndarray:
        """Δγ (cm, all attributes) for changes and/or absolute targets on this scan.

        Unnamed attributes are held (Δ = 0), or with ``correlated=True`` follow the database's
        correlations (:meth:`AttributeRegression.conditional_change`). Raises when the
        result leaves what the database spans by more than ``RANGE_MARGIN`` of its range.
        """
        d, dg = self._vector(deltas, "change")
        t, tg = self._vector(targets, "target")
        if (dg & tg).any():
            both = [n for n, b in zip(self.names, dg & tg) if b]
            raise BadInputError(f"{', '.join(both)}: give either a change or a target, not both")
        d = np.where(tg, t - self.before, d)
        given = dg | tg
        if correlated and given.any():
            d = self.regression.conditional_change({n: d[i] for i, n in enumerate(self.names) if given[i]})
        low, high = self.regression.low, self.regression.high
        span = high - low
        new = self.rest_before + d
        for i, n in enumerate(self.names):
            lo, hi = low[i] - RANGE_MARGIN * span[i], high[i] + RANGE_MARGIN * span[i]
            if not lo <= new[i] <= hi:
                raise BadInputError(
                    f"{n} {d[i]:+.1f} cm would make the body's {n} {new[i]:.1f} cm, outside what the "
                    f"database spans ({low[i]:.1f}–{high[i]:.1f} cm); ask for a smaller change")
        return d

    # ---------------------------------------------------------------- fast path
    def preview(self, delta) -> tuple[np.ndarray, np.ndarray | None]:
        """The reshaped scan for Δγ (cm, (n_attributes,) array or dict), by the linear map B.

        Exactly ``transfer.apply(body(β' + B Δγ))`` (the solve is linear), as six scan-sized
        multiply-adds: the slider path. Returns vertices and (with a rig) joints.
        """
        if isinstance(delta, dict):
            delta = self._vector(delta, "change")[0]
        delta = np.asarray(delta, dtype=np.float64)
        X = (self._flat0 + delta @ self._flat_basis).reshape(-1, 3)
        joints = None
        if self._joint_basis is not None:
            joints = self.rig.joints + (delta @ self._joint_basis).reshape(-1, 3)
        return X, joints

    def measure(self, vertices) -> dict:
        """The six attributes (cm) of the scan at these vertex positions."""
        return dict(zip(self.names, map(float, self._measure(vertices))))

    # ---------------------------------------------------------------- exact path
    def reshape(self, deltas=None, targets=None, *, correlated=False, tolerance_cm=0.05,
                max_iterations=8) -> Reshape:
        """β* so that the reshaped scan measures what was asked, by the full solve.

        Parameters
        ----------
        deltas : dict of str -> float, optional
            Changes, centimetres (``{"height": +10}``).
        targets : dict of str -> float, optional
            Absolute values, centimetres (``{"height": 180}``).
        correlated : bool
            Unnamed attributes follow the database's correlations instead of being held.
        """
        tic = time.perf_counter()
        d = self.requested_change(deltas, targets, correlated=correlated)
        goal = self.before + d
        # The reshaped scan is exactly affine in u (β = β' + B u, X = X₀ + Σ u_b X_b, see
        # :meth:`preview`), so the solve is a 6-unknown Newton iteration on the scan's own
        # measurements m(X(u)) = goal: each step measures (cheap, landmark products) and takes
        # the Jacobian by central differences at the current u; no linear solve of the scan.
        # Steps that do not reduce the largest residual are halved (backtracking).
        history = []
        u = d.copy()
        measure = lambda v: self._measure(self.preview(v)[0])  # noqa: E731
        got = measure(u)
        error = float(np.abs(goal - got).max())
        history.append(error)
        for it in range(max_iterations):
            if error <= tolerance_cm:
                break
            J = np.stack([(measure(u + 0.5 * e) - measure(u - 0.5 * e)) for e in np.eye(len(u))], axis=1)
            try:
                step = np.linalg.solve(J, goal - got)
            except np.linalg.LinAlgError:
                break
            norm = np.linalg.norm(goal - got)
            for _ in range(8):
                trial = u + step
                trial_got = measure(trial)
                if np.linalg.norm(goal - trial_got) < norm:
                    break
                step = step / 2
            else:
                break
            u, got = trial, trial_got
            error = float(np.abs(goal - got).max())
            history.append(error)
        betas = self.fit.betas + self.directions @ u
        X = self.transfer.apply(self.body(betas)[0])   # the full solve of the chosen β
        got = self._measure(X)
        error = float(np.abs(goal - got).max())
        joints = self.rig.joints_for(X) if self.rig is not None else None
        report = {"iterations": len(history), "max_error_cm": history, "seconds": time.perf_counter() - tic,
                  "correlated": bool(correlated)}
        report["error_cm"] = error
        if error > 1.0:
            report["warning"] = (f"the reshaped scan misses a request by {error:.2f} cm (the scan is far "
                                 "from the database's bodies, or its landmarks are poorly placed)")
        return Reshape(betas=betas, vertices=X, joints=joints if joints is not None else np.zeros((0, 3)),
                       before=dict(zip(self.names, map(float, self.before))),
                       requested=dict(zip(self.names, map(float, goal))),
                       achieved=dict(zip(self.names, map(float, got))), report=report)


def reshape_scan(scan, fit, model, rig=None, *, deltas=None, targets=None, regression=None,
                 correlated=False, throw=True) -> Reshape:
    """One-shot: set up a :class:`Reshaper` for the scan and solve one request (``throw`` as there)."""
    from .regression import load_or_build_regression

    regression = regression or load_or_build_regression(model)
    return Reshaper(scan, fit, model, regression, rig, throw=throw).reshape(deltas, targets, correlated=correlated)

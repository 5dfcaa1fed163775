"""Reshaping a fitted, rigged scan to measurements (§5.1), and the stage value it returns.

:class:`Reshaper` is set up once per scan (triangle correspondence, one factorisation, the
landmarks and body parts carried onto the scan, the measurement directions); after that

* :meth:`Reshaper.preview` gives the reshaped scan for measurement changes as a sum of
  precomputed scan-sized arrays — the slider path, exact for the linear map it uses because the
  reshaped scan is affine in β (see :mod:`scapekit.reshape.transfer`);
* :meth:`Reshaper.reshape` solves for β* so the *scan* measures what was asked — changes or
  absolute targets in real units (cm, kg, kg/m²; a change may be a percentage) — by the
  measurement definitions of :mod:`scapekit.reshape.measurements`, re-reading the reshaped scan
  every iteration — with the fast reading (the set-up's floor, crown and bands), re-aimed by its
  difference from the reading from scratch until that one meets the goal (defect correction).

What is held. Named measurements reach their goal; the lengths (stature, inseam, arm length,
shoulder breadth) that are not named are held; the girths that are not named are held too,
unless mass or BMI is named — they then follow the database's weight direction (how its bodies
of one stature differ in mass: belly, hips, thighs, arms, face; :meth:`AttributeRegression.
weight_direction`), since a mass cannot change with every girth kept. Mass is not held when a
girth or length changes (it is what the girths and lengths make it); name ``mass=+0`` to hold
it. With ``correlated=True`` everything not named follows the database's correlations instead.
``attributes="paper"`` reshapes by the paper's six attributes, all held unless named.

The directions are the regression's, A (f(γ) = β over the database, :mod:`.regression`),
solved for the set held; the Jacobian of the scan's own measurements along them (measured once
at set-up, central differences) starts a quasi-Newton (Broyden) solve. The skeleton follows
from the rig's eq. 6 coordinates; the weights are kept.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field

import numpy as np

from .._stage import Stage
from ..errors import BadInputError, ScapekitError
from .measurements import DEFAULT_DENSITY, ISO_MEASUREMENTS, PAPER_MEASUREMENTS, resolve_name, unit_of
from .regression import GIRTHS, LENGTHS

#: 2: measurements in real units (ISO set or the paper's), what was held, the attribute set
SCHEMA_VERSION = 2

__all__ = ["PosedBody", "Reshaper", "Reshape", "reshape_scan", "RANGE_MARGIN", "TOLERANCE"]

#: how far past the database's range (as a share of that range) a requested value may go.
RANGE_MARGIN = 0.1
#: a scan's own measurement this far past the database's range (share of the range) is noted
#: as implausible (:meth:`Reshaper._implausible`).
IMPLAUSIBLE_MARGIN = 0.25
#: the solve stops when every constrained measurement is within this of its goal, per unit.
TOLERANCE = {"cm": 0.02, "kg": 0.02, "kg/m²": 0.005}
#: rounds of the defect correction: the fast reading re-aimed by its difference from the
#: reading from scratch, until that reading is within EXACT_SLACK x TOLERANCE of every goal.
EXACT_ROUNDS = 3
EXACT_SLACK = 5.0
_PERCENT = re.compile(r"\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+))\s*%\s*")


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
        β*; with the fit (θ′ and its placement) and the scan it rebuilds the result.
    vertices : (n_scan_verts, 3) float array
        The reshaped scan, metres, model frame.
    joints : (n_joints, 3) float array
        The skeleton re-placed by the rig's eq. 6 coordinates.
    before, requested, achieved : dict of str -> float
        The scan's measurements before, the goal of each named or held one, and the result's
        read from scratch (floor, crown and sections found afresh on its vertices, as
        :meth:`Reshaper.measure_file` reads the written file; units:
        :func:`~scapekit.reshape.unit_of`).
    named, held : tuple of str
        What was asked for, and what was held at its value.
    attributes : str
        ``"iso"`` or ``"paper"``.
    report : dict
        Iterations, timings, warnings, notes of the measurements.

    ``save(path)`` / ``Reshape.load(path)`` store every field (:class:`scapekit._stage.Stage`).
    """

    betas: np.ndarray
    vertices: np.ndarray = field(repr=False)
    joints: np.ndarray = field(repr=False)
    before: dict = field(default_factory=dict)
    requested: dict = field(default_factory=dict)
    achieved: dict = field(default_factory=dict)
    named: tuple = ()
    held: tuple = ()
    attributes: str = "iso"
    report: dict = field(default_factory=dict, repr=False)

    def errors(self) -> dict:
        """achieved − requested, for every named or held measurement."""
        return {k: self.achieved[k] - self.requested[k] for k in self.requested}

    def table(self, measured: dict | None = None) -> str:
        """Before / asked / achieved per measurement with units; ``measured`` (e.g.
        :meth:`Reshaper.measure_file`'s reading) replaces the achieved column."""
        achieved = self.achieved if measured is None else measured
        lines = [f"{'measurement':<17} {'before':>9} {'asked':>9} {'achieved':>9}  unit"]
        for k, v in self.before.items():
            asked = self.requested.get(k)
            note = "" if k in self.named else (" held" if k in self.held else "")
            a = "" if asked is None else f"{asked:9.2f}"
            got = achieved.get(k, float("nan"))
            lines.append(f"{k:<17} {v:9.2f} {a:>9} {got:9.2f}  {unit_of(k)}{note}")
        return "\n".join(lines)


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
        (default); ``throw=False`` reshapes it anyway (``--force``); its body then does not
        close the scan's holes, so an open scan has no mass.
    attributes : {"iso", "paper"}
        The ISO measurement set (default) or the paper's six attributes.
    density : float
        kg/m³ for mass and BMI (default :data:`~scapekit.reshape.DEFAULT_DENSITY`).
    """

    def __init__(self, scan, fit, model, regression, rig=None, *, throw=True, attributes="iso",
                 density=DEFAULT_DENSITY):
        from .landmarks import face_parts_on_scan, landmarks_on_scan, template_face_parts, template_landmarks
        from .measurer import BodyMeasurer
        from .transfer import DeformationTransfer

        if throw:
            fit.raise_if_failed("the scan is not reshaped")
        if attributes not in ("iso", "paper"):
            raise BadInputError(f"attributes {attributes!r}: give 'iso' (the ISO measurements) or 'paper' "
                                "(the paper's six attributes)")
        if tuple(getattr(regression, "names", ())) != tuple(ISO_MEASUREMENTS):
            raise BadInputError("the regression's measurements do not match this scapekit version; rebuild it")
        tic = time.perf_counter()
        self.scan, self.fit, self.model, self.regression, self.rig = scan, fit, model, regression, rig
        self.attributes, self.density = attributes, float(density)
        self.body = PosedBody(model, fit)
        self.transfer = DeformationTransfer(scan.vertices, scan.faces, fit.vertices, model.faces)
        self.landmarks = template_landmarks()
        self.scan_landmarks = landmarks_on_scan(self.landmarks, fit.vertices, scan.vertices, scan.faces)
        self.parts = face_parts_on_scan(template_face_parts(), self.transfer.match)
        self.vertices0 = np.asarray(scan.vertices, dtype=np.float64)
        M0, _ = self.body(fit.betas)
        self._closing0 = M0
        closing = (M0, model.faces) if fit.passed else None
        self.measurer = BodyMeasurer(self.vertices0, scan.faces, self.scan_landmarks, self.parts, closing=closing,
                                     density=self.density, attributes=attributes,
                                     open_note="the scan has holes and its fit failed its quality check, so the "
                                               "fitted body cannot close them")
        measured = self.measurer.measure(self.vertices0)
        self.notes = list(measured.notes)
        self.names = tuple(measured)                                     # what this scan has
        self.before = np.array([measured[k] for k in self.names])
        self._scale = self.density / float(regression.info.get("density", DEFAULT_DENSITY))
        self.notes += self._implausible()

        # The directions: one per controllable measurement (bmi is mass's), β per unit.
        if attributes == "paper":
            self.controls = tuple(PAPER_MEASUREMENTS)
            A = regression.directions(self.controls, "paper")
        else:
            self.controls = tuple(n for n in ISO_MEASUREMENTS if n != "bmi" and n in self.names)
            shaped = [n for n in self.controls if n != "mass"]
            columns = dict(zip(shaped, regression.directions(shaped, "iso").T))
            columns["mass"] = regression.weight_direction() / self._scale
            A = np.stack([columns[n] for n in self.controls], axis=1)
        self.directions = A                                               # (k, n_controls)
        dM = np.stack([self.body(fit.betas + A[:, a])[0] - M0 for a in range(A.shape[1])])
        self._closing_basis = dM.reshape(len(dM), -1)
        dX = self.transfer.displacement(dM)                               # (n_dir, n_scan, 3)
        self._flat_basis = np.ascontiguousarray(dX.reshape(len(dX), -1))
        self._flat0 = self.vertices0.ravel()
        self._joint_basis = None
        if rig is not None:
            coords = np.asarray(rig.coordinates, dtype=np.float64)
            self._joint_basis = np.einsum("jv,bvd->bjd", coords, dX).reshape(len(dX), -1)
        # J[m, d]: the scan's measurement m per unit along direction d (central differences).
        cols = []
        for d in range(len(dX)):
            e = np.zeros(len(dX))
            e[d] = 1.0
            cols.append((self._read(e) - self._read(-e)) / 2.0)
        self.calibration = np.stack(cols, axis=1)                         # (n_names, n_dir)
        ctrl = [self.names.index(c) for c in self.controls]
        if np.linalg.cond(self.calibration[ctrl]) > 1e8:
            raise ScapekitError("the measurement directions are degenerate on this scan (its landmarks may "
                                "have fallen on holes); reshaping is not possible")
        self._sliders = self._slider_columns()
        self.report = {"setup_s": time.perf_counter() - tic, **{f"transfer_{k}": v for k, v in
                                                                  self.transfer.report.items()}}

    # ---------------------------------------------------------------- reading
    def _at(self, u):
        """Scan vertices and closing body for direction coefficients u (exactly affine)."""
        X = (self._flat0 + u @ self._flat_basis).reshape(-1, 3)
        B = (self._closing0.ravel() + u @ self._closing_basis).reshape(-1, 3)
        return X, B

    def _read(self, u) -> np.ndarray:
        X, B = self._at(u)
        m = self.measurer._read(X, B)                   # unchecked: X, B are this scan's own
        return np.array([m[k] for k in self.names])

    def measure(self, vertices, closing_vertices=None, *, exact=False) -> dict:
        """The scan's measurements at these vertex positions (the set-up's reading; ``exact``
        sets up afresh, as :func:`~scapekit.reshape.measure` does)."""
        return self.measurer.measure(vertices, closing_vertices, exact=exact)

    def measure_file(self, path, betas, *, shift=None) -> dict:
        """The measurements of a written avatar, read back: the GLB's vertices measured by the
        definitions from scratch (floor, crown, sections found afresh; landmarks and parts by
        vertex, the file keeping the scan's vertex order), the holes closed by the model at
        ``betas`` — independent of the solver's reading.

        Parameters
        ----------
        path : path
            A GLB written by :func:`scapekit.export.write_avatar` for this scan.
        betas : (n_components,) float array
            The variant's β* (``Reshape.betas``, or the manifest's).
        shift : (3,) float array, optional
            What the writer subtracted (``AvatarParts.shift``; default the scan's loader
            translation).
        """
        import trimesh

        mesh = trimesh.load(path, force="mesh", process=False)
        V = np.asarray(mesh.vertices, dtype=np.float64)
        if len(V) != len(self.vertices0):
            raise BadInputError(f"{path} holds {len(V)} vertices, the scan {len(self.vertices0)}; it is not "
                                "one of this scan's avatars")
        if shift is None:
            shift = np.asarray(self.scan.frame.translation, dtype=np.float64)
        return self.measurer.measure(V + shift, self.body(np.asarray(betas, dtype=np.float64))[0], exact=True)

    # ---------------------------------------------------------------- requests
    def _values(self, values, what):
        """{canonical name: (value, is_percent)} of a change or target request."""
        out = {}
        for key, v in (values or {}).items():
            name = resolve_name(key, self.attributes)
            if name in out:
                raise BadInputError(f"{key}: {name} is given twice")
            percent = False
            if isinstance(v, str):
                m = _PERCENT.fullmatch(v)
                if m is None:
                    try:
                        v = float(v)
                    except ValueError:
                        raise BadInputError(f"{what} {key}={v!r} is not a number (or a percentage, e.g. +10%)") from None
                else:
                    if what == "target":
                        raise BadInputError(f"target {key}={v}: a target is an absolute value in "
                                            f"{unit_of(name)}; give a percentage as a change (--set {key}={v})")
                    v, percent = float(m.group(1)), True
            v = float(v)
            if not np.isfinite(v):
                raise BadInputError(f"{what} {key}={v} is not a finite number of {unit_of(name)}")
            if name not in self.names:
                raise BadInputError(f"{name} cannot be measured on this scan ({'; '.join(self.notes)}); "
                                    "close its holes or fit it so the fit passes")
            out[name] = (v, percent)
        return out

    def _implausible(self) -> list:
        """Notes for the scan's own measurements that lie far (:data:`IMPLAUSIBLE_MARGIN` of the
        span) outside what the database spans: misplaced landmarks, or not a body of human size."""
        far = []
        for name, value in zip(self.names, self.before):
            low, high = self._span(name)
            margin = IMPLAUSIBLE_MARGIN * (high - low)
            if not low - margin <= value <= high + margin:
                u = unit_of(name)
                far.append(f"{name} {value:.1f} {u} (the database {low:.1f}–{high:.1f})")
        if not far:
            return []
        return [f"{', '.join(far)}: far outside what the database spans — the scan's landmarks may be misplaced "
                "(a poor fit), or it is not of human size (give --height or --units); its reshapes are unreliable"]

    def _span(self, name):
        low, high = self.regression.span(name, self.attributes)
        if unit_of(name) in ("kg", "kg/m²"):
            low, high = low * self._scale, high * self._scale
        return low, high

    def _check_range(self, name, value):
        low, high = self._span(name)
        span = high - low
        lo, hi = low - RANGE_MARGIN * span, high + RANGE_MARGIN * span
        if not lo <= value <= hi:
            u = unit_of(name)
            raise BadInputError(
                f"{name} {value:.1f} {u} is outside what the database spans ({low:.1f}–{high:.1f} {u}; "
                f"{lo:.1f}–{hi:.1f} {u} allowed, ±{100 * RANGE_MARGIN:.0f} % of that span); ask for a smaller change")

    def goals(self, deltas=None, targets=None, *, correlated=False):
        """What a request asks, on this scan: (goals, named, held).

        ``goals`` maps every constrained measurement to its value (the named ones' goals, the
        held ones' values now); changes are added to the scan's own measurements (a percentage
        of them), and each goal — and the BMI a stature or mass goal makes — is checked
        against what the database spans (±:data:`RANGE_MARGIN` of its range). A BMI goal is
        met as the mass it means at the goal stature.
        """
        d = self._values(deltas, "change")
        t = self._values(targets, "target")
        both = sorted(set(d) & set(t))
        if both:
            raise BadInputError(f"{', '.join(both)}: give either a change or a target, not both")
        before = dict(zip(self.names, map(float, self.before)))
        goal = {}
        for name, (v, percent) in d.items():
            goal[name] = before[name] * (1.0 + v / 100.0) if percent else before[name] + v
        for name, (v, _) in t.items():
            goal[name] = v
        if "mass" in goal and "bmi" in goal:
            raise BadInputError("give mass or bmi, not both (bmi is mass / stature²)")
        for name, v in goal.items():
            self._check_range(name, v)
        named = tuple(goal)
        if self.attributes == "iso":
            stature = goal.get("stature", before["stature"])
            if "bmi" in goal:                            # met as the mass it means (kept, reported)
                goal["mass"] = goal["bmi"] * (stature / 100.0) ** 2
            if "mass" in goal and "bmi" not in named:
                self._check_range("bmi", goal["mass"] / (stature / 100.0) ** 2)
        if correlated and goal:
            change = {k: v - before[k] for k, v in goal.items() if k in self.controls}
            follow = self.regression.conditional_change(change, self.controls, self.attributes)
            for k in self.controls:
                goal.setdefault(k, before[k] + follow[k])
            return goal, named, ()
        held = self._held(goal)
        goal.update({k: before[k] for k in held})
        return goal, named, held

    def _held(self, named) -> tuple:
        """What a request naming ``named`` (bmi already as mass) holds: see the module docstring."""
        return tuple(k for k in self.controls if k not in named and (
            self.attributes == "paper" or k in LENGTHS or (k in GIRTHS and "mass" not in named)))

    def requested_change(self, deltas=None, targets=None, *, correlated=False) -> dict:
        """Δ per constrained measurement (goal − now) for a request; raises when it leaves what
        the database spans (see :meth:`goals`)."""
        goal, _, _ = self.goals(deltas, targets, correlated=correlated)
        before = dict(zip(self.names, map(float, self.before)))
        return {k: v - before[k] for k, v in goal.items()}

    # ---------------------------------------------------------------- fast path
    def _slider_columns(self) -> np.ndarray:
        """Direction coefficients per unit of each control, the others held as a request
        naming it alone holds them (to first order): (n_controls, n_dir)."""
        J = self.calibration
        out = np.zeros((len(self.controls), len(self.controls)))
        for i, c in enumerate(self.controls):
            held = self._held((c,))
            cons = [k for k in self.controls if k == c or k in held]
            rows = [self.names.index(k) for k in cons]
            dirs = [self.controls.index(k) for k in cons]
            rhs = np.zeros(len(cons))
            rhs[cons.index(c)] = 1.0
            out[i, dirs] = np.linalg.solve(J[np.ix_(rows, dirs)], rhs)
        return out

    def preview(self, delta) -> tuple[np.ndarray, np.ndarray | None]:
        """The reshaped scan for measurement changes, by the linear map (the slider path).

        Parameters
        ----------
        delta : dict of str -> float, or (n_controls,) float array
            Changes in real units per :attr:`controls` (``{"waist_girth": 3}``; ``bmi`` is taken
            as the mass it means at the scan's stature); each moves its measurement with the
            others held as a request naming it alone holds them, to first order.

        Returns
        -------
        vertices : (n_scan_verts, 3) float array
            Exactly ``transfer.apply(body(β' + A u))`` for the directions' coefficients u (the
            solve is linear), as a few scan-sized multiply-adds.
        joints : (n_joints, 3) float array or None
        """
        if isinstance(delta, dict):
            vec = np.zeros(len(self.controls))
            for k, v in delta.items():
                name = resolve_name(k, self.attributes)
                if name == "bmi":
                    name, v = "mass", float(v) * (self.before[self.names.index("stature")] / 100.0) ** 2
                if name not in self.controls:
                    raise BadInputError(f"{name} cannot be changed on this scan; valid: {', '.join(self.controls)}")
                vec[self.controls.index(name)] += float(v)
            delta = vec
        u = np.asarray(delta, dtype=np.float64) @ self._sliders
        return self._preview_u(u)

    def _preview_u(self, u):
        X = (self._flat0 + u @ self._flat_basis).reshape(-1, 3)
        joints = None
        if self._joint_basis is not None:
            joints = self.rig.joints + (u @ self._joint_basis).reshape(-1, 3)
        return X, joints

    # ---------------------------------------------------------------- exact path
    def _solve(self, u, got, J, rows, dirs, aim, scale, history, max_iterations):
        """Broyden's quasi-Newton solve of the fast reading for ``aim`` from ``u`` (where it
        reads ``got``), backtracking when the residual grows: (u, got, J) at the end (J updated
        along every step taken)."""
        for _ in range(max_iterations):
            r = aim - got
            history.append(float(np.max(np.abs(r) / scale)))
            if history[-1] <= 1.0:
                break
            step = np.linalg.solve(J, r)
            for _ in range(6):                           # backtrack when the residual grows
                trial = u.copy()
                trial[dirs] += step
                trial_got = self._read(trial)[rows]
                if np.linalg.norm((aim - trial_got) / scale) < np.linalg.norm(r / scale):
                    break
                step = step / 2
            else:
                break
            dy = trial_got - got
            J = J + np.outer(dy - J @ step, step) / (step @ step)
            u, got = trial, trial_got
        return u, got, J

    def reshape(self, deltas=None, targets=None, *, correlated=False, max_iterations=12) -> Reshape:
        """β* so that the reshaped scan measures what was asked, by the full solve.

        Parameters
        ----------
        deltas : dict of str -> float or str, optional
            Changes in real units (``{"stature": +10}``, ``{"mass": -5}``) or percentages of the
            scan's own value (``{"bmi": "+10%"}``).
        targets : dict of str -> float, optional
            Absolute values (``{"stature": 180, "bmi": 22}``).
        correlated : bool
            Unnamed measurements follow the database's correlations instead of being held.

        Returns
        -------
        Reshape
        """
        tic = time.perf_counter()
        goal, named, held = self.goals(deltas, targets, correlated=correlated)
        cons = [k for k in goal if k in self.controls]
        rows = [self.names.index(k) for k in cons]
        dirs = [self.controls.index(k) for k in cons]
        target = np.array([goal[k] for k in cons])
        scale = np.array([TOLERANCE[unit_of(k)] for k in cons])
        history, rounds = [], []
        u = np.zeros(len(self.controls))
        measured = None
        if cons:
            J = self.calibration[np.ix_(rows, dirs)].copy()
            aim, got = target.copy(), self.before[rows]      # the set-up's reading is the fast one at u = 0
            for _ in range(1 + EXACT_ROUNDS):
                u, got, J = self._solve(u, got, J, rows, dirs, aim, scale, history, max_iterations)
                # The fast reading re-reads the set-up's floor, crown and bands; the file is read
                # from scratch. Where the two differ, aim the fast reading off by the difference
                # (a defect correction) until the reading from scratch meets the goal.
                X, B = self._at(u)
                measured = self.measurer.measure(X, B, exact=True)
                exact = np.array([measured[k] for k in cons])
                rounds.append(float(np.max(np.abs(exact - target) / scale)))
                if rounds[-1] <= EXACT_SLACK:
                    break
                aim = aim - (exact - target)
        betas = self.fit.betas + self.directions @ u
        X = self.transfer.apply(self.body(betas)[0])     # the full solve of the chosen β
        if measured is None:                             # nothing constrained: u = 0
            measured = self.measurer.measure(*self._at(u), exact=True)
        joints = self.rig.joints_for(X) if self.rig is not None else None
        achieved = {k: float(measured[k]) for k in self.names}
        report = {"iterations": len(history), "residual": history, "exact_rounds": rounds,
                  "seconds": time.perf_counter() - tic,
                  "correlated": bool(correlated), "direction_coefficients": u.tolist(),
                  "notes": list(dict.fromkeys([*self.notes, *measured.notes]))}
        misses = [f"{k} by {achieved[k] - goal[k]:+.2f} {unit_of(k)}" for k in cons
                  if abs(achieved[k] - goal[k]) > 25 * TOLERANCE[unit_of(k)]]
        if misses:
            report["warning"] = (f"the reshaped scan misses {', '.join(misses)} (the scan is far from the "
                                 "database's bodies, or its landmarks are poorly placed)")
        return Reshape(betas=betas, vertices=X, joints=joints if joints is not None else np.zeros((0, 3)),
                       before=dict(zip(self.names, map(float, self.before))),
                       requested={k: float(v) for k, v in goal.items()}, achieved=achieved,
                       named=named, held=held, attributes=self.attributes, report=report)


def reshape_scan(scan, fit, model, rig=None, *, deltas=None, targets=None, regression=None,
                 correlated=False, throw=True, attributes="iso", density=DEFAULT_DENSITY) -> Reshape:
    """One-shot: set up a :class:`Reshaper` for the scan and solve one request (``throw`` as there)."""
    from .regression import load_or_build_regression

    regression = regression or load_or_build_regression(model)
    return Reshaper(scan, fit, model, regression, rig, throw=throw, attributes=attributes,
                    density=density).reshape(deltas, targets, correlated=correlated)

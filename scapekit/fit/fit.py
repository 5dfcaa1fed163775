"""Fit the morphable model to a scan with no landmarks (§4.3): the ICP-like alternation.

:func:`fit_points` is the algorithm on arrays in the model frame; :func:`fit_scan` runs it on
a loaded :class:`~scapekit.scan.Scan` and records the scan↔model transform. Steps:

1. **Initial pose from the scan itself.** The scan arrives upright (the loader finds the up
   axis and puts the soles on y = 0). The widest horizontal direction of the upper body is
   the shoulder line, which leaves the facing direction ambiguous by 180°: the feet, which
   point forward, settle it (:func:`_facing_yaws`). The arms may hang (A-pose) or spread
   (T-pose): the span along the shoulder line settles that (:func:`_arm_hypotheses`). What
   the cues leave open (cropped feet, half-raised arms) is tried: each remaining hypothesis
   gets a few stiff rounds and the one whose pairs agree best wins. Every start is the mean
   shape at scale 1, centred on the scan by surface (:func:`_surface_centre`). This replaces
   the paper's skeleton extraction with cues measured on every benchmark scan.
2. **ICP rounds.** Nearest compatible pairs in both directions (random tenth, robust weights),
   then the pose step and the shape step of eq. 5 in alternation, until the mean pair
   distance stops improving or the round limit is hit. Each round is recorded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from .._progress import as_progress, steps
from ..geometry import vertex_normals
from .correspondences import Pairs, compatible_pairs
from .solver import (FitWeights, initial_params, pose_bones, posed_model, solve_pose, solve_shape,
                     sparse_weights)

__all__ = ["FitOptions", "fit_points"]


@dataclass(frozen=True)
class FitOptions:
    """Settings of :func:`fit_points` (defaults suit a full-body scan of 50K–250K points)."""

    max_rounds: int = 24
    min_rounds: int = 8
    hypothesis_rounds: int = 5
    tolerance_mm: float = 0.05
    #: a fit whose mean pair distance is still above this (mm) is not stopped for stalling: a
    #: fit that starts far off improves slowly, with plateaus the stall rule would take for
    #: convergence (seen on a noisy T-pose scan, 15 -> 8 mm over 24 rounds, before the start
    #: was centred by surface rather than by vertex mean).
    converged_mm: float = 6.0
    fraction: float = 0.1
    n_model_pairs: int = 1024
    n_scan_pairs: int = 2048
    max_angle: float = 60.0
    pose_steps: int = 2
    shape_damping: float = 20.0
    seed: int = 0
    weights: FitWeights = field(default_factory=FitWeights)
    hypotheses: tuple[str, ...] = ("rest", "t-pose")


def _pairs_arrays(pairs: Pairs, dtype):
    return (jnp.asarray(pairs.model_index), jnp.asarray(pairs.target, dtype),
            jnp.asarray(pairs.normal, dtype), jnp.asarray(pairs.weight, dtype))


def _shoulder_yaws(points):
    """Yaw angles that put the model's left–right (X) axis along the scan's shoulder line."""
    y = points[:, 1]
    top = y.max()
    band = points[(y > 0.6 * top) & (y < 0.85 * top)]
    if len(band) < 10:
        band = points
    xz = band[:, [0, 2]] - band[:, [0, 2]].mean(axis=0)
    _, vecs = np.linalg.eigh(xz.T @ xz)
    major = vecs[:, -1]                      # (x, z) of the widest direction
    phi = np.arctan2(-major[1], major[0])    # rotation about +Y taking X onto it
    return [phi, phi + np.pi]


def _facing_yaws(points, min_offset=0.015):
    """The shoulder-line yaws, the likelier facing first; only that one when the feet are clear.

    Feet point forward: the slab of the scan under 4% of its height (the feet) has its
    centroid in front of the slab at 8–20% (the shins) — by 20–100 mm on every benchmark
    scan, always on the correct side. When the offset is smaller than ``min_offset`` (feet
    cropped away, a scan from the knees up) both facings are kept as hypotheses.
    """
    yaws = _shoulder_yaws(points)
    y = points[:, 1]
    height = np.ptp(y)
    feet = points[y < y.min() + 0.04 * height]
    shins = points[(y > y.min() + 0.08 * height) & (y < y.min() + 0.2 * height)]
    if len(feet) < 20 or len(shins) < 20:
        return yaws
    front = np.array([np.sin(yaws[0]), 0.0, np.cos(yaws[0])])  # model +Z turned by the yaw
    offset = float((feet @ front).mean() - (shins @ front).mean())
    ordered = yaws if offset >= 0 else yaws[::-1]
    return ordered[:1] if abs(offset) >= min_offset else ordered


def _arm_hypotheses(points, yaw, hypotheses):
    """Arms spread (T-pose) or down, judged from the span along the shoulder line.

    Arm span is about a person's height; hanging arms (the template's A-pose) span ~0.6 of
    it. Clear cases get one hypothesis, ambiguous ones (0.7–0.85) both.
    """
    axis = np.array([np.cos(yaw), 0.0, -np.sin(yaw)])
    span = np.ptp(points @ axis) / max(np.ptp(points[:, 1]), 1e-9)
    if span > 0.85 and "t-pose" in hypotheses:
        return ("t-pose",)
    if span < 0.7:
        return ("rest",)
    return hypotheses


def _surface_centre(points, cell=0.02):
    """Centre of the surface a point set samples, independent of its sampling density.

    The mean of the occupied cells of a 2 cm grid: a scan's vertices are spread by area, the
    template's crowd on the head and hands (a third of them are the head's), so plain vertex
    means differ by ~15 cm vertically on the same body.
    """
    cells = np.unique(np.floor(np.asarray(points) / cell).astype(np.int64), axis=0)
    return (cells.mean(axis=0) + 0.5) * cell


class _Fitter:
    def __init__(self, model, points, normals, options: FitOptions, pose_init, tree=None):
        self.options = options
        self.jm = model.to_jax()
        self.faces = np.asarray(model.faces)
        self.dtype = self.jm.mean_vertices.dtype
        names = list(model.bone_names)
        bones = pose_bones(names)  # (this skeleton's bone, its game_engine name)
        self.pose_bones = [b for b, _ in bones]
        self.pose_index = jnp.asarray([names.index(b) for b in self.pose_bones])
        self.points = np.asarray(points, dtype=np.float64)
        self.normals = None if normals is None else np.asarray(normals, dtype=np.float64)
        self.tree = cKDTree(self.points) if tree is None else tree
        self.centre = _surface_centre(self.points)
        self.rng = np.random.default_rng(options.seed)
        self.pose_init = pose_init
        self.height = float(np.ptp(model.body()[:, 1]))
        w = options.weights
        extremity = ("hand", "foot", "ball", "neck", "head")
        sigma = []
        for _, b in bones:
            if b.startswith(("calf", "lowerarm")):
                sigma.append([w.pose, w.hinge, w.hinge])   # hinges bend about local X
            elif b.startswith(extremity):
                sigma.append([w.extremity] * 3)
            else:
                sigma.append([w.pose] * 3)
        self.pose_sigma = np.asarray(sigma)
        index, value = sparse_weights(model.weights)
        self.w_sparse = (jnp.asarray(index), jnp.asarray(value, self.dtype))

    def posed(self, params):
        v, j = posed_model(self.jm, self.pose_index, params)
        return np.asarray(v, dtype=np.float64), np.asarray(j, dtype=np.float64)

    def pairs(self, params, fraction=None):
        v, _ = self.posed(params)
        return compatible_pairs(
            v, vertex_normals(v, self.faces), self.points, self.normals, self.rng,
            scan_tree=self.tree, n_model=self.options.n_model_pairs,
            n_scan=self.options.n_scan_pairs, fraction=fraction or self.options.fraction,
            max_angle=self.options.max_angle,
        )

    def start(self, yaw, arms):
        # Height is mostly β's job (the first component is overall size); the global scale
        # starts at 1 and only absorbs what the database cannot.
        scale = 1.0
        centre = self.centre
        params = initial_params(self.jm, len(self.pose_bones), yaw=yaw, scale=scale,
                                dtype=self.dtype)
        if arms != "rest":
            params["pose"] = jnp.asarray(self.pose_init[arms], self.dtype)
        v, _ = self.posed(params)
        params["translation"] = jnp.asarray(centre - _surface_centre(v), self.dtype)
        return params

    def pose_round(self, params, stiffness=1.0):
        """One ICP round's pose step; ``stiffness`` < 1 tightens the pose prior (coarse start)."""
        pairs = self.pairs(params)
        sigma = jnp.asarray(self.pose_sigma * stiffness, self.dtype)
        params, _ = solve_pose(self.jm, self.pose_index, params, _pairs_arrays(pairs, self.dtype),
                               self.w_sparse, self.options.weights, self.options.pose_steps, sigma)
        return params, pairs

    def shape_round(self, params, pairs, prior_gain=1.0, damping=0.0):
        return solve_shape(self.jm, self.pose_index, params, _pairs_arrays(pairs, self.dtype),
                           self.w_sparse, self.options.weights,
                           jnp.asarray(prior_gain, self.dtype), jnp.asarray(damping, self.dtype))


def _score(pairs: Pairs):
    """Mean robust pair distance (mm) and the share of compatible pairs."""
    ok = pairs.weight > 0
    if not ok.any():
        return np.inf, 0.0
    return 1000 * float(np.average(pairs.distance[ok], weights=pairs.weight[ok])), ok.mean()


def fit_points(model, points, normals=None, *, options: FitOptions | None = None,
               pose_init: dict | None = None, progress=None, tree=None):
    """Fit M(θ, β) to scan points in the model frame (Y up, soles near y = 0).

    Parameters
    ----------
    model : ShapeModel
    points : (n_scan_verts, 3) float array
    normals : (n_scan_verts, 3) float array or None
    options : FitOptions
    pose_init : dict of str -> (n_pose_bones, 3) array
        Arm-pose hypotheses besides ``"rest"`` (e.g. ``"t-pose"``).
    tree : scipy.spatial.cKDTree, optional
        A k-d tree of ``points``, if the caller has one (built here otherwise).

    Returns
    -------
    params : dict
        Final global rotation, translation, log scale, pose (posable bones) and β.
    history : list of dict
        One entry per round and hypothesis trial.
    info : dict
        Chosen hypothesis, pose bone names, timings.
    """
    from .._jax import enable_compilation_cache

    enable_compilation_cache()
    options = options or FitOptions()
    fitter = _Fitter(model, points, normals, options, pose_init or {}, tree)
    history = []
    tic = time.perf_counter()

    # 1. hypotheses: facing (2) x arms
    trials = []
    yaws = _facing_yaws(fitter.points)
    arms_options = _arm_hypotheses(fitter.points, yaws[0], options.hypotheses)
    arms_options = [a for a in arms_options if a == "rest" or a in fitter.pose_init]
    with steps(progress, total=len(yaws) * len(arms_options) + options.max_rounds,
               desc="fitting", unit="step") as step:
        return _fit_rounds(fitter, options, yaws, arms_options, trials, history, tic, step)


def _fit_rounds(fitter, options, yaws, arms_options, trials, history, tic, step):
    """The hypothesis trials and the pose/shape rounds of :func:`fit_points`; ``step`` is
    called once per trial and per round."""
    for yaw in yaws:
        for arms in arms_options:
            params = fitter.start(yaw, arms)
            for r in range(options.hypothesis_rounds):
                params, pairs = fitter.pose_round(params, stiffness=0.3)
                # β explains height and build, held close to the mean while pairs are rough
                params = fitter.shape_round(params, pairs, prior_gain=100.0)
            score, share = _score(fitter.pairs(params))
            history.append({"stage": "hypothesis", "yaw_deg": float(np.degrees(yaw)), "arms": arms,
                            "mean_pair_mm": score, "compatible": share})
            trials.append((score / max(share, 1e-3), params, yaw, arms))
            step(f"hypothesis yaw {np.degrees(yaw):6.1f}°, arms {arms:7s}: "
                 f"{score:.1f} mm mean pair distance, {100 * share:.0f}% compatible")
    trials.sort(key=lambda t: t[0])
    _, params, yaw, arms = trials[0]
    hypothesis_s = time.perf_counter() - tic

    # 2. alternate pose and shape
    previous = np.inf
    stalled = 0
    for round_ in range(options.max_rounds):
        # coarse to fine: a stiff skeleton first, so the body turns and scales as a whole
        params, pairs = fitter.pose_round(params, stiffness=min(1.0, 0.4 + 0.15 * round_))
        gain = max(1.0, 100.0 * 0.5 ** round_)   # the β prior relaxes as the pairs settle
        params = fitter.shape_round(params, pairs, prior_gain=gain, damping=options.shape_damping)
        score, share = _score(pairs)
        history.append({"stage": "fit", "round": round_, "mean_pair_mm": score, "compatible": share})
        step(f"round {round_ + 1:2d}: {score:.2f} mm mean pair distance, "
             f"{100 * share:.0f}% pairs compatible")
        stalled = stalled + 1 if previous - score < options.tolerance_mm else 0
        previous = min(previous, score)
        if round_ + 1 >= options.min_rounds and stalled >= 2 and score < options.converged_mm:
            break
    info = {"yaw_deg": float(np.degrees(yaw)), "arms": arms, "pose_bones": fitter.pose_bones,
            "hypothesis_s": hypothesis_s, "fit_s": time.perf_counter() - tic - hypothesis_s,
            "rounds": round_ + 1}
    return params, history, info


def fit_scan(scan, model=None, *, options: FitOptions | None = None, progress=None):
    """Fit the morphable model to a loaded scan (no landmarks) and assess the result.

    Parameters
    ----------
    scan : scapekit.scan.Scan
        From :func:`scapekit.scan.load_scan` (model frame: metres, Y up, soles at y = 0).
    model : ShapeModel, optional
        Default: :func:`scapekit.model.load_or_build_model`.

    Returns
    -------
    Fit
    """
    from ..assets import load_template
    from ..errors import BadInputError
    from ..model import load_or_build_model
    from .solver import posed_model
    from .stage import Fit, assess, surface_distances

    progress = as_progress(progress)
    model = model or load_or_build_model(progress=progress)
    points = np.asarray(scan.vertices, dtype=np.float64)
    if len(points) < 500:
        raise BadInputError(f"{scan.path}: {len(points)} points are too few to fit a body (need 500+)")
    normals = None if scan.is_point_cloud else np.asarray(scan.normals, dtype=np.float64)
    names = list(model.bone_names)
    pose_init = {}
    full = model.info.get("t_pose")
    if full is None:  # a model built before the T-pose was kept in it
        template = load_template()
        if model.skeleton in [p["skeleton"] for p in template.poses.values()]:
            full = template.pose_axis_angles("t-pose", model.skeleton)
    if full is not None:
        pose_init["t-pose"] = np.asarray(full)[[names.index(b) for b, _ in pose_bones(names)]]
    tic = time.perf_counter()
    tree = cKDTree(points)
    params, history, info = fit_points(model, points, normals, options=options,
                                       pose_init=pose_init, progress=progress, tree=tree)
    jm = model.to_jax()
    pose_index = jnp.asarray([names.index(b) for b in info["pose_bones"]])
    vertices, joints = posed_model(jm, pose_index, params)
    vertices = np.asarray(vertices, dtype=np.float64)
    joints = np.asarray(joints, dtype=np.float64)

    residuals = surface_distances(points, vertices, model.faces)
    body_to_scan = tree.query(vertices)[0]
    stats = {
        "mean_mm": 1000 * float(residuals.mean()),
        "rms_mm": 1000 * float(np.sqrt(np.mean(residuals**2))),
        "p95_mm": 1000 * float(np.percentile(residuals, 95)),
        "max_mm": 1000 * float(residuals.max()),
        "scan_coverage": float(np.mean(residuals < 0.03)),
        "body_coverage": float(np.mean(body_to_scan < 0.03)),
    }
    full_pose = np.zeros((model.n_joints, 3))
    full_pose[np.asarray(pose_index)] = np.asarray(params["pose"])
    from scipy.spatial.transform import Rotation

    scale = float(np.exp(params["log_scale"]))
    betas = np.asarray(params["betas"], dtype=np.float64)
    quality = assess(stats, betas, scale, float(np.ptp(vertices[:, 1])))
    info["total_s"] = time.perf_counter() - tic
    frame = scan.frame
    return Fit(
        pose=full_pose, betas=betas,
        # (SciPy's Rodrigues: JAX's run op by op in a fresh process costs 0.3 s)
        rotation=Rotation.from_rotvec(np.array(params["rotation"], dtype=np.float64)).as_matrix(),
        translation=np.asarray(params["translation"], dtype=np.float64), scale=scale,
        vertices=vertices, joints=joints, residuals=residuals, stats=stats, quality=quality,
        history=history,
        scan_frame={"scale": float(frame.scale), "rotation": np.asarray(frame.rotation),
                    "translation": np.asarray(frame.translation)},
        info=info,
    )

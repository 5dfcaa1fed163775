"""Fit the morphable model to a scan with no landmarks (§4.3): the ICP-like alternation.

:func:`fit_points` is the algorithm on arrays in the model frame; :func:`fit_scan` runs it on
a loaded :class:`~scapekit.scan.Scan` and records the scan↔model transform. Steps:

1. **Initial pose from the scan itself.** The scan arrives upright (the loader finds the up
   axis and puts the soles on y = 0). The widest horizontal direction of the upper body is
   the shoulder line, which leaves the facing direction ambiguous by 180°; the arms may hang
   (A-pose) or spread (T-pose). Each of the four hypotheses — two facings × two arm poses —
   is fitted for a few pose-only rounds and the one whose pairs agree best wins. This
   replaces the paper's skeleton extraction with something measured on every scan.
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

from ..geometry import vertex_normals
from .correspondences import Pairs, compatible_pairs
from .solver import (POSE_BONES, FitWeights, initial_params, posed_model, solve_pose, solve_shape,
                     sparse_weights)

__all__ = ["FitOptions", "fit_points"]


@dataclass(frozen=True)
class FitOptions:
    """Settings of :func:`fit_points` (defaults suit a full-body scan of 50K–250K points)."""

    max_rounds: int = 24
    min_rounds: int = 8
    hypothesis_rounds: int = 3
    tolerance_mm: float = 0.05
    fraction: float = 0.1
    n_model_pairs: int = 1024
    n_scan_pairs: int = 2048
    max_angle: float = 60.0
    pose_steps: int = 5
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


class _Fitter:
    def __init__(self, model, points, normals, options: FitOptions, pose_init):
        self.options = options
        self.jm = model.to_jax()
        self.faces = np.asarray(model.faces)
        self.dtype = self.jm.mean_vertices.dtype
        names = list(model.bone_names)
        self.pose_bones = [b for b in POSE_BONES if b in names]
        self.pose_index = jnp.asarray([names.index(b) for b in self.pose_bones])
        self.points = np.asarray(points, dtype=np.float64)
        self.normals = None if normals is None else np.asarray(normals, dtype=np.float64)
        self.tree = cKDTree(self.points)
        self.rng = np.random.default_rng(options.seed)
        self.pose_init = pose_init
        self.height = float(np.ptp(model.body()[:, 1]))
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
        scale = float(np.ptp(self.points[:, 1])) / self.height
        centre = self.points.mean(axis=0)
        params = initial_params(self.jm, len(self.pose_bones), yaw=yaw, scale=scale,
                                dtype=self.dtype)
        if arms != "rest":
            params["pose"] = jnp.asarray(self.pose_init[arms], self.dtype)
        v, _ = self.posed(params)
        params["translation"] = jnp.asarray(centre - v.mean(axis=0), self.dtype)
        return params

    def pose_round(self, params):
        pairs = self.pairs(params)
        params, _ = solve_pose(self.jm, self.pose_index, params, _pairs_arrays(pairs, self.dtype),
                               self.w_sparse, self.options.weights, self.options.pose_steps)
        return params, pairs

    def shape_round(self, params, pairs):
        return solve_shape(self.jm, self.pose_index, params, _pairs_arrays(pairs, self.dtype),
                           self.w_sparse, self.options.weights)


def _score(pairs: Pairs):
    """Mean robust pair distance (mm) and the share of compatible pairs."""
    ok = pairs.weight > 0
    if not ok.any():
        return np.inf, 0.0
    return 1000 * float(np.average(pairs.distance[ok], weights=pairs.weight[ok])), ok.mean()


def fit_points(model, points, normals=None, *, options: FitOptions | None = None,
               pose_init: dict | None = None, progress=None):
    """Fit M(θ, β) to scan points in the model frame (Y up, soles near y = 0).

    Parameters
    ----------
    model : ShapeModel
    points : (n_scan_verts, 3) float array
    normals : (n_scan_verts, 3) float array or None
    options : FitOptions
    pose_init : dict of str -> (n_pose_bones, 3) array
        Arm-pose hypotheses besides ``"rest"`` (e.g. ``"t-pose"``).

    Returns
    -------
    params : dict
        Final global rotation, translation, log scale, pose (posable bones) and β.
    history : list of dict
        One entry per round and hypothesis trial.
    info : dict
        Chosen hypothesis, pose bone names, timings.
    """
    options = options or FitOptions()
    fitter = _Fitter(model, points, normals, options, pose_init or {})
    history = []
    tic = time.perf_counter()

    # 1. hypotheses: facing (2) x arms
    trials = []
    for yaw in _shoulder_yaws(fitter.points):
        for arms in options.hypotheses:
            if arms != "rest" and arms not in fitter.pose_init:
                continue
            params = fitter.start(yaw, arms)
            for r in range(options.hypothesis_rounds):
                params, pairs = fitter.pose_round(params)
            score, share = _score(fitter.pairs(params))
            history.append({"stage": "hypothesis", "yaw_deg": float(np.degrees(yaw)), "arms": arms,
                            "mean_pair_mm": score, "compatible": share})
            trials.append((score / max(share, 1e-3), params, yaw, arms))
            if progress:
                progress(f"hypothesis yaw {np.degrees(yaw):6.1f}°, arms {arms:7s}: "
                         f"{score:.1f} mm mean pair distance, {100 * share:.0f}% compatible")
    trials.sort(key=lambda t: t[0])
    _, params, yaw, arms = trials[0]
    hypothesis_s = time.perf_counter() - tic

    # 2. alternate pose and shape
    previous = np.inf
    stalled = 0
    for round_ in range(options.max_rounds):
        params, pairs = fitter.pose_round(params)
        params = fitter.shape_round(params, pairs)
        score, share = _score(pairs)
        history.append({"stage": "fit", "round": round_, "mean_pair_mm": score, "compatible": share})
        if progress:
            progress(f"round {round_ + 1:2d}: {score:.2f} mm mean pair distance, "
                     f"{100 * share:.0f}% pairs compatible")
        stalled = stalled + 1 if previous - score < options.tolerance_mm else 0
        previous = min(previous, score)
        if round_ + 1 >= options.min_rounds and stalled >= 2:
            break
    info = {"yaw_deg": float(np.degrees(yaw)), "arms": arms, "pose_bones": fitter.pose_bones,
            "hypothesis_s": hypothesis_s, "fit_s": time.perf_counter() - tic - hypothesis_s,
            "rounds": round_ + 1}
    return params, history, info

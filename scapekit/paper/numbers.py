"""The numbers each of the paper's Figs. 3–9 is graded by, computed without drawing.

Every function returns a :class:`Measured`: ``numbers``, the JSON-ready values
``figures.json`` holds for the figure (with a one-line ``summary``), and ``arrays``, what the
picture shows (posed bodies, weight fields, walk frames), for :mod:`scapekit.paper.draw`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .stages import LEG_CHANGES, TEST_POSES

__all__ = ["Measured", "fig3_numbers", "fig4_numbers", "reshape_variants", "reshape_numbers",
           "weight_errors", "fig6_numbers", "fig8_numbers", "fig9_numbers", "walker"]


@dataclass(frozen=True)
class Measured:
    """One figure's numbers (JSON-ready, ``numbers["summary"]`` a line) and the arrays it draws."""

    numbers: dict
    arrays: dict = field(default_factory=dict, repr=False)


def _row(values, fmt):
    return " / ".join(format(v, fmt) for v in values)


def fig3_numbers(model, *, component=0, steps=(-2.5, 0.0, 2.5)) -> Measured:
    """Fig. 3: bodies along one shape component, with the skeleton eq. 4 places in each.

    Numbers: stature, the hip joints' height as a share of stature (constant when the
    skeleton follows the body), and the shoulder joints' spacing, per step (σ). Arrays:
    ``bodies`` (n_steps, n_verts, 3) and ``joints`` (n_steps, n_joints, 3), metres.
    """
    betas = np.zeros((len(steps), model.n_components))
    betas[:, component] = steps
    bodies, joints = model.body(betas), model.joints(betas)
    names = list(model.bone_names)
    floor = bodies[:, :, 1].min(axis=1)
    stature = bodies[:, :, 1].max(axis=1) - floor
    hips = joints[:, [names.index("thigh_l"), names.index("thigh_r")], 1].mean(axis=1) - floor
    shoulders = np.linalg.norm(joints[:, names.index("upperarm_l")] - joints[:, names.index("upperarm_r")], axis=1)
    summary = (f"β{component + 1} = {_row(steps, '+.1f')} σ: stature {_row(stature, '.2f')} m, "
               f"hip joints at {_row(hips / stature, '.3f')} of stature, "
               f"shoulder joints {_row(shoulders, '.3f')} m apart")
    numbers = {"component": component + 1, "steps_sigma": list(steps), "stature_m": stature,
               "hip_joint_height_m": hips, "hip_height_over_stature": hips / stature,
               "shoulder_joint_width_m": shoulders, "summary": summary}
    return Measured(numbers, {"bodies": bodies, "joints": joints})


def fig4_numbers(stages) -> Measured:
    """Fig. 4: the fit's mean scan-to-model distance; the eq. 6 joints' mean and largest error
    against the true skeleton, and the error of M''s joints copied over unchanged (mm)."""
    s, rig = stages, stages.rigs["harmonic"]
    names, graded = s.bone_names, s.graded
    eq6 = 1000 * np.linalg.norm(rig.joints - s.true_joints, axis=1)[graded]
    copied = 1000 * np.linalg.norm(s.fit.joints - s.true_joints, axis=1)[graded]
    numbers = {"fit_mean_mm": s.fit.stats["mean_mm"], "fit_passed": bool(s.fit.passed),
               "n_joints_graded": len(graded), "eq6_mean_mm": eq6.mean(), "eq6_max_mm": eq6.max(),
               "eq6_worst_joint": names[graded[eq6.argmax()]], "copied_mean_mm": copied.mean()}
    numbers["summary"] = (f"fit {numbers['fit_mean_mm']:.2f} mm mean ({'passed' if s.fit.passed else 'FAILED'}); "
                          f"eq. 6 joints {eq6.mean():.1f} mm mean error, max {eq6.max():.1f} mm "
                          f"({numbers['eq6_worst_joint']}), over {len(graded)} joints; "
                          f"M' joints copied: {copied.mean():.1f} mm")
    return Measured(numbers)


def reshape_variants(reshaper, changes) -> list:
    """``(label, deltas, correlated, Reshape or the refusal's message)`` per change."""
    from ..errors import ScapekitError

    out = []
    for label, deltas, correlated in changes:
        try:
            result = reshaper.reshape(deltas, correlated=correlated)
        except ScapekitError as exc:  # a request the database does not span is refused
            result = str(exc)
        out.append((label, deltas, correlated, result))
    return out


def _variant_numbers(label, deltas, correlated, result) -> dict:
    if isinstance(result, str):
        return {"label": label, "change_cm": deltas, "correlated": correlated, "refused": result}
    held = [k for k in result.requested if k not in deltas]
    numbers = {"label": label, "change_cm": deltas, "correlated": correlated,
               "before_cm": result.before, "requested_cm": result.requested, "achieved_cm": result.achieved,
               "max_error_named_cm": max(abs(result.achieved[k] - result.requested[k]) for k in deltas)}
    if held and not correlated:  # held attributes should not move
        numbers["max_change_held_cm"] = max(abs(result.achieved[k] - result.before[k]) for k in held)
    return numbers


def reshape_numbers(variants) -> Measured:
    """Figs. 5 and 7: per variant (from :func:`reshape_variants`) before / asked / achieved cm;
    the largest miss of a named attribute, the largest move of a held one, and the refusals.
    Arrays: ``variants``, the solved ones (label, deltas, correlated, Reshape)."""
    numbers = {"variants": [_variant_numbers(*v) for v in variants]}
    ok = [v for v in numbers["variants"] if "refused" not in v]
    worst = max((v["max_error_named_cm"] for v in ok), default=float("nan"))
    held = [v["max_change_held_cm"] for v in ok if "max_change_held_cm" in v]
    numbers["max_error_named_cm"] = worst
    if held:
        numbers["max_change_held_cm"] = max(held)
    numbers["n_refused"] = len(variants) - len(ok)
    numbers["summary"] = (f"{len(ok)} variants: achieved within {worst:.2f} cm of the asked value"
                          + (f", held attributes moved at most {max(held):.2f} cm" if held else "")
                          + (f"; {numbers['n_refused']} refused (outside the database)"
                             if numbers["n_refused"] else ""))
    done = [v for v in variants if not isinstance(v[3], str)]
    return Measured(numbers, {"variants": done})


def weight_errors(stages) -> dict:
    """½·L1 distance of each method's weights to the truth, per vertex: mean and 99th percentile."""
    out = {}
    for method, rig in stages.rigs.items():
        err = 0.5 * np.abs(np.asarray(rig.weights, dtype=np.float64) - stages.true_weights).sum(axis=1)
        out[method] = {"mean": float(err.mean()), "p99": float(np.percentile(err, 99))}
    return out


def fig6_numbers(stages, *, bone="upperarm_l") -> Measured:
    """Fig. 6: one bone's weights, truth / harmonic / eq. 7 as printed / barycentric.

    Numbers, per method: the ½·L1 distance of all weights to the truth (mean, 99th pct), the
    bone's mean absolute weight error, the 99th percentile of its weight jump per mm along the
    scan's edges, and its Dirichlet energy ∫|∇w|² on the scan (wᵀLw, cotangent L): the
    roughness eq. 7 minimises, where the barycentric projection's kinks and steps show; the
    share of scan vertices eq. 7 pins. Arrays: ``fields`` (the bone's weight per scan vertex,
    per method and the truth), ``jumps`` (per edge, per mm), ``energy``, ``pinned``.
    """
    from ..geometry import cotangent_laplacian

    s = stages
    j = s.bone_names.index(bone)
    faces = s.scan.faces
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    lengths = 1000 * np.linalg.norm(s.scan.vertices[edges[:, 0]] - s.scan.vertices[edges[:, 1]], axis=1)
    edges, lengths = edges[lengths > 1e-3], lengths[lengths > 1e-3]
    half_l1 = weight_errors(s)
    fields = {"truth": s.true_weights[:, j]}
    methods = ("harmonic", "eq7_printed", "barycentric")
    fields.update({m: np.asarray(s.rigs[m].weights[:, j], dtype=np.float64) for m in methods})
    jumps = {m: np.abs(w[edges[:, 0]] - w[edges[:, 1]]) / lengths for m, w in fields.items()}
    L = cotangent_laplacian(s.scan.vertices, faces)
    energy = {m: float(w @ (L @ w)) for m, w in fields.items()}
    pinned = {m: s.rigs[m].report.get("n_boundary", float("nan")) / s.scan.n_scan_verts
              for m in ("harmonic", "eq7_printed")}
    numbers = {"bone": bone, "methods": {}, "truth_bone_dirichlet_energy": energy["truth"],
               "truth_bone_jump_p99_per_mm": float(np.percentile(jumps["truth"], 99))}
    for m in methods:
        numbers["methods"][m] = {"half_l1_mean": half_l1[m]["mean"], "half_l1_p99": half_l1[m]["p99"],
                                 "bone_abs_error_mean": float(np.abs(fields[m] - fields["truth"]).mean()),
                                 "bone_jump_p99_per_mm": float(np.percentile(jumps[m], 99)),
                                 "bone_dirichlet_energy": energy[m]}
        if m in pinned:
            numbers["methods"][m]["pinned_share"] = pinned[m]
    numbers["summary"] = ("½·L1 to the true weights: " + ", ".join(
        f"{m} {half_l1[m]['mean']:.4f}" for m in methods) + f"; {bone} ∫|∇w|²: " + ", ".join(
        f"{m} {energy[m]:.3f}" for m in (*methods, "truth")) + "; eq. 7 pins " + ", ".join(
        f"{m} {100 * pinned[m]:.0f}%" for m in pinned) + " of the scan's vertices")
    return Measured(numbers, {"bone_index": j, "methods": methods, "fields": fields, "jumps": jumps,
                              "energy": energy, "pinned": pinned, "half_l1": half_l1})


def fig8_numbers(stages, *, pose="everything") -> Measured:
    """Fig. 8: the scan posed with each method's weights against the same pose skinned with the
    true weights (same skeleton, so only the weights differ).

    Numbers, per method: ½·L1 of the weights, and the mean posed-vertex error (mm) in each of
    :data:`~scapekit.paper.stages.TEST_POSES`; the 99th percentile in ``pose``, the pose drawn.
    Arrays: ``truth`` (the truth-weighted pose, upright) and ``drawn`` (method -> (posed
    vertices upright, per-vertex error mm)) for ``pose``.
    """
    from ..rig import limb_pose, pose_rig

    s = stages
    base = s.rigs["harmonic"]
    numbers = {"pose_drawn": pose, "half_l1_mean": {m: v["mean"] for m, v in weight_errors(s).items()},
               "posed_mean_mm": {m: {} for m in s.rigs}, "posed_p99_mm": {}}
    drawn, drawn_truth = {}, None
    for name, args in TEST_POSES.items():
        theta = limb_pose(base, *args)
        truth, _ = pose_rig(base, theta, s.scan.vertices, weights=s.true_weights)
        for m, rig in s.rigs.items():
            posed, _ = pose_rig(rig, theta, s.scan.vertices)
            error = 1000 * np.linalg.norm(posed - truth, axis=1)
            numbers["posed_mean_mm"][m][name] = float(error.mean())
            if name == pose:
                numbers["posed_p99_mm"][m] = float(np.percentile(error, 99))
                drawn[m] = (s.upright(posed), error)
        if name == pose:
            drawn_truth = s.upright(truth)
    numbers["summary"] = "; ".join(
        f"{m}: ½·L1 {numbers['half_l1_mean'][m]:.4f}, posed {numbers['posed_mean_mm'][m][pose]:.2f} mm mean "
        f"({numbers['posed_p99_mm'][m]:.1f} mm 99th pct)" for m in s.rigs)
    return Measured(numbers, {"truth": drawn_truth, "drawn": drawn})


def walker(stages, change, n_frames):
    """One reshaped walker: its numbers, ``n_frames`` skinned frames over one cycle, and the
    hips' first and last positions."""
    from ..export.animation import pose_clip, skin_clip, walk_cycle_for_rig

    rig = stages.rigs["harmonic"]
    r = stages.reshaper.reshape({"leg_length": change})
    clip = walk_cycle_for_rig(dataclasses.replace(rig, joints=r.joints))
    rig_args = dict(rest_frames=rig.bone_rotations, joints=r.joints, parents=rig.parents, bone_names=rig.bone_names)
    _, world = pose_clip(clip, **rig_args)
    hips = world[:, list(rig.bone_names).index("pelvis")]
    stride = float(np.linalg.norm(hips[-1, [0, 2]] - hips[0, [0, 2]]))
    period = float(clip["times"][-1] - clip["times"][0])
    keys = np.unique(np.linspace(0, len(clip["times"]) - 1, n_frames).round().astype(int))
    frames, _ = skin_clip(r.vertices, rig.weights, clip, keys=keys, **rig_args)
    leg = r.achieved["leg_length"]
    numbers = {"leg_change_cm": change, "leg_length_cm": leg, "leg_length_asked_cm": r.requested["leg_length"],
               "stride_cm": 100 * stride, "stride_over_leg": 100 * stride / leg, "cycle_s": period,
               "speed_m_s": stride / period}
    return numbers, frames, hips[[0, -1]]


def fig9_numbers(stages, *, leg_changes=LEG_CHANGES, n_frames=5) -> Measured:
    """Fig. 9: walkers of one person with shorter and longer legs; the stride follows the leg.

    Numbers, per walker: leg length (cm, measured), stride (cm the hips travel per cycle),
    their ratio, the cycle's duration and the walking speed. Arrays: ``walkers``, per walker
    (numbers, (n_frames, n_scan_verts, 3) frames, hips' first and last positions).
    """
    walkers = [walker(stages, change, n_frames) for change in leg_changes]
    rows = [w for w, _, _ in walkers]

    def column(key, fmt):
        return " / ".join(format(w[key], fmt) for w in rows)

    numbers = {"walkers": rows,
               "summary": (f"leg length {column('leg_length_cm', '.1f')} cm → stride {column('stride_cm', '.1f')} "
                           f"cm, speed {column('speed_m_s', '.2f')} m/s (stride/leg "
                           f"{column('stride_over_leg', '.3f')})")}
    return Measured(numbers, {"walkers": walkers})

"""An anatomically possible skeleton: segment-length ratios and the range the database spans.

On a straight limb the surface barely shows where the joint is: a fit can match a T-posed
arm's surface to a centimetre with the elbow 10 cm down the forearm (upper arm 39.5 cm,
forearm 17 cm). The model's joints are affine in β (``model.joint_basis``), so the lengths of
its segments are functions of β alone, and the body database says which proportions people
have. :data:`RATIOS` are the proportions kept: upper arm / forearm and thigh / shank on each
side, and left / right of each segment. :func:`database_ranges` measures them over the
database's bodies (their β, ``ShapeModel.training_betas``); the fit's shape step keeps β
inside those ranges by a hinge prior (:func:`scapekit.fit.solver.solve_shape`'s
``segments``), and :func:`skeleton_report` tells the quality check when a fitted skeleton
lies outside them anyway. Joints have a range of motion too (:data:`ROTATION_LIMITS`: feet,
neck and head, which shoes, drapery and hair hide from the pairs): the pose step holds them
inside it (:func:`solver_limits`, :func:`hold_in_range`), and the check fails a fit the scan
pulled to that limit (:func:`turned_bones`). Without the limits the fits of bench_real.py's
draped statues turned a foot 93-177° about the shin; the bare and clothed benches' fits turn
none past 17°.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RATIOS", "ROTATION_LIMITS", "AT_LIMIT", "solver_limits", "hold_in_range", "ratio_index",
           "database_ranges", "turned_bones", "skeleton_report"]

#: name -> (a, b, c, d): ratio |h_a − h_b| / |h_c − h_d| of bone heads (game_engine names;
#: ``{s}`` is the side). The elbow is ``lowerarm``'s head, the knee ``calf``'s, the wrist
#: ``hand``'s, the ankle ``foot``'s.
RATIOS = {
    "upper arm / forearm, left": ("upperarm_l", "lowerarm_l", "lowerarm_l", "hand_l"),
    "upper arm / forearm, right": ("upperarm_r", "lowerarm_r", "lowerarm_r", "hand_r"),
    "thigh / shank, left": ("thigh_l", "calf_l", "calf_l", "foot_l"),
    "thigh / shank, right": ("thigh_r", "calf_r", "calf_r", "foot_r"),
    "upper arm, left / right": ("upperarm_l", "lowerarm_l", "upperarm_r", "lowerarm_r"),
    "forearm, left / right": ("lowerarm_l", "hand_l", "lowerarm_r", "hand_r"),
    "thigh, left / right": ("thigh_l", "calf_l", "thigh_r", "calf_r"),
    "shank, left / right": ("calf_l", "foot_l", "calf_r", "foot_r"),
}
#: the most a posable bone turns from the template's rest pose in a living body (degrees: the
#: size of its rotation, about any axis), by game_engine name prefix — the range of motion of
#: the joint at its head: the ankle (plantar flexion ~50° with inversion ~35°), the neck and
#: the head (~80° of turn each at most). Only the joints the scan may hide from the pairs:
#: shoulders, elbows, hips, knees and the spine move through most angles a fit can reach
ROTATION_LIMITS = {"foot": 75.0, "neck": 80.0, "head": 80.0}
#: the fit holds those bones at their limits (:func:`hold_in_range`); one within this much
#: (degrees) of its limit is held there by the scan, pulling it further (:func:`turned_bones`)
AT_LIMIT = 1.0
#: the database's range is widened by this share of its span (plus ``MARGIN_ABS``) on each
#: side: the prior leaves room for proportions at the edge of what the database holds.
MARGIN = 0.1
MARGIN_ABS = 0.01


def ratio_index(bone_names):
    """(n_ratios, 4) int array of :data:`RATIOS`' bones in this skeleton, and their names;
    ``(None, [])`` when the skeleton lacks them (a rig other than game_engine)."""
    names = list(bone_names)
    try:
        index = np.array([[names.index(b) for b in bones] for bones in RATIOS.values()], dtype=np.int32)
    except ValueError:
        return None, []
    return index, list(RATIOS)


def _joints(model, betas):
    """Rest joints h(β) = h̄ + β·H of a stack of β, as the fit computes them (the JAX model's
    affine joints: MVC of V'(β) plus the learned correction)."""
    jm = model.to_jax()
    return np.asarray(jm.mean_joints, np.float64) + np.tensordot(np.asarray(betas, np.float64),
                                                                 np.asarray(jm.joint_basis, np.float64), axes=1)


def _ratios(joints, index):
    length = lambda a, b: np.linalg.norm(joints[..., a, :] - joints[..., b, :], axis=-1)  # noqa: E731
    return length(index[:, 0], index[:, 1]) / length(index[:, 2], index[:, 3])


def database_ranges(model):
    """Each ratio's ``(low, high)`` over the model's database bodies, widened by
    :data:`MARGIN`; ``None`` when the model has no database β or the skeleton lacks the bones.

    Computed once per model (kept on it, like its JAX form).

    Returns
    -------
    index : (n_ratios, 4) int array
    low, high : (n_ratios,) float arrays
    names : list of str
    """
    cache = model.__dict__.setdefault("_skeleton_ranges", {})
    if "ranges" not in cache:
        index, names = ratio_index(model.bone_names)
        betas = np.asarray(model.training_betas, dtype=np.float64)
        if index is None or betas.ndim != 2 or len(betas) < 10 or betas.shape[1] != model.n_components:
            cache["ranges"] = None
        else:
            ratios = _ratios(_joints(model, betas), index)
            lo, hi = ratios.min(axis=0), ratios.max(axis=0)
            pad = MARGIN * (hi - lo) + MARGIN_ABS
            cache["ranges"] = (index, lo - pad, hi + pad, names)
    return cache["ranges"]


def solver_limits(pose_bone_names):
    """Each posed bone's range of motion for the fit (:func:`hold_in_range`), radians:
    :data:`ROTATION_LIMITS` by game_engine name, and 2π (no limit) for the bones without one.

    Why in the fit, not only in the check: where the scan hides a foot (a hem on the floor,
    a shoe) its few pairs can turn it round — bench_real.py's draped statues turned a foot
    93-177° — and a fit made anyway (``--force``) then rigs a foot turned round.

    Parameters
    ----------
    pose_bone_names : sequence of str
        The game_engine names of the posed bones (:func:`~scapekit.fit.solver.pose_bones`).
    """
    return np.radians([_rotation_limit(b) or 360.0 for b in pose_bone_names])


def _rotation_limit(generic):
    """:data:`ROTATION_LIMITS`' degrees for a bone by its game_engine name; None without one."""
    return next((v for k, v in ROTATION_LIMITS.items() if generic.startswith(k)), None)


def hold_in_range(pose, limits):
    """θ with each bone turned past its limit turned back onto it, about the same axis.

    The projection of a projected Gauss–Newton method onto the box of joint limits: the pose
    step (:func:`~scapekit.fit.solver.solve_pose`) solves freely and its answer is projected.
    A bone inside its range is returned exactly as it was, so a fit that never reaches a limit
    is the fit without limits, bit for bit (a hinge residual in the solve changed the fits of
    the clothed bench by its rounding alone: the petite case stopped before its shoes were
    found, knees 27 -> 44 mm).

    Parameters
    ----------
    pose : (n_pose_bones, 3) float array
        Axis-angle θ of the posed bones.
    limits : (n_pose_bones,) float array
        :func:`solver_limits`.
    """
    import jax.numpy as jnp

    angle = jnp.linalg.norm(pose, axis=1)
    past = angle > limits
    return jnp.where(past[:, None], pose * (limits / jnp.where(past, angle, 1.0))[:, None], pose)


def turned_bones(pose, bone_names):
    """The posable bones turned as far as :data:`ROTATION_LIMITS` allow or further, in words.

    The fit holds those bones inside their limits (:func:`solver_limits`), so a fitted bone
    within :data:`AT_LIMIT` of its limit is one the scan pulled further, as a hem or a shoe
    does a foot the body under it cannot explain; beyond it, one fitted without the limits
    (``FitOptions(joint_limits=False)``).

    Parameters
    ----------
    pose : (n_joints, 3) float array
        θ: each bone's axis-angle rotation from the rest pose (``Fit.pose``).
    bone_names : sequence of str
        The model's bones (game_engine or an alias skeleton, :func:`~scapekit.fit.solver.pose_bones`).

    Returns
    -------
    list of str
        E.g. ``"foot (right) turned 166° from rest (a living one turns at most 75°)"``, or for
        a bone the fit held at its limit ``"foot (right) held at 75° from rest, as far as a
        living one turns, by a scan pulling it further"``.
    """
    from .solver import pose_bones

    names = list(bone_names)
    angle = np.degrees(np.linalg.norm(np.asarray(pose, dtype=np.float64), axis=1))
    out = []
    for bone, generic in pose_bones(names):
        limit = _rotation_limit(generic)
        a = angle[names.index(bone)]
        if limit is None or a <= limit - AT_LIMIT:
            continue
        side = {"_l": " (left)", "_r": " (right)"}.get(generic[-2:], "")
        part = generic[:-2] if side else generic.replace("_01", "")
        if a > limit + AT_LIMIT:
            out.append(f"{part}{side} turned {a:.0f}° from rest (a living one turns at most {limit:.0f}°)")
        else:
            out.append(f"{part}{side} held at {a:.0f}° from rest, as far as a living one turns, by a scan "
                       "pulling it further")
    return out


def skeleton_report(model, betas, *, pose=None, tolerance=0.03):
    """The fitted skeleton's ratios and which lie outside the database's range, and the bones
    turned further than a living body turns.

    Parameters
    ----------
    model : ShapeModel
    betas : (n_components,) float array
    pose : (n_joints, 3) float array, optional
        θ, for :func:`turned_bones`.
    tolerance : float
        Slack (ratio units) beyond the widened range before a ratio counts as implausible
        (the fit's prior is a soft hinge).

    Returns
    -------
    dict
        ``ratios`` (name -> value), ``ranges`` (name -> [low, high]), ``turned`` (the
        :func:`turned_bones` list) and ``implausible`` (the ratios outside, as "name 1.52
        (database 1.05–1.31)" strings, then ``turned``); without ``ratios`` and ``ranges``
        when the model has no ranges.
    """
    report = {}
    bad = []
    ranges = database_ranges(model)
    if ranges is not None:
        index, lo, hi, names = ranges
        ratios = _ratios(_joints(model, betas), index)
        bad = [f"{n} {r:.2f} (database {a:.2f}–{b:.2f})" for n, r, a, b in zip(names, ratios, lo, hi)
               if r < a - tolerance or r > b + tolerance]
        report.update(ratios=dict(zip(names, map(float, ratios))),
                      ranges={n: [float(a), float(b)] for n, a, b in zip(names, lo, hi)})
    if pose is not None:
        report["turned"] = turned_bones(pose, model.bone_names)
        bad += report["turned"]
    if report:
        report["implausible"] = bad
    return report

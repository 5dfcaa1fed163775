"""The CC0 walk cycle, played from its Blender f-curves and retargeted onto any rig.

The walk (MakeHuman / MPFB2 ``walkcycles/crappy_experimental_female.json``, CC0) is a set of
Blender f-curves for the ``default_no_toes`` rig *with MPFB's IK helpers*: the legs and arms
are driven by IK targets (``left_foot_ik``, ``left_knee_ik``, ``left_hand_ik``,
``left_elbow_ik``, ...), the spine, neck, head, clavicles and toes by forward-kinematic Euler
angles, and the ``root`` bone (at the hips) carries the body forward. One cycle is 40 frames
(two steps); MPFB plays it repeated, adding each cycle's forward travel to the root and to
the foot, knee and elbow targets.

This module

1. evaluates the f-curves as Blender does: cubic Bézier segments in (frame, value) between
   keyframes, the curve parameter solved for each sample frame, with the keys' stored
   handles; only the two seam keys (frames 0 and 40), whose stored handles are flat
   end-of-curve "ease" handles, get Blender's auto-clamped handles recomputed from their
   neighbours across the seam, so the repeated cycle has no stop at each loop;
2. poses the template's ``default_no_toes`` skeleton with it: FK for the Euler-driven bones
   (pose-bone rotations relative to the rest frame, ``R = R_parent · R⁰_parentᵀ R⁰ · E``),
   and an analytic two-bone IK per limb (the foot / hand target places the ankle / wrist, the
   knee / elbow target gives the bending plane, the foot / hand copies its target's rotation,
   as MPFB's "target rotates foot / hand" helpers do); a few corrections fit the walk, keyed
   on another body, to the template (:func:`_source_pose` lists them and why);
3. retargets by world-space rotation deltas: for each mapped bone (:data:`BONE_MAPS`)
   ``Δ = R_src_posed · R_src_restᵀ`` (source rest frames on the template, Blender's
   ``vec_roll_to_mat3``) gives the target bone's posed frame ``Δ · R_rest`` and its glTF
   local rotation ``R_parent_posedᵀ · R_posed``, where ``R_rest`` is the target bone's rest
   frame on the template (so any bind pose walks alike) or, on request, the rig's own bind
   frame; the hips translation is scaled by the ratio of the rig's leg length to the
   template's, so stride follows leg length, and set so the feet meet the floor.

Frames: the model frame (metres, +Y up, the template facing +Z). A rig that faces another way
(a fitted scan's bind frames carry the fit's yaw) gets the walk turned by that yaw, estimated
from its torso bones.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import BadInputError

__all__ = ["walk_cycle", "walk_cycle_for_rig", "pose_clip", "sample_walk_cycle", "BONE_MAPS"]

SOURCE_SKELETON = "default_no_toes"
SOURCE_FPS = 24.0  # Blender's default scene rate; the walk file does not record its own

# Target bone -> source (default_no_toes) bone whose world rotation delta it takes. Bones of
# the target not listed keep their rest local rotation (fingers; game_engine's floor Root).
# The target spans match the source's on the template (game_engine's pelvis *is* spine05,
# spine_01..03 are spine04..02; clavicle_l spans clavicle.L + shoulder01.L, neck_01 spans
# neck01..03, which the walk leaves straight relative to neck01).
BONE_MAPS = {
    "game_engine": {
        "pelvis": "spine05", "spine_01": "spine04", "spine_02": "spine03",
        "spine_03": "spine02", "neck_01": "neck01", "head": "head",
        **{f"{t}_{s}": f"{b}.{s.upper()}" for s in "lr" for t, b in (
            ("clavicle", "clavicle"), ("upperarm", "upperarm01"), ("lowerarm", "lowerarm01"),
            ("hand", "wrist"), ("thigh", "upperleg01"), ("calf", "lowerleg01"),
            ("foot", "foot"), ("ball", "toe1-1"))},
    },
    "mixamo": {
        "mixamorig:Hips": "spine05", "mixamorig:Spine": "spine03",
        "mixamorig:Spine1": "spine02", "mixamorig:Spine2": "spine01",
        "mixamorig:Neck": "neck01", "mixamorig:Head": "head",
        **{f"mixamorig:{side}{t}": f"{b}.{side[0]}" for side in ("Left", "Right") for t, b in (
            ("Shoulder", "clavicle"), ("Arm", "upperarm01"), ("ForeArm", "lowerarm01"),
            ("Hand", "wrist"), ("UpLeg", "upperleg01"), ("Leg", "lowerleg01"),
            ("Foot", "foot"), ("ToeBase", "toe1-1"))},
    },
}
# The bone that carries the walk's translation, and the torso bones that give a rig's facing.
HIPS = {"game_engine": "pelvis", "mixamo": "mixamorig:Hips"}
_TORSO = {"game_engine": ("pelvis", "spine_01", "spine_02", "spine_03"),
          "mixamo": ("mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1",
                     "mixamorig:Spine2")}
# Foot and toe bones per foot: the joints kept near the floor.
_FEET = {"game_engine": (("foot_l", "ball_l"), ("foot_r", "ball_r")),
         "mixamo": tuple((f"mixamorig:{s}Foot", f"mixamorig:{s}ToeBase")
                         for s in ("Left", "Right"))}
# (hip, knee, ankle) bones per leg: leg length = |knee - hip| + |ankle - knee| (heads).
_LEGS = {"game_engine": (("thigh_l", "calf_l", "foot_l"), ("thigh_r", "calf_r", "foot_r")),
         "mixamo": tuple(tuple(f"mixamorig:{s}{b}" for b in ("UpLeg", "Leg", "Foot"))
                         for s in ("Left", "Right"))}
# Source limbs solved by IK: (upper bones, lower bones, end bone, end target, the bone whose
# rest frame the end target takes, bend target, parent of the targets or None for the world).
# The arm targets do not travel with the walk (their keys loop), so they hang from the root
# bone (MPFB's "ROOT" helper parenting); the leg targets travel (MPFB's default, no parent).
_LIMBS = tuple(
    (f"upper{limb}01.{s}", f"upper{limb}02.{s}", f"lower{limb}01.{s}", f"lower{limb}02.{s}",
     end, f"{side}_{target}_ik", frame, f"{side}_{bend}_ik", parent)
    for s, side in (("L", "left"), ("R", "right"))
    for limb, end, target, frame, bend, parent in (
        ("leg", f"foot.{s}", "foot", f"foot.{s}", "knee", None),
        ("arm", f"wrist.{s}", "hand", f"lowerarm01.{s}", "elbow", "root"))
)


# --------------------------------------------------------------------------------------------
# Blender f-curves


def _auto_clamped_handles(prev, key, nxt):
    """Blender's AUTO_CLAMPED handles of ``key`` between ``prev`` and ``nxt`` ((frame, value)).

    As ``calchandleNurb_intern`` computes them for F-curves with handles a third of each
    interval long: slope the mean of the two secants, flat at a local extremum, and clamped
    so no handle overshoots its neighbour's value.
    """
    (x0, y0), (x, y), (x1, y1) = prev, key, nxt
    dxa, dxb = x - x0, x1 - x
    tvec = np.array([2.0, (y1 - y) / dxb + (y - y0) / dxa])
    left, right = np.array([x, y]) - tvec * dxa / 6.0, np.array([x, y]) + tvec * dxb / 6.0
    ydiff1, ydiff2 = y0 - y, y1 - y
    if (ydiff1 <= 0 and ydiff2 <= 0) or (ydiff1 >= 0 and ydiff2 >= 0):
        left[1] = right[1] = y
        return left, right
    left_violate = ydiff1 <= 0 and y0 > left[1] or ydiff1 > 0 and y0 < left[1]
    right_violate = ydiff1 <= 0 and y1 < right[1] or ydiff1 > 0 and y1 > right[1]
    if left_violate:
        left[1] = y0
        right[1] = y + (y - left[1]) / (left[0] - x) * (x - right[0])
    elif right_violate:
        right[1] = y1
        left[1] = y + (y - right[1]) / (x - right[0]) * (left[0] - x)
    return left, right


def _periodic_curve(keys, period):
    """One channel's keys as arrays, closed over ``[0, period]``.

    ``keys``: list of (frame, value, handle_left, handle_right, interpolation, auto) sorted
    by frame. A channel without a key at ``period`` repeats its first key there; the seam
    keys get auto-clamped handles from their neighbours across the seam (the curve repeats
    with the offset ``value(period) - value(0)``, the forward travel of location channels).
    """
    keys = [list(k) for k in keys]
    if len(keys) == 1:
        return keys
    if keys[-1][0] != period:
        f, v, hl, hr, interp, auto = keys[0]
        keys.append([f + period, v, hl + (period, 0.0), hr + (period, 0.0), interp, auto])
    offset = keys[-1][1] - keys[0][1]
    before = (keys[-2][0] - period, keys[-2][1] - offset)
    after = (keys[1][0] + period, keys[1][1] + offset)
    for k, prev, nxt in ((keys[0], before, keys[1][:2]), (keys[-1], keys[-2][:2], after)):
        if k[5]:
            k[2], k[3] = _auto_clamped_handles(prev, k[:2], nxt)
    return keys


def _evaluate_curve(keys, frames):
    """Blender's F-curve value at ``frames``: Bézier, linear or constant between keys."""
    frames = np.asarray(frames, dtype=float)
    x = np.array([k[0] for k in keys], dtype=float)
    y = np.array([k[1] for k in keys], dtype=float)
    if len(x) == 1:
        return np.full_like(frames, y[0])
    seg = np.clip(np.searchsorted(x, frames, side="right") - 1, 0, len(x) - 2)
    # Control points of every segment; BKE_fcurve_correct_bezpart keeps the handles' time
    # inside their segment (a handle on the wrong side collapses onto its key).
    p0, p3 = np.stack([x[:-1], y[:-1]], 1), np.stack([x[1:], y[1:]], 1)
    p1 = np.array([k[3] for k in keys[:-1]], dtype=float)
    p2 = np.array([k[2] for k in keys[1:]], dtype=float)
    p1 = np.where((p1[:, 0] < p0[:, 0])[:, None], p0, p1)
    p2 = np.where((p2[:, 0] > p3[:, 0])[:, None], p3, p2)
    h1, h2, span = p1[:, 0] - p0[:, 0], p3[:, 0] - p2[:, 0], p3[:, 0] - p0[:, 0]
    scale = np.where(h1 + h2 > span, span / np.maximum(h1 + h2, 1e-300), 1.0)[:, None]
    p1, p2 = p0 + (p1 - p0) * scale, p3 + (p2 - p3) * scale
    c0, c1, c2, c3 = p0[seg], p1[seg], p2[seg], p3[seg]
    f = np.clip(frames, c0[:, 0], c3[:, 0])

    def bezier(u, k):
        return ((1 - u) ** 3 * c0[:, k] + 3 * (1 - u) ** 2 * u * c1[:, k]
                + 3 * (1 - u) * u ** 2 * c2[:, k] + u ** 3 * c3[:, k])

    lo, hi = np.zeros_like(f), np.ones_like(f)
    for _ in range(52):  # x(u) is monotone on [0, 1]: bisection to float precision
        u = 0.5 * (lo + hi)
        below = bezier(u, 0) < f
        lo, hi = np.where(below, u, lo), np.where(below, hi, u)
    out = bezier(0.5 * (lo + hi), 1)
    interp = np.array([k[4] for k in keys[:-1]])[seg]
    t = (f - c0[:, 0]) / (c3[:, 0] - c0[:, 0])
    out = np.where(interp == "LINEAR", c0[:, 1] + t * (c3[:, 1] - c0[:, 1]), out)
    return np.where(interp == "CONSTANT", np.where(f < c3[:, 0], c0[:, 1], c3[:, 1]), out)


def _channels(walk):
    """{(bone, channel): [keys per component]} from the walk file's nested dicts."""
    out = {}
    for bone, by_frame in walk["animation_data"].items():
        for frame in sorted(by_frame, key=int):
            for channel, data in by_frame[frame].items():
                comps = out.setdefault((bone, channel), [[] for _ in data["values"]])
                for c, (value, meta) in enumerate(zip(data["values"], data["metadata"])):
                    auto = {meta.get("handle_left_type"), meta.get("handle_right_type")} <= {
                        "AUTO", "AUTO_CLAMPED"}
                    co = (int(frame), value)
                    comps[c].append((float(int(frame)), float(value),
                                     np.asarray(meta.get("handle_left", co), float),
                                     np.asarray(meta.get("handle_right", co), float),
                                     meta.get("interpolation", "BEZIER"), auto))
    return out


def sample_walk_cycle(walk=None, *, fps=30.0, source_fps=SOURCE_FPS):
    """The walk's f-curves sampled over one cycle.

    Parameters
    ----------
    walk : dict, optional
        The walk file as shipped (``Template.walk_cycle``); the template's by default.
    fps : float
        Samples per second of the result.
    source_fps : float
        Frames per second the cycle was keyed at (Blender's default, 24).

    Returns
    -------
    times : (n_keys,) float array
        Seconds, ``0`` to one cycle inclusive (first and last sample are the same pose, up to
        the cycle's forward travel).
    frames : (n_keys,) float array
        The same instants in the walk's frames.
    channels : dict
        ``channels[bone][channel]`` is an (n_keys, 3) array: ``"rotation_euler"`` (XYZ
        Euler, radians, relative to the bone's rest frame), ``"location"`` (metres, in the
        bone's rest frame), ``"scale"``.
    """
    if walk is None:
        from ..assets import load_template

        walk = load_template().walk_cycle
    if not (np.isfinite(fps) and fps > 0):
        raise BadInputError(f"fps should be a positive number, got {fps!r}")
    curves = _channels(walk)
    period = max(k[0] for comps in curves.values() for keys in comps for k in keys)
    n = int(np.ceil(period * fps / source_fps - 1e-9)) + 1
    frames = np.linspace(0.0, period, n)
    channels = {}
    for (bone, channel), comps in curves.items():
        channels.setdefault(bone, {})[channel] = np.stack(
            [_evaluate_curve(_periodic_curve(keys, period), frames) for keys in comps], axis=1)
    return frames / source_fps, frames, channels


# --------------------------------------------------------------------------------------------
# The walk on the template's default_no_toes skeleton


def _euler_xyz(angles):
    """(n, 3) Blender XYZ Euler angles -> (n, 3, 3) matrices ``Rz Ry Rx``."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", angles).as_matrix()  # extrinsic x, y, z = Rz Ry Rx


def _triad(direction, bend):
    """Frames (columns e1 along ``direction``, e2 toward ``bend``, e3 = e1 x e2)."""
    e1 = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    e2 = bend - np.sum(bend * e1, axis=-1, keepdims=True) * e1
    e2 /= np.linalg.norm(e2, axis=-1, keepdims=True)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def _two_bone_ik(root, target, bend, rest_root, rest_mid, rest_end):
    """Analytic two-bone IK: world rotation deltas of the upper and lower segment.

    The end reaches ``target`` (or points at it when out of reach), the middle joint bends
    toward ``bend`` (a pole). Rest and posed segments are compared through frames built the
    same way (segment direction, bend direction), so the deltas carry no twist ambiguity.
    Returns (upper delta, lower delta, middle position, end position), vectorized over time.
    """
    a, b = np.linalg.norm(rest_mid - rest_root), np.linalg.norm(rest_end - rest_mid)
    reach = target - root
    dist = np.linalg.norm(reach, axis=1, keepdims=True)
    u = reach / dist
    d = np.clip(dist, abs(a - b) + 1e-9, (a + b) * (1 - 1e-9))
    v = bend - root
    v = v - np.sum(v * u, axis=1, keepdims=True) * u
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    along = (a * a - b * b + d * d) / (2 * d)
    mid = root + along * u + np.sqrt(np.maximum(a * a - along * along, 0.0)) * v
    end = root + d * u
    rest_u = rest_end - rest_root
    rest_bend = rest_mid - rest_root  # the rest middle joint's offset gives the rest plane
    rest_bend = rest_bend - rest_bend @ rest_u / (rest_u @ rest_u) * rest_u
    upper = _triad(mid - root, v) @ _triad(rest_mid - rest_root, rest_bend).T
    lower = _triad(end - mid, v) @ _triad(rest_end - rest_mid, rest_bend).T
    return upper, lower, mid, end


def _levelled(frame, travel):
    """``frame`` pitched about its own X axis so that ``frame @ travel`` is horizontal."""
    from ..assets import axis_angle_matrix

    w = frame @ travel
    pitch = np.arctan2(w[1], np.hypot(w[0], w[2]))
    return axis_angle_matrix(frame[:, 0], pitch) @ frame


def _turn(a, b):
    """The smallest rotation taking the direction of ``a`` onto that of ``b``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    k, c = np.cross(a, b), a @ b
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


@lru_cache(maxsize=4)
def _source_pose(fps):
    """World frames and heads of the template's default_no_toes bones over one cycle.

    The walk was keyed on another body, with other bone frames; these corrections fit it to
    the template (each found from, and checked on, the result; see tests/test_animation.py):

    - location keys are scaled by the template's limb length over the one the walk file
      records (``leg_length`` for the root and the leg targets, ``arm_length`` for the arm
      targets), so the stride and target offsets fit the template's limbs;
    - the root's keys are read in a rest frame pitched about its X axis until the cycle's
      travel is level: the template's root bone tilts 10 degrees up from the horizontal the
      authoring body's evidently had (read in the template's own frame the body would climb
      16 cm per cycle); likewise the foot and knee targets, which travel with the walk, are
      read in frames turned (3 degrees) onto the root's travel, and what is left over (1 mm
      for the feet, 2 cm for the knee poles) is spread over the cycle, so every target ends
      the cycle one root stride on and the clip loops;
    - the hand targets' rest frame is the forearm's: the template's wrist bone is 3 cm long
      and turned 40 degrees off the forearm; in its frame the keyed targets fold the elbows
      150 degrees and twist the hands 70-107 degrees, in the forearm's they hang the hands
      beside the thighs, swinging in antiphase, with the wrists within 40 degrees of rest;
    - each foot target is lowered by the height its sole keeps over the whole cycle (1-2 cm:
      the authoring body's ankles sat lower), so the stance foot stands on the floor.

    Returns (times, names, R (n_keys, n_src, 3, 3), P (n_keys, n_src, 3), rest frames,
    rest heads).
    """
    from ..assets import bone_frame, load_template

    template = load_template()
    skel = template.skeleton(SOURCE_SKELETON)
    heads, tails = skel.heads(template.points), skel.tails(template.points)
    frames0 = bone_frame(heads, tails, skel.roll)
    times, _, channels = sample_walk_cycle(template.walk_cycle, fps=fps)
    n, index = len(times), {b: j for j, b in enumerate(skel.bone_names)}
    zeros, eye = np.zeros((n, 3)), np.broadcast_to(np.eye(3), (n, 3, 3))
    meta = template.walk_cycle["metadata"]

    def limb_length(a, b, c):
        ha, hb, hc = (heads[index[x]] for x in (a, b, c))
        return np.linalg.norm(hb - ha) + np.linalg.norm(hc - hb)

    leg_scale = limb_length("upperleg01.L", "lowerleg01.L", "foot.L") / float(meta["leg_length"])
    arm_scale = limb_length("upperarm01.L", "lowerarm01.L", "wrist.L") / float(meta["arm_length"])

    def rot(bone):
        return _euler_xyz(channels[bone]["rotation_euler"]) if bone in channels else eye

    def loc(bone):
        scale = arm_scale if bone.endswith(("hand_ik", "elbow_ik")) else leg_scale
        return scale * channels.get(bone, {}).get("location", zeros)

    def pose(drop):
        return _pose_source(skel, heads, tails, frames0, n, rot, loc, drop)

    # Soles: the template's foot and toe vertices (game_engine's artist weights), carried by
    # the posed foot and toe bones; their lowest point over the cycle is lowered to y = 0.
    engine = template.skeleton("game_engine")
    R, P = pose({})
    drop = {}
    for side, s in (("left", "l"), ("right", "r")):
        w = engine.weights[:, [engine.index(f"foot_{s}"), engine.index(f"ball_{s}")]].toarray()
        low = np.inf
        for col, bone in enumerate((f"foot.{s.upper()}", f"toe1-1.{s.upper()}")):
            b = index[bone]
            v = template.vertices[(w.sum(axis=1) > 0.5) & (w.argmax(axis=1) == col)] - heads[b]
            low = min(low, (np.einsum("na,va->nv", (R[:, b] @ frames0[b].T)[:, 1], v)
                            + P[:, b, 1:2]).min())
        drop[f"{side}_foot_ik"] = low
    R, P = pose(drop)
    return times, skel.bone_names, R, P, frames0, heads


def _pose_source(skel, heads, tails, frames0, n, rot, loc, drop):
    """FK for the keyed bones, two-bone IK for the limbs; ``drop`` lowers end targets (m)."""
    from ..assets import bone_frame

    index = {b: j for j, b in enumerate(skel.bone_names)}
    R = np.empty((n, skel.n_joints, 3, 3))
    P = np.empty((n, skel.n_joints, 3))
    override = {}
    limbs = {limb[0]: limb for limb in _LIMBS}
    for j, bone in enumerate(skel.bone_names):
        if bone in override:
            R[:, j], P[:, j] = override.pop(bone)
            continue
        p = skel.parents[j]
        if p < 0:  # the root: keys read in its levelled frame
            level = _levelled(frames0[j], loc(bone)[-1] - loc(bone)[0])
            R[:, j] = level @ rot(bone) @ level.T @ frames0[j]
            P[:, j] = heads[j] + loc(bone) @ level.T
            travel = P[-1, j] - P[0, j]
            ramp = np.linspace(0.0, 1.0, n)[:, None]
        else:
            base = R[:, p] @ (frames0[p].T @ frames0[j])
            P[:, j] = P[:, p] + R[:, p] @ (frames0[p].T @ (heads[j] - heads[p])) \
                + np.einsum("nab,nb->na", base, loc(bone))
            R[:, j] = base @ rot(bone)
        if bone not in limbs:
            continue
        # An IK limb: its first bone's head is placed by FK (just done); solve the rest.
        up1, up2, lo1, lo2, end, target, target_bone, bend, parent = limbs[bone]
        i1, i2, i3, i4, ie = (index[b] for b in (up1, up2, lo1, lo2, end))
        mid0 = heads[i3]

        def helper(name, rest_head, rest_frame):
            """World head and world rotation delta of an IK helper bone."""
            if parent is None:  # travels with the walk: turned and ramped to the root's travel
                keys = loc(name)
                turn = _turn(rest_frame @ (keys[-1] - keys[0]), travel)
                head = rest_head + keys @ (turn @ rest_frame).T
                head += ramp * (travel - (head[-1] - head[0]))
                return head, rest_frame @ rot(name) @ rest_frame.T
            q = index[parent]
            to_world = R[:, q] @ frames0[q].T
            head = P[:, q] + to_world @ (rest_head - heads[q]) \
                + np.einsum("nab,nb->na", to_world @ rest_frame, loc(name))
            return head, to_world @ rest_frame @ rot(name) @ rest_frame.T

        # MPFB's helpers: the end target copies the end bone's rest (the hand's: the forearm's
        # frame, see _source_pose); the bend target starts at the middle joint, along the
        # upper bone, roll 0.
        target_pos, target_delta = helper(target, heads[ie], frames0[index[target_bone]])
        target_pos = target_pos - [0.0, drop.get(target, 0.0), 0.0]
        bend_frame = bone_frame(mid0, mid0 + (tails[i2] - heads[i2]) / 5.0, 0.0)[0]
        bend_pos, _ = helper(bend, mid0, bend_frame)
        upper, lower, mid, end_pos = _two_bone_ik(P[:, j], target_pos, bend_pos, heads[i1],
                                                   mid0, heads[ie])
        R[:, j] = upper @ frames0[i1]
        override[up2] = (upper @ frames0[i2], P[:, j] + upper @ (heads[i2] - heads[i1]))
        override[lo1] = (lower @ frames0[i3], mid)
        override[lo2] = (lower @ frames0[i4], mid + lower @ (heads[i4] - heads[i3]))
        override[end] = (target_delta @ frames0[ie], end_pos)
    return R, P


# --------------------------------------------------------------------------------------------
# Retargeting


def _yaw(rest_frames, template_frames):
    """The rotation about +Y that best turns the template's frames onto the rig's."""
    m = np.einsum("nij,nkj->ik", rest_frames, template_frames)
    psi = np.arctan2(m[0, 2] - m[2, 0], m[0, 0] + m[2, 2])
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _leg_length(joints, index, skeleton):
    return np.mean([np.linalg.norm(joints[index[k]] - joints[index[h]])
                    + np.linalg.norm(joints[index[a]] - joints[index[k]])
                    for h, k, a in _LEGS[skeleton]])


def _quaternions(rotations):
    """(n_keys, 3, 3) -> (n_keys, 4) unit x, y, z, w, consecutive keys in one hemisphere."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(rotations).as_quat()
    for k in range(1, len(q)):
        if q[k] @ q[k - 1] < 0:
            q[k] = -q[k]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def walk_cycle(skeleton="game_engine", *, rest_frames, joints, parents, bone_names, fps=30.0,
               in_place=False, keep_bind_pose=False, floor=0.0, name="walk"):
    """The CC0 walk cycle retargeted to a rig, as an animation clip for :func:`write_glb`.

    Each mapped bone (:data:`BONE_MAPS`) takes the world rotation delta of its source bone,
    ``Δ = R_src_posed · R_src_restᵀ``, turned to the rig's facing ``Y`` (a yaw found from its
    torso): its posed frame is ``Y Δ R_t`` with ``R_t`` the bone's rest frame on the
    template, so every rig walks the template's walk whatever pose it was bound in (a scan
    bound in a T-pose swings its arms at its sides); with ``keep_bind_pose`` it is
    ``Y Δ Yᵀ R_bind`` instead, the delta on top of the rig's own bind pose. The glTF local
    rotation is ``R_parent_posedᵀ R_posed``. The hips carry the walk's translation, scaled by
    the rig's leg length over the template's (stride follows leg length) and lifted so the
    feet's lowest joints come as close to ``floor`` as the template's do to its own.

    Parameters
    ----------
    skeleton : {"game_engine", "mixamo"}
        Which MakeHuman skeleton the rig's bones are named after (the bone map to use).
    rest_frames : (n_joints, 3, 3) float array
        The rig's world bind frames (columns: bone X, Y, Z axes), e.g. ``Rig.bone_rotations``.
    joints : (n_joints, 3) float array
        The rig's bind joint positions in metres, as they are written to the GLB.
    parents : (n_joints,) int array
        Parent of each bone, -1 for roots, parents first.
    bone_names : sequence of str, length n_joints
    fps : float
        Keys per second (one cycle, both ends included).
    in_place : bool
        Remove the cycle's forward travel from the hips, so the clip walks on the spot and
        loops seamlessly; by default the hips travel one stride per cycle (root motion).
    keep_bind_pose : bool
        Apply the deltas to the rig's bind frames rather than the template's rest frames.
    floor : float or None
        Height of the ground (y, metres) in the frame of ``joints``; None leaves the hips'
        height as the deltas give it.
    name : str
        The clip's name.

    Returns
    -------
    dict
        ``{"name", "times" (n_keys,), "rotations": {bone: (n_keys, 4) x, y, z, w},
        "translations": {hips bone: (n_keys, 3)}}``: full local node transforms, as
        :func:`scapekit.export.write_glb` takes them in ``animations=[...]``.

    Examples
    --------
    >>> from scapekit.assets import bone_frame, load_template
    >>> t = load_template(); s = t.skeleton("game_engine")
    >>> heads = s.heads(t.points)
    >>> clip = walk_cycle(rest_frames=bone_frame(heads, s.tails(t.points), s.roll),
    ...                   joints=heads, parents=s.parents, bone_names=s.bone_names)
    >>> clip["rotations"]["thigh_l"].shape
    (51, 4)
    """
    if skeleton not in BONE_MAPS:
        raise BadInputError(f"no walk-cycle bone map for skeleton {skeleton!r}; choose one of "
                            f"{', '.join(BONE_MAPS)}")
    names = tuple(bone_names)
    n_joints = len(names)
    rest_frames = np.asarray(rest_frames, dtype=float)
    joints = np.asarray(joints, dtype=float)
    parents = np.asarray(parents, dtype=np.int64)
    if rest_frames.shape != (n_joints, 3, 3) or joints.shape != (n_joints, 3) \
            or parents.shape != (n_joints,):
        raise BadInputError(f"rest_frames, joints and parents should be (n_joints, 3, 3), "
                            f"(n_joints, 3) and (n_joints,) with n_joints = {n_joints}, got "
                            f"{rest_frames.shape}, {joints.shape} and {parents.shape}")
    if not (np.isfinite(rest_frames).all() and np.isfinite(joints).all()):
        raise BadInputError("rest_frames and joints should be finite")
    index = {b: j for j, b in enumerate(names)}
    missing = sorted({b for b in (*BONE_MAPS[skeleton], *(x for leg in _LEGS[skeleton]
                                                         for x in leg)) if b not in index})
    if missing:
        raise BadInputError(f"the rig lacks {len(missing)} of the {skeleton} bones the walk "
                            f"drives: {', '.join(missing[:5])}{', ...' * (len(missing) > 5)}; "
                            f"is it a {skeleton} skeleton?")
    rig = (skeleton, rest_frames, joints, parents, names, index)
    times, world, hips_world = _retarget(rig, float(fps), in_place, keep_bind_pose)
    if floor is not None:
        _, lowest, ratio = _template_walk(skeleton, float(fps))
        low = _lowest_foot_joint(rig, times, world, hips_world)
        hips_world[:, 1] += float(floor) + ratio(joints, index) * lowest - low
    return _clip(rig, name, times, world, hips_world)


def _retarget(rig, fps, in_place, keep_bind_pose):
    """World frames of the rig's bones and the hips' world position over one cycle."""
    from ..assets import bone_frame, load_template

    skeleton, rest_frames, joints, parents, names, index = rig
    bone_map = BONE_MAPS[skeleton]
    times, src_names, R_src, P_src, src_rest, src_heads = _source_pose(fps)
    src = {b: j for j, b in enumerate(src_names)}
    template = load_template()
    tskel = template.skeleton(skeleton)
    t_heads = tskel.heads(template.points)
    t_frames = bone_frame(t_heads, tskel.tails(template.points), tskel.roll)
    t_index = {b: j for j, b in enumerate(tskel.bone_names)}

    torso = _TORSO[skeleton]
    yaw = _yaw(rest_frames[[index[b] for b in torso]], t_frames[[t_index[b] for b in torso]])
    n = len(times)
    world = np.empty((n, len(names), 3, 3))
    for j, bone in enumerate(names):
        if bone not in bone_map:  # rest local rotation under the (posed) parent
            p = parents[j]
            world[:, j] = rest_frames[j] if p < 0 else \
                world[:, p] @ (rest_frames[p].T @ rest_frames[j])
            continue
        s = src[bone_map[bone]]
        delta = R_src[:, s] @ src_rest[s].T
        world[:, j] = (yaw @ delta @ yaw.T @ rest_frames[j] if keep_bind_pose
                       else yaw @ delta @ t_frames[t_index[bone]])

    # Hips: the template's hips head carried rigidly by its source bone; its displacement
    # from rest turned to the rig's facing and scaled to its legs.
    hips = HIPS[skeleton]
    s = src[bone_map[hips]]
    offset = t_heads[t_index[hips]] - src_heads[s]
    moved = P_src[:, s] + np.einsum("nab,b->na", R_src[:, s] @ src_rest[s].T, offset)
    ratio = _leg_length(joints, index, skeleton) / _leg_length(t_heads, t_index, skeleton)
    displacement = (moved - t_heads[t_index[hips]]) * ratio @ yaw.T
    if in_place:
        travel = displacement[-1] - displacement[0]  # level, one stride
        displacement = displacement - (times / times[-1])[:, None] * travel
    return times, world, joints[index[hips]] + displacement


def _clip(rig, name, times, world, hips_world):
    """The clip dict: local rotations of the mapped bones, local translation of the hips."""
    skeleton, rest_frames, joints, parents, names, index = rig
    rotations = {}
    for bone in BONE_MAPS[skeleton]:
        j, p = index[bone], parents[index[bone]]
        local = world[:, j] if p < 0 else np.swapaxes(world[:, p], 1, 2) @ world[:, j]
        rotations[bone] = _quaternions(local)
    hips = HIPS[skeleton]
    h, p = index[hips], parents[index[hips]]
    position = hips_world
    if p >= 0:  # the hips' parent does not move: local = its rest frame's view of the offset
        position = (hips_world - joints[p]) @ rest_frames[p]
    return {"name": name, "times": times, "rotations": rotations,
            "translations": {hips: position}}


def _lowest_foot_joint(rig, times, world, hips_world):
    """Lowest height the foot and toe joints reach over the cycle."""
    skeleton, rest_frames, joints, parents, names, index = rig
    _, positions = pose_clip(_clip(rig, "", times, world, hips_world), rest_frames=rest_frames,
                             joints=joints, parents=parents, bone_names=names)
    feet = [index[b] for pair in _FEET[skeleton] for b in pair]
    return positions[:, feet, 1].min()


@lru_cache(maxsize=8)
def _template_walk(skeleton, fps):
    """The walk on the template's own rig: (rig, lowest foot joint height, leg-length ratio)."""
    from ..assets import bone_frame, load_template

    template = load_template()
    tskel = template.skeleton(skeleton)
    heads = tskel.heads(template.points)
    frames = bone_frame(heads, tskel.tails(template.points), tskel.roll)
    index = {b: j for j, b in enumerate(tskel.bone_names)}
    rig = (skeleton, frames, heads, tskel.parents, tskel.bone_names, index)
    times, world, hips_world = _retarget(rig, fps, False, False)
    template_legs = _leg_length(heads, index, skeleton)

    def ratio(joints, index):
        return _leg_length(joints, index, skeleton) / template_legs

    return rig, _lowest_foot_joint(rig, times, world, hips_world), ratio


def walk_cycle_for_rig(rig, *, shift=None, **options):
    """:func:`walk_cycle` for a :class:`scapekit.rig.Rig` (its skeleton found from its bones).

    ``shift`` (3,) is subtracted from ``rig.joints`` as the GLB writer is given them (the CLI
    writes ``rig.joints - scan.frame.translation``); the floor (y = 0 in the rig's model
    frame, where scans stand) moves with it. Other keywords go to :func:`walk_cycle`.
    """
    from ..assets import load_template

    names = tuple(rig.bone_names)
    template = load_template()
    skeleton = next((k for k in BONE_MAPS if template.skeleton(k).bone_names == names), None)
    if skeleton is None:
        raise BadInputError("the rig's bones are neither the game_engine nor the mixamo "
                            "skeleton; call walk_cycle with skeleton=... instead")
    joints = np.asarray(rig.joints, dtype=float)
    shift = np.zeros(3) if shift is None else np.asarray(shift, dtype=float)
    options.setdefault("floor", 0.0)
    if options["floor"] is not None:
        options["floor"] = options["floor"] - shift[1]
    return walk_cycle(skeleton, rest_frames=rig.bone_rotations, joints=joints - shift,
                      parents=rig.parents, bone_names=names, **options)


def pose_clip(clip, *, rest_frames, joints, parents, bone_names):
    """World bone frames and joint positions of a rig at each key of a clip (glTF FK).

    What a glTF viewer computes from the node hierarchy: bones the clip does not animate keep
    their rest local transform. Skinning with ``G = rotations[k] @ rest_framesᵀ`` and
    ``t = positions[k] - G @ joints`` (:func:`scapekit.geometry.linear_blend_skinning`)
    poses the mesh at key ``k``.

    Parameters
    ----------
    clip : dict
        An animation in :func:`write_glb`'s format (e.g. from :func:`walk_cycle`).
    rest_frames, joints, parents, bone_names
        The rig, as :func:`walk_cycle` takes it.

    Returns
    -------
    rotations : (n_keys, n_joints, 3, 3) float array
    positions : (n_keys, n_joints, 3) float array
    """
    from scipy.spatial.transform import Rotation

    rest_frames, joints = np.asarray(rest_frames, float), np.asarray(joints, float)
    parents = np.asarray(parents)
    n = len(clip["times"])
    R = np.empty((n, len(parents), 3, 3))
    P = np.empty((n, len(parents), 3))
    for j, bone in enumerate(bone_names):
        p = parents[j]
        rest_r = rest_frames[j] if p < 0 else rest_frames[p].T @ rest_frames[j]
        rest_t = joints[j] if p < 0 else (joints[j] - joints[p]) @ rest_frames[p]
        local_r = (Rotation.from_quat(clip["rotations"][bone]).as_matrix()
                   if bone in clip.get("rotations", {}) else np.broadcast_to(rest_r, (n, 3, 3)))
        local_t = np.asarray(clip.get("translations", {}).get(
            bone, np.broadcast_to(rest_t, (n, 3))))
        if p < 0:
            R[:, j], P[:, j] = local_r, local_t
        else:
            R[:, j] = R[:, p] @ local_r
            P[:, j] = P[:, p] + np.einsum("nab,nb->na", R[:, p], local_t)
    return R, P


def skin_clip(vertices, weights, clip, *, rest_frames, joints, parents, bone_names, keys=None):
    """The mesh posed at each key of a clip by linear blend skinning (eq. 2), as a viewer shows it.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Bind-pose positions (the frame ``joints`` are in).
    weights : (n_verts, n_joints) float array or sparse matrix
    clip : dict
        From :func:`walk_cycle` (called with the same ``joints``).
    keys : sequence of int, optional
        Which keys (default: all).

    Returns
    -------
    vertices : (n_keys, n_verts, 3) float array
    joints : (n_keys, n_joints, 3) float array
    """
    from ..geometry import linear_blend_skinning

    rest_frames = np.asarray(rest_frames, float)
    joints = np.asarray(joints, float)
    R, P = pose_clip(clip, rest_frames=rest_frames, joints=joints, parents=parents, bone_names=bone_names)
    keys = range(len(R)) if keys is None else keys
    out = []
    for k in keys:
        G = R[k] @ np.swapaxes(rest_frames, 1, 2)
        t = P[k] - np.einsum("jab,jb->ja", G, joints)
        out.append(linear_blend_skinning(vertices, weights, G, t))
    return np.stack(out), P[list(keys)]

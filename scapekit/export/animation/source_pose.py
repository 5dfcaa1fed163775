"""The walk on the template's own ``default_no_toes`` skeleton: the source pose retargeting reads.

FK for the Euler-driven bones (pose-bone rotations relative to the rest frame,
``R = R_parent · R⁰_parentᵀ R⁰ · E``), and an analytic two-bone IK per limb (the foot / hand
target places the ankle / wrist, the knee / elbow target gives the bending plane, the foot /
hand copies its target's rotation, as MPFB's "target rotates foot / hand" helpers do); a few
corrections fit the walk, keyed on another body, to the template (:func:`source_pose` lists
them and why).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable, NamedTuple

import numpy as np

from .fcurves import sample_walk_cycle

__all__ = ["source_pose", "template_bones", "SOURCE_SKELETON"]

SOURCE_SKELETON = "default_no_toes"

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


class TemplateBones(NamedTuple):
    """One of the template's skeletons at rest: bone heads, tails and world rest frames
    (n_joints, 3) / (n_joints, 3, 3), and bone name -> index."""

    skeleton: object
    heads: np.ndarray
    tails: np.ndarray
    frames: np.ndarray
    index: dict


def template_bones(skeleton: str) -> TemplateBones:
    """The template's ``skeleton`` at rest (:meth:`scapekit.assets.Skeleton.rest_frames`)."""
    from ...assets import load_template

    template = load_template()
    skel = template.skeleton(skeleton)
    return TemplateBones(skel, skel.heads(template.points), skel.tails(template.points),
                         skel.rest_frames(template.points),
                         {b: j for j, b in enumerate(skel.bone_names)})


class _Keys(NamedTuple):
    """The sampled walk: ``rot(bone)`` (n_keys, 3, 3) pose rotations and ``loc(bone)``
    (n_keys, 3) scaled locations, identity / zero for bones without keys."""

    rot: Callable
    loc: Callable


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
    from ...assets import axis_angle_matrix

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
def source_pose(fps):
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
    from ...assets import load_template

    template = load_template()
    bones = template_bones(SOURCE_SKELETON)
    times, keys = _walk_keys(template, bones, fps)
    R, P = _pose_source(bones, keys, len(times), {})
    R, P = _pose_source(bones, keys, len(times), _sole_drops(template, bones, R, P))
    return times, bones.skeleton.bone_names, R, P, bones.frames, bones.heads


def _walk_keys(template, bones: TemplateBones, fps) -> tuple[np.ndarray, _Keys]:
    """The walk sampled at ``fps``: its times and its keys, locations scaled to the
    template's legs (root, leg targets) or arms (arm targets)."""
    times, _, channels = sample_walk_cycle(template.walk_cycle, fps=fps)
    n, heads, index = len(times), bones.heads, bones.index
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

    return times, _Keys(rot, loc)


def _sole_drops(template, bones: TemplateBones, R, P) -> dict:
    """How far to lower each foot target (m) so its sole's lowest point over the cycle is at
    y = 0. Soles: the template's foot and toe vertices (game_engine's artist weights), carried
    by the posed foot and toe bones."""
    engine = template.skeleton("game_engine")
    drop = {}
    for side, s in (("left", "l"), ("right", "r")):
        w = engine.weights[:, [engine.index(f"foot_{s}"), engine.index(f"ball_{s}")]].toarray()
        low = np.inf
        for col, bone in enumerate((f"foot.{s.upper()}", f"toe1-1.{s.upper()}")):
            b = bones.index[bone]
            v = template.vertices[(w.sum(axis=1) > 0.5) & (w.argmax(axis=1) == col)] - bones.heads[b]
            low = min(low, (np.einsum("na,va->nv", (R[:, b] @ bones.frames[b].T)[:, 1], v)
                            + P[:, b, 1:2]).min())
        drop[f"{side}_foot_ik"] = low
    return drop


def _pose_source(bones: TemplateBones, keys: _Keys, n: int, drop: dict):
    """FK for the keyed bones, two-bone IK for the limbs; ``drop`` lowers end targets (m)."""
    skel, heads, frames0 = bones.skeleton, bones.heads, bones.frames
    rot, loc = keys
    R = np.empty((n, skel.n_joints, 3, 3))
    P = np.empty((n, skel.n_joints, 3))
    override, travel = {}, None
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
        else:
            base = R[:, p] @ (frames0[p].T @ frames0[j])
            P[:, j] = P[:, p] + R[:, p] @ (frames0[p].T @ (heads[j] - heads[p])) \
                + np.einsum("nab,nb->na", base, loc(bone))
            R[:, j] = base @ rot(bone)
        if bone in limbs:
            override.update(_solve_limb(limbs[bone], j, R, P, bones, keys, drop, travel))
    return R, P


def _solve_limb(limb, j, R, P, bones: TemplateBones, keys: _Keys, drop: dict, travel):
    """An IK limb whose first bone ``j`` FK has just placed: sets its world frame in ``R`` and
    returns the world (frame, head) of the limb's other bones, {bone: (R, P)}."""
    from ...assets import bone_frame

    up1, up2, lo1, lo2, end, target, target_bone, bend, parent = limb
    heads, tails, frames0, index = bones.heads, bones.tails, bones.frames, bones.index
    i1, i2, i3, i4, ie = (index[b] for b in (up1, up2, lo1, lo2, end))
    mid0 = heads[i3]
    helper = (R, P, bones, keys, parent, travel)
    # MPFB's helpers: the end target copies the end bone's rest (the hand's: the forearm's
    # frame, see source_pose); the bend target starts at the middle joint, along the upper
    # bone, roll 0.
    target_pos, target_delta = _ik_helper(target, heads[ie], frames0[index[target_bone]], *helper)
    target_pos = target_pos - [0.0, drop.get(target, 0.0), 0.0]
    bend_frame = bone_frame(mid0, mid0 + (tails[i2] - heads[i2]) / 5.0, 0.0)[0]
    bend_pos, _ = _ik_helper(bend, mid0, bend_frame, *helper)
    upper, lower, mid, end_pos = _two_bone_ik(P[:, j], target_pos, bend_pos, heads[i1],
                                               mid0, heads[ie])
    R[:, j] = upper @ frames0[i1]
    return {up2: (upper @ frames0[i2], P[:, j] + upper @ (heads[i2] - heads[i1])),
            lo1: (lower @ frames0[i3], mid),
            lo2: (lower @ frames0[i4], mid + lower @ (heads[i4] - heads[i3])),
            end: (target_delta @ frames0[ie], end_pos)}


def _ik_helper(name, rest_head, rest_frame, R, P, bones: TemplateBones, keys: _Keys, parent,
               travel):
    """World head (n_keys, 3) and world rotation delta (n_keys, 3, 3) of an IK helper bone.

    A helper without ``parent`` travels with the walk: its keys are turned and ramped onto
    the root's ``travel``; one with a parent (the arm targets hang from the root bone) follows
    that bone's posed frame.
    """
    rot, loc = keys
    if parent is None:
        offsets = loc(name)
        turn = _turn(rest_frame @ (offsets[-1] - offsets[0]), travel)
        head = rest_head + offsets @ (turn @ rest_frame).T
        ramp = np.linspace(0.0, 1.0, len(offsets))[:, None]
        head += ramp * (travel - (head[-1] - head[0]))
        return head, rest_frame @ rot(name) @ rest_frame.T
    q = bones.index[parent]
    to_world = R[:, q] @ bones.frames[q].T
    head = P[:, q] + to_world @ (rest_head - bones.heads[q]) \
        + np.einsum("nab,nb->na", to_world @ rest_frame, loc(name))
    return head, to_world @ rest_frame @ rot(name) @ rest_frame.T

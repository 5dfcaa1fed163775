"""Retargeting the walk onto any rig by world-space rotation deltas.

For each mapped bone (:data:`BONE_MAPS`) ``Δ = R_src_posed · R_src_restᵀ`` (source rest frames
on the template, Blender's ``vec_roll_to_mat3``) gives the target bone's posed frame
``Δ · R_rest`` and its glTF local rotation ``R_parent_posedᵀ · R_posed``, where ``R_rest`` is
the target bone's rest frame on the template (so any bind pose walks alike) or, on request,
the rig's own bind frame; the hips translation is scaled by the ratio of the rig's leg length
to the template's, so stride follows leg length, and set so the feet meet the floor. A rig
that faces another way (a fitted scan's bind frames carry the fit's yaw) gets the walk turned
by that yaw, estimated from its torso bones.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ..._checks import as_array, as_parents
from ...geometry import matrix_to_quaternion
from ...errors import BadInputError
from .playback import pose_clip
from .source_pose import source_pose, template_bones

__all__ = ["walk_cycle", "walk_cycle_for_rig", "TargetRig", "BONE_MAPS", "HIPS"]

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


class TargetRig(NamedTuple):
    """The rig a walk is retargeted onto: which skeleton its bones are named after
    (a key of :data:`BONE_MAPS`), its world bind frames (n_joints, 3, 3), bind joint
    positions (n_joints, 3) metres, parents (n_joints,), bone names and name -> index."""

    skeleton: str
    rest_frames: np.ndarray
    joints: np.ndarray
    parents: np.ndarray
    bone_names: tuple
    index: dict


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
    >>> from scapekit.assets import load_template
    >>> t = load_template(); s = t.skeleton("game_engine")
    >>> clip = walk_cycle(rest_frames=s.rest_frames(t.points), joints=s.heads(t.points),
    ...                   parents=s.parents, bone_names=s.bone_names)
    >>> clip["rotations"]["thigh_l"].shape
    (51, 4)
    """
    if skeleton not in BONE_MAPS:
        raise BadInputError(f"no walk-cycle bone map for skeleton {skeleton!r}; choose one of "
                            f"{', '.join(BONE_MAPS)}")
    rig = _target_rig(skeleton, rest_frames, joints, parents, bone_names)
    times, world, hips_world = _retarget(rig, float(fps), in_place, keep_bind_pose)
    if floor is not None:
        _, lowest, ratio = _template_walk(skeleton, float(fps))
        low = _lowest_foot_joint(rig, times, world, hips_world)
        hips_world[:, 1] += float(floor) + ratio(rig.joints, rig.index) * lowest - low
    return _clip(rig, name, times, world, hips_world)


def _target_rig(skeleton, rest_frames, joints, parents, bone_names) -> TargetRig:
    """The rig :func:`walk_cycle` was given, checked: shapes agree, values finite, and every
    bone the walk drives is there."""
    names = tuple(bone_names)
    sizes = {"n_joints": len(names)}
    rest_frames = as_array(rest_frames, "rest_frames", ("n_joints", 3, 3), sizes)
    joints = as_array(joints, "joints", ("n_joints", 3), sizes)
    parents = as_parents(parents, len(names), bone_names=names)
    index = {b: j for j, b in enumerate(names)}
    missing = sorted({b for b in (*BONE_MAPS[skeleton], *(x for leg in _LEGS[skeleton]
                                                         for x in leg)) if b not in index})
    if missing:
        raise BadInputError(f"the rig lacks {len(missing)} of the {skeleton} bones the walk "
                            f"drives: {', '.join(missing[:5])}{', ...' * (len(missing) > 5)}; "
                            f"is it a {skeleton} skeleton?")
    return TargetRig(skeleton, rest_frames, joints, parents, names, index)


def _retarget(rig: TargetRig, fps, in_place, keep_bind_pose):
    """World frames of the rig's bones and the hips' world position over one cycle."""
    skeleton, rest_frames, joints, parents, names, index = rig
    bone_map = BONE_MAPS[skeleton]
    times, src_names, R_src, P_src, src_rest, src_heads = source_pose(fps)
    src = {b: j for j, b in enumerate(src_names)}
    template = template_bones(skeleton)
    t_heads, t_frames, t_index = template.heads, template.frames, template.index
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
        rotations[bone] = matrix_to_quaternion(local, continuous=True)
    hips = HIPS[skeleton]
    h, p = index[hips], parents[index[hips]]
    position = hips_world
    if p >= 0:  # the hips' parent does not move: local = its rest frame's view of the offset
        position = (hips_world - joints[p]) @ rest_frames[p]
    return {"name": name, "times": times, "rotations": rotations,
            "translations": {hips: position}}


def _lowest_foot_joint(rig: TargetRig, times, world, hips_world):
    """Lowest height the foot and toe joints reach over the cycle."""
    _, positions = pose_clip(_clip(rig, "", times, world, hips_world), rest_frames=rig.rest_frames,
                             joints=rig.joints, parents=rig.parents, bone_names=rig.bone_names)
    feet = [rig.index[b] for pair in _FEET[rig.skeleton] for b in pair]
    return positions[:, feet, 1].min()


@lru_cache(maxsize=8)
def _template_walk(skeleton, fps):
    """The walk on the template's own rig: (rig, lowest foot joint height, leg-length ratio)."""
    bones = template_bones(skeleton)
    rig = TargetRig(skeleton, bones.frames, bones.heads, bones.skeleton.parents,
                    bones.skeleton.bone_names, bones.index)
    times, world, hips_world = _retarget(rig, fps, False, False)
    template_legs = _leg_length(bones.heads, bones.index, skeleton)

    def ratio(joints, index):
        return _leg_length(joints, index, skeleton) / template_legs

    return rig, _lowest_foot_joint(rig, times, world, hips_world), ratio


def walk_cycle_for_rig(rig, *, shift=None, **options):
    """:func:`walk_cycle` for a :class:`scapekit.rig.Rig` (its skeleton found from its bones).

    ``shift`` (3,) is subtracted from ``rig.joints`` as the GLB writer is given them (the CLI
    writes ``rig.joints - scan.frame.translation``); the floor (y = 0 in the rig's model
    frame, where scans stand) moves with it. Other keywords go to :func:`walk_cycle`.
    """
    from ...assets import load_template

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



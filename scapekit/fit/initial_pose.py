"""The fit's starting poses, read from the scan itself (paper §4.3, "initial pose").

The scan arrives upright, soles on y = 0. Its shoulder line gives the yaw up to 180°
(:func:`shoulder_yaws`), the feet settle that (:func:`facing_yaws`); the span along the
shoulder line tells hanging arms from a T (:func:`arm_hypotheses`), and
:func:`pose_candidates` builds the arm and leg poses that the fit ranks by overlap (arms
20–90° from the vertical, hands on the hips, one hand at the face and the other arm across
the body, legs apart). :func:`surface_centre` centres a
body on a scan independently of how densely each is sampled.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HANDS_ON_HIPS", "HAND_AT_FACE", "ARM_ACROSS", "arm_hypotheses", "facing_yaws", "mixed_arms", "pose_candidates",
           "shoulder_yaws", "surface_centre"]


def shoulder_yaws(points):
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


def facing_yaws(points, min_offset=0.015):
    """The shoulder-line yaws, the likelier facing first; only that one when the feet are clear.

    Feet point forward: the slab of the scan under 4% of its height (the feet) has its
    centroid in front of the slab at 8–20% (the shins) — by 20–100 mm on every benchmark
    scan, always on the correct side. When the offset is smaller than ``min_offset`` (feet
    cropped away, a scan from the knees up) both facings are kept as hypotheses.
    """
    yaws = shoulder_yaws(points)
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


def arm_hypotheses(points, yaw, hypotheses):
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


#: Hands on the hips, as local rotations (radians, each bone's rest frame) of the template's
#: arm bones: the upper arm turned 75° about its own axis so the bent forearm points back to
#: the hip, the elbow bent 37° more than at rest. Found by inverse kinematics on the template
#: (the wrists at the sides of the waist, elbows out; bench/clothing.py ``_hands_on``).
HANDS_ON_HIPS = {"upperarm_l": (-0.11, 1.30, 0.02), "lowerarm_l": (0.65, 0.0, 0.0),
                 "upperarm_r": (-0.11, -1.30, -0.02), "lowerarm_r": (0.65, 0.0, 0.0)}


#: One hand at the face, the other arm across the body — a draped statue's pose (Maria, the
#: Danish photogrammetry statue: her right hand at her chin, the left arm across her waist),
#: which no symmetric start reaches in the trials' five stiff rounds. Left-side rotations as
#: :data:`HANDS_ON_HIPS`, found by inverse kinematics on the template (scipy Nelder-Mead on
#: the four angles): the wrist 9 cm below the head joint and 9 cm in front of it, the elbow
#: kept 15 cm below the shoulder; across: the wrist in front of the other hip. The right
#: side mirrors them (x, -y, -z), the template's rest frames being mirror images.
HAND_AT_FACE = {"upperarm_l": (0.98, 0.51, -1.25), "lowerarm_l": (1.44, 0.0, 0.0)}
ARM_ACROSS = {"upperarm_l": (0.34, 0.69, -1.18), "lowerarm_l": (-0.25, 0.0, 0.0)}


def _mirrored(rotations):
    """Left-arm rotations as their right-arm mirror images (names ``_l`` → ``_r``)."""
    return {bone[:-1] + "r": (x, -y, -z) for bone, (x, y, z) in rotations.items()}


def pose_candidates(model, bones, t_pose=None,
                    names=("rest", "t-pose", "a20", "a60", "a75", "hands-hips", "face-l", "face-r"),
                    legs_apart=True):
    """Starting poses for the fit: θ of the posable bones per name.

    ``rest`` (the template's A-pose: upper arms ~40° from the vertical), ``t-pose`` (given, the
    model's own), ``aNN`` (both upper arms NN° from the vertical, elbows a little straighter
    than at rest), ``hands-hips`` (:data:`HANDS_ON_HIPS`), ``face-l`` / ``face-r`` (the left /
    right hand at the face, :data:`HAND_AT_FACE`, the other arm across the body,
    :data:`ARM_ACROSS`); with ``legs_apart`` each symmetric one also as ``"<name>+legs"``, the
    thighs 12° out to the sides (a draped figure's legs are hidden: the face poses are tried
    with the legs together only, which keeps the ranking cheap). Rotations are built in the model's
    rest frames (``model.rest_frames``).

    Parameters
    ----------
    model : ShapeModel
    bones : list of (str, str)
        The fit's posable bones: this skeleton's name and its game_engine name.
    t_pose : (n_pose_bones, 3) float array, optional

    Returns
    -------
    dict of str -> (n_pose_bones, 3) float array
    """
    frames = np.asarray(model.rest_frames, dtype=np.float64)
    all_names = list(model.bone_names)
    pos = {ge: k for k, (_, ge) in enumerate(bones)}
    joint = {ge: all_names.index(b) for b, ge in bones}
    zero = np.zeros((len(bones), 3))
    out = {}

    def turn(pose, ge, axis, angle):
        axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
        pose[pos[ge]] = angle * (frames[joint[ge]].T @ axis)

    arms = {"rest": zero}
    if t_pose is not None:
        arms["t-pose"] = np.asarray(t_pose, dtype=np.float64)
    needed = {"upperarm_l", "upperarm_r", "lowerarm_l", "lowerarm_r"}
    if needed <= set(pos):
        heads = model.joints()
        upper = heads[all_names.index(bones[pos["lowerarm_l"]][0])] - heads[joint["upperarm_l"]]
        rest_angle = float(np.arccos(np.clip(-upper[1] / np.linalg.norm(upper), -1.0, 1.0)))
        for name in names:
            if name.startswith("a") and name[1:].isdigit():
                pose = zero.copy()
                for side, sign in (("l", 1.0), ("r", -1.0)):
                    turn(pose, f"upperarm_{side}", (0.0, 0.0, sign), np.radians(float(name[1:])) - rest_angle)
                    pose[pos[f"lowerarm_{side}"]] = (-0.3, 0.0, 0.0)
                arms[name] = pose
        if "hands-hips" in names:
            pose = zero.copy()
            for bone, rotvec in HANDS_ON_HIPS.items():
                pose[pos[bone]] = rotvec
            arms["hands-hips"] = pose
        for name, face, across in (("face-l", HAND_AT_FACE, _mirrored(ARM_ACROSS)),
                                   ("face-r", _mirrored(HAND_AT_FACE), ARM_ACROSS)):
            if name in names:
                pose = zero.copy()
                for bone, rotvec in {**face, **across}.items():
                    pose[pos[bone]] = rotvec
                arms[name] = pose
    for name, pose in arms.items():
        if name in names:
            out[name] = pose
    if legs_apart and {"thigh_l", "thigh_r", "foot_l", "foot_r"} <= set(pos):
        for name, pose in list(out.items()):
            if name.startswith("face-"):
                continue
            legs = pose.copy()
            for side, sign in (("l", 1.0), ("r", -1.0)):
                turn(legs, f"thigh_{side}", (0.0, 0.0, sign), np.radians(12.0))
                turn(legs, f"foot_{side}", (0.0, 0.0, -sign), np.radians(12.0))
            out[f"{name}+legs"] = legs
    return out


#: the posable bones of each arm (game_engine names), which :func:`mixed_arms` swaps
ARM_BONES = {"l": ("clavicle_l", "upperarm_l", "lowerarm_l"), "r": ("clavicle_r", "upperarm_r", "lowerarm_r")}


def mixed_arms(poses, ranked, bones, k=4):
    """Starts whose two arms come from different poses — one hand on the hip, the other
    hanging; one hand at the face, the other down — which :func:`pose_candidates`' symmetric
    poses and two face poses do not hold: the left arm of one of the ``k`` best-ranked arm
    poses with the right arm of another, on the best start's trunk and legs.

    A mean body's overlap is too coarse a cue to rank these beside the symmetric starts (it
    put one within 3 % of the symmetric best on 8 of the 25 bench scans, all symmetric), so
    the fit tries them only when its first answer fails the check with an arm where the scan
    has none (:func:`~scapekit.fit.fit_scan`).
    The face poses' arms mirror each other's: two of their mixtures are left out, both hands at
    the face and both arms across the body, compact poses that the overlap favours on any scan
    (on bench_clothed.py's T-posed dress-tpose, both hands at the face 48.2 mm, its T-pose 57.0 mm).

    Parameters
    ----------
    poses : dict of str -> (n_pose_bones, 3) float array
        The candidates (``"<arms>+legs"``: legs apart; their arms are their base pose's).
    ranked : list of str
        Candidate names, best overlap first.
    bones : list of (str, str)
        The fit's posable bones, as :func:`pose_candidates` takes them.

    Returns
    -------
    dict of str -> (n_pose_bones, 3) float array
        Named ``"<left arm's pose>|<right arm's pose>"`` (``+legs`` as the best start's).
    """
    pos = {ge: k for k, (_, ge) in enumerate(bones)}
    if not ranked or not all(b in pos for side in ARM_BONES.values() for b in side):
        return {}
    left, right = ([pos[b] for b in ARM_BONES[side]] for side in "lr")
    best = ranked[0]
    legs = "+legs" if best.endswith("+legs") else ""
    top = list(dict.fromkeys(n.removesuffix("+legs") for n in ranked if "|" not in n))[:k]
    out = {}
    for a in top:
        for b in top:
            if a != b and {a, b} != {"face-l", "face-r"}:
                pose = np.array(poses[best], dtype=np.float64)
                pose[left], pose[right] = poses[a][left], poses[b][right]
                out[f"{a}|{b}{legs}"] = pose
    return out


def surface_centre(points, cell=0.02):
    """Centre of the surface a point set samples, independent of its sampling density.

    The mean of the occupied cells of a 2 cm grid: a scan's vertices are spread by area, the
    template's crowd on the head and hands (a third of them are the head's), so plain vertex
    means differ by ~15 cm vertically on the same body.
    """
    cells = np.floor(np.asarray(points) / cell).astype(np.int64)
    low = cells.min(axis=0)
    cells -= low
    size = cells.max(axis=0) + 1
    # one integer per cell (np.unique along axis 0 sorts rows as records: ~10x slower)
    keys = np.unique((cells[:, 0] * size[1] + cells[:, 1]) * size[2] + cells[:, 2])
    occupied = np.stack([keys // (size[1] * size[2]), (keys // size[2]) % size[1], keys % size[2]], axis=1)
    return (occupied.mean(axis=0) + low + 0.5) * cell

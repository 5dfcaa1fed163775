"""The clothed benchmark's scans: procedural garments over synthetic bodies, with their truth.

    python bench/clothing.py                       # every case into bench/data/clothed/
    python bench/clothing.py --only skirt-rest --scale 0.5 --render   # one case, half size, PNG

A case is a MakeHuman body made from chosen parameters (:func:`make_body`: heights 1.4–2.1 m,
some outside the model database's spread: muscular, heavy, stylised proportions), posed by
linear blend skinning on its own skeleton (:func:`case_pose`: rest/A-pose, T-pose, A-poses of
30–60°, hands on the hips or on the thighs reached by inverse kinematics, legs apart), then
dressed (:func:`dress`):

* **offset shells** — shirts (short or long, loose or tight sleeves), trousers or shorts,
  shoes, short hair: the body's own vertices pushed out along their normals by a thickness
  that drapes (a few millimetres where cloth rests on the body — shoulders, waist — up to
  centimetres where it hangs), never more than ~0.45 of the free space in front of the skin,
  so arm and torso, or two thighs, do not push through each other; a hem is the strip of
  triangles between a pushed vertex and an unpushed one;
* **hanging surfaces** — a skirt (or the skirt of a dress) from the waist to above the knees:
  at each height the convex hull of the legs' cross-section, grown by an ease that flares
  towards the hem, so it bridges the gap between the legs; the legs under it are not seen and
  are removed; long hair: a curtain from the back of the head down over the nape and the
  upper back, touching it;
* **a plinth** under the feet, for the statue-like cases (the loader removes it).

Truth. A garment point takes the skin weights of the body point it was made from: a pushed
vertex those of its body vertex; a skirt point on a hull edge between body points a and b
(one on each leg, where it bridges them) the blend ``(1 − t) w_a + t w_b``; a hair-curtain
point those of the scalp point it hangs from. The dressed surface (``source_*``: vertices,
faces, weights, labels skin 0 / garment 1 / hair 2 / support 3) is re-topologised and degraded
as the bare benchmark's scans are (:mod:`scapekit.synthetic`), so every scan vertex lies on it:
its truth weights and label are those interpolated at its closest point there
(:func:`truth_at`). The true joints are the body's own posed bone heads; ``true_body`` is the
posed body under the clothes, in the template's topology (the fit's M' has the same), so the
body-under-clothing error is a per-vertex distance.

Writes ``<name>.ply`` (the scan in its file frame and units), ``<name>.truth.npz`` and
``manifest.json`` (the cases, their file frames: yaw, up, units), like ``bench/make_scans.py``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEFAULT_OUT = Path(__file__).parent / "data" / "clothed"
SCHEMA_VERSION = 1
LABELS = ("skin", "garment", "hair", "support")
SKIN, GARMENT, HAIR, SUPPORT = range(4)

#: Body specs: MakeHuman macro parameters (gender 0 female – 1 male, age in years, muscle,
#: weight, proportions in [0, 1]), the stature in metres (the height parameter is solved for
#: it) and local modifiers (the database draws them within ±0.5; beyond is outside its spread).
BODIES = {
    "woman": dict(gender=0.0, age=30, muscle=0.5, weight=0.5, proportions=0.5, height_m=1.64),
    "man": dict(gender=1.0, age=35, muscle=0.5, weight=0.5, proportions=0.5, height_m=1.78),
    "petite": dict(gender=0.1, age=25, muscle=0.4, weight=0.4, proportions=0.6, height_m=1.42),
    "tall": dict(gender=0.9, age=28, muscle=0.6, weight=0.45, proportions=0.6, height_m=2.06),
    "muscular": dict(gender=1.0, age=27, muscle=1.0, weight=0.35, proportions=0.8, height_m=1.84,
                     local={"arms/upperarm-muscle-decr-incr": 0.9, "torso/torso-muscle-pectoral-decr-incr": 0.9,
                            "torso/torso-vshape-decr-incr": 0.8, "legs/upperleg-muscle-decr-incr": 0.8}),
    "heavy": dict(gender=0.7, age=55, muscle=0.3, weight=1.0, proportions=0.3, height_m=1.72,
                  local={"stomach/stomach-pregnant-decr-incr": 0.6}),
    "curvy": dict(gender=0.0, age=40, muscle=0.4, weight=0.75, proportions=0.4, height_m=1.58,
                  local={"hip/hip-scale-horiz-decr-incr": 0.7, "buttocks/buttocks-volume-decr-incr": 0.7}),
    # A stylised character at the edge of the database's proportions (its local modifiers
    # reach ±0.5): short upper arms and long forearms, long thighs and short shanks, broad
    # shoulders, MakeHuman's "ideal" (heroic) proportions.
    "character": dict(gender=0.8, age=25, muscle=0.7, weight=0.3, proportions=1.0, height_m=1.90,
                      local={"arms/measure-upperarm-length-decr-incr": -0.5,
                             "arms/measure-lowerarm-length-decr-incr": 0.5,
                             "legs/measure-upperleg-height-decr-incr": 0.5,
                             "legs/measure-lowerleg-height-decr-incr": -0.5,
                             "torso/measure-shoulder-dist-decr-incr": 0.5}),
}

#: The cases: body, pose, garments, scan options. Seeds derive from the position.
CASES = (
    ("shirt-trousers-a45", dict(body="man", pose="a45", verts=60_000, noise_mm=0.8, holes=2,
                                garments=dict(shirt=dict(sleeve="short"), trousers={}, shoes={}, hair="short"))),
    ("dress-tpose", dict(body="woman", pose="t-pose", verts=100_000, noise_mm=0.8, units="mm", up="z",
                         garments=dict(shirt=dict(sleeve="none", hem="waist"), skirt=dict(flare=0.06),
                                       hair="bob"))),
    ("skirt-rest", dict(body="curvy", pose="rest", verts=60_000, noise_mm=0.8,
                        garments=dict(shirt=dict(sleeve="short", loose=0.02, hem="waist"),
                                      skirt=dict(flare=0.05), shoes={}, hair="long"))),
    ("skirt-hands-thighs", dict(body="woman", pose="hands-thighs", verts=60_000, noise_mm=0.8, holes=2,
                                garments=dict(shirt=dict(sleeve="long", hem="waist"), skirt=dict(flare=0.03),
                                              hair="short"))),
    ("hands-hips-trousers", dict(body="muscular", pose="hands-hips", verts=60_000, noise_mm=0.8,
                                 garments=dict(shirt=dict(sleeve="short", loose=0.015), trousers=dict(loose=0.03),
                                               shoes={}))),
    ("legs-apart-dress", dict(body="petite", pose="legs-apart", verts=60_000, noise_mm=0.8, units="cm",
                              garments=dict(shirt=dict(sleeve="short", hem="waist"), skirt=dict(flare=0.07),
                                            hair="long"))),
    ("tall-a30", dict(body="tall", pose="a30", verts=60_000, noise_mm=0.8, holes=2,
                      garments=dict(shirt=dict(sleeve="long", loose=0.035, sleeve_loose=0.035),
                                    trousers=dict(loose=0.025), shoes={}, hair="short"))),
    ("petite-a60-shorts", dict(body="petite", pose="a60", verts=60_000, noise_mm=0.8,
                               garments=dict(shirt=dict(sleeve="short"), trousers=dict(length="shorts"),
                                             shoes={}, hair="bob"))),
    ("muscular-tpose-tank", dict(body="muscular", pose="t-pose", verts=60_000, noise_mm=0.8, up="z",
                                 garments=dict(shirt=dict(sleeve="none", loose=0.01), trousers=dict(length="shorts"),
                                               shoes={}))),
    ("heavy-plinth", dict(body="heavy", pose="rest", verts=60_000, noise_mm=0.8, plinth=True,
                          garments=dict(shirt=dict(sleeve="short", loose=0.03), trousers={}, shoes={},
                                        hair="short"))),
    ("character-tpose", dict(body="character", pose="t-pose-straight", verts=40_000, noise_mm=0.0,
                             garments={}, character=True)),
    ("character-tpose-clothed", dict(body="character", pose="t-pose-straight", verts=60_000, noise_mm=0.5,
                                     garments=dict(shirt=dict(sleeve="long", loose=0.02), trousers={}, shoes={}),
                                     character=True)),
)


# --------------------------------------------------------------------------------------
# Bodies and poses


@dataclass(frozen=True)
class Body:
    """A body at rest: the template's point set moved by its targets, and its bones."""

    points: np.ndarray         # (n_points, 3) every template point (vertices, joint cubes, helpers)
    vertices: np.ndarray       # (n_verts, 3) the body
    heads: np.ndarray          # (n_joints, 3)
    tails: np.ndarray          # (n_joints, 3)
    frames: np.ndarray         # (n_joints, 3, 3) rest frames (columns: local X, Y along, Z)
    parameters: np.ndarray
    parameter_names: tuple


def make_body(spec: dict, template) -> Body:
    """A body of the given macro parameters and stature (the height parameter is bisected)."""
    from scapekit.assets import bone_frame
    from scapekit.database import MACRO_PARAMETERS, age_value, target_weight_matrix

    names = tuple(MACRO_PARAMETERS) + tuple(m["name"] for m in template.targets.modifiers)
    row = np.zeros(len(names))
    row[:6] = [spec["gender"], float(age_value(spec["age"])), spec["muscle"], spec["weight"], 0.5,
               spec["proportions"]]
    row[6:9] = 1.0 / 3.0
    for name, value in spec.get("local", {}).items():
        row[names.index(name)] = value
    rig = template.skeleton("game_engine")

    def build(h):
        row[4] = h
        points = template.targets.apply(template.points, target_weight_matrix(row[None], names, template))[0]
        return points

    lo, hi = 0.0, 1.0
    for _ in range(18):
        mid = 0.5 * (lo + hi)
        points = build(mid)
        if np.ptp(points[:template.n_verts, 1]) < spec["height_m"]:
            lo = mid
        else:
            hi = mid
    points = build(0.5 * (lo + hi))
    heads, tails = rig.heads(points), rig.tails(points)
    return Body(points=points, vertices=points[:template.n_verts], heads=heads, tails=tails,
                frames=bone_frame(heads, tails, rig.roll), parameters=row.copy(), parameter_names=names)


def forward(body: Body, pose: np.ndarray, parents) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-relative bone rotations, translations and posed heads (NumPy, as
    :func:`scapekit.model.forward_kinematics`)."""
    from scipy.spatial.transform import Rotation

    Q = Rotation.from_rotvec(pose).as_matrix()
    A = body.frames @ Q @ np.swapaxes(body.frames, 1, 2)
    R = np.empty_like(A)
    posed = np.empty_like(body.heads)
    for j, p in enumerate(parents):
        if p < 0:
            R[j], posed[j] = A[j], body.heads[j]
        else:
            R[j] = R[p] @ A[j]
            posed[j] = R[p] @ (body.heads[j] - body.heads[p]) + posed[p]
    t = posed - np.einsum("jab,jb->ja", R, body.heads)
    return R, t, posed


def _model_axis(body, rig, bone, axis, angle):
    """θ entry turning ``bone`` by ``angle`` about a model-frame ``axis`` (at rest above it)."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return angle * (body.frames[rig.index(bone)].T @ axis)


def case_pose(name: str, body: Body, template) -> np.ndarray:
    """θ (n_joints, 3) of a named pose on this body's own skeleton.

    ``rest`` (the template's A-pose, upper arms ~40° from the vertical, elbows a little bent),
    ``t-pose`` (the template's), ``t-pose-straight`` (T with the elbows fully straight),
    ``a30`` / ``a45`` / ``a60`` (upper arms that far from the vertical), ``hands-hips``,
    ``hands-thighs`` (wrists placed there by inverse kinematics), ``legs-apart`` (thighs out
    by 13° each, arms at 50°).
    """
    rig = template.skeleton("game_engine")
    n = rig.n_joints
    pose = np.zeros((n, 3))
    arm = body.tails[rig.index("upperarm_l")] - body.heads[rig.index("upperarm_l")]
    rest_angle = np.arccos(-arm[1] / np.linalg.norm(arm))
    if name == "rest":
        return pose
    if name.startswith("t-pose"):
        pose = template.pose_axis_angles("t-pose")
        if name == "t-pose-straight":
            pose = _straighten_elbows(body, rig, pose)
        return pose
    if name.startswith("a") and name[1:].isdigit() or name == "legs-apart":
        angle = np.radians(50.0 if name == "legs-apart" else float(name[1:]))
        for side, sign in (("l", 1.0), ("r", -1.0)):
            pose[rig.index(f"upperarm_{side}")] = _model_axis(body, rig, f"upperarm_{side}", (0, 0, sign),
                                                              angle - rest_angle)
            pose[rig.index(f"lowerarm_{side}")] = [-0.3, 0.0, 0.0]  # straighter than rest
        if name == "legs-apart":
            for side, sign in (("l", 1.0), ("r", -1.0)):
                pose[rig.index(f"thigh_{side}")] = _model_axis(body, rig, f"thigh_{side}", (0, 0, sign),
                                                               np.radians(13.0))
                pose[rig.index(f"foot_{side}")] = _model_axis(body, rig, f"foot_{side}", (0, 0, -sign),
                                                              np.radians(13.0))
        return pose
    if name in ("hands-hips", "hands-thighs"):
        return _hands_on(body, rig, template, name)
    raise ValueError(f"unknown pose {name!r}")


def _straighten_elbows(body, rig, pose):
    """The lowerarm flexion that makes each forearm continue its upper arm (a straight arm)."""
    from scipy.optimize import minimize_scalar

    pose = pose.copy()
    for side in ("l", "r"):
        j = rig.index(f"lowerarm_{side}")
        u, h = rig.index(f"upperarm_{side}"), rig.index(f"hand_{side}")

        def bend(x):
            p = pose.copy()
            p[j] = [x, 0.0, 0.0]
            _, _, posed = forward(body, p, rig.parents)
            a, b = posed[j] - posed[u], posed[h] - posed[j]
            return -float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))

        pose[j] = [minimize_scalar(bend, bounds=(-1.5, 0.5), method="bounded").x, 0.0, 0.0]
    return pose


def _hands_on(body, rig, template, name):
    """Arms placed by inverse kinematics: the wrists on the sides of the hips (elbows out) or
    on the outer thighs (arms hanging)."""
    from scipy.optimize import minimize

    V = body.vertices
    pelvis = body.heads[rig.index("pelvis")]
    height = np.ptp(V[:, 1])
    pose = np.zeros((rig.n_joints, 3))
    for side, sign in (("l", 1.0), ("r", -1.0)):
        u, lo, hand = (rig.index(f"{b}_{side}") for b in ("upperarm", "lowerarm", "hand"))
        if name == "hands-hips":
            y = pelvis[1] + 0.06 * height
        else:
            y = pelvis[1] - 0.13 * height
        band = V[(np.abs(V[:, 1] - y) < 0.01) & (sign * V[:, 0] > 0.03) & (np.abs(V[:, 2] - pelvis[2]) < 0.12)]
        side_x = band[np.argmax(sign * band[:, 0])]
        target = side_x + np.array([sign * (0.035 if name == "hands-hips" else 0.03), 0.0, 0.0])
        shoulder = body.heads[u]

        def cost(x):
            p = pose.copy()
            p[u] = x[:3]
            p[lo] = [x[3], 0.0, 0.0]
            _, _, posed = forward(body, p, rig.parents)
            c = np.sum((posed[hand] - target) ** 2) + 1e-4 * np.sum(x ** 2)
            if name == "hands-hips":  # elbow out to the side, level with the back
                c += 4.0 * max(0.0, abs(shoulder[0]) + 0.16 - sign * posed[lo][0]) ** 2
                c += 4.0 * (posed[lo][2] - shoulder[2] + 0.02) ** 2
            return c

        best = None
        for start in ([0, 0, 0, -0.3], [0, 0, 0.6 * sign, 1.2], [0.5, 0, 0.3 * sign, 1.5], [-0.3, 0.3, -0.2 * sign, 0.3]):
            r = minimize(cost, np.asarray(start, float), method="Nelder-Mead",
                         options=dict(maxiter=4000, xatol=1e-5, fatol=1e-10))
            if best is None or r.fun < best.fun:
                best = r
        pose[u] = best.x[:3]
        pose[lo] = [best.x[3], 0.0, 0.0]
    return pose


# --------------------------------------------------------------------------------------
# Garments


@dataclass
class Dressed:
    """The dressed surface: a triangle mesh with per-vertex truth weights and labels."""

    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray        # (n, n_joints) float32
    labels: np.ndarray         # (n,) int8: SKIN, GARMENT, HAIR, SUPPORT
    garments: list = field(default_factory=list)

    def add(self, vertices, faces, weights, labels):
        offset = len(self.vertices)
        self.vertices = np.vstack([self.vertices, vertices])
        self.faces = np.vstack([self.faces, np.asarray(faces) + offset])
        self.weights = np.vstack([self.weights, weights]).astype(np.float32)
        self.labels = np.concatenate([self.labels, np.broadcast_to(labels, (len(vertices),)).astype(np.int8)])


def _clearance(V, N, radius=0.08, steps=20):
    """Free space in front of each vertex along its normal, capped at ``radius``: twice the
    first distance s at which the point v + s·n is nearer to some other body point than 0.8 s
    (half-way to whatever faces it)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(V)
    out = np.full(len(V), radius)
    for s in np.linspace(radius / steps, radius / 2, steps)[::-1]:
        d, _ = tree.query(V + s * N)
        out = np.where(d < 0.8 * s, 2 * s, out)
    return out


def _smooth(values, faces, mask, iterations=3):
    """A few rounds of neighbour averaging of ``values`` over the vertices in ``mask``."""
    import scipy.sparse as sp

    n = len(values)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    keep = mask[e[:, 0]] & mask[e[:, 1]]
    e = e[keep]
    A = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    deg = np.asarray(A.sum(axis=1)).ravel()
    for _ in range(iterations):
        avg = np.divide(A @ values, deg, out=values.copy(), where=deg > 0)
        values = np.where(mask & (deg > 0), 0.5 * values + 0.5 * avg, values)
    return values


def _along(points, head, tail):
    """Position of points along a bone: 0 at its head, 1 at its tail."""
    d = tail - head
    return (points - head) @ d / (d @ d)


def dress(body: Body, pose: np.ndarray, garments: dict, template, *, plinth=False) -> Dressed:
    """The posed body with its garments, hair and plinth (see the module docstring)."""
    from scapekit.geometry import vertex_normals
    from scapekit.geometry import linear_blend_skinning

    rig = template.skeleton("game_engine")
    names = rig.bone_names
    bi = {b: i for i, b in enumerate(names)}
    W = np.asarray(rig.weights.toarray(), dtype=np.float64)
    R, t, posed_heads = forward(body, pose, rig.parents)
    posed_tails = np.einsum("jab,jb->ja", R, body.tails) + t
    P = linear_blend_skinning(body.vertices, W, R, t)
    F = np.asarray(template.faces)
    N = vertex_normals(P, F)
    dominant = np.array(names)[np.argmax(W, axis=1)]
    y = P[:, 1]
    height = np.ptp(y)

    def group(*bones):
        return np.isin(dominant, bones)

    head_i, neck_i = bi["head"], bi["neck_01"]
    torso = group("spine_01", "spine_02", "spine_03", "clavicle_l", "clavicle_r", "pelvis")
    shoulder_y = posed_heads[bi["upperarm_l"]][1]
    waist_y = posed_heads[bi["spine_01"]][1] + 0.02 * height
    hip_y = posed_heads[bi["pelvis"]][1] - 0.04 * height
    offset = np.zeros(len(P))
    label = np.zeros(len(P), np.int8)
    listed = []

    shirt = garments.get("shirt")
    if shirt is not None:
        # "waist": tucked into a skirt (its top is at the waist), "hip": worn over trousers
        hem = {"waist": waist_y - 0.02 * height, "hip": hip_y}[shirt.get("hem", "hip")]
        covered = torso & (y > hem)
        sleeve = shirt.get("sleeve", "short")
        for side in ("l", "r"):
            ua = group(f"upperarm_{side}")
            u = _along(P, posed_heads[bi[f"upperarm_{side}"]], posed_tails[bi[f"upperarm_{side}"]])
            if sleeve == "none":
                covered &= ~(ua & (u > 0.08))
            elif sleeve == "short":
                covered |= ua & (u < 0.5)
            else:
                la = group(f"lowerarm_{side}")
                v = _along(P, posed_heads[bi[f"lowerarm_{side}"]], posed_tails[bi[f"lowerarm_{side}"]])
                covered |= ua | (la & (v < 0.85))
        tight, loose = shirt.get("tight", 0.004), shirt.get("loose", 0.02)
        drape = np.clip((shoulder_y - y) / max(shoulder_y - hem, 1e-6), 0.0, 1.0) ** 1.5
        d = tight + (loose - tight) * drape
        arms = group("upperarm_l", "upperarm_r", "lowerarm_l", "lowerarm_r")
        d = np.where(arms, shirt.get("sleeve_loose", 0.012), d)
        offset = np.where(covered, np.maximum(offset, d), offset)
        label[covered] = GARMENT
        listed.append(f"shirt ({sleeve} sleeves)")

    trousers = garments.get("trousers")
    if trousers is not None:
        legs = group("thigh_l", "thigh_r", "calf_l", "calf_r", "pelvis")
        covered = legs & (y < waist_y + 0.01)
        if trousers.get("length") == "shorts":
            for side in ("l", "r"):
                calf = group(f"calf_{side}")
                th = group(f"thigh_{side}")
                u = _along(P, posed_heads[bi[f"thigh_{side}"]], posed_tails[bi[f"thigh_{side}"]])
                covered &= ~calf & ~(th & (u > 0.7))
        else:
            for side in ("l", "r"):
                v = _along(P, posed_heads[bi[f"calf_{side}"]], posed_tails[bi[f"calf_{side}"]])
                covered &= ~(group(f"calf_{side}") & (v > 0.93))
        tight, loose = trousers.get("tight", 0.005), trousers.get("loose", 0.018)
        drape = np.clip((hip_y - y) / max(hip_y - 0.05, 1e-6), 0.0, 1.0)
        d = tight + (loose - tight) * drape
        offset = np.where(covered, np.maximum(offset, d), offset)
        label[covered] = GARMENT
        listed.append("shorts" if trousers.get("length") == "shorts" else "trousers")

    if garments.get("shoes") is not None:
        feet = group("foot_l", "foot_r", "ball_l", "ball_r") | (group("calf_l", "calf_r") & (y < 0.06 * height))
        d = np.where(N[:, 1] < -0.5, 0.018, 0.009)
        offset = np.where(feet, np.maximum(offset, d), offset)
        label[feet] = GARMENT
        listed.append("shoes")

    hair = garments.get("hair")
    head_h, head_t = posed_heads[head_i], posed_tails[head_i]
    up = (head_t - head_h) / np.linalg.norm(head_t - head_h)
    forward_dir = R[head_i] @ np.array([0.0, 0.0, 1.0])
    centre = head_h + 0.45 * (head_t - head_h)
    rel = P - centre
    if hair is not None:
        headish = group("head", "neck_01")
        top = rel @ up
        front = rel @ forward_dir
        scalp = headish & (((top > 0.035) & ~((front > 0.03) & (top < 0.075))) | ((front < -0.02) & (top > -0.01)))
        if hair in ("bob", "long"):
            scalp |= headish & (front < 0.0) & (top > -0.065) & (np.abs(rel @ (R[head_i] @ [1.0, 0, 0])) < 0.09)
        d = np.where(top > 0.06, 0.025, 0.016)
        offset = np.where(scalp, np.maximum(offset, d), offset)
        label[scalp] = HAIR
        listed.append({"short": "short hair", "bob": "bob", "long": "long hair"}[hair])

    moved = offset > 0
    if moved.any():
        offset = _smooth(offset, F, moved)
        offset = np.minimum(offset, 0.45 * _clearance(P, N))
        offset[~moved] = 0.0
    V = P + offset[:, None] * N
    weights = W.copy()

    keep_face = np.ones(len(F), bool)
    out = Dressed(vertices=V, faces=F, weights=weights.astype(np.float32), labels=label, garments=listed)
    skirt = garments.get("skirt")
    extra = []
    if skirt is not None:
        top_y = waist_y
        knee_y = max(posed_heads[bi["calf_l"]][1], posed_heads[bi["calf_r"]][1])
        hem_y = knee_y + 0.05 * height
        lower = group("pelvis", "thigh_l", "thigh_r", "calf_l", "calf_r", "spine_01")
        ring_v, ring_w = _skirt_rings(P, W, lower, top_y, hem_y, skirt.get("flare", 0.05),
                                      ease=skirt.get("ease", 0.008))
        covered = lower & (y < top_y - 0.004) & (y > hem_y + 0.004)
        keep_face &= ~covered[F].all(axis=1)
        extra.append((ring_v, _tube_faces(*ring_v.shape[:2]), ring_w, GARMENT))
        listed.append("skirt")
    if hair == "long":
        tube_v, root = _hair_curtain(P, N, posed_heads, bi, height)
        tube_w = np.broadcast_to(W[root], (tube_v.shape[0] * tube_v.shape[1], W.shape[1]))
        extra.append((tube_v, _tube_faces(*tube_v.shape[:2], closed_end=True), tube_w, HAIR))
    out.faces = F[keep_face]
    for verts, faces, w, lab in extra:
        out.add(verts.reshape(-1, 3), faces, w, lab)
    if plinth:
        box_v, box_f = _box(out.vertices, P)
        out.add(box_v, box_f, np.zeros((len(box_v), W.shape[1])), SUPPORT)
        listed.append("plinth")
    return _compact(out), P, posed_heads


def _compact(d: Dressed) -> Dressed:
    used = np.zeros(len(d.vertices), bool)
    used[d.faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return Dressed(d.vertices[used], remap[d.faces], d.weights[used], d.labels[used], d.garments)


def _skirt_rings(P, W, lower, top_y, hem_y, flare, *, ease=0.008, n_rings=28, n_around=120):
    """Rings of a skirt hanging from ``top_y`` to ``hem_y``: per height, the convex hull of the
    legs' cross-section grown radially by an ease that flares towards the hem. Returns the ring
    points (n_rings, n_around, 3) and their truth weights (n_rings · n_around, n_joints)."""
    from scipy.spatial import ConvexHull

    rings, weights = [], []
    centre = None
    for k, yk in enumerate(np.linspace(top_y, hem_y, n_rings)):
        s = (top_y - yk) / (top_y - hem_y)
        sel = np.flatnonzero(lower & (np.abs(P[:, 1] - yk) < 0.012))
        xz = P[sel][:, [0, 2]]
        hull = ConvexHull(xz)
        loop = sel[hull.vertices]              # counter-clockwise in (x, z)
        poly = P[loop][:, [0, 2]]
        if centre is None:
            centre = poly.mean(axis=0)
        c = np.r_[centre[0], poly.mean(axis=0)[1]]
        grow = ease + flare * s ** 1.3
        ring, w = [], []
        for phi in np.linspace(0.0, 2 * np.pi, n_around, endpoint=False):
            direction = np.array([np.sin(phi), np.cos(phi)])   # phi = 0 faces +z (front)
            a, b, tt, point = _ray_polygon(c, direction, poly)
            ring.append([point[0] + grow * direction[0], yk, point[1] + grow * direction[1]])
            w.append((1 - tt) * W[loop[a]] + tt * W[loop[b]])
        rings.append(ring)
        weights.extend(w)
    return np.asarray(rings), np.asarray(weights)


def _ray_polygon(c, direction, poly):
    """Where the ray c + s·direction leaves a convex polygon: edge (a, b), parameter t, point."""
    n = len(poly)
    best = None
    for a in range(n):
        b = (a + 1) % n
        p, q = poly[a], poly[b]
        e = q - p
        M = np.array([[direction[0], -e[0]], [direction[1], -e[1]]])
        det = np.linalg.det(M)
        if abs(det) < 1e-12:
            continue
        s, tt = np.linalg.solve(M, p - c)
        if s > 0 and -1e-9 <= tt <= 1 + 1e-9 and (best is None or s < best[0]):
            best = (s, a, b, float(np.clip(tt, 0.0, 1.0)))
    s, a, b, tt = best
    return a, b, tt, c + s * direction


def _tube_faces(n_rings, n_around, closed_end=False):
    """Triangles joining consecutive rings (outward for counter-clockwise rings seen from above,
    hanging downwards); ``closed_end`` caps the last ring with a fan to its first point."""
    faces = []
    for k in range(n_rings - 1):
        for i in range(n_around):
            a, b = k * n_around + i, k * n_around + (i + 1) % n_around
            c, d = a + n_around, b + n_around
            faces += [[a, c, b], [b, c, d]]
    if closed_end:
        last = (n_rings - 1) * n_around
        for i in range(1, n_around - 1):
            faces.append([last, last + i + 1, last + i])
    return np.asarray(faces)


def _hair_curtain(P, N, heads, bi, height, *, half_width=0.075, half_depth=0.022, n_rings=18, n_around=40):
    """Long hair: an elliptical tube from the back of the head down over the nape to the upper
    back, its front touching the body. Returns rings (n_rings, n_around, 3) and the scalp
    vertex it hangs from."""
    head = heads[bi["head"]]
    top_y = head[1] + 0.06
    bottom_y = heads[bi["spine_03"]][1] + 0.05 * height
    mid = np.abs(P[:, 0] - head[0]) < 0.04
    rings = []
    for yk in np.linspace(top_y, bottom_y, n_rings):
        band = P[mid & (np.abs(P[:, 1] - yk) < 0.015)]
        back_z = band[:, 2].min()
        cz = back_z - half_depth - 0.003
        ring = []
        for phi in np.linspace(0.0, 2 * np.pi, n_around, endpoint=False):
            ring.append([head[0] + half_width * np.sin(phi), yk, cz + half_depth * np.cos(phi)])
        rings.append(ring)
    rings = np.asarray(rings)
    # the scalp vertex nearest the top of the curtain, on the head
    top = rings[0].mean(axis=0)
    root = int(np.argmin(np.linalg.norm(P - top, axis=1)))
    return rings, root


def _box(V, P, size=0.7, height=0.12, subdivisions=24):
    """A plinth: a box under the body's feet, its top at the lowest body point."""
    floor = V[:, 1].min()
    cx, cz = P[:, 0].mean(), P[:, 2].mean()
    g = np.linspace(-0.5, 0.5, subdivisions + 1)
    faces, verts = [], []

    def grid(origin, du, dv):
        base = len(verts)
        for a in g:
            for b in g:
                verts.append(origin + a * du + b * dv)
        m = subdivisions + 1
        for i in range(subdivisions):
            for j in range(subdivisions):
                p, q, r, s = base + i * m + j, base + (i + 1) * m + j, base + i * m + j + 1, base + (i + 1) * m + j + 1
                faces.extend([[p, q, r], [r, q, s]])

    c = np.array([cx, floor - height / 2, cz])
    X, Y, Z = np.array([size, 0, 0]), np.array([0, height, 0]), np.array([0, 0, size])
    for axis, du, dv in ((Y, Z, X), (-Y, X, Z), (X, Y, Z), (-X, Z, Y), (Z, X, Y), (-Z, Y, X)):
        grid(c + axis / 2, du, dv)
    verts = np.asarray(verts)
    faces = np.asarray(faces)
    # weld the shared edges of the six grids
    keys = np.round(verts / 1e-6).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return verts[first], inverse.ravel()[faces]


# --------------------------------------------------------------------------------------
# Cases


@dataclass(frozen=True)
class ClothedCase:
    name: str
    vertices: np.ndarray         # scan, file frame and units
    faces: np.ndarray
    truth: dict                  # arrays of the truth file
    entry: dict                  # manifest entry


def truth_at(points, source_vertices, source_faces, source_weights, source_labels):
    """Truth weights and labels at points on (or near) the dressed surface: the barycentric
    interpolation of its per-vertex weights at each point's closest point, and the label of
    that triangle's nearest corner."""
    from scapekit.rig import closest_triangle_barycentrics

    face, bary, _ = closest_triangle_barycentrics(points, source_vertices, source_faces)
    corners = source_faces[face]
    weights = np.einsum("nk,nkj->nj", bary, source_weights[corners].astype(np.float64))
    labels = source_labels[corners[np.arange(len(face)), np.argmax(bary, axis=1)]]
    return weights, labels


def make_case(name: str, spec: dict, seed: int, template, *, scale: float = 1.0) -> ClothedCase:
    """One clothed scan and its truth."""
    from scapekit.synthetic import degrade, jitter_on_surface, model_to_file, refine_to

    rig = template.skeleton("game_engine")
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]
    body = make_body(BODIES[spec["body"]], template)
    pose = case_pose(spec["pose"], body, template)
    dressed, true_body, true_joints = dress(body, pose, spec.get("garments", {}), template,
                                            plinth=spec.get("plinth", False))
    target = max(int(round(spec.get("verts", 60_000) * scale)), len(dressed.vertices) + 1000)
    # the bare benchmark's re-topologising without its Delaunay flips, which need a closed
    # surface (a skirt's hem, the legs under it and a hem strip leave boundaries)
    V, F = refine_to(dressed.vertices, dressed.faces, target, streams[0])
    V = jitter_on_surface(V, F, dressed.vertices, dressed.faces, streams[0])
    V, F = degrade(V, F, streams[1], noise_mm=spec.get("noise_mm", 0.0), holes=spec.get("holes", 0),
                   floor=dressed.vertices[:, 1].min(), head=true_joints[rig.index("head")])
    yaw = float(streams[2].uniform(-np.pi, np.pi))
    units, up = spec.get("units", "m"), spec.get("up", "y")
    labels = truth_at(V, dressed.vertices, dressed.faces, dressed.weights, dressed.labels)[1]
    truth = {
        "true_joints": true_joints, "true_body": true_body, "rest_joints": body.heads,
        "pose": pose, "parameters": body.parameters,
        "source_vertices": dressed.vertices, "source_faces": dressed.faces.astype(np.int32),
        "source_weights": dressed.weights.astype(np.float32), "source_labels": dressed.labels,
    }
    shares = {LABELS[k]: float(np.mean(labels == k)) for k in range(4)}
    entry = {
        "name": name, "file": f"{name}.ply", "truth": f"{name}.truth.npz", "seed": seed,
        "body": spec["body"], "pose": spec["pose"], "garments": dressed.garments,
        "skirt": "skirt" in dressed.garments, "character": bool(spec.get("character", False)),
        "n_scan_verts": int(len(V)), "n_scan_faces": int(len(F)), "noise_mm": spec.get("noise_mm", 0.0),
        "holes": spec.get("holes", 0), "units": units, "up": up, "yaw": yaw,
        "yaw_deg": float(np.degrees(yaw)), "height_m": float(np.ptp(true_body[:, 1])),
        "label_shares": shares,
    }
    return ClothedCase(name, model_to_file(V, yaw, up, units), F.astype(np.int64), truth, entry)


def write_case(case: ClothedCase, out: Path) -> None:
    import trimesh

    from scapekit._io import atomic_write_bytes

    mesh = trimesh.Trimesh(case.vertices, case.faces, process=False)
    atomic_write_bytes(out / case.entry["file"], mesh.export(file_type="ply"))
    with open(out / case.entry["truth"], "wb") as f:
        np.savez_compressed(f, **case.truth)


def load_case_truth(path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def render(case: ClothedCase, path: Path) -> None:
    """A front and side picture of the scan, coloured by truth label (skin, garment, hair)."""
    from scapekit.synthetic import file_to_model
    from scapekit.viz.render import render_png

    e = case.entry
    V = file_to_model(case.vertices, e["yaw"], e["up"], e["units"])
    t = case.truth
    labels = truth_at(V, t["source_vertices"], t["source_faces"], t["source_weights"], t["source_labels"])[1]
    palette = np.array([[0.85, 0.68, 0.58], [0.25, 0.42, 0.75], [0.35, 0.2, 0.1], [0.6, 0.6, 0.6]])
    render_png(path, V, case.faces, vertex_colors=palette[labels], views=("front", "left"), height=640)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--only", nargs="*")
    parser.add_argument("--scale", type=float, default=1.0, help="multiply every vertex count")
    parser.add_argument("--first-seed", type=int, default=3000)
    parser.add_argument("--render", action="store_true", help="also write <name>.png (truth labels)")
    args = parser.parse_args(argv)

    from scapekit import __version__
    from scapekit._io import atomic_write_bytes
    from scapekit.assets import load_template

    template = load_template()
    args.out.mkdir(parents=True, exist_ok=True)
    manifest_path = args.out / "manifest.json"
    old = json.loads(manifest_path.read_text())["cases"] if manifest_path.is_file() else []
    entries = {e["name"]: e for e in old}
    known = [n for n, _ in CASES]
    for name in args.only or []:
        if name not in known:
            parser.error(f"--only {name}: no such case ({', '.join(known)})")
    start = time.perf_counter()
    for k, (name, spec) in enumerate(CASES):
        if args.only and name not in args.only:
            continue
        tic = time.perf_counter()
        case = make_case(name, spec, args.first_seed + k, template, scale=args.scale)
        write_case(case, args.out)
        if args.render:
            render(case, args.out / f"{name}.png")
        case.entry["seconds"] = round(time.perf_counter() - tic, 1)
        entries[name] = case.entry
        print(f"  {name}: {case.entry['n_scan_verts']} verts, {', '.join(case.entry['garments']) or 'bare'}, "
              f"{case.entry['height_m']:.2f} m, in {case.entry['seconds']:.1f} s", flush=True)
    manifest = {
        "schema_version": SCHEMA_VERSION, "generator": "bench/clothing.py", "scapekit_version": __version__,
        "labels": list(LABELS),
        "frames": ("truth arrays: metres, model frame (Y up, facing +Z, no yaw); scan files: model frame "
                   "turned by yaw about Y, then for up='z' (x, y, z) -> (x, -z, y), then in 'units'"),
        "cases": [entries[n] for n in known if n in entries],
    }
    atomic_write_bytes(manifest_path, (json.dumps(manifest, indent=2) + "\n").encode())
    print(f"\n{len(manifest['cases'])} cases in {manifest_path} ({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()

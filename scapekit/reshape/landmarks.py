"""Body landmarks and body parts, found once on the template and carried to any body or scan.

Landmarks are rows of a sparse matrix ``L`` (n_landmarks, n_verts): ``L @ vertices`` places
them on any body with the template's vertex order. They are found once, by geometric rules on
the template (highest vertex, most anterior chest point in a band, narrowest torso level, ...;
see :func:`template_landmarks`), never by hand-picked indices. Surface landmarks are single
vertices; joints (hip, knee, ankle, shoulder, elbow, wrist, neck, head) lie inside the body, so
each is a small affine combination of the surface ring around it that reproduces the rig's
joint on the template exactly. :func:`landmarks_on_scan` carries them onto a scan through the
model fitted to it.

Body parts (:data:`PARTS`: torso, head and neck, each arm, each leg) label every triangle, from
the rig's dominant bone on the template (:func:`template_face_parts`) and, on a scan, from the
model triangle matched to each scan triangle (:func:`face_parts_on_scan`). A girth cuts only
the parts it is defined on, which is how arms are kept out of a chest girth even where they
touch the torso.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from .._checks import as_array, as_faces, as_points
from ..errors import BadInputError

__all__ = ["Landmarks", "PARTS", "template_landmarks", "landmarks_on_scan", "template_face_parts",
           "face_parts_on_scan"]

_ROWS = "the landmarks' vertex count"  # what fixes the vertex count, for input-check messages
_SIDES = ("l", "r")
_ARM_BONES = ("upperarm", "lowerarm", "hand", "thumb", "index", "middle", "ring", "pinky")
_LEG_BONES = ("thigh", "calf", "foot", "ball")

#: Body parts, in the order of the integer labels of :func:`template_face_parts` (−1: none).
PARTS = ("torso", "head", "arm_l", "arm_r", "leg_l", "leg_r")


@dataclass(frozen=True, eq=False)
class Landmarks:
    """Named points of a body, each a fixed linear combination of its vertices.

    Attributes
    ----------
    names : tuple of str, length n_landmarks
    matrix : (n_landmarks, n_verts) sparse CSR matrix
        Row ``k`` holds the weights (summing to one) of the vertices whose combination is
        landmark ``k``, so ``matrix @ vertices`` is the (n_landmarks, 3) array of landmark
        positions of any body with this vertex order (metres).

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> lm = Landmarks(("a",), sp.csr_matrix(np.array([[0.5, 0.5, 0.0]])))
    >>> lm.positions(np.eye(3))[0].tolist()
    [0.5, 0.5, 0.0]
    """

    names: tuple[str, ...]
    matrix: sp.csr_matrix

    def __post_init__(self):
        matrix = sp.csr_matrix(self.matrix, dtype=np.float64)
        if matrix.shape[0] != len(self.names):
            raise BadInputError(f"landmark matrix has {matrix.shape[0]} rows for "
                                f"{len(self.names)} names")
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "matrix", matrix)

    @property
    def n_landmarks(self) -> int:
        return len(self.names)

    @property
    def n_verts(self) -> int:
        """Number of vertices of the bodies these landmarks live on."""
        return self.matrix.shape[1]

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no landmark {name!r}") from None

    def positions(self, vertices: np.ndarray) -> np.ndarray:
        """Landmark positions ``matrix @ vertices``, (n_landmarks, 3), in the vertices' units."""
        return self.matrix @ as_points(vertices, "vertices", n=self.n_verts, rows=_ROWS)

    def transfer(self, correspondence) -> "Landmarks":
        """The same landmarks on another mesh, given how its points interpolate this one's.

        Parameters
        ----------
        correspondence : (n_verts, n_scan_verts) sparse matrix
            Row ``i`` expresses this body's vertex ``i`` as a combination of the other
            mesh's vertices (e.g. barycentric weights of its closest scan triangle).

        Returns
        -------
        Landmarks
            With a (n_landmarks, n_scan_verts) matrix, ``matrix @ correspondence``.
        """
        correspondence = sp.csr_matrix(correspondence)
        if correspondence.shape[0] != self.n_verts:
            raise BadInputError(f"correspondence should have {self.n_verts} rows (one per "
                                f"vertex), got shape {correspondence.shape}")
        return Landmarks(self.names, (self.matrix @ correspondence).tocsr())


def template_landmarks(template=None) -> Landmarks:
    """The landmarks of the measurements, found by geometric rules on the template.

    Parameters
    ----------
    template : scapekit.assets.Template, optional
        Defaults to the packaged template (then the result is computed once and cached).

    Returns
    -------
    Landmarks
        On the template's n_verts vertices. The rules (template frame: metres, Y up, facing
        +Z, left = +x, H = template height):

        ``head_top``
            the highest vertex (where the crown is looked for).
        ``heel_*``, ``ball_*``
            the lowest vertex of each foot behind / in front of the ankle joint.
        ``sole_*``
            the sole vertex (within 5 mm of the floor) horizontally nearest the ankle.
        ``navel``
            the belly button: on the front midline between 0.55 H and 0.65 H, the point
            deepest below the chord of the profile 4 cm above and below it.
        ``navel_back``, ``chest_back``
            the back midline at the navel's / nipples' height, linearly interpolated between
            the two back-midline vertices that bracket that height.
        ``nipple_*``
            the bust points: the most anterior torso vertex between 0.70 H and 0.76 H and at
            least 4 cm off the midline.
        ``waist_*``
            the natural waist, ISO 8559-1's waist level (midway between the lowest rib and the
            iliac crest, where the torso is narrowest): the level of the smallest torso girth
            between 5 cm above the hip joints and 5 cm below the bust points, and on it the
            lateral extreme of each side.
        ``buttock_*``
            the greatest posterior protrusion of each buttock (the hip girth's level): the
            rearmost torso/thigh vertex between 3 and 12 cm off the midline and from 15 cm
            below to 5 cm above the hip joints.
        ``crotch``
            the lowest midline vertex between the legs (below 0.6 H): where the inside-leg
            measurement starts.
        ``hip_*``
            the lateral extreme (greater trochanter) within 1.5 cm of the hip joint's height.
        ``shoulder_*``
            the shoulder point (acromion): the highest vertex within 3 cm, horizontally, of
            the shoulder joint.
        ``hip_joint_*``, ``knee_*``, ``ankle_*``, ``shoulder_joint_*``, ``elbow_*``,
        ``wrist_*``, ``neck_joint``, ``head_joint``
            the rig's joints (``thigh``, ``calf``, ``foot``, ``upperarm``, ``lowerarm``,
            ``hand``, ``neck_01``, ``head`` heads), each as an affine combination of the surface
            ring around it (see :func:`_ring_combination`) that reproduces the joint on the
            template exactly.
        ``palm_*``
            likewise, the midpoint of the wrist and the middle finger's knuckle.
    """
    from ..assets import load_template

    if template is None or template is load_template():
        return _default_landmarks()
    return _find_landmarks(template)


@lru_cache(maxsize=1)
def _default_landmarks() -> Landmarks:
    from ..assets import load_template

    return _find_landmarks(load_template())


def _dominant_bones(template) -> np.ndarray:
    rig = template.skeleton("game_engine")
    dominant = np.asarray(rig.weights.argmax(axis=1)).ravel()
    return np.array(rig.bone_names)[dominant]


def _find_landmarks(template) -> Landmarks:
    """The template's landmarks (:class:`Landmarks`), found by one rule each.

    Long (about 120 lines) on purpose: the rules read one after another, as a reader checks
    them against ``docs/measurements.md``'s figure, and they share the template's masks and
    profiles (sides, midline, arm and leg vertices, the midline front and back profiles, the
    joint heads); split apart they would pass a dozen arrays between functions and hide the
    order.
    """
    from .girths import convex_girth, plane_section

    V = np.asarray(template.vertices, dtype=np.float64)
    n_verts = len(V)
    x, y, z = V.T
    floor, top = y.min(), y.max()
    H = top - floor
    rig = template.skeleton("game_engine")
    heads = dict(zip(rig.bone_names, rig.heads(template.points)))
    bone_of = _dominant_bones(template)
    is_arm = np.array([n.split("_")[0] in _ARM_BONES for n in bone_of])
    is_leg = np.array([n.split("_")[0] in _LEG_BONES for n in bone_of])
    side_mask = {}
    for s, group in (("l", "left"), ("r", "right")):
        side_mask[s] = np.zeros(n_verts, bool)
        side_mask[s][template.groups[group]] = True
    mid = np.zeros(n_verts, bool)
    mid[template.groups["mid"]] = True
    midline = mid & (np.abs(x) < 1e-9)
    spine_z = heads["spine_01"][2]
    rows: dict[str, dict[int, float]] = {}

    def vertex(mask, score) -> dict[int, float]:
        candidates = np.flatnonzero(mask)
        if len(candidates) == 0:
            raise BadInputError("the template has no vertex where a landmark rule looks")
        return {int(candidates[np.argmax(score[candidates])]): 1.0}

    rows["head_top"] = vertex(np.ones(n_verts, bool), y)

    # Midline front profile (belly) and back profile, sorted by height.
    front = np.flatnonzero(midline & (z > spine_z))
    front = front[np.argsort(y[front])]
    band = front[(y[front] > floor + 0.55 * H) & (y[front] < floor + 0.65 * H)]
    chord = 0.5 * (np.interp(y[band] - 0.04, y[front], z[front])
                   + np.interp(y[band] + 0.04, y[front], z[front]))
    navel = int(band[np.argmin(z[band] - chord)])
    rows["navel"] = {navel: 1.0}
    back = np.flatnonzero(midline & (z < spine_z) & (y > floor + 0.45 * H) & (y < floor + 0.85 * H))

    def back_at(height) -> dict[int, float]:
        below, above = back[y[back] <= height], back[y[back] > height]
        lo, hi = below[np.argmax(y[below])], above[np.argmin(y[above])]
        t = (height - y[lo]) / (y[hi] - y[lo])
        return {int(lo): 1.0 - t, int(hi): t}

    rows["navel_back"] = back_at(y[navel])
    rows["crotch"] = vertex(midline & (y < floor + 0.6 * H) & (y > floor + 0.3 * H), -y)

    joint_names = {"hip_joint": "thigh", "knee": "calf", "ankle": "foot", "shoulder_joint": "upperarm",
                   "elbow": "lowerarm", "wrist": "hand"}
    for s in _SIDES:
        side = side_mask[s]
        sign = 1.0 if s == "l" else -1.0
        lateral = sign * x
        rows[f"nipple_{s}"] = vertex(
            side & ~is_arm & (lateral > 0.04) & (y > floor + 0.70 * H) & (y < floor + 0.76 * H), z)
        hip_y = heads[f"thigh_{s}"][1]
        rows[f"hip_{s}"] = vertex(side & ~is_arm & (np.abs(y - hip_y) < 0.015), lateral)
        rows[f"buttock_{s}"] = vertex(side & ~is_arm & (lateral > 0.03) & (lateral < 0.12)
                                      & (y > hip_y - 0.15) & (y < hip_y + 0.05), -z)
        shoulder = heads[f"upperarm_{s}"]
        horizontal = np.hypot(x - shoulder[0], z - shoulder[2])
        rows[f"shoulder_{s}"] = vertex(side & (horizontal < 0.03), y)

        ankle = heads[f"foot_{s}"]
        foot = side & np.isin(bone_of, [f"foot_{s}", f"ball_{s}"])
        rows[f"heel_{s}"] = vertex(foot & (z < ankle[2]), -y)
        rows[f"ball_{s}"] = vertex(foot & (z > ankle[2]), -y)
        sole = foot & (y < floor + 0.005)
        rows[f"sole_{s}"] = vertex(sole, -np.hypot(x - ankle[0], z - ankle[2]))

        def bones(*names):
            return side & np.isin(bone_of, [f"{n}_{s}" for n in names])

        rings = {
            "hip_joint": (side & ~is_arm, heads[f"calf_{s}"] - heads[f"thigh_{s}"], 0.15),
            "knee": (bones("thigh", "calf"), heads[f"foot_{s}"] - heads[f"thigh_{s}"], 0.12),
            "ankle": (bones("calf", "foot"), heads[f"foot_{s}"] - heads[f"calf_{s}"], 0.10),
            "shoulder_joint": (bones("upperarm", "clavicle"),
                               heads[f"lowerarm_{s}"] - heads[f"upperarm_{s}"], 0.10),
            "elbow": (bones("upperarm", "lowerarm"),
                      heads[f"hand_{s}"] - heads[f"upperarm_{s}"], 0.10),
            "wrist": (bones("lowerarm", "hand"), heads[f"hand_{s}"] - heads[f"lowerarm_{s}"],
                      0.08),
        }
        for name, (mask, axis, radius) in rings.items():
            rows[f"{name}_{s}"] = _ring_combination(V, mask, heads[f"{joint_names[name]}_{s}"],
                                                    axis, radius)
        palm = 0.5 * (heads[f"hand_{s}"] + heads[f"middle_01_{s}"])
        rows[f"palm_{s}"] = _ring_combination(V, bones("hand"), palm,
                                              heads[f"middle_01_{s}"] - heads[f"hand_{s}"], 0.08)

    nipples_y = 0.5 * sum(y[next(iter(rows[f"nipple_{s}"]))] for s in _SIDES)
    rows["chest_back"] = back_at(nipples_y)

    neck_axis = heads["head"] - heads["neck_01"]
    neck_bones = np.isin(bone_of, ["neck_01", "head", "spine_03"])
    rows["neck_joint"] = _ring_combination(V, neck_bones, heads["neck_01"], neck_axis, 0.08)
    rows["head_joint"] = _ring_combination(V, np.isin(bone_of, ["neck_01"]), heads["head"], neck_axis, 0.07,
                                           half_thickness=0.03)

    # The natural waist: the narrowest torso section between the hip joints and the bust.
    torso_faces = np.flatnonzero((~is_arm & ~is_leg)[template.faces].all(axis=1))
    hip_y = max(heads["thigh_l"][1], heads["thigh_r"][1])
    levels = np.arange(hip_y + 0.05, nipples_y - 0.05, 0.005)
    up = np.array([0.0, 1.0, 0.0])
    girths = [convex_girth(plane_section(V, template.faces, [0.0, level, 0.0], up, subset=torso_faces), up)
              for level in levels]
    waist_y = levels[int(np.argmin(girths))]
    for s in _SIDES:
        lateral = (1.0 if s == "l" else -1.0) * x
        rows[f"waist_{s}"] = vertex(side_mask[s] & ~is_arm & ~is_leg & (np.abs(y - waist_y) < 0.01), lateral)

    names = tuple(rows)
    r = np.repeat(np.arange(len(names)), [len(rows[n]) for n in names])
    c = np.concatenate([list(rows[n].keys()) for n in names])
    w = np.concatenate([list(rows[n].values()) for n in names])
    return Landmarks(names, sp.csr_matrix((w, (r, c)), shape=(len(names), n_verts)))


def _ring_combination(V, mask, joint, axis, radius, half_thickness=0.015) -> dict[int, float]:
    """A joint inside a limb as an affine combination of the surface ring around it.

    The ring is the masked vertices within ``half_thickness`` of the plane through ``joint``
    normal to ``axis`` and within ``radius`` of the joint. Its weights are the smallest
    change of uniform weights u that reproduces the joint: minimise ‖w − u‖² subject to
    Σ w = 1 and Σ w v = joint, i.e. w = u + Aᵀ(AAᵀ)⁻¹(b − Au) with A = [vᵀ; 1ᵀ]. Being
    affine, the combination follows the ring when the body is moved, scaled or reshaped.
    """
    axis = axis / np.linalg.norm(axis)
    offset = V - joint
    ring = np.flatnonzero(mask & (np.abs(offset @ axis) < half_thickness)
                          & (np.linalg.norm(offset, axis=1) < radius))
    if len(ring) < 4:
        raise BadInputError("the template has too few vertices around a joint landmark")
    A = np.vstack([V[ring].T, np.ones(len(ring))])
    u = np.full(len(ring), 1.0 / len(ring))
    b = np.append(joint, 1.0)
    w = u + A.T @ np.linalg.solve(A @ A.T, b - A @ u)
    return {int(i): float(wi) for i, wi in zip(ring, w)}


def landmarks_on_scan(landmarks: Landmarks, model_vertices, scan_vertices, scan_faces) -> Landmarks:
    """Carry landmarks from a fitted model (template topology) onto the scan it fits.

    Every model vertex a landmark uses is replaced by its closest point on the scan surface,
    written as the barycentric weights of that scan triangle (libigl's exact closest point, via
    :func:`scapekit.rig.closest_triangle_barycentrics`). A single-vertex landmark thus becomes
    the scan point closest to it; a joint, an affine combination of a ring of model vertices,
    becomes the same combination of their scan projections, so it stays inside the scan's limb
    rather than being pulled onto its surface.

    Parameters
    ----------
    landmarks : Landmarks
        On the model's n_verts vertices (e.g. :func:`template_landmarks`).
    model_vertices : (n_verts, 3) float array
        The model fitted to (and standing in the frame of) the scan, metres.
    scan_vertices : (n_scan_verts, 3) float array
    scan_faces : (n_scan_faces, 3) int array

    Returns
    -------
    Landmarks
        With a (n_landmarks, n_scan_verts) matrix: ``landmarks.positions(scan_vertices)``
        places them on the scan (and on any reshape of it, same vertex order).
    """
    from ..rig import closest_triangle_barycentrics

    model_vertices = as_points(model_vertices, "model_vertices", n=landmarks.n_verts, rows=_ROWS)
    scan_vertices = as_points(scan_vertices, "scan_vertices", axis="n_scan_verts")
    scan_faces = as_faces(scan_faces, len(scan_vertices), "scan_faces")
    used = np.unique(landmarks.matrix.indices)
    face, bary, _ = closest_triangle_barycentrics(model_vertices[used], scan_vertices, scan_faces)
    correspondence = sp.csr_matrix(
        (bary.ravel(), (np.repeat(used, 3), scan_faces[face].ravel())),
        shape=(landmarks.n_verts, len(scan_vertices)),
    )
    return landmarks.transfer(correspondence)


def template_face_parts(template=None) -> np.ndarray:
    """The body part (:data:`PARTS` index) of each template triangle, from the rig's weights.

    A vertex belongs to the part of its dominant bone (``game_engine`` rig): head and neck
    (``neck_01``, ``head``), each arm (``upperarm`` to the fingertips), each leg (``thigh`` to
    ``ball``), the torso otherwise (pelvis, spine, clavicles). A triangle takes the part two
    or three of its corners share, else its first corner's.

    Returns
    -------
    (n_faces,) int8 array
    """
    from ..assets import load_template

    if template is None or template is load_template():
        return _default_face_parts()
    return _face_parts(template)


@lru_cache(maxsize=1)
def _default_face_parts() -> np.ndarray:
    from ..assets import load_template

    return _face_parts(load_template())


def _face_parts(template) -> np.ndarray:
    bone_of = _dominant_bones(template)
    part = np.zeros(len(bone_of), np.int8)                      # torso
    for k, name in enumerate(bone_of):
        root = name.split("_")[0]
        if name in ("neck_01", "head"):
            part[k] = PARTS.index("head")
        elif root in _ARM_BONES:
            part[k] = PARTS.index(f"arm_{name[-1]}")
        elif root in _LEG_BONES:
            part[k] = PARTS.index(f"leg_{name[-1]}")
    p = part[np.asarray(template.faces)]
    out = np.where(p[:, 1] == p[:, 2], p[:, 1], p[:, 0])
    out.setflags(write=False)
    return out


def face_parts_on_scan(model_face_parts, match) -> np.ndarray:
    """Body parts of a scan's triangles from the model triangle matched to each.

    Parameters
    ----------
    model_face_parts : (n_faces,) int array
        :func:`template_face_parts`.
    match : (n_scan_faces,) int array
        The model triangle of each scan triangle, −1 for none
        (:func:`scapekit.reshape.triangle_correspondence`).

    Returns
    -------
    (n_scan_faces,) int8 array
        −1 where a scan triangle has no model triangle (it belongs to no part).
    """
    parts = np.asarray(as_array(model_face_parts, "model_face_parts", ("n_faces",)), dtype=np.int8)
    match = np.asarray(as_array(match, "match", ("n_scan_faces",)), dtype=np.int64)
    if match.size and (match.max() >= len(parts) or match.min() < -1):
        raise BadInputError(f"match holds indices outside the model's {len(parts)} triangles")
    return np.where(match >= 0, parts[np.maximum(match, 0)], -1).astype(np.int8)

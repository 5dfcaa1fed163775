"""Body measurements on template landmarks: the semantic attributes of reshaping (§5.1).

Feng, Casas & Shapiro §5.1 drive reshaping by six attributes, each a distance between body
landmarks: height (top of head to the floor), "weight" (belly button to back), chest (back to
nipple), hip (left hip to right hip), leg length (top of leg to the bottom of the foot) and arm
length (top of shoulder to palm). Here they are measured in **centimetres** on any body in the
template's topology, and, through :func:`landmarks_on_scan`, on a scan.

Landmarks are rows of a sparse matrix ``L`` (n_landmarks, n_verts): ``L @ vertices`` places
them on any body with the template's vertex order. They are found once, by geometric rules on
the template (highest vertex, most anterior chest point in a band, ...; see
:func:`template_landmarks`), never by hand-picked indices. Surface landmarks are single
vertices; joints (hip, knee, ankle, elbow, wrist, palm centre) lie inside the body, so each is a
small affine combination of the surface ring around it that reproduces the rig's joint on the
template exactly.

The six attributes are sums of Euclidean distances between linear combinations of landmarks
(and, for height, a difference of up-coordinates), so they are smooth in the vertices and
:func:`attribute_jacobian` gives their exact derivative. The tape-measure circumferences (convex
hull of a horizontal section of the torso) and the enclosed volume are reported too, but are
not differentiated.

Examples
--------
>>> from scapekit.assets import load_template
>>> from scapekit.reshape import measure
>>> t = load_template()
>>> m = measure(t.vertices, faces=t.faces)
>>> bool(166.0 < m["height"] < 167.0) and bool(40.0 < m["volume"] < 80.0)
True
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

from .._checks import as_choice, as_faces, as_point_batch, as_points
from ..errors import BadInputError

__all__ = ["ATTRIBUTES", "MEASUREMENTS", "Landmarks", "template_landmarks", "landmarks_on_scan",
           "measure", "measure_attributes", "attribute_jacobian"]

#: The paper's six semantic attributes (§5.1), in the column order of
#: :func:`measure_attributes` and the row order of :func:`attribute_jacobian`.
ATTRIBUTES = ("height", "weight", "chest", "hip", "leg_length", "arm_length")

#: Everything :func:`measure` reports: the attributes (cm), three tape-measure girths (cm) and
#: the enclosed volume (litres).
MEASUREMENTS = ATTRIBUTES + ("chest_circumference", "waist_circumference", "hip_circumference",
                             "volume")

CM = 100.0  # centimetres per metre
_ROWS = "the landmarks' vertex count"  # what fixes the vertex count, for input-check messages

_SIDES = ("l", "r")

# Each attribute is  Σ_terms coeff · ‖Σ_k c_k p_k‖  over landmark positions p_k (cm after CM).
# A term is (coeff, {landmark: c_k}). Height is linear instead; see _HEIGHT.
_DISTANCE_TERMS: dict[str, list[tuple[float, dict[str, float]]]] = {
    "weight": [(1.0, {"navel": 1.0, "navel_back": -1.0})],
    "chest": [(1.0, {"nipple_l": 0.5, "nipple_r": 0.5, "chest_back": -1.0})],
    "hip": [(1.0, {"hip_l": 1.0, "hip_r": -1.0})],
    "leg_length": [
        (0.5, {f"{a}_{s}": 1.0, f"{b}_{s}": -1.0})
        for s in _SIDES
        for a, b in (("hip_joint", "knee"), ("knee", "ankle"), ("ankle", "sole"))
    ],
    "arm_length": [
        (0.5, {f"{a}_{s}": 1.0, f"{b}_{s}": -1.0})
        for s in _SIDES
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist"), ("wrist", "palm"))
    ],
}
# Height = up-coordinate of the head top minus the floor, the mean over the four contact points
# of the feet (not a min over all vertices, which would not be smooth).
_HEIGHT = {"head_top": 1.0, "heel_l": -0.25, "ball_l": -0.25, "heel_r": -0.25, "ball_r": -0.25}

_ARM_BONES = ("upperarm", "lowerarm", "hand", "thumb", "index", "middle", "ring", "pinky")


# --------------------------------------------------------------------------------------
# Landmarks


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
    """The landmarks of the six attributes, found by geometric rules on the template.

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
            the highest vertex.
        ``heel_*``, ``ball_*``
            the lowest vertex of each foot behind / in front of the ankle joint: the points a
            standing foot rests on; their mean up-coordinate is the floor.
        ``sole_*``
            the sole vertex (within 5 mm of the floor) horizontally nearest the ankle.
        ``navel``
            the belly button: on the front midline between 0.55 H and 0.65 H (the navel sits
            at ~0.6 H in adults), the point deepest below the chord of the profile 4 cm above
            and below it, i.e. the most concave front point.
        ``navel_back``, ``chest_back``
            the back midline at the navel's / nipples' height, linearly interpolated between
            the two back-midline vertices that bracket that height.
        ``nipple_*``
            the most anterior torso vertex between 0.70 H and 0.76 H (nipples sit at ~0.72 H)
            and at least 4 cm off the midline; the band stops below the belly, which on this
            template is as anterior as the chest.
        ``hip_*``
            the lateral extreme (greater trochanter) of the torso/leg within 1.5 cm of the hip
            joint's height: the trochanter's tip is level with the femoral head's centre.
            A band-wide max would pick the thighs, which splay outwards below it.
        ``shoulder_*``
            top of the shoulder (acromion): the highest vertex within 3 cm, horizontally, of
            the shoulder joint.
        ``hip_joint_*``, ``knee_*``, ``ankle_*``, ``elbow_*``, ``wrist_*``
            the rig's joints (``thigh``, ``calf``, ``foot``, ``lowerarm``, ``hand`` heads),
            each as an affine combination of the surface ring around it (see
            :func:`_ring_combination`) that reproduces the joint on the template exactly.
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


def _find_landmarks(template) -> Landmarks:
    V = np.asarray(template.vertices, dtype=np.float64)
    n_verts = len(V)
    x, y, z = V.T
    floor, top = y.min(), y.max()
    H = top - floor
    rig = template.skeleton("game_engine")
    heads = dict(zip(rig.bone_names, rig.heads(template.points)))
    dominant = np.asarray(rig.weights.argmax(axis=1)).ravel()
    bone_of = np.array(rig.bone_names)[dominant]
    is_arm = np.array([n.split("_")[0] in _ARM_BONES for n in bone_of])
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

    joint_names = {"hip_joint": "thigh", "knee": "calf", "ankle": "foot",
                   "elbow": "lowerarm", "wrist": "hand"}
    for s in _SIDES:
        side = side_mask[s]
        sign = 1.0 if s == "l" else -1.0
        lateral = sign * x
        rows[f"nipple_{s}"] = vertex(
            side & ~is_arm & (lateral > 0.04) & (y > floor + 0.70 * H) & (y < floor + 0.76 * H), z)
        hip_y = heads[f"thigh_{s}"][1]
        rows[f"hip_{s}"] = vertex(side & ~is_arm & (np.abs(y - hip_y) < 0.015), lateral)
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
        With a (n_landmarks, n_scan_verts) matrix: ``measure(scan_vertices, result,
        scan_faces)`` measures the scan.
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


# --------------------------------------------------------------------------------------
# The six attributes, their Jacobian, and the other measurements


def _attribute_gradients(P, landmarks: Landmarks, up: int):
    """Attribute values (cm) and their gradients w.r.t. landmark positions.

    Parameters
    ----------
    P : (n_bodies, n_landmarks, 3) float array, metres

    Returns
    -------
    values : (n_bodies, 6) float array
    grads : (n_bodies, 6, n_landmarks, 3) float array, cm per metre
    """
    n_bodies, n_landmarks, _ = P.shape
    values = np.zeros((n_bodies, len(ATTRIBUTES)))
    grads = np.zeros((n_bodies, len(ATTRIBUTES), n_landmarks, 3))

    def coefficients(combination):
        c = np.zeros(n_landmarks)
        for name, weight in combination.items():
            c[landmarks.index(name)] += weight
        return c

    c = coefficients(_HEIGHT)
    values[:, 0] = CM * (P[:, :, up] @ c)
    grads[:, 0, :, up] = CM * c
    for a, name in enumerate(ATTRIBUTES[1:], start=1):
        for coeff, combination in _DISTANCE_TERMS[name]:
            c = coefficients(combination)
            r = np.einsum("k,bkd->bd", c, P)
            d = np.linalg.norm(r, axis=1)
            values[:, a] += CM * coeff * d
            unit = r / np.where(d > 0, d, 1.0)[:, None]
            grads[:, a] += CM * coeff * c[None, :, None] * unit[:, None, :]
    return values, grads


def measure_attributes(vertices_batch, landmarks: Landmarks | None = None, *, up: int = 1):
    """The six attributes of many bodies at once.

    Parameters
    ----------
    vertices_batch : (n_bodies, n_verts, 3) float array
        Bodies in the landmarks' topology, metres; a single (n_verts, 3) body is accepted too.
    landmarks : Landmarks, optional
        Defaults to :func:`template_landmarks`.
    up : int
        The vertical axis (0, 1 or 2) of the bodies' frame.

    Returns
    -------
    (n_bodies, 6) float array
        Centimetres, columns in the order of :data:`ATTRIBUTES`.
    """
    landmarks = template_landmarks() if landmarks is None else landmarks
    V = as_point_batch(vertices_batch, "vertices_batch", landmarks.n_verts)
    up = int(as_choice(up, (0, 1, 2), "up"))  # the vertical axis
    n_bodies, n_verts, _ = V.shape
    flat = np.ascontiguousarray(V.transpose(1, 0, 2)).reshape(n_verts, n_bodies * 3)
    P = (landmarks.matrix @ flat).reshape(-1, n_bodies, 3).transpose(1, 0, 2)
    return _attribute_gradients(P, landmarks, up)[0]


def attribute_jacobian(vertices, landmarks: Landmarks | None = None, *, up: int = 1):
    """Analytic Jacobian of the six attributes w.r.t. the vertex coordinates.

    Each attribute is a sum of distances ‖Σ_k c_k L_k V‖ (gradient c_k · r/‖r‖ on landmark k)
    or, for height, a linear function of up-coordinates; the chain rule through the landmark
    matrix L gives ``J[a] = (Lᵀ G_a).ravel()`` with G_a the (n_landmarks, 3) gradient.

    Parameters
    ----------
    vertices : (n_verts, 3) float array, metres
    landmarks : Landmarks, optional
    up : int

    Returns
    -------
    (6, 3 * n_verts) float array
        cm per metre; columns point-major (x0, y0, z0, x1, ...), as ``vertices.ravel()``.
    """
    landmarks = template_landmarks() if landmarks is None else landmarks
    V = as_points(vertices, "vertices", n=landmarks.n_verts, rows=_ROWS)
    up = int(as_choice(up, (0, 1, 2), "up"))  # the vertical axis
    _, grads = _attribute_gradients((landmarks.matrix @ V)[None], landmarks, up)
    LT = landmarks.matrix.T.tocsr()
    return np.stack([(LT @ g).ravel() for g in grads[0]])


def measure(vertices, landmarks: Landmarks | None = None, faces=None, *, up: int = 1):
    """Body measurements of one body: the six attributes, girths and volume.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        The body, metres (template topology, or a scan with landmarks from
        :func:`landmarks_on_scan`).
    landmarks : Landmarks, optional
        Defaults to :func:`template_landmarks` (template topology).
    faces : (n_faces, 3) int array, optional
        Needed for the circumferences and the volume; without it they are left out.
    up : int
        The vertical axis (0, 1 or 2): height is measured along it and girths are taken in the
        planes normal to it.

    Returns
    -------
    dict of str -> float
        ``height``, ``weight``, ``chest``, ``hip``, ``leg_length``, ``arm_length`` (cm, see
        :data:`ATTRIBUTES`); with faces also ``chest_circumference`` (at the nipples),
        ``waist_circumference`` (at the navel), ``hip_circumference`` (at the trochanters),
        in cm, and ``volume`` in litres.

    Notes
    -----
    A girth is the perimeter of the convex hull of the torso's horizontal section, as a tape
    measure spans the concavities between breasts or buttocks. The section's connected loops
    are kept when their convex hull contains a point known to be in the torso (the midpoint of
    the front and back landmarks; at the hips also each hip joint, so that two thigh loops
    count), which drops arms and hands. If no loop qualifies, the loop nearest that point is
    used. The volume is Σ_f det(v0, v1, v2) / 6 over the faces with coordinates taken from the
    vertex centroid (divergence theorem): exact for a closed, outward-wound mesh such as the
    template; for an open scan it is an approximation (the holes are closed by cones to the
    centroid), still translation invariant.
    """
    landmarks = template_landmarks() if landmarks is None else landmarks
    V = as_points(vertices, "vertices", n=landmarks.n_verts, rows=_ROWS)
    up = int(as_choice(up, (0, 1, 2), "up"))  # the vertical axis
    P = landmarks.matrix @ V
    values = _attribute_gradients(P[None], landmarks, up)[0][0]
    out = {name: float(v) for name, v in zip(ATTRIBUTES, values)}
    if faces is None:
        return out
    F = as_faces(faces, len(V))

    def at(name):
        return P[landmarks.index(name)]

    nipples = 0.5 * (at("nipple_l") + at("nipple_r"))
    hips = 0.5 * (at("hip_l") + at("hip_r"))
    sections = {
        "chest_circumference": (nipples[up], [0.5 * (nipples + at("chest_back"))]),
        "waist_circumference": (at("navel")[up], [0.5 * (at("navel") + at("navel_back"))]),
        "hip_circumference": (hips[up], [hips, at("hip_joint_l"), at("hip_joint_r")]),
    }
    for name, (height, probes) in sections.items():
        out[name] = CM * _girth(V, F, height, np.array(probes), up)
    corners = V[F] - V.mean(axis=0)
    out["volume"] = float(np.linalg.det(corners).sum() / 6.0 * 1000.0)
    return out


def _section_loops(V, F, height, up):
    """The connected pieces of the section of a mesh by the plane ``V[:, up] = height``.

    Returns a list of (n_i, 3) arrays of section points (one per crossed mesh edge). A vertex
    on the plane counts as above it, so every crossed triangle has exactly two crossed edges.
    """
    above = V[:, up] >= height
    side = above[F]
    crossed = side.any(axis=1) & ~side.all(axis=1)
    Fc = F[crossed]
    edges = np.stack([Fc[:, [0, 1]], Fc[:, [1, 2]], Fc[:, [2, 0]]], axis=1)  # (m, 3, 2)
    cuts = above[edges[..., 0]] != above[edges[..., 1]]  # exactly two per row
    pairs = np.sort(edges[cuts].reshape(-1, 2, 2), axis=2)  # (m, 2 crossed edges, 2 verts)
    if len(pairs) == 0:
        return []
    unique, inverse = np.unique(pairs.reshape(-1, 2), axis=0, return_inverse=True)
    segments = inverse.reshape(-1, 2)
    a, b = V[unique[:, 0]], V[unique[:, 1]]
    t = (height - a[:, up]) / (b[:, up] - a[:, up])
    points = a + t[:, None] * (b - a)
    n = len(unique)
    graph = sp.coo_matrix((np.ones(len(segments)), (segments[:, 0], segments[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    return [points[label == k] for k in range(label.max() + 1)]


def _girth(V, F, height, probes, up):
    """Convex-hull perimeter (metres) of the section loops that hold one of the probe points."""
    plane = [k for k in range(3) if k != up]
    loops = [p[:, plane] for p in _section_loops(V, F, height, up) if len(p) >= 3]
    if not loops:
        return 0.0
    probes = probes[:, plane]
    kept, hulls = [], []
    for loop in loops:
        try:
            hull = ConvexHull(loop)
        except QhullError:  # a degenerate (collinear) sliver
            continue
        hulls.append(loop)
        inside = (probes @ hull.equations[:, :2].T + hull.equations[:, 2] <= 1e-12).all(axis=1)
        if inside.any():
            kept.append(loop)
    if not kept:
        if not hulls:
            return 0.0
        nearest = np.argmin([np.min(np.linalg.norm(loop[:, None] - probes[None], axis=2))
                             for loop in hulls])
        kept = [hulls[nearest]]
    return float(ConvexHull(np.concatenate(kept)).area)  # in 2-D, "area" is the perimeter

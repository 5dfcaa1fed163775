"""Body measurements that match the tape: the ISO 7250-1 / ISO 8559-1 set, body mass and BMI.

One code path measures a scan, the model fitted to it and a reshaped avatar: the landmarks and
body parts are carried from the template (:mod:`.landmarks`), everything else is found on the
surface itself — the floor the soles stand on, the crown, the plane sections a tape follows,
the enclosed volume (:mod:`.girths`). The definitions (``docs/measurements.md`` has a figure):

``stature`` (cm) — ISO 7250-1 *stature*: vertical distance from the floor to the vertex (the
    crown), standing. The floor is the plane the soles rest on, found from the scan
    (:func:`~scapekit.reshape.girths.floor_plane`: a supporting plane of the lowest points,
    denoised, tilted only when the scan is); the crown the denoised top of the head above it.
    ``height`` means stature everywhere.
``mass`` (kg) — enclosed volume × density (default :data:`DEFAULT_DENSITY`, 1000 kg/m³, an
    option everywhere). A scan with holes is closed by the fitted body's triangles over them
    (and says so); a scan that is open with no fitted body to close it has no mass.
``bmi`` (kg/m²) — mass / stature².
``chest_girth`` (cm) — ISO 8559-1 *chest girth* / *bust girth* (women): horizontal girth at
    the level of the bust points, arms excluded.
``waist_girth`` (cm) — ISO 8559-1 / ISO 7250-1 *waist girth*: horizontal girth at the natural
    waist, midway between the lowest rib and the iliac crest (the template's narrowest torso
    level, carried as two lateral waist points).
``hip_girth`` (cm) — ISO 8559-1 *hip girth*: horizontal girth at the level of the greatest
    buttock protrusion, around both buttocks and thighs (hands excluded).
``thigh_girth`` (cm) — ISO 8559-1 *thigh girth*: horizontal girth of the thigh at its highest
    part, just below the gluteal fold (:data:`THIGH_DROP` below the crotch); the mean of both.
``upper_arm_girth`` (cm) — ISO 8559-1 *upper arm girth*: girth of the upper arm midway
    between the shoulder point (acromion) and the elbow, perpendicular to the arm; both arms'
    mean.
``neck_girth`` (cm) — ISO 8559-1 *neck girth*: girth of the neck just below the laryngeal
    prominence (a quarter of the way from the neck's base joint to the skull's), perpendicular
    to its axis.
``inseam`` (cm) — ISO 8559-1 *inside leg length*: height of the crotch above the floor, the
    lowest point between the legs on the body's mid-plane.
``arm_length`` (cm) — ISO 8559-1 *arm length*: shoulder point (acromion) over the elbow to the
    wrist, along the joints (so a bent arm measures as a straight one); both arms' mean.
``shoulder_breadth`` (cm) — ISO 7250-1 *biacromial breadth*: horizontal distance between the
    two shoulder points (acromia).

A girth is what a tape reads: the perimeter of the convex hull of the body part's section in
that plane (:func:`~scapekit.reshape.girths.convex_girth`), so it spans the concavities between
the breasts or buttocks and never dips into them; only the parts a girth is defined on are cut
(arms are kept out of the chest girth even where they touch the torso).

:class:`BodyMeasurer` is set up once for a mesh (its landmarks, parts and the faces near each
plane) and then measures moved copies of it in a few milliseconds — the reshaping sliders and
solver; :func:`measure` sets one up on the mesh itself, the reference every fast reading is
tested against.

Examples
--------
>>> from scapekit.assets import load_template
>>> t = load_template()
>>> m = measure(t.vertices, faces=t.faces)
>>> round(m["stature"], 1), bool(40 < m["mass"] < 90), bool(15 < m["bmi"] < 35)
(166.6, True, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import as_faces, as_points, as_positive
from ..errors import BadInputError
from .girths import (SOLE_CENTRES, _hull_perimeter, _lowest, _section, _volume, boundary_edges,
                     crown_height, floor_plane, plane_basis, section_loops)
from .landmarks import PARTS, Landmarks, template_face_parts, template_landmarks

__all__ = ["Measurement", "MEASUREMENTS", "ISO_MEASUREMENTS", "PAPER_MEASUREMENTS", "DEFAULT_DENSITY",
           "BodyMeasurer", "Measurements", "measure", "resolve_name", "unit_of", "closing_faces",
           "closing_stitch"]

#: Default whole-body density, kg/m³. Two-compartment densities (fat 900, fat-free mass
#: 1100 kg/m³; Siri 1961, Brožek et al. 1963) give 1040–1060 kg/m³ for 15–30 % body fat with
#: the lungs empty, as underwater weighing measures; a scan holds the lungs at normal
#: breathing (functional residual capacity, about 2.5–3 L, ~4 % of the body's volume), which
#: brings a scanned body to about 1000 kg/m³ (985 with a deep breath in, ~1010 breathing
#: out). Every entry point takes ``density=``.
DEFAULT_DENSITY = 1000.0
#: the thigh girth is taken this far (metres) below the crotch: just below the gluteal fold.
THIGH_DROP = 0.025
#: the neck girth's plane crosses the neck this far from its base joint (neck_01) to the skull's
#: (head): just below the laryngeal prominence, and below the jaw.
NECK_LEVEL = 0.25
#: the crotch is looked for this far (metres) from its landmark along the body's mid-plane.
CROTCH_RADIUS = 0.12
#: faces within this distance (metres) of a plane at set-up are the ones a reading re-cuts.
BAND = 0.03


@dataclass(frozen=True)
class Measurement:
    """One measurement's definition (for tables, error messages and the docs).

    Attributes
    ----------
    name : str
    unit : str
        ``cm``, ``kg`` or ``kg/m²``.
    standard : str
        The standard's name for it.
    definition : str
        One line, as a tape or stadiometer takes it.
    """

    name: str
    unit: str
    standard: str
    definition: str


MEASUREMENTS = {m.name: m for m in (
    Measurement("stature", "cm", "ISO 7250-1 stature",
                "floor to crown, standing; the floor is the plane the soles rest on"),
    Measurement("mass", "kg", "body mass", "enclosed volume x density (default 1000 kg/m3)"),
    Measurement("bmi", "kg/m²", "body mass index (WHO)", "mass / stature²"),
    Measurement("chest_girth", "cm", "ISO 8559-1 chest girth / bust girth",
                "horizontal girth at the bust points, arms excluded"),
    Measurement("waist_girth", "cm", "ISO 8559-1 waist girth",
                "horizontal girth at the natural waist (midway lowest rib - iliac crest)"),
    Measurement("hip_girth", "cm", "ISO 8559-1 hip girth",
                "horizontal girth at the greatest buttock protrusion"),
    Measurement("thigh_girth", "cm", "ISO 8559-1 thigh girth",
                "horizontal girth of the thigh just below the gluteal fold (mean of both)"),
    Measurement("upper_arm_girth", "cm", "ISO 8559-1 upper arm girth",
                "girth midway shoulder point - elbow, across the arm (mean of both)"),
    Measurement("neck_girth", "cm", "ISO 8559-1 neck girth",
                "girth just below the Adam's apple, across the neck"),
    Measurement("inseam", "cm", "ISO 8559-1 inside leg length", "crotch to floor"),
    Measurement("arm_length", "cm", "ISO 8559-1 arm length",
                "shoulder point over the elbow to the wrist (mean of both)"),
    Measurement("shoulder_breadth", "cm", "ISO 7250-1 biacromial breadth",
                "horizontal distance between the shoulder points"),
)}
#: The measurement set every user-facing table, label and manifest column uses, in order.
ISO_MEASUREMENTS = tuple(MEASUREMENTS)
#: The paper's six attributes (§5.1) as :class:`BodyMeasurer` reads them: ``height`` is
#: stature (floor to crown, as everywhere), the other five the paper's landmark distances
#: (:mod:`scapekit.reshape.attributes`), in centimetres.
PAPER_MEASUREMENTS = ("height", "weight", "chest", "hip", "leg_length", "arm_length")
_PAPER_DEFINITIONS = {
    "weight": "the paper's 'weight': belly button to back (a depth, cm)",
    "chest": "the paper's chest: back to the nipples (a depth, cm)",
    "hip": "the paper's hip: left to right hip (a breadth, cm)",
    "leg_length": "the paper's leg length: hip joint over knee and ankle to the sole (cm)",
    "arm_length": "the paper's arm length: shoulder top over elbow and wrist to the palm (cm)",
}
_ALIASES = {"height": "stature", "bust_girth": "chest_girth", "inside_leg": "inseam",
            "biacromial_breadth": "shoulder_breadth", "body_mass": "mass", "weight_kg": "mass"}


def unit_of(name: str) -> str:
    """The unit of a measurement or paper attribute (``cm``, ``kg`` or ``kg/m²``)."""
    return MEASUREMENTS[name].unit if name in MEASUREMENTS else "cm"


def resolve_name(name: str, attributes: str = "iso") -> str:
    """A measurement's canonical name in a set (``height`` → ``stature``), or a one-line
    :class:`BadInputError` listing the valid names with their units."""
    names = ISO_MEASUREMENTS if attributes == "iso" else PAPER_MEASUREMENTS
    key = _ALIASES.get(str(name).strip().lower(), str(name).strip().lower())
    if attributes != "iso" and key == "stature":
        key = "height"                                   # the paper's name for it
    if key in names:
        return key
    valid = ", ".join(f"{n} ({unit_of(n)})" for n in names)
    if attributes == "iso" and key in _PAPER_DEFINITIONS:
        hint = ("give mass (kg) or bmi (kg/m²); " if key == "weight" else "") + \
            f"{_PAPER_DEFINITIONS[key]} is --attributes paper"
        raise BadInputError(f"{name!r} is not an ISO measurement ({hint}); valid: {valid}")
    raise BadInputError(f"unknown measurement {name!r}; valid: {valid}")


class Measurements(dict):
    """Measurement name → value (units: :func:`unit_of`), with how they were taken.

    Attributes
    ----------
    notes : list of str
        What the reading had to work around (a scan closed by the fitted body, mass left out).
    volume_l : float or None
        The enclosed volume, litres (None when it could not be closed).
    floor : dict
        The floor plane: ``normal``, ``offset`` (metres), ``tilt_deg``.
    """

    def __init__(self, values=(), *, notes=(), volume_l=None, floor=None):
        super().__init__(values)
        self.notes = list(notes)
        self.volume_l = volume_l
        self.floor = dict(floor or {})

    def table(self) -> str:
        """One line per measurement: name, value and unit."""
        return "\n".join(f"{k:<17} {v:8.2f} {unit_of(k)}" for k, v in self.items())


def closing_faces(scan_vertices, scan_faces, body_vertices, body_faces, *, gap=0.0005, deep=0.02) -> np.ndarray:
    """The fitted body's triangles that close a scan's holes.

    A body triangle lies over a hole when the scan point closest to its centroid is on the rim
    of a hole (a boundary edge of the scan, or a vertex of one) and more than ``gap`` away,
    or when it is connected to such triangles through body triangles whose nearest scan point
    is more than ``deep`` behind them (the middle of a large hole, such as a cropped sole,
    whose nearest scan point is the top of the foot): everywhere else the scan covers the body. Cropped soles, a missing crown or patches the
    scanner did not see are then the body's surface, so the volume and the floor see a
    closed body.

    Returns
    -------
    (k,) int array
        Indices into ``body_faces``; empty when the scan is closed.
    """
    from ..rig import closest_triangle_barycentrics

    X = as_points(scan_vertices, "scan_vertices", axis="n_scan_verts")
    F = as_faces(scan_faces, len(X), "scan_faces")
    B = as_points(body_vertices, "body_vertices")
    FB = as_faces(body_faces, len(B), "body_faces")
    rim = boundary_edges(F)
    if len(rim) == 0:
        return np.zeros(0, np.int64)
    on_rim_vertex = np.zeros(len(X), bool)
    on_rim_vertex[rim.ravel()] = True
    rim_keys = set((rim[:, 0] * len(X) + rim[:, 1]).tolist())
    centroids = B[FB].mean(axis=1)
    face, bary, dist = closest_triangle_barycentrics(centroids, X, F)
    corners = F[face]
    tiny = bary < 1e-6
    on_rim = np.zeros(len(centroids), bool)
    for k in range(3):                                # on the edge opposite corner k
        a, b = corners[:, (k + 1) % 3], corners[:, (k + 2) % 3]
        key = np.minimum(a, b) * len(X) + np.maximum(a, b)
        hit = tiny[:, k] & np.fromiter((int(q) in rim_keys for q in key), bool, len(key))
        on_rim |= hit
    vertex_hit = (tiny.sum(axis=1) >= 2) & on_rim_vertex[corners[np.arange(len(corners)), np.argmax(bary, axis=1)]]
    seed = (on_rim | vertex_hit) & (dist > gap)
    # Deep in a hole (a cropped sole) the nearest scan point may be across the body (the top of
    # the foot, behind the triangle): grow from the rim through body triangles whose nearest
    # scan point lies more than ``deep`` behind them.
    from ..geometry import triangle_normals

    nearest = np.einsum("fk,fkd->fd", bary, X[corners])
    behind = np.einsum("fd,fd->f", nearest - centroids, triangle_normals(B, FB)) < -deep
    candidate = seed | behind
    idx = np.flatnonzero(candidate)
    if len(idx) == 0:
        return idx
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    sub = FB[idx]
    edges = np.concatenate([sub[:, [0, 1]], sub[:, [1, 2]], sub[:, [2, 0]]])
    keys = np.minimum(edges[:, 0], edges[:, 1]) * len(B) + np.maximum(edges[:, 0], edges[:, 1])
    owner = np.tile(np.arange(len(idx)), 3)
    order = np.argsort(keys, kind="stable")
    same = keys[order][1:] == keys[order][:-1]
    a, b = owner[order][:-1][same], owner[order][1:][same]
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(idx), len(idx)))
    _, label = connected_components(graph, directed=False)
    keep = np.isin(label, np.unique(label[seed[idx]]))
    return idx[keep]


def _oriented_boundary(F) -> np.ndarray:
    """The boundary edges of a triangle mesh, each as its one face orders it: (k, 2)."""
    if len(F) == 0:
        return np.zeros((0, 2), np.int64)
    edges = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    n = int(F.max()) + 1
    keys = np.minimum(edges[:, 0], edges[:, 1]) * n + np.maximum(edges[:, 0], edges[:, 1])
    unique, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    return edges[counts[inverse] == 1]


def closing_stitch(scan_vertices, scan_faces, body_vertices, body_faces, patch, *, reach=0.03) -> np.ndarray:
    """Triangles that zip a scan's hole rims to the closing body's patch over them.

    Each rim edge (a, b) of the scan gets the triangle (b, a, p) with p the patch-boundary vertex
    nearest to it, and each boundary edge (c, d) of the patch the triangle (d, c, q) with q the
    nearest rim vertex — a zipper across the gap, wound as the surfaces are, so scan + patch +
    stitch is closed and the divergence theorem gives its volume (a gap left open would count
    the cone from the origin over it). A rim with no patch within ``reach`` (a hole the body
    does not reach) is closed by a fan from one of its own vertices.

    Returns
    -------
    (k, 3) int array
        Vertex indices into the scan's vertices followed by the body's (``n_scan_verts + i`` is
        body vertex i).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    X, F = np.asarray(scan_vertices), np.asarray(scan_faces)
    B, FB = np.asarray(body_vertices), np.asarray(body_faces)[np.asarray(patch, dtype=np.int64)]
    n = len(X)
    rim = _oriented_boundary(F)
    if len(rim) == 0:
        return np.zeros((0, 3), np.int64)
    rim_vertices = np.unique(rim)
    pb = _oriented_boundary(FB)
    tris = []
    far = np.ones(len(rim), bool)
    if len(pb):
        pb_vertices = np.unique(pb)
        dist, k = cKDTree(B[pb_vertices]).query(0.5 * (X[rim[:, 0]] + X[rim[:, 1]]))
        far = dist > reach
        p = n + pb_vertices[k]
        tris.append(np.stack([rim[:, 1], rim[:, 0], p], axis=1)[~far])
        _, k = cKDTree(X[rim_vertices]).query(0.5 * (B[pb[:, 0]] + B[pb[:, 1]]))
        tris.append(np.stack([n + pb[:, 1], n + pb[:, 0], rim_vertices[k]], axis=1))
    if far.any():
        graph = coo_matrix((np.ones(len(rim)), (rim[:, 0], rim[:, 1])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        apex = {}
        for v in rim_vertices:
            apex.setdefault(label[v], v)
        e = rim[far]
        a = np.array([apex[label[v]] for v in e[:, 0]])
        fan = np.stack([e[:, 1], e[:, 0], a], axis=1)
        tris.append(fan[(fan[:, 0] != fan[:, 2]) & (fan[:, 1] != fan[:, 2])])
    return np.concatenate(tris).astype(np.int64)


class BodyMeasurer:
    """The measurements of a body mesh and of any moved copy of it (same vertices and faces).

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        The body as it is now: a scan, a fitted model, a reshaped avatar. Metres.
    faces : (n_faces, 3) int array
    landmarks : Landmarks, optional
        On these vertices (:func:`~scapekit.reshape.landmarks_on_scan` for a scan); default the
        template's (the template's topology).
    parts : (n_faces,) int array, optional
        Body part per face (:data:`~scapekit.reshape.landmarks.PARTS`, −1 none; default the
        template's).
    closing : (body_vertices, body_faces), optional
        A body fitted to this one (the fit's M′), used to close its holes for the volume and
        the floor (:func:`closing_faces`).
    up : (3,) float array
        Roughly up (the model frame's +Y).
    density : float
        kg/m³ for the mass.
    attributes : {"iso", "paper"}
        :data:`ISO_MEASUREMENTS` or the paper's six (:data:`PAPER_MEASUREMENTS`).

    Notes
    -----
    At set-up the floor plane, the crown's and soles' candidate points and, for each girth,
    the faces within :data:`BAND` of its plane are found on ``vertices`` (exactly as
    :func:`measure` does). :meth:`measure` then re-reads moved copies from those sets only —
    the floor's height and the crown re-fitted, each plane re-placed by its landmarks and
    re-cut — which is what makes a reading take milliseconds; a plane that has moved out of
    its band is re-cut on every face. ``measure(vertices, exact=True)`` instead sets up again.
    """

    def __init__(self, vertices, faces, landmarks: Landmarks | None = None, parts=None, *, closing=None,
                 up=(0.0, 1.0, 0.0), density: float = DEFAULT_DENSITY, attributes: str = "iso"):
        from ..geometry import vertex_normals

        V = as_points(vertices, "vertices")
        F = as_faces(faces, len(V))
        self.landmarks = template_landmarks() if landmarks is None else landmarks
        if self.landmarks.n_verts != len(V):
            raise BadInputError(f"the landmarks are on {self.landmarks.n_verts} vertices, the body has "
                                f"{len(V)}; carry them with landmarks_on_scan")
        if parts is None:
            parts = template_face_parts()
        parts = np.asarray(parts)
        if parts.shape != (len(F),):
            raise BadInputError(f"parts should hold one body part per face ({len(F)}), got shape {parts.shape}")
        if attributes not in ("iso", "paper"):
            raise BadInputError(f"attributes {attributes!r}: give 'iso' or 'paper'")
        self.faces, self.parts, self.attributes = F, parts, attributes
        self.names = ISO_MEASUREMENTS if attributes == "iso" else PAPER_MEASUREMENTS
        self.density = float(as_positive(density, "density"))
        self.up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
        self.n_verts = len(V)
        self.closed = len(boundary_edges(F)) == 0
        self._closing_faces = None
        self._closing_mesh = None
        if closing is not None:
            B, FB = closing
            B = as_points(B, "closing vertices")
            FB = as_faces(FB, len(B), "closing faces")
            self._closing_mesh = (B, FB)
            self._closing_faces = closing_faces(V, F, B, FB) if not self.closed else np.zeros(0, np.int64)
            used = np.unique(FB[self._closing_faces])
            self._closing_used = used
            stitch = closing_stitch(V, F, B, FB, self._closing_faces)
            self._stitch_vertices, local = np.unique(stitch, return_inverse=True)
            self._stitch = local.reshape(stitch.shape)
        self._setup(V, vertex_normals(V, F, fallback=(0.0, 1.0, 0.0)))

    # ------------------------------------------------------------------ set-up
    def _merged(self, V, B):
        """The body's points plus the closing body's points over its holes."""
        if self._closing_faces is None or len(self._closing_faces) == 0:
            return V
        return np.concatenate([V, B[self._closing_used]])

    def _take(self, V, B, idx):
        """Rows ``idx`` of :meth:`_merged` without building it."""
        if self._closing_faces is None or len(self._closing_faces) == 0:
            return V[idx]
        own = idx < len(V)
        out = np.empty((len(idx), 3))
        out[own] = V[idx[own]]
        out[~own] = B[self._closing_used[idx[~own] - len(V)]]
        return out

    def _setup(self, V, normals):
        B = self._closing_mesh[0] if self._closing_mesh is not None else None
        if B is not None and len(self._closing_faces):
            from ..geometry import vertex_normals

            Bn = vertex_normals(B, self._closing_mesh[1], fallback=(0.0, 1.0, 0.0))[self._closing_used]
            merged_normals = np.concatenate([normals, Bn])
        else:
            merged_normals = normals
        P = self._merged(V, B)
        n, offset, info = floor_plane(P, up=self.up, normals=merged_normals)
        self.normal, self._normals = n, merged_normals
        self.floor_info = {k: v for k, v in info.items() if k != "candidates"}
        t = P @ n - offset
        soles = info["candidates"]
        lowest = t[soles].min()
        self._soles = soles[t[soles] < lowest + 0.016]
        self._sole_pairs = self._pairs(P, self._soles, t[self._soles] < lowest + 0.008)
        self._crown = np.flatnonzero(t > t.max() - 0.05)
        L = self.landmarks.positions(V)
        self._planes = {}
        for key, origin, normal, subset in self._plane_specs(L, n):
            h = (V - origin) @ normal
            near = (np.abs(h[self.faces[subset]]) < BAND).any(axis=1)
            if key == "crotch":
                near &= np.linalg.norm(V[self.faces[subset, 0]] - origin, axis=1) < CROTCH_RADIUS + BAND
            band = self.faces[subset[near]]
            vidx, local = np.unique(band, return_inverse=True)
            self._planes[key] = (vidx, local.reshape(band.shape), h[vidx])

    def _pairs(self, P, idx, centre):
        """(centre, neighbour) pairs in the floor's plane among the sole candidates ``idx`` whose
        centres may be among the lowest (``centre`` mask), with a margin on the radius;
        sorted by centre."""
        from scipy.spatial import cKDTree

        from .girths import SOLE_RADIUS

        xy = P[idx] @ plane_basis(self.normal).T
        centres = np.flatnonzero(centre)
        lists = cKDTree(xy).query_ball_point(xy[centres], 1.5 * SOLE_RADIUS)
        counts = np.fromiter((len(x) for x in lists), np.int64, len(lists))
        i = np.repeat(centres, counts)
        j = np.concatenate([np.asarray(x, np.int64) for x in lists]) if len(lists) else np.zeros(0, np.int64)
        return np.stack([i, j], axis=1)

    def _subset(self, *names):
        """Indices of the faces of these body parts (computed once per combination)."""
        cache = self.__dict__.setdefault("_subsets", {})
        if names not in cache:
            cache[names] = np.flatnonzero(np.isin(self.parts, [PARTS.index(n) for n in names]))
        return cache[names]

    def _plane_specs(self, L, n):
        """(key, origin, normal, face subset) of every plane cut, from landmark positions."""
        lm = self.landmarks

        def at(name):
            return L[lm.index(name)]

        def level(*names):
            return np.mean([at(k) for k in names], axis=0)

        specs = []
        if self.attributes == "iso":
            specs.append(("chest_girth", level("nipple_l", "nipple_r"), n, self._subset("torso")))
            specs.append(("waist_girth", level("waist_l", "waist_r"), n, self._subset("torso")))
            specs.append(("hip_girth", level("buttock_l", "buttock_r"), n,
                          self._subset("torso", "leg_l", "leg_r")))
            lateral = at("hip_l") - at("hip_r")
            lateral -= (lateral @ n) * n
            lateral /= np.linalg.norm(lateral)
            specs.append(("crotch", at("crotch"), lateral, self._subset("torso")))
            for s in "lr":
                shoulder, elbow = at(f"shoulder_{s}"), at(f"elbow_{s}")
                axis = elbow - at(f"shoulder_joint_{s}")
                specs.append((f"upper_arm_{s}", 0.5 * (shoulder + elbow), axis / np.linalg.norm(axis),
                              self._subset(f"arm_{s}")))
                # the thigh plane's level depends on the crotch; placed at the crotch landmark
                # at set-up (its band covers the drop), re-placed when read.
                specs.append((f"thigh_{s}", at("crotch") - THIGH_DROP * n, n,
                              self._subset(f"leg_{s}", "torso")))
            neck = at("head_joint") - at("neck_joint")
            specs.append(("neck_girth", at("neck_joint") + NECK_LEVEL * neck, neck / np.linalg.norm(neck),
                          self._subset("head")))
        return specs

    # ------------------------------------------------------------------ reading
    def _cut(self, V, key, origin, normal, *, radius=None, loop=False, side=None):
        """Convex-hull girth (metres) of the plane's section of its faces."""
        ends, keys = self._section(V, key, origin, normal)
        if len(ends) and side is not None:
            centre, direction = side
            keep = ((ends.mean(axis=1) - centre) @ direction) > 0
            ends, keys = ends[keep], keys[keep]
        if len(ends) and radius is not None:
            keep = np.linalg.norm(ends.mean(axis=1) - origin, axis=1) < radius
            ends, keys = ends[keep], keys[keep]
        if len(ends) and loop:
            # the loop around the plane's point: the one holding the segment nearest to it
            label = section_loops(keys)
            ends = ends[label == label[np.argmin(np.linalg.norm(ends.mean(axis=1) - origin, axis=1))]]
        P = ends.reshape(-1, 3)
        return _hull_perimeter(P @ plane_basis(normal).T) if len(P) >= 3 else 0.0

    def _all_faces(self, key):
        spec = {"chest_girth": ("torso",), "waist_girth": ("torso",), "hip_girth": ("torso", "leg_l", "leg_r"),
                "crotch": ("torso",), "neck_girth": ("head",)}
        if key in spec:
            return self._subset(*spec[key])
        part, s = key.rsplit("_", 1)
        return self._subset(f"arm_{s}") if part == "upper_arm" else self._subset(f"leg_{s}", "torso")

    def _section(self, V, key, origin, normal):
        """The plane's section of the faces in its band — of all its part's faces when the
        band's vertices have moved more than 0.8 :data:`BAND` across the plane since set-up
        (the section could then reach past the band)."""
        vidx, local, h0 = self._planes[key]
        W = V[vidx]
        h = (W - origin) @ normal
        if len(h) == 0 or np.abs(h - h0).max() > 0.8 * BAND:
            return _section(V, self.faces[self._all_faces(key)], origin, normal, keys=True)
        return _section(W, local, origin, normal, keys=True)

    def _floor(self, Q):
        """Floor offset along the set-up normal from the sole candidates' positions ``Q``
        (their set-up pairs)."""
        n = self.normal
        t = Q @ n
        lo = t.min()
        centre = np.zeros(len(t), bool)
        centre[np.argpartition(t, min(SOLE_CENTRES, len(t)) - 1)[:SOLE_CENTRES]] = True
        support = t < lo + 0.012
        i, j = self._sole_pairs[:, 0], self._sole_pairs[:, 1]
        xy = Q @ plane_basis(n).T
        keep = centre[i] & support[j]
        i, j = i[keep], j[keep]
        from .girths import SOLE_RADIUS, _quadric_design

        d = xy[j] - xy[i]
        close = np.einsum("ij,ij->i", d, d) < SOLE_RADIUS**2
        i, j, d = i[close], j[close], d[close]
        if len(i) == 0:
            return float(lo)
        starts = np.flatnonzero(np.r_[True, i[1:] != i[:-1]])         # pairs are sorted by centre
        A = _quadric_design(d)
        AtA = np.add.reduceat(A[:, :, None] * A[:, None, :], starts, axis=0)
        Ath = np.add.reduceat(A * t[j][:, None], starts, axis=0)
        ok = np.diff(np.r_[starts, len(i)]) >= 8
        if not ok.any():
            return float(lo)
        coef = np.linalg.solve(AtA[ok] + 1e-12 * np.eye(6), Ath[ok][..., None])[..., 0]
        return _lowest(coef[:, 0], lo)

    def measure(self, vertices, closing_vertices=None, *, exact: bool = False) -> Measurements:
        """The measurements (:attr:`names`) of a moved copy of the set-up mesh.

        Parameters
        ----------
        vertices : (n_verts, 3) float array
            Same vertex order as at set-up, metres.
        closing_vertices : (n_body_verts, 3) float array, optional
            The closing body moved with it (a reshaped scan: the reshaped model M*); default
            the one given at set-up.
        exact : bool
            Set up again on these vertices (floor, candidates, bands found afresh) instead of
            re-reading from the set-up's: :func:`measure`'s reading.

        Returns
        -------
        Measurements
        """
        V = as_points(vertices, "vertices", n=self.n_verts, rows="the measured body's vertex count")
        B = None
        if self._closing_mesh is not None:
            B = self._closing_mesh[0] if closing_vertices is None else as_points(
                closing_vertices, "closing_vertices", n=len(self._closing_mesh[0]))
        if exact:
            other = BodyMeasurer.__new__(BodyMeasurer)
            other.__dict__.update(self.__dict__)
            if B is not None:
                other._closing_mesh = (B, self._closing_mesh[1])
            from ..geometry import vertex_normals

            other._setup(V, vertex_normals(V, self.faces, fallback=(0.0, 1.0, 0.0)))
            return other.measure(V, B)
        return self._read(V, B)

    def _read(self, V, B) -> Measurements:
        n = self.normal
        notes = []
        offset = self._floor(self._take(V, B, self._soles))
        crown = crown_height(self._take(V, B, self._crown), n, offset, normals=self._normals[self._crown])
        out = {"stature" if self.attributes == "iso" else "height": 100.0 * crown}
        L = self.landmarks.positions(V)
        lm = self.landmarks

        def at(name):
            return L[lm.index(name)]
        volume_l = None
        if self.attributes == "paper":
            from .attributes import _attribute_gradients

            values = _attribute_gradients(L[None], lm, int(np.argmax(np.abs(self.up))))[0][0]
            out.update(zip(PAPER_MEASUREMENTS[1:], map(float, values[1:])))
            return Measurements(out, notes=notes, floor={"normal": n, "offset": offset, **self.floor_info})

        closed = self.closed or (self._closing_faces is not None)
        if closed:
            origin = V.mean(axis=0)
            vol = _volume(V, self.faces, origin)
            if self._closing_faces is not None and len(self._closing_faces):
                vol += _volume(B, self._closing_mesh[1][self._closing_faces], origin)
            if self._closing_faces is not None and len(self._stitch):
                idx = self._stitch_vertices
                own = idx < len(V)
                W = np.empty((len(idx), 3))
                W[own], W[~own] = V[idx[own]], B[idx[~own] - len(V)]
                vol += _volume(W, self._stitch, origin)
                notes.append(f"mass: the scan's holes are closed by {len(self._closing_faces)} triangles "
                             "of the fitted body")
            volume_l = 1000.0 * vol
            out["mass"] = vol * self.density
            out["bmi"] = out["mass"] / crown**2
        else:
            notes.append("mass, bmi: the mesh is not closed (it has holes) and no fitted body was given "
                         "to close them")
        lateral = at("hip_l") - at("hip_r")
        lateral -= (lateral @ n) * n
        lateral /= np.linalg.norm(lateral)
        girth = {}
        for key, origin, normal, _ in self._plane_specs(L, n):
            if key.startswith("thigh") or key == "crotch":
                continue
            loop = key.startswith(("upper_arm", "neck"))
            girth[key] = self._cut(V, key, origin, normal, radius=0.12 if loop else None, loop=loop)
        crotch_height = self._crotch(V, at("crotch"), lateral, n, offset)
        for s, sign in (("l", 1.0), ("r", -1.0)):
            origin = at("crotch") + ((offset + crotch_height - THIGH_DROP) - at("crotch") @ n) * n
            girth[f"thigh_{s}"] = self._cut(V, f"thigh_{s}", origin, n, side=(at("crotch"), sign * lateral))
        out["chest_girth"] = 100.0 * girth["chest_girth"]
        out["waist_girth"] = 100.0 * girth["waist_girth"]
        out["hip_girth"] = 100.0 * girth["hip_girth"]
        out["thigh_girth"] = 50.0 * (girth["thigh_l"] + girth["thigh_r"])
        out["upper_arm_girth"] = 50.0 * (girth["upper_arm_l"] + girth["upper_arm_r"])
        out["neck_girth"] = 100.0 * girth["neck_girth"]
        out["inseam"] = 100.0 * crotch_height
        out["arm_length"] = 50.0 * sum(np.linalg.norm(at(f"shoulder_{s}") - at(f"elbow_{s}"))
                                       + np.linalg.norm(at(f"elbow_{s}") - at(f"wrist_{s}")) for s in "lr")
        breadth = at("shoulder_l") - at("shoulder_r")
        out["shoulder_breadth"] = 100.0 * float(np.linalg.norm(breadth - (breadth @ n) * n))
        ordered = {k: float(out[k]) for k in self.names if k in out}
        return Measurements(ordered, notes=notes, volume_l=volume_l,
                            floor={"normal": n, "offset": offset, **self.floor_info})

    def _crotch(self, V, crotch, lateral, n, offset):
        """Height (metres) of the crotch above the floor: the lowest point of the torso's
        section by the body's mid-plane, within :data:`CROTCH_RADIUS` of the crotch landmark, denoised by a
        parabola through the section points within 2 cm (front to back) of the lowest."""
        ends, _ = self._section(V, "crotch", crotch, lateral)
        pts = ends.reshape(-1, 3)
        pts = pts[np.linalg.norm(pts - crotch, axis=1) < CROTCH_RADIUS]
        if len(pts) < 3:
            return float(crotch @ n - offset)
        h = pts @ n - offset
        forward = np.cross(n, lateral)
        s = pts @ forward
        s0 = s[np.argmin(h)]
        near = np.abs(s - s0) < 0.02
        if near.sum() < 6:
            return float(h.min())
        x = s[near] - s0
        A = np.stack([np.ones_like(x), x, x * x], axis=1)
        (c0, c1, c2), *_ = np.linalg.lstsq(A, h[near], rcond=None)
        fitted = A @ np.array([c0, c1, c2])
        if c2 > 0 and abs(c1 / (2 * c2)) < 0.02:           # the parabola's bottom, within reach
            return float(min(fitted.min(), c0 - c1 * c1 / (4 * c2)))
        return float(fitted.min())


def measure(vertices, landmarks: Landmarks | None = None, faces=None, *, parts=None, closing=None,
            up=(0.0, 1.0, 0.0), density: float = DEFAULT_DENSITY, attributes: str = "iso") -> Measurements:
    """The measurements of one body, by the definitions (module docstring).

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        The body, metres: template topology, or a scan with landmarks from
        :func:`~scapekit.reshape.landmarks_on_scan` and parts from
        :func:`~scapekit.reshape.landmarks.face_parts_on_scan`.
    landmarks : Landmarks, optional
        Default: the template's.
    faces : (n_faces, 3) int array, optional
        Default: the template's faces (template topology).
    parts : (n_faces,) int array, optional
        Default: the template's.
    closing : (body_vertices, body_faces), optional
        The body fitted to it, to close its holes (see :func:`closing_faces`).
    up : (3,) float array
    density : float
        kg/m³ (default :data:`DEFAULT_DENSITY`).
    attributes : {"iso", "paper"}

    Returns
    -------
    Measurements
        ``stature`` (cm), ``mass`` (kg), ``bmi`` (kg/m²), the girths, ``inseam``,
        ``arm_length``, ``shoulder_breadth`` (cm), in the order of :data:`ISO_MEASUREMENTS`;
        ``notes`` says what was closed or left out (an open mesh with no ``closing`` has no
        mass or BMI).
    """
    if faces is None:
        from ..assets import load_template

        faces = load_template().faces
    return BodyMeasurer(vertices, faces, landmarks, parts, closing=closing, up=up, density=density,
                        attributes=attributes).measure(vertices)

"""The fast measurer: :class:`BodyMeasurer` is set up once for a mesh and reads moved copies.

The definitions are :mod:`scapekit.reshape.measurements`'; here the set-up (the landmarks and
body parts carried to the mesh, the faces near each plane, the sole and crown vertices) and the
reading (the plane sections, the floor, the crotch, the volume), in a few milliseconds a
reading — what the reshaping sliders and solver call.
"""

from __future__ import annotations

import numpy as np

from .._checks import as_faces, as_points, as_positive
from ..errors import BadInputError
from .girths import (SOLE_CENTRES, _hull_perimeter, _lowest, _section, _volume, boundary_edges,
                     crown_height, floor_plane, hull_2d, hull_contains, plane_basis, section_loops)
from .landmarks import PARTS, Landmarks, template_face_parts, template_landmarks
from .closing import closing_faces, closing_stitch
from .measurements import (BAND, CROTCH_RADIUS, DEFAULT_DENSITY, ISO_MEASUREMENTS, NECK_LEVEL,
                           PAPER_MEASUREMENTS, THIGH_DROP, Measurements)

__all__ = ["BodyMeasurer"]

#: what an open mesh's note says when no fitted body closes it (after "mass, bmi:")
OPEN_NOTE = "the mesh is not closed (it has holes) and no fitted body was given to close them"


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
    open_note : str, optional
        Why an open mesh without ``closing`` has no mass, as its note says after "mass, bmi:"
        (default: no fitted body was given; the reshaper says its fit failed).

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
                 up=(0.0, 1.0, 0.0), density: float = DEFAULT_DENSITY, attributes: str = "iso",
                 open_note: str = OPEN_NOTE):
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
        self.faces, self.parts, self.attributes = np.ascontiguousarray(F, dtype=np.int64), parts, attributes
        self.names = ISO_MEASUREMENTS if attributes == "iso" else PAPER_MEASUREMENTS
        self.open_note = str(open_note)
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
        smooth_from = len(V) if len(P) > len(V) else None         # the closing body's points
        n, offset, info = floor_plane(P, up=self.up, normals=merged_normals, smooth_from=smooth_from)
        self.normal, self._normals = n, merged_normals
        self.floor_info = {k: v for k, v in info.items() if k != "candidates"}
        t = P @ n - offset
        soles = info["candidates"]
        lowest = t[soles].min()
        self._soles = soles[t[soles] < lowest + 0.016]
        # the reading's centres (its SOLE_CENTRES lowest) are looked for among the set-up's
        # 4 x SOLE_CENTRES lowest: the soles barely move under a reshape (the transfer keeps them)
        ts = t[self._soles]
        centre = np.zeros(len(ts), bool)
        centre[np.argsort(ts)[:4 * SOLE_CENTRES]] = True
        self._sole_centres = centre
        self._sole_pairs = self._pairs(P, self._soles, centre)
        self._soles_smooth = np.flatnonzero(self._soles >= len(V)) if smooth_from else np.zeros(0, np.int64)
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
    def _cut(self, V, key, origin, normal, *, radius=None, loop=False, side=None, probes=None):
        """Convex-hull girth (metres) of the plane's section of its faces: with ``probes``
        (points inside the body there), only the loops around one of them — a hand near the
        hips that a poor fit labelled as thigh is a loop of its own and stays out."""
        ends, keys = self._section(V, key, origin, normal)
        if len(ends) and probes is not None:
            label = section_loops(keys)
            basis = plane_basis(normal)
            inside = np.zeros(label.max() + 1, bool)
            for k in range(len(inside)):
                P2 = ends[label == k].reshape(-1, 3) @ basis.T
                if len(P2) < 3:
                    continue
                inside[k] = hull_contains(P2[hull_2d(P2)], np.asarray(probes) @ basis.T).any()
            if inside.any():
                keep = inside[label]
                ends, keys = ends[keep], keys[keep]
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
        pool = np.flatnonzero(self._sole_centres)
        centre[pool[np.argsort(t[pool])[:SOLE_CENTRES]]] = True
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
        offset = _lowest(coef[:, 0], lo)
        if len(self._soles_smooth):                     # the closing body's, as floor_plane takes them
            offset = min(offset, float(t[self._soles_smooth].min()))
        return offset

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
            notes.append(f"mass, bmi: {self.open_note}")
        lateral = at("hip_l") - at("hip_r")
        lateral -= (lateral @ n) * n
        lateral /= np.linalg.norm(lateral)
        girth = {}
        for key, origin, normal, _ in self._plane_specs(L, n):
            if key.startswith("thigh") or key == "crotch":
                continue
            loop = key.startswith(("upper_arm", "neck"))
            probes = {"chest_girth": [0.25 * (at("nipple_l") + at("nipple_r")) + 0.5 * at("chest_back")],
                      "waist_girth": [origin],
                      "hip_girth": [at("hip_joint_l"), at("hip_joint_r"), 0.5 * (at("hip_l") + at("hip_r"))]}
            girth[key] = self._cut(V, key, origin, normal, radius=0.12 if loop else None, loop=loop,
                                   probes=probes.get(key))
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

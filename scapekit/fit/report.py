"""What a fit found: its distances to the scan, split by skin, garment and hair, and the
parts of a scan no body explains (a second person, a chair, a carried object) — the numbers
:func:`scapekit.fit.stage.assess` turns into a verdict.
"""

from __future__ import annotations

import numpy as np

from ..geometry import vertex_areas, vertex_normals
from .labels import scan_graph
from .stage import CLOTH_MAX

__all__ = ["fit_stats", "level_surface", "self_intersection", "unexplained_parts"]


def self_intersection(vertices, faces, exclude=None, *, offset=0.004):
    """The share of a closed surface's area that lies inside the surface itself.

    Each vertex is tested a little outside itself (``offset`` metres along its normal): on
    a surface that does not pass through itself that point is outside (winding number 0);
    on a limb sunk into another part it is inside (1). libigl's fast winding number
    (Barill et al. 2018) answers all vertices at once (0.06 s for the 13,380-vertex body).

    Why: a fit that swells into drapery can match a statue's skin while its legs merge into
    one balloon and an arm sinks into the chest — no distance or β bound says so, but the
    body crossing itself does. :func:`~scapekit.fit.fit_scan` leaves the hands out (``exclude``:
    the skin of :data:`~scapekit.fit.labels.HAND_BONES`), since a hand resting on a hip or a
    thigh sinks into it a little in any fit and its fingers hold much of the surface's detail.
    Measured so: 0.2 % on the mean body and the bare bench, at most 6 % on the clothed bench
    (hands on the thighs), 25-29 % on the two Maria statue fits.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array
    exclude : (n_verts,) bool array, optional
        Vertices whose area is not counted (they are still part of the surface tested against).

    Returns
    -------
    float
        Area share in [0, 1] of the counted vertices (one third of each adjacent triangle's area).
    """
    import igl

    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    outside = V + offset * vertex_normals(V, F)
    inside = igl.fast_winding_number(V, F, outside) > 0.5
    area = vertex_areas(V, F)
    if exclude is not None:
        area = np.where(np.asarray(exclude, dtype=bool), 0.0, area)
    total = float(area.sum())
    return float(area[inside].sum() / total) if total > 0 else 0.0


def unexplained_parts(points, faces, explained, joints, bone_names, *, cloth=None, min_share=0.03):
    """What the parts of the scan the body does not explain are, in words, biggest first.

    ``explained`` is :func:`fit_stats`' mask and ``cloth`` the scan's garment and hair labels
    (``Fit.scan_labels > 0``). Unexplained points are grouped into connected pieces of the
    scan; each piece of at least ``min_share`` of the scan is named by where it lies against
    the fitted skeleton: at the hands (an object held), under the hips and around the thighs
    (a chair, a seat), beside the body (another person, or an object). A flat, level surface at
    a seat's height among them (:func:`level_surface`) is said first — a person sitting — and
    the other pieces then (the chair, the bent legs) are not. A piece that is cloth throughout
    (:data:`DRAPED_SHARE` of it) and not at the hands or beside the body is loose drapery that
    stands off the body beyond what clothing explains: so are the many small pieces left over
    when most of them are cloth (the side walls of a statue's folds, a cloak's hem on the
    floor: measured on bench_real.py's Maria.glb, 11 % of the scan in 201 pieces, 97 % of it
    cloth, none of them 3 % of the scan). Pieces said alike are said once, their shares summed.
    """
    from scipy.sparse.csgraph import connected_components

    far = ~explained
    n = len(points)
    if far.sum() < min_share * n:
        return []
    cloth = np.zeros(n, bool) if cloth is None else np.asarray(cloth, dtype=bool)
    A = scan_graph(points, faces)
    sub = A[far][:, far]
    n_comp, comp = connected_components(sub, directed=False)
    sizes = np.bincount(comp, minlength=n_comp)
    far_index = np.flatnonzero(far)
    names = list(bone_names)
    at = lambda *bones: np.array([joints[names.index(b)] for b in bones if b in names])  # noqa: E731
    hands, hips, knees = at("hand_l", "hand_r"), at("thigh_l", "thigh_r"), at("calf_l", "calf_r")
    pelvis = at("pelvis")
    height = float(np.ptp(points[:, 1]))
    seat = level_surface(points, faces, far)
    out = {}          # what was said -> the share of the scan it covers (said alike: summed)
    if seat is not None:
        out[f"a flat, level surface {100 * seat[0]:.0f} cm above the floor ({1e4 * seat[1]:.0f} cm², a chair "
            "or a seat?) with the body on it: scan the person standing, with nothing under or against them"] = None
    said = np.zeros(n, bool)  # the unexplained points a piece said above covers
    drapery = ("loose cloth that stands off the body (drapery, a cloak or a wide skirt: its folds and hem){}: the "
               "limbs under it cannot be seen, so their pose is a guess")

    def say(what, members):
        out[what] = out.get(what, 0) + len(members)
        said[members] = True

    for c in np.argsort(-sizes):
        if sizes[c] < min_share * n:
            break
        members = far_index[comp == c]
        piece = points[members]
        centre = piece.mean(axis=0)
        span = float(np.linalg.norm(np.ptp(piece, axis=0)))
        near_hand = len(hands) and np.min(np.linalg.norm(piece[:, None] - hands[None], axis=2)) < 0.12
        horizontal = np.linalg.norm((centre - pelvis[0])[[0, 2]]) if len(pelvis) else 0.0
        low = len(hips) and centre[1] < hips[:, 1].mean() + 0.05 and (len(knees) == 0 or centre[1] > 0.1 * height)
        draped = cloth[members].mean() >= DRAPED_SHARE
        if seat is not None and not near_hand:
            continue                                   # the chair, or the legs bent on it
        if near_hand and centre[1] > (knees[:, 1].mean() if len(knees) else 0.0):
            say(f"a large object at the hands, {100 * span:.0f} cm across{{}}: scan the person without it", members)
        elif low and horizontal < 0.45:
            say(drapery if draped else "something under and around the hips and thighs (a chair, a seat?){}: scan "
                "the person standing, with nothing under or against them", members)
        elif horizontal > 0.3:
            say("something beside the body (another person, an object?){}: crop the scan to one person", members)
        else:
            say(drapery if draped else f"a part the body does not explain around the {_region(centre, joints, names)}{{}}",
                members)
    rest = far & ~said
    if seat is None and rest.sum() >= min_share * n and cloth[rest].mean() >= DRAPED_SHARE:
        say(drapery, np.flatnonzero(rest))
    share = lambda k: "" if k is None else f", {100 * k / n:.0f}% of the scan"  # noqa: E731
    return [what.format(share(k)) for what, k in out.items()]


#: a piece of the unexplained scan that is cloth over this share of it is loose drapery
#: (:func:`unexplained_parts`); a chair or a held box a scan fuses with the body is labelled
#: cloth too, but is said first by its seat or at the hands
DRAPED_SHARE = 0.8


#: a seat: a level (normal within 10° of up), flat (within 1 cm of one height) surface of at
#: least this area (m²) among the unexplained parts, ...
SEAT_AREA = 0.02
#: ... between these heights above the floor (m): stools and chairs, not a plinth or a table.
SEAT_HEIGHTS = (0.25, 0.8)


def level_surface(points, faces, mask):
    """(height above the floor m, area m²) of the largest flat, level, upward-facing surface
    among the faces whose vertices are all in ``mask`` — a chair's seat, which a body has no
    such patch of — at a seat's height (:data:`SEAT_HEIGHTS`), or None."""
    if faces is None or len(faces) == 0:
        return None
    F = np.asarray(faces)
    F = F[np.asarray(mask)[F].all(axis=1)]
    if len(F) == 0:
        return None
    from ..geometry import triangle_areas, triangle_normals

    P = np.asarray(points, dtype=np.float64)
    area = triangle_areas(P, F)
    up = triangle_normals(P, F)[:, 1] > np.cos(np.radians(10.0))
    h = P[F, 1].mean(axis=1) - float(P[:, 1].min())
    keep = up & (h > SEAT_HEIGHTS[0]) & (h < SEAT_HEIGHTS[1])
    if area[keep].sum() < SEAT_AREA:
        return None
    bins = np.floor(h[keep] / 0.01).astype(np.int64)            # 1 cm slabs, and each with its neighbour
    first = bins.min()
    per = np.bincount(bins - first, weights=area[keep])
    pair = per + np.r_[per[1:], 0.0]
    k = int(np.argmax(pair))
    if pair[k] < SEAT_AREA:
        return None
    return 0.01 * (first + k + 1), float(pair[k])


def _region(point, joints, names):
    """The bone whose head is nearest a point (a word for where on the body it is)."""
    body = [i for i, n in enumerate(names) if not n.startswith(("thumb", "index", "middle", "ring", "pinky", "Root"))]
    j = body[int(np.argmin(np.linalg.norm(joints[body] - point, axis=1)))]
    return names[j].replace("_l", " (left)").replace("_r", " (right)").replace("_01", "").replace("_", " ")


def fit_stats(residuals, offsets, labels, vertices, faces, points, tree, nearest, scan_normals=None):
    """``Fit.stats``: the scan-to-model distances, and how much of each surface the other
    explains, clothing counted (see :func:`scapekit.fit.stage.assess`); and the mask of scan
    vertices explained.

    A scan vertex is explained when it lies within 3 cm of M', or is cloth that *covers* the
    body: up to :data:`~scapekit.fit.stage.CLOTH_MAX` outside it and facing away from it (its
    normal within 70° of the direction from its nearest body point) — the back of a box held
    in front of the chest faces the body, a shirt never does.
    """
    body_to_scan, near = tree.query(vertices)
    cloth = labels > 0
    skin = ~cloth
    normals = vertex_normals(vertices, faces)
    covering = cloth & (offsets > 0) & (offsets < CLOTH_MAX)
    if scan_normals is not None:
        out = points - vertices[nearest]
        facing = np.einsum("ij,ij->i", out, scan_normals) > np.cos(np.radians(70.0)) * np.linalg.norm(out, axis=1)
        covering &= facing
    explained = (residuals < 0.03) | covering
    under = (cloth[near] & (body_to_scan < CLOTH_MAX)
             & (np.einsum("ij,ij->i", points[near] - vertices, normals) > 0))
    covered = (body_to_scan < 0.03) | under
    stats = {
        "mean_mm": 1000 * float(residuals.mean()),
        "rms_mm": 1000 * float(np.sqrt(np.mean(residuals**2))),
        "p95_mm": 1000 * float(np.percentile(residuals, 95)),
        "max_mm": 1000 * float(residuals.max()),
        "scan_coverage": float(np.mean(residuals < 0.03)),
        "body_coverage": float(np.mean(body_to_scan < 0.03)),
        "garment_share": float(np.mean(labels == 1)),
        "hair_share": float(np.mean(labels == 2)),
        "skin_mean_mm": 1000 * float(residuals[skin].mean()) if skin.mean() >= 0.05 else None,
        "explained_coverage": float(np.mean(explained)),
        "covered_body": float(np.mean(covered)),
    }
    return stats, explained, covered


#: the limbs whose cover :func:`limb_coverage` measures, by their game_engine bones: the bone a body
#: vertex weighs most on makes it part of one (hands and feet aside: a scanner misses fingers and soles)
LIMBS = {"upper arm": "upperarm", "forearm": "lowerarm", "thigh": "thigh", "shank": "calf"}


def limb_coverage(covered, weights, bone_names):
    """The share of each limb of the fitted body that the scan covers, by name (e.g.
    ``"forearm (right)"``): ``covered`` is :func:`fit_stats`' mask of body vertices within
    3 cm of the scan or under its clothing. A limb the fit put where the scan has none — an
    arm hanging where the scan's hand is on its hip — is barely covered (0-31 % on two such
    fits), a fitted one is (94-100 % on every bench fit that passed)."""
    from .solver import pose_bones

    names = list(bone_names)
    bone_of = {ge: b for b, ge in pose_bones(names)}   # game_engine name -> this skeleton's (Mixamo's)
    heaviest = np.argmax(np.asarray(weights), axis=1)
    covered = np.asarray(covered, dtype=bool)
    out = {}
    for word, bone in LIMBS.items():
        for side, name in (("l", "left"), ("r", "right")):
            b = bone_of.get(f"{bone}_{side}")
            part = heaviest == names.index(b) if b is not None else np.zeros(len(covered), bool)
            if part.any():
                out[f"{word} ({name})"] = float(covered[part].mean())
    return out

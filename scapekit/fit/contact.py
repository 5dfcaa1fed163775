"""The body may not pass through itself, nor through the floor: contact pairs for the fit.

A scan of a draped statue, or of a long dress, hides the legs and often the arms in one
surface. Nothing in the data term stops the body from filling it: the thighs swell into the
drapery between them and merge into one balloon, an arm sinks into the trunk, and the fit
matches the surface with a body no person has (measured on the Maria statue: 26–32 % of the
fitted body inside itself, refused by :func:`~scapekit.fit.report.self_intersection`).

So each ICP round also pairs every body vertex that lies inside *another* body part with that
part's surface: its nearest vertex there, if the vertex lies behind that vertex's tangent
plane (the point-to-plane sign test of :func:`~scapekit.fit.labels.signed_offsets`), is pulled
out to the plane — a point-to-plane pair with the target on the plane, in the same least
squares as the scan pairs, recomputed every round as they are. This is the interpenetration
penalty of body-fitting methods (SMPLify-X, Pavlakos et al. 2019, with a bounding-volume
hierarchy over triangles), done the ICP way, by nearest vertices, which the fit already uses
for its data term.

The floor is a contact too (:func:`floor_pairs`): every body vertex below it is paired with the
floor plane. The scan pairs already do so for the vertices they sample, but a random tenth
holds only a few of the soles' vertices, too few to lift a body standing in shoes, whose
floor :func:`~scapekit.fit.fit_scan` raises by a sole's thickness once the feet are found
to be shod.

Parts are the legs, the arms (without the hands) and the trunk with the head
(:data:`PART_BONES`); only vertices skinned almost wholly (:data:`PURITY`) to one part take
part, so a joint's own crease (the groin, the armpit, a bent elbow) never counts. The hands
are left out: a hand on a hip or at a cheek rests on it, and its fingers are not posed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["PART_BONES", "PART_RANK", "PURITY", "Contact", "body_parts", "floor_pairs", "joined", "self_contact_pairs"]

#: bones of each body part whose vertices must not enter another part; every other bone
#: (pelvis, spine, clavicles, neck, head) is the trunk's, the hands' bones are no part's
PART_BONES = {
    "left leg": ("thigh_l", "calf_l", "foot_l", "ball_l"),
    "right leg": ("thigh_r", "calf_r", "foot_r", "ball_r"),
    "left arm": ("upperarm_l", "lowerarm_l"),
    "right arm": ("upperarm_r", "lowerarm_r"),
}
#: which part gives way where two meet: an arm comes out of a leg or the trunk (a hand on a
#: thigh or a hip rests on it; denting the thigh instead shrank it, the clothed bench's
#: skirt-hands-thighs spine 19 -> 29 mm), the legs out of each other and the trunk, and the
#: trunk (ranked above them all) out of nothing
PART_RANK = (1, 1, 0, 0)
#: a vertex takes part when this share of its skin weight is on one part
PURITY = 0.9


@dataclass(frozen=True)
class Contact:
    """Fixed-size self-contact pairs (padded with zero weights), the arrays of a data pair."""

    model_index: np.ndarray
    target: np.ndarray
    normal: np.ndarray
    weight: np.ndarray
    n_inside: int  #: how many vertices were found inside (or below the floor), before thinning


def joined(*blocks) -> Contact:
    """Blocks of pairs (:class:`Contact`, or the scan's :class:`~scapekit.fit.correspondences.Pairs`)
    as one, in order: the solver's model index, target, normal and weight arrays."""
    def cat(k):
        return np.concatenate([getattr(b, k) for b in blocks])

    return Contact(model_index=cat("model_index").astype(np.int32), target=cat("target"), normal=cat("normal"),
                   weight=cat("weight"), n_inside=sum(getattr(b, "n_inside", 0) for b in blocks))


def body_parts(weights, bone_names, purity=PURITY):
    """Each vertex's body part (an index; the trunk is ``len(PART_BONES)``) and whether it is
    skinned almost wholly to it (at least ``purity`` of its weight) and is not the hand's."""
    from .labels import HAND_BONES

    names = list(bone_names)
    W = np.asarray(weights, dtype=np.float64)
    trunk, hand = len(PART_BONES), len(PART_BONES) + 1
    bone_part = np.full(len(names), trunk)
    for k, bones in enumerate(PART_BONES.values()):
        bone_part[[names.index(b) for b in bones if b in names]] = k
    bone_part[[i for i, b in enumerate(names) if b.startswith(HAND_BONES)]] = hand
    share = np.stack([W[:, bone_part == k].sum(axis=1) for k in range(hand + 1)], axis=1)
    part = share.argmax(axis=1)
    return part, (share.max(axis=1) >= purity) & (part != hand)


def self_contact_pairs(vertices, normals, part, pure, *, n_pairs=256, reach=0.05, margin=0.002) -> Contact:
    """Pairs pulling body vertices that lie inside another body part back out of it.

    Parameters
    ----------
    vertices, normals : (n_verts, 3) float arrays
        The posed body and its unit vertex normals.
    part, pure : (n_verts,) arrays
        From :func:`body_parts`.
    n_pairs : int
        Fixed number of pairs (so the solver compiles once); the vertices found inside are
        thinned evenly to it.
    reach : float
        Farthest other-part vertex (metres) a vertex is tested against.
    margin : float
        The target lies this far outside the other part's tangent plane.

    Returns
    -------
    Contact
    """
    V = np.asarray(vertices, dtype=np.float64)
    N = np.asarray(normals, dtype=np.float64)
    index, j = [], []
    rank = np.asarray(PART_RANK + (max(PART_RANK) + 1, -1))   # the trunk above every limb; hands none
    for k in np.unique(part[pure]):
        # a part comes out of parts that rank as high or higher; a lower one does not dent it
        others = np.flatnonzero(pure & (part != k) & (rank[part] >= rank[k]))
        mine = np.flatnonzero(pure & (part == k))
        if len(others) == 0:
            continue
        dist, near = cKDTree(V[others]).query(V[mine], distance_upper_bound=reach)
        found = np.isfinite(dist)
        index.append(mine[found])
        j.append(others[near[found]])
    index = np.concatenate(index) if index else np.zeros(0, dtype=int)
    j = np.concatenate(j) if j else np.zeros(0, dtype=int)
    depth = np.einsum("ij,ij->i", V[index] - V[j], N[j])
    inside = np.flatnonzero(depth < 0)
    n_inside = len(inside)
    if n_inside > n_pairs:
        inside = inside[np.linspace(0, n_inside - 1, n_pairs).round().astype(int)]
    model_index = np.zeros(n_pairs, dtype=np.int32)
    target = np.zeros((n_pairs, 3))
    normal = np.zeros((n_pairs, 3))
    weight = np.zeros(n_pairs)
    m = len(inside)
    i, jj = index[inside], j[inside]
    depth = depth[inside]
    model_index[:m] = i
    normal[:m] = N[jj]
    target[:m] = V[i] - (depth - margin)[:, None] * N[jj]
    weight[:m] = 1.0
    return Contact(model_index=model_index, target=target, normal=normal, weight=weight, n_inside=n_inside)


def floor_pairs(vertices, floor, *, n_pairs=128) -> Contact:
    """Pairs lifting every body vertex below the height ``floor`` (model-frame y) onto the
    floor plane (thinned evenly to ``n_pairs``; all zero weights when ``floor`` is None)."""
    V = np.asarray(vertices, dtype=np.float64)
    sunk = np.zeros(0, dtype=int) if floor is None else np.flatnonzero(V[:, 1] < floor)
    n_sunk = len(sunk)
    if n_sunk > n_pairs:
        sunk = sunk[np.linspace(0, n_sunk - 1, n_pairs).round().astype(int)]
    m = len(sunk)
    model_index = np.zeros(n_pairs, dtype=np.int32)
    target = np.zeros((n_pairs, 3))
    normal = np.zeros((n_pairs, 3))
    weight = np.zeros(n_pairs)
    model_index[:m] = sunk
    if m:
        target[:m] = V[sunk] * [1.0, 0.0, 1.0] + [0.0, floor, 0.0]
    normal[:m] = [0.0, 1.0, 0.0]
    weight[:m] = 1.0
    return Contact(model_index=model_index, target=target, normal=normal, weight=weight, n_inside=n_sunk)

"""Which parts of a scan are skin, garment or hair: the per-vertex label of a clothed fit.

The body is inside or on the clothed surface (Bălan & Black 2008, "The naked truth"; Zhang
et al. 2017, BUFF): where the scan is skin the fitted body M' lies on it, where it is a
garment or hair the scan lies *outside* M', by the cloth's ease. So a scan vertex is labelled
from its signed distance to M' (positive outside): skin within ``garment_mm`` of the body (or
inside it), garment or hair beyond — after the labels are made spatially coherent on the
scan (a soft score smoothed over the scan's edges, then garment islands and skin islands
smaller than ``min_share`` of the scan absorbed by their surroundings), since a garment is a
region, not a scatter of points. The threshold has hysteresis, as edges do in Canny's
detector: a region beyond ``grow_mm`` (6 mm) that holds cloth beyond ``garment_mm`` (8 mm) is
cloth throughout — a garment's ease varies and the body swells into its tighter parts, while
a lone region between the two is a fit's misfit (measured: one threshold of 6 mm took 1.9 % of
the bare CGAL man, fitted at 4.3 mm, for trousers on the shanks; with the hysteresis none, and
``bench/bench_clothed.py``'s ½·L1 went 0.0626 → 0.0590). Three rules keep it honest:

* cloth lies *outside* the body only, and a head the scan lies on both sides of (more than
  ``through_share`` of it over ``through_mm`` inside the body) is misfitted, not dressed — a
  head not yet turned to the scan's, whose face would be taken for hair and stop pulling it
  round — so none of it is hair. Only the head (:data:`MISFIT_BONES`): a body swollen into a
  skirt or a hair curtain pokes through it in places too (measured on ``bench/bench_clothed.py``'s
  skirts: 8–17 % of the thighs' and pelvis's scan over 6 mm inside, 10–30 % over 8 mm outside),
  and vetoing those parts kept the skirt labelled skin and the body swollen; there the
  asymmetric pairs (:mod:`~scapekit.fit.correspondences`) push the body back in where it pokes
  through, as they do a misplaced limb. A fit not yet near the scan anywhere — more than
  ``unconverged_share`` of the whole scan over ``through_mm`` inside the body (a draped statue
  the body misses by 4 cm: 29 %; the clothed bench's cases at their first labels: 7–11 %) —
  has the test on every body part, else its cloth grows round by round as the body shrinks
  away from the scan (measured on that statue: 46 % → 91 % cloth, the fit 38 → 76 mm);
* a separate piece of the scan (a skirt, a shoe, a hair curtain modelled apart) that is mostly
  cloth is cloth throughout; the hands (whose fingers the fit does not pose) never are;
* cloth on the head — vertices whose closest body point weighs mostly on ``head`` or
  ``neck_01``, and any cloth region a quarter of which does — is hair.

Tight garments (a few millimetres of ease), and loose ones the body model can swell into,
cannot be told from skin by geometry alone and are labelled skin; that is harmless to the
fit and the rig, which treat them as the body's surface.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = ["SKIN", "GARMENT", "HAIR", "LABEL_NAMES", "GARMENT_MM", "GROW_MM", "MISFIT_BONES", "FOOT_BONES",
           "SHOD_SHARE", "UNSHOD_SHARE", "label_scan", "signed_offsets", "scan_graph", "foot_vertices",
           "feet_cloth_share"]

SKIN, GARMENT, HAIR = 0, 1, 2
LABEL_NAMES = ("skin", "garment", "hair")

#: bones whose skin weights make a body point part of the head, for hair.
HEAD_BONES = ("head", "neck_01")
#: a scan vertex farther outside the body than this (mm) is cloth ...
GARMENT_MM = 8.0
#: ... and so is one farther than this, in a region that holds such cloth (hysteresis)
GROW_MM = 6.0
#: bones whose scan, lying on both sides of the body, marks a misfit rather than cloth (the
#: module docstring says why the head alone)
MISFIT_BONES = ("head",)
#: bones whose skin weights make a body point part of a foot, for shoes
FOOT_BONES = ("foot_l", "foot_r", "ball_l", "ball_r")
#: the feet are in shoes when more than this share of the scan nearest them is garment
#: (:func:`feet_cloth_share`), and are still, or are said to be (:func:`describe_garments`),
#: down to :data:`UNSHOD_SHARE`: real shoes' share flickers about one half over a fit's
#: labellings (``bench/bench_clothed.py``'s hands-hips-trousers at seed 0: 0.40, 0.47, 0.52,
#: 0.47, 0.46), a bare foot's cloth is a patch under the sole (bench_real.py's floor.ply: 1.3 %
#: of the scan, 0.11 of the feet's scan at its last labelling)
SHOD_SHARE = 0.5
UNSHOD_SHARE = 0.35
#: bone name prefixes of the hands (never labelled cloth)
HAND_BONES = ("hand", "thumb", "index", "middle", "ring", "pinky")


def foot_vertices(weights, bone_names):
    """Which body vertices are part of a foot: heaviest on one of :data:`FOOT_BONES`."""
    feet = [i for i, b in enumerate(bone_names) if b in FOOT_BONES]
    return np.isin(np.asarray(weights).argmax(axis=1), feet)


def feet_cloth_share(labels, nearest, feet):
    """The share of the scan vertices nearest the body's feet (``nearest``: each scan vertex's
    nearest body vertex; ``feet``: :func:`foot_vertices`) that is garment; 0 with none."""
    on_feet = np.asarray(feet)[np.asarray(nearest)]
    return float(np.mean(np.asarray(labels)[on_feet] == GARMENT)) if on_feet.any() else 0.0


def hand_weight(weights, bone_names):
    """Each row's skin weight on the :data:`HAND_BONES` (0 where the skeleton has none)."""
    hands = [i for i, b in enumerate(bone_names) if b.startswith(HAND_BONES)]
    return np.asarray(weights)[:, hands].sum(axis=1)


def signed_offsets(points, model_vertices, model_normals, tree=None):
    """Signed distance of each point to the body, positive outside, and its nearest body vertex.

    The point-to-plane offset along the nearest model vertex's normal: cheap (a k-d tree query
    per point, ~20× faster than exact point-to-triangle distances at 100K points) and, for a
    smooth closed body within a few centimetres, within a millimetre of the exact signed
    distance where it matters (the sign).

    Parameters
    ----------
    points : (n, 3) float array
    model_vertices, model_normals : (n_verts, 3) float arrays
        M' and its unit vertex normals (outward).
    tree : cKDTree, optional
        Over ``model_vertices``.

    Returns
    -------
    offset : (n,) float array
        Metres; positive where the point lies outside the body.
    distance : (n,) float array
        Distance to the nearest body vertex, metres.
    nearest : (n,) int array
    """
    tree = tree or cKDTree(model_vertices)
    distance, nearest = tree.query(points)
    offset = np.einsum("ij,ij->i", points - model_vertices[nearest], model_normals[nearest])
    return offset, distance, nearest


def scan_graph(points, faces=None, k=8):
    """The scan's vertex adjacency (its edges; k nearest neighbours for a point cloud), CSR."""
    n = len(points)
    if faces is not None and len(faces):
        f = np.asarray(faces)
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    else:
        _, idx = cKDTree(points).query(points, k=min(k + 1, n))
        e = np.stack([np.repeat(np.arange(n), idx.shape[1] - 1), idx[:, 1:].ravel()], axis=1)
    A = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
    A = A.tocsr()
    A.data[:] = 1.0
    return A


def _smooth(score, A, iterations):
    deg = np.asarray(A.sum(axis=1)).ravel()
    for _ in range(iterations):
        score = 0.5 * score + 0.5 * np.divide(A @ score, deg, out=score.copy(), where=deg > 0)
    return score


def _pieces(mask, A):
    """``(n_pieces, piece)``: the connected pieces of the ``mask`` vertices in graph ``A``, one
    label per masked vertex (in ``np.flatnonzero(mask)`` order)."""
    return connected_components(A[mask][:, mask], directed=False)


def _absorb_small(mask, A, min_size):
    """``mask`` with its connected components smaller than ``min_size`` vertices removed."""
    n_comp, comp = _pieces(mask, A)
    sizes = np.bincount(comp, minlength=n_comp)
    keep = np.zeros(len(mask), bool)
    keep[np.flatnonzero(mask)] = sizes[comp] >= min_size
    return keep


def label_scan(points, offsets, nearest, model_weights, bone_names, *, faces=None, graph=None,
               garment_mm=GARMENT_MM, grow_mm=GROW_MM, ramp_mm=5.0, smoothing=6, min_share=0.004,
               through_mm=6.0, through_share=0.05, misfit_bones=MISFIT_BONES, unconverged_share=0.2):
    """Skin / garment / hair label of each scan vertex (module docstring).

    Parameters
    ----------
    points : (n_scan_verts, 3) float array
    offsets : (n_scan_verts,) float array
        Signed distance to M', metres, positive outside (:func:`signed_offsets`).
    nearest : (n_scan_verts,) int array
        Nearest model vertex of each scan vertex.
    model_weights : (n_verts, n_joints) float array
        Skin weights of M' (for hair: the head's).
    bone_names : sequence of str
    faces : (n_scan_faces, 3) int array, optional
        The scan's triangles (a point cloud uses its nearest neighbours).
    graph : sparse matrix, optional
        :func:`scan_graph`, when the caller has it.
    garment_mm : float
        Offset beyond which a vertex is cloth (the score is ½ there).
    grow_mm : float or None
        Hysteresis: a connected region beyond this offset that holds cloth (after small
        islands are absorbed) is cloth throughout; None: no growing.
    ramp_mm : float
        Width of the soft score's ramp around ``garment_mm`` (and ``grow_mm``).
    smoothing : int
        Rounds of neighbour averaging of the score.
    min_share : float
        Garment and skin islands smaller than this share of the scan's vertices are absorbed.
    through_mm, through_share : float
        A body part of ``misfit_bones`` (the scan vertices nearest to one bone's skin) more
        than ``through_share`` of whose scan lies over ``through_mm`` *inside* the body is
        misfitted there, and none of it is cloth.
    misfit_bones : sequence of str
        The bones that test applies to (default :data:`MISFIT_BONES`, the head)...
    unconverged_share : float
        ... or every bone, when more than this share of the whole scan lies over
        ``through_mm`` inside the body.

    Returns
    -------
    (n_scan_verts,) int8 array
        :data:`SKIN`, :data:`GARMENT` or :data:`HAIR`.
    """
    n = len(points)
    A = graph if graph is not None else scan_graph(points, faces)
    offsets = np.asarray(offsets)

    def beyond(mm):  # the smoothed soft score of lying over ``mm`` outside the body, thresholded
        return _smooth(np.clip((1000 * offsets - mm) / (2 * ramp_mm) + 0.5, 0.0, 1.0), A, smoothing) > 0.5

    cloth = beyond(garment_mm)
    # what each scan vertex needs of its nearest body vertex's weights, looked up per body
    # vertex and gathered (gathering the whole weight rows for 100K scan vertices cost ~25 ms)
    W = np.asarray(model_weights)
    nearest = np.asarray(nearest)
    bone = np.argmax(W, axis=1)[nearest]
    # a head the scan lies on both sides of — the body sticking out of the scan there too, by
    # more than ``through_mm`` — is a misfit (not yet turned), not hair; any body part is, in a
    # fit that is not yet near the scan anywhere
    through = offsets < -through_mm / 1000.0
    size = np.bincount(bone, minlength=W.shape[1])
    misfit = np.bincount(bone, weights=through, minlength=W.shape[1]) > through_share * np.maximum(size, 1)
    if through.mean() <= unconverged_share:
        misfit &= np.isin(np.asarray(bone_names), misfit_bones)
    misfit = misfit[bone]                                      # per scan vertex
    cloth &= ~misfit
    min_size = max(20, int(min_share * n))
    cloth = _absorb_small(cloth, A, min_size)
    if grow_mm is not None and grow_mm < garment_mm and cloth.any():
        # hysteresis: a region over ``grow_mm`` outside the body is cloth where it holds cloth
        wide = (beyond(grow_mm) & ~misfit) | cloth
        n_comp, comp = _pieces(wide, A)
        seeded = np.zeros(n_comp, bool)
        seeded[comp[cloth[wide]]] = True
        cloth = np.zeros(n, bool)
        cloth[np.flatnonzero(wide)[seeded[comp]]] = True
    cloth = ~_absorb_small(~cloth, A, min_size)
    # fingers are not posed by the fit: a hand off its fit is no glove
    cloth &= (hand_weight(W, bone_names) < 0.5)[nearest]
    # a separate piece of the scan (a skirt, a shoe, a hair curtain) mostly of cloth is all cloth
    n_comp, comp = connected_components(A, directed=False)
    if n_comp > 1:
        size = np.bincount(comp, minlength=n_comp)
        share = np.bincount(comp, weights=cloth, minlength=n_comp) / np.maximum(size, 1)
        piece = (size < 0.5 * n) & (size >= min_size) & (share >= 0.4)
        cloth |= piece[comp]
    labels = np.where(cloth, GARMENT, SKIN).astype(np.int8)
    head = [i for i, b in enumerate(bone_names) if b in HEAD_BONES]
    if head and cloth.any():
        on_head = (W[:, head].sum(axis=1) > 0.5)[nearest[cloth]]
        labels[np.flatnonzero(cloth)[on_head]] = HAIR
        # a cloth island a quarter of which lies on the head is all hair (long hair hangs from
        # the head past the neck onto the back)
        n_comp, comp = _pieces(cloth, A)
        share = np.bincount(comp, weights=on_head, minlength=n_comp) / np.bincount(comp, minlength=n_comp)
        labels[np.flatnonzero(cloth)[share[comp] >= 0.25]] = HAIR
    return labels


def describe_garments(labels, nearest, model_weights, bone_names, *, min_share=0.01):
    """Where the garments lie on the body, in words (e.g. ``["hair", "torso", "thighs"]``).

    Each garment vertex is put on a body region by its nearest model vertex's heaviest bone;
    regions holding at least ``min_share`` of the scan are listed, head first, feet last — the
    feet only when shod, :data:`UNSHOD_SHARE` of the scan nearest them garment
    (:func:`feet_cloth_share`), not a patch under a bare sole pressed flat.
    """
    labels = np.asarray(labels)
    regions = (("hair", None), ("torso", ("pelvis", "spine_01", "spine_02", "spine_03", "clavicle_l", "clavicle_r",
                                         "neck_01")),
               ("upper arms", ("upperarm_l", "upperarm_r")), ("forearms", ("lowerarm_l", "lowerarm_r")),
               ("thighs", ("thigh_l", "thigh_r")), ("shanks", ("calf_l", "calf_r")),
               ("feet", FOOT_BONES))
    n = max(len(labels), 1)
    out = []
    if np.sum(labels == HAIR) >= min_share * n:
        out.append("hair")
    cloth = labels == GARMENT
    if not cloth.any():
        return out
    names = np.asarray(bone_names)
    heaviest = names[np.argmax(np.asarray(model_weights), axis=1)]          # per body vertex
    bone = heaviest[np.asarray(nearest)[cloth]]
    for region, bones in regions[1:]:
        if np.isin(bone, bones).sum() >= min_share * n:
            if region == "feet" and feet_cloth_share(labels, nearest, np.isin(heaviest, FOOT_BONES)) < UNSHOD_SHARE:
                continue
            out.append(region)
    return out

"""Fit the morphable model to a scan with no landmarks (§4.3): the ICP-like alternation.

:func:`fit_points` is the algorithm on arrays in the model frame; :func:`fit_scan` runs it on
a loaded :class:`~scapekit.scan.Scan` and records the scan↔model transform. Steps:

1. **Initial pose from the scan itself.** The scan arrives upright (the loader finds the up
   axis and puts the soles on y = 0). The widest horizontal direction of the upper body is
   the shoulder line, which leaves the facing direction ambiguous by 180°: the feet, which
   point forward, settle it (:func:`facing_yaws`). The arms may hang, touch the thighs or
   the hips, or spread anywhere up to a T; the legs may stand apart: a set of starting poses
   (:func:`pose_candidates`: arms at 20–90° from the vertical, the template's A-pose, hands
   on the hips, one hand at the face and the other arm across the body; legs together or
   apart) is ranked by how well each, on the mean body scaled to the scan's height, overlaps
   the scan (a truncated two-way nearest-point distance, :func:`_overlap`), and the best one
   or two per facing get a few stiff rounds; the one whose pairs agree best wins. Every start
   is the mean shape at scale 1, centred on the scan by surface (:func:`surface_centre`). This
   replaces the paper's skeleton extraction with cues measured on every benchmark scan.
2. **ICP rounds.** Nearest compatible pairs in both directions (a random tenth, drawn by surface
   area, robust weights), and self-contact pairs that pull a limb found inside another body
   part back out of it (:mod:`scapekit.fit.contact`), then the pose step and the shape step
   of eq. 5 in alternation, until the fit stops improving (the two-way distance on fixed
   samples, :func:`may_stop`) or the round limit is hit. Each round is recorded.
3. **Under clothing.** From round ``label_from`` on, every ``label_every`` rounds, each scan
   vertex is labelled skin, garment or hair from its signed offset to the current body
   (:func:`scapekit.fit.labels.label_scan`), and pairs on garment and hair are weighted
   asymmetrically (the body inside the cloth: :func:`~scapekit.fit.correspondences.compatible_pairs`).
   The shape step keeps the skeleton's proportions inside the database's range
   (:mod:`scapekit.fit.skeleton`). A bare scan has no vertex beyond ``garment_mm`` of its fit,
   gets no garment label, and is fitted exactly as without these steps.
4. **Fitted again** (:func:`fit_scan`). The starts are symmetric but for the face poses, and a
   body with one hand on its hip and the other arm down is fitted with both arms alike: one
   lies where the scan has none, and the check refuses it (each limb's cover,
   :func:`~scapekit.fit.report.limb_coverage`). Such a fit is fitted again from starts whose
   arms are posed apart (:func:`~scapekit.fit.initial_pose.mixed_arms`), none posing a failed
   arm as before, up to :data:`MAX_REFITS` times; the first answer that passes is kept. A fit
   that passes at once is the only one made (``bench/bench_arms.py``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from .._progress import as_progress, steps
from ..geometry import vertex_areas, vertex_normals
from .contact import body_parts, floor_pairs, joined, self_contact_pairs
from .correspondences import Pairs, compatible_pairs
from .initial_pose import facing_yaws, mixed_arms, pose_candidates, surface_centre
from .labels import (GARMENT_MM, GROW_MM, SHOD_SHARE, UNSHOD_SHARE, feet_cloth_share, foot_vertices, hand_weight,
                     label_scan, scan_graph, signed_offsets)
from .report import fit_stats, self_intersection, unexplained_parts
from .skeleton import hold_in_range, solver_limits
from .stage import surface_offsets
from .solver import (FitWeights, initial_params, pose_bones, posed_model, solve_pose, solve_shape,
                     sparse_weights)

__all__ = ["FitOptions", "beta_prior_gain", "fit_points", "may_stop"]


@dataclass(frozen=True)
class FitOptions:
    """Settings of :func:`fit_points` (defaults suit a full-body scan of 50K–250K points)."""

    max_rounds: int = 24
    min_rounds: int = 8
    hypothesis_rounds: int = 5
    #: a round that improves the best two-way distance to the scan (:func:`_two_way`, on the
    #: fixed samples) by less than this (mm) has stalled. The round's own mean pair distance,
    #: over a fresh random tenth, jitters by about as much: on the bare bench's mild-mm-zup it
    #: "stalled" at round 11 (1.37 mm) of a fit that went on improving to round 17 (1.19 mm)
    tolerance_mm: float = 0.05
    #: a fit whose mean pair distance is still above this (mm) is not stopped for stalling: a
    #: fit that starts far off improves slowly, with plateaus the stall rule would take for
    #: convergence (seen on a noisy T-pose scan, 15 -> 8 mm over 24 rounds, before the start
    #: was centred by surface rather than by vertex mean).
    converged_mm: float = 6.0
    fraction: float = 0.1
    n_model_pairs: int = 1024
    n_scan_pairs: int = 2048
    #: how ICP draws its points: ``"area"``, each vertex in proportion to its surface area,
    #: on both sides; ``"vertex"``, every vertex alike. The template crowds a third of its
    #: vertices on the head, so a draw by vertex fits β to the face first, and what β does to
    #: the legs follows: on a stylised T-posed character the knees landed 25-35 mm from its
    #: own over seeds 0-2, by area 18-22 mm (``bench/bench_clothed.py``)
    pair_density: str = "area"
    max_angle: float = 60.0
    pose_steps: int = 2
    shape_damping: float = 20.0
    seed: int = 0
    weights: FitWeights = field(default_factory=FitWeights)
    #: starting poses ranked by overlap (:func:`pose_candidates`); ``("rest", "t-pose")``
    #: restricts them to those two.
    hypotheses: tuple[str, ...] = ("rest", "t-pose", "a10", "a25", "a60", "a75", "hands-hips", "face-l", "face-r")
    #: try the legs apart too (each arm pose with the thighs 12° out)
    legs_apart: bool = True
    #: label scan vertices skin / garment / hair and fit garments asymmetrically
    clothing: bool = True
    #: the first labelling's round: with pairs by area and the first labels at round 8 the
    #: body had swollen into a loose shirt before it was found (shirt-trousers-a45: no cloth
    #: found, ½L1 0.040 -> 0.080)
    label_from: int = 4
    label_every: int = 3
    #: a scan vertex farther outside the body than this (mm) is cloth, and one farther than
    #: ``grow_mm`` in a region holding such cloth (:func:`~scapekit.fit.labels.label_scan`)
    garment_mm: float = GARMENT_MM
    grow_mm: float = GROW_MM
    #: how much cloth outside the body pulls it out (a weight factor on its pairs) and within
    #: what distance (Cauchy scale, metres): where a garment rests on the body, not where it
    #: hangs away (:func:`~scapekit.fit.correspondences.compatible_pairs`)
    cloth_weight: float = 0.2
    cloth_scale: float = 0.008
    #: keep segment-length ratios inside the database's range (:mod:`scapekit.fit.skeleton`)
    segment_prior: bool = True
    #: hold feet, neck and head inside a living body's range of motion (each pose step's
    #: answer projected onto it, :func:`~scapekit.fit.skeleton.hold_in_range`)
    joint_limits: bool = True
    #: after the starts, move the global scale's share of the size into β (the database's
    #: proportions for the scan's stature, :meth:`_Fitter.scale_into_shape`)
    scale_into_shape: bool = True
    #: the β prior's gain relaxes from 100 by half each round down to this
    prior_floor: float = 1.0
    #: ... or down to this once garments or hair cover more than :data:`CLOTHED_SHARE` of the
    #: scan: under cloth the data bound the body from outside only, and where they cannot tell
    #: shapes apart (a straight leg in trousers: where its knee is; a body in drapery) the
    #: prior decides. Measured on the clothed bench (seeds 0-2): joints 10.8-11.1 -> 10.3-10.6 mm
    #: mean, the clothed T-pose character's knees 22-34 -> 17-24 mm; on bare scans a floor of
    #: 3 loosened the fit (1.23 -> 1.29 mm), so they keep ``prior_floor``.
    clothed_prior_floor: float = 3.0
    #: log-scale prior of the rounds after that (the starts use ``weights.scale``)
    rounds_scale_sigma: float = 0.015
    #: body points may go this far (metres) below the scan's lowest point, no farther; None:
    #: no floor (a scan under 1 m tall has none)
    floor_margin: float | None = 0.02
    #: the body may not pass through itself: each round pairs the vertices of one body part
    #: found inside another with that part's surface (:mod:`~scapekit.fit.contact`), up to
    #: ``n_contact_pairs`` of them. Without it a draped statue's thighs merged in the drapery
    #: (bench/bench_real.py's Maria.glb: 32 % of the fitted body inside itself; with it 4 %)
    self_contact: bool = True
    n_contact_pairs: int = 256
    #: shoes: once the labels find the feet shod (most of the scan nearest the body's feet is
    #: cloth), the body's soles stand this far (metres) above the scan's lowest point, not on
    #: it — the thinnest common shoe sole (heels stand higher). The body, which until then had
    #: grown into the soles, is shortened by as much (:meth:`_Fitter.stand_on_soles`), and
    #: every body vertex below the raised floor is lifted to it from then on
    #: (:func:`~scapekit.fit.contact.floor_pairs`). Without it a shod body stood on the soles'
    #: undersides, its legs stretched to reach them. Measured on the clothed bench (18 mm
    #: soles, seeds 0-2): joints 10.5/10.2/10.4 -> 9.5/9.5/9.6 mm, 1/2L1 0.0527/0.0524/0.0520 ->
    #: 0.0498/0.0503/0.0497, heavy-plinth's knees 46/43/43 -> 35/23/29 mm, petite-a60-shorts'
    #: 44/38/37 -> 27/34/29 mm (the clothed T-pose character's 12/12/13 -> 21/18/18 mm: its
    #: thighs were already short). When shoes are found and lost again is :func:`in_shoes`'
    #: rule (a body sunk into the floor is not shod: bench_real.py's floor.ply, a bare 1.9 m
    #: body, was taken for shod at its first labels, 1.52 -> 1.72 mm; with the rule 1.52).
    #: None: shoes are not told apart.
    shoe_sole: float | None = 0.015
    n_floor_pairs: int = 128
    #: a fit that fails its check with an arm where the scan has none is fitted again, up to
    #: :data:`MAX_REFITS` times (:func:`fit_scan`): with starts whose arms are posed apart (one
    #: hand on a hip, the other down: :func:`~scapekit.fit.initial_pose.mixed_arms`), none posing
    #: a failed arm as a failed start did; the first answer that passes is kept
    retry: bool = True


class RoundPairs(NamedTuple):
    """A round's pairs (:meth:`_Fitter.pairs`): with the scan, and the contact pairs found at
    the same body (self-contact, the raised floor; None when there are none)."""

    scan: Pairs
    contact: Pairs | None = None


def _pairs_arrays(pairs: RoundPairs, dtype):
    """The solver's (model index, target, normal, weight) arrays: the scan pairs, then the
    contact pairs when there are any (:mod:`~scapekit.fit.contact`)."""
    p = joined(pairs.scan) if pairs.contact is None else joined(pairs.scan, pairs.contact)
    return (jnp.asarray(p.model_index), jnp.asarray(p.target, dtype), jnp.asarray(p.normal, dtype),
            jnp.asarray(p.weight, dtype))


#: starting poses whose overlap is within this share of the best one's are tried as well
TIED_OVERLAP = 0.03
#: the feet are not found shod while the body's soles are more than this (metres) below the
#: scan's lowest point (:func:`in_shoes`)
SUNK_FEET = 0.008


def in_shoes(shod: bool, taken_off: bool, share: float, *, sunk: bool, previous: float | None = None) -> bool:
    """Whether the feet are shod after a labelling: when more than
    :data:`~scapekit.fit.labels.SHOD_SHARE` of the scan nearest them is cloth (``share``,
    :func:`~scapekit.fit.labels.feet_cloth_share`), and still until less than
    :data:`~scapekit.fit.labels.UNSHOD_SHARE` is — hysteresis, since that share flickers about
    one half on real shoes. Not while the body is ``sunk`` into the floor (its soles more than
    :data:`SUNK_FEET` below the scan's lowest point): the scan's bare feet then lie above the
    body's own, where they look like cloth, while a body grown into shoes stands on their
    undersides (bench_real.py's floor.ply, a bare 1.9 m body, was found shod at its first
    labels 12 mm sunk, 63 % of its feet's scan cloth). Nor while that share is falling
    (``previous``: the share at the labelling before): a body rising out of the floor sheds
    the bare feet's false cloth over the rounds, while the body shrinks away from a real shoe
    and its share grows (the same floor.ply at ``--seed 6``, 0.68 -> 0.58 -> 0.52 cloth as the
    body rose from 15 to 7 mm sunk, was found shod at the last; the clothed bench's shoes rose
    to their detection, 0.40 -> 0.51, 0.47 -> 0.52, 0.49 -> 0.56). Shoes once ``taken_off``
    stay off."""
    if shod:
        return share >= UNSHOD_SHARE
    rising = previous is None or share >= previous
    return not taken_off and not sunk and rising and share > SHOD_SHARE


#: a trial's distances are truncated at this (metres) when trials are ranked (:func:`_two_way`)
TRIAL_CAP = 0.05
#: a fit whose garment and hair labels cover more than this share of the scan is fitted as
#: clothed (``FitOptions.clothed_prior_floor``); a bare scan's stray labels stay below it
#: (at most 0.05 % on the bare bench)
CLOTHED_SHARE = 0.01


def _two_way(fitter, v, cap=TRIAL_CAP, tree=None):
    """Mean two-way nearest-point distance (metres, each truncated at ``cap``) between posed
    body vertices ``v`` and the scan, over the fixed samples of each: how a trial is ranked.
    The pairs' own mean distance would favour a body that pairs with less of the scan (arms
    down beside a T-pose's sleeves: its pairs are few, and near)."""
    # (on every core, the same answer: ranking the starts makes one of these per candidate, and
    # the body's samples, far from a 100K-vertex scan, cost 13 ms on one core, 7 on two)
    d_model = np.minimum(fitter.tree.query(v[fitter.model_sample], distance_upper_bound=cap, workers=-1)[0], cap)
    tree = cKDTree(v) if tree is None else tree  # (a tree over ``v``, if the caller has one)
    d_scan = np.minimum(tree.query(fitter.scan_sample, distance_upper_bound=cap, workers=-1)[0], cap)
    return float(d_model.mean() + d_scan.mean())


def _overlap(fitter, yaw, pose, cap=0.1):
    """How badly a start overlaps the scan: the mean body in ``pose``, turned by ``yaw``,
    scaled to the scan's height and centred on it by surface; the mean of the two-way
    nearest-point distances (:func:`_two_way`, each truncated at ``cap``)."""
    params = initial_params(fitter.jm, len(fitter.pose_bones), yaw=yaw, pose=pose, dtype=fitter.dtype)
    v, _ = fitter.posed(params)
    scale = np.ptp(fitter.points[:, 1]) / max(np.ptp(v[:, 1]), 1e-6)
    return _two_way(fitter, (v - surface_centre(v)) * scale + fitter.centre, cap)


#: the parameters :func:`~scapekit.fit.solver.posed_model` reads
_POSED_BY = ("rotation", "translation", "log_scale", "pose", "betas")


class _Fitter:
    def __init__(self, model, points, normals, options: FitOptions, pose_init, tree=None, faces=None):
        self.options = options
        self.model = model
        self.scan_faces = faces
        self.labels = None
        self._graph = None
        self.jm = model.to_jax()
        self.faces = np.asarray(model.faces)
        self.dtype = self.jm.mean_vertices.dtype
        names = list(model.bone_names)
        bones = pose_bones(names)  # (this skeleton's bone, its game_engine name)
        self.pose_bones = [b for b, _ in bones]
        self.pose_index = jnp.asarray([names.index(b) for b in self.pose_bones])
        self.points = np.asarray(points, dtype=np.float64)
        self.normals = None if normals is None else np.asarray(normals, dtype=np.float64)
        self.tree = cKDTree(self.points) if tree is None else tree
        self.centre = surface_centre(self.points)
        # a whole standing body has its soles on the scan's lowest point (the loader puts it
        # at y = 0): the body's feet may not sink below it (a cropped sole, a shoe's)
        lowest, tall = float(self.points[:, 1].min()), float(np.ptp(self.points[:, 1]))
        self.bare_floor = lowest - options.floor_margin if options.floor_margin is not None and tall > 1.0 else None
        self.lowest = lowest
        self.shod = False  # the feet found in shoes (:meth:`relabel`): the floor rises by a sole
        self.unshod = False  # ... and found bare again later (then they stay bare)
        self.feet_share = None  # at the last labels: the share of the scan nearest the feet that is
        self.sunk = None  # cloth, and how far (m) the body's soles were below the scan's lowest point
        self.rng = np.random.default_rng(options.seed)
        self.pose_init = pose_init
        self.height = float(np.ptp(model.body()[:, 1]))
        w = options.weights
        extremity = ("hand", "foot", "ball", "neck", "head")
        sigma = []
        for _, b in bones:
            if b.startswith(("calf", "lowerarm")):
                sigma.append([w.pose, w.hinge, w.hinge])   # hinges bend about local X
            elif b.startswith(extremity):
                sigma.append([w.extremity] * 3)
            else:
                sigma.append([w.pose] * 3)
        self.pose_sigma = np.asarray(sigma)
        self.pose_limit = None
        if options.joint_limits:
            self.pose_limit = jnp.asarray(solver_limits([b for _, b in bones]), self.dtype)
        index, value = sparse_weights(model.weights)
        self.w_sparse = (jnp.asarray(index), jnp.asarray(value, self.dtype))
        sample = np.random.default_rng(options.seed + 1)
        self.model_sample = sample.choice(len(model.mean_vertices), min(2000, len(model.mean_vertices)), replace=False)
        self.scan_sample = self.points[sample.choice(len(self.points), min(3000, len(self.points)), replace=False)]
        # stature is linear in β: the rest body's top-of-head minus sole height
        mean = np.asarray(model.mean_vertices)
        top, sole = int(np.argmax(mean[:, 1])), int(np.argmin(mean[:, 1]))
        basis = np.asarray(model.basis)
        self.stature = (float(mean[top, 1] - mean[sole, 1]), basis[:, top, 1] - basis[:, sole, 1])
        self.model_density = self.scan_density = None
        if options.pair_density == "area":  # (a point cloud's points are drawn alike)
            self.model_density = vertex_areas(mean, self.faces)
            if faces is not None:
                self.scan_density = vertex_areas(self.points, faces)
        elif options.pair_density != "vertex":
            raise ValueError(f"pair_density {options.pair_density!r}: use 'vertex' or 'area'")
        self.parts = body_parts(model.weights, model.bone_names) if options.self_contact else None
        self.feet = foot_vertices(model.weights, names)
        self._posed = None   # the last (parameters, posed body) of :meth:`posed`
        self._body_tree = None
        self.segments = None
        if options.segment_prior:
            from .skeleton import database_ranges

            ranges = database_ranges(model)
            if ranges is not None:
                index, low, high, _ = ranges
                self.segments = (jnp.asarray(index), jnp.asarray(low, self.dtype), jnp.asarray(high, self.dtype))

    @property
    def floor(self):
        """No body point may go below this height: ``options.floor_margin`` under the scan's
        lowest point, or ``options.shoe_sole`` above it once the feet are found shod."""
        return self.lowest + self.options.shoe_sole if self.shod else self.bare_floor

    def posed(self, params):
        """M(θ, β) and its joints for ``params``, as float64 arrays. The last answer is kept:
        a round's stop test and the next round's pairs pose the same parameters (JAX arrays
        are immutable, so the arrays' identities are the key)."""
        key = tuple(params[k] for k in _POSED_BY)
        if self._posed is None or any(a is not b for a, b in zip(self._posed[0], key)):
            v, j = (np.array(a, dtype=np.float64) for a in posed_model(self.jm, self.pose_index, params))
            v.flags.writeable = j.flags.writeable = False  # shared by the callers
            self._posed = (key, (v, j))
            self._body_tree = None
        return self._posed[1]

    def body_tree(self, params):
        """A k-d tree over :meth:`posed`'s body, built once per answer: a round's stop test and
        the next round's pairs query the same body."""
        v, _ = self.posed(params)
        if self._body_tree is None:
            self._body_tree = cKDTree(v)
        return self._body_tree

    def pairs(self, params, fraction=None, deflate=False, contact=True) -> RoundPairs:
        """The round's pairs; ``deflate``: cloth outside the body does not pull at all (the
        round after new labels, so the body shrinks back under the cloth it had swollen into).
        With ``contact``, the round's contact pairs too, at the same body, for the round's pose
        and shape solves: self-contact (``options.self_contact``) and, on shod feet, the raised
        floor (``options.shoe_sole``); a trial's score needs the scan pairs only."""
        v, _ = self.posed(params)
        normals = vertex_normals(v, self.faces)
        contacts = []
        if contact and self.parts is not None:
            contacts.append(self_contact_pairs(v, normals, *self.parts, n_pairs=self.options.n_contact_pairs))
        if contact and self.options.shoe_sole is not None:
            contacts.append(floor_pairs(v, self.floor if self.shod else None, n_pairs=self.options.n_floor_pairs))
        scan = compatible_pairs(
            v, normals, self.points, self.normals, self.rng,
            scan_tree=self.tree, n_model=self.options.n_model_pairs,
            n_scan=self.options.n_scan_pairs, fraction=fraction or self.options.fraction,
            max_angle=self.options.max_angle, scan_labels=self.labels,
            cloth_weight=0.0 if deflate else self.options.cloth_weight, cloth_scale=self.options.cloth_scale,
            floor=self.floor, model_density=self.model_density, scan_density=self.scan_density,
            model_tree=self.body_tree(params),
        )
        return RoundPairs(scan, joined(*contacts) if contacts else None)

    @property
    def graph(self):
        if self._graph is None:
            self._graph = scan_graph(self.points, self.scan_faces)
        return self._graph

    def relabel(self, params):
        """Label the scan skin / garment / hair against the current body (None: all skin)."""
        v, _ = self.posed(params)
        offsets, _, nearest = signed_offsets(self.points, v, vertex_normals(v, self.faces))
        labels = label_scan(self.points, offsets, nearest, self.model.weights, self.model.bone_names,
                            graph=self.graph, garment_mm=self.options.garment_mm,
                            grow_mm=self.options.grow_mm)
        before = 0 if self.labels is None else int((self.labels > 0).sum())
        self.labels = labels if (labels > 0).any() else None
        if self.options.shoe_sole is not None and self.bare_floor is not None:
            previous, share = self.feet_share, feet_cloth_share(labels, nearest, self.feet)
            self.feet_share = share
            self.sunk = self.lowest - float(v[:, 1].min())
            shod = in_shoes(self.shod, self.unshod, share, sunk=self.sunk > SUNK_FEET, previous=previous)
            self.unshod |= self.shod and not shod
            self.shod = shod
        grew = int((labels > 0).sum()) > before + 0.002 * len(labels)
        return labels, grew

    def start(self, yaw, arms):
        # Height is mostly β's job (the first component is overall size); the global scale
        # starts at 1 and only absorbs what the database cannot.
        scale = 1.0
        centre = self.centre
        params = initial_params(self.jm, len(self.pose_bones), yaw=yaw, scale=scale,
                                dtype=self.dtype)
        if arms != "rest":
            params["pose"] = jnp.asarray(self.pose_init[arms], self.dtype)
        v, _ = self.posed(params)
        params["translation"] = jnp.asarray(centre - surface_centre(v), self.dtype)
        return params

    def _taller(self, betas, rise):
        """β changed least (in norm: the likeliest under the PCA prior) to make the rest body's
        stature ``rise`` metres taller (the stature is linear in β)."""
        _, g = self.stature
        return np.asarray(betas, dtype=np.float64) + g * rise / (g @ g)

    def stand_on_soles(self, params, sign=1.0):
        """The body shortened by ``options.shoe_sole``, its top kept where it is: the least-norm
        change of β (as :meth:`scale_into_shape`) that lowers the rest body's stature so much.
        Until the feet were found shod the fit took the soles for feet and the body had grown
        into them. ``sign`` −1 lengthens it back."""
        betas = self._taller(params["betas"], -sign * self.options.shoe_sole)
        top = self.posed(params)[0][:, 1].max()
        out = {**params, "betas": jnp.asarray(betas, self.dtype)}
        drop = top - self.posed(out)[0][:, 1].max()
        out["translation"] = params["translation"] + jnp.asarray([0.0, drop, 0.0], self.dtype)
        return out

    def scale_into_shape(self, params):
        """The global scale's share of the body's size moved into β: the least-norm change of
        β (the likeliest, under the PCA prior) that gives the rest body the stature the scale
        gave it, the scale reset to 1 and the body re-centred. The start's mean shape can only
        reach a tall or short scan by scaling it whole, which scales every segment alike; β
        has the database's proportions for that stature, so the rounds start from them (on a
        1.9 m character the scaled mean put the knees 5 cm low, fitting the surface as well)."""
        h0, g = self.stature
        betas = np.asarray(params["betas"], dtype=np.float64)
        s = float(np.exp(params["log_scale"]))
        height = h0 + g @ betas
        v_before, _ = self.posed(params)
        betas = self._taller(betas, s * height - height)
        out = {**params, "betas": jnp.asarray(betas, self.dtype), "log_scale": jnp.zeros_like(params["log_scale"])}
        v, _ = self.posed(out)
        out["translation"] = params["translation"] + jnp.asarray(surface_centre(v_before) - surface_centre(v), self.dtype)
        return out

    def pose_round(self, params, stiffness=1.0, deflate=False):
        """One ICP round's pose step; ``stiffness`` < 1 tightens the pose prior (coarse start)."""
        pairs = self.pairs(params, deflate=deflate)
        sigma = jnp.asarray(self.pose_sigma * stiffness, self.dtype)
        params, _ = solve_pose(self.jm, self.pose_index, params, _pairs_arrays(pairs, self.dtype),
                               self.w_sparse, self.options.weights, self.options.pose_steps, sigma)
        if self.pose_limit is not None:
            params = {**params, "pose": hold_in_range(params["pose"], self.pose_limit)}
        return params, pairs

    def shape_round(self, params, pairs, prior_gain=1.0, damping=0.0):
        return solve_shape(self.jm, self.pose_index, params, _pairs_arrays(pairs, self.dtype),
                           self.w_sparse, self.options.weights,
                           jnp.asarray(prior_gain, self.dtype), jnp.asarray(damping, self.dtype),
                           self.segments)


def beta_prior_gain(options: FitOptions, round_: int, labels=None) -> float:
    """The β prior's gain in ICP round ``round_``: from 100, halved each round as the pairs
    settle, down to ``options.prior_floor`` on a bare scan and to
    ``options.clothed_prior_floor`` once garment and hair ``labels`` (0 skin) cover more than
    :data:`CLOTHED_SHARE` of it — and the clothed floor until the first labelling, when nobody
    knows yet (with the bare floor in those rounds a statue's body had swollen into her drapery
    by the first labels: Maria.glb fitted at 40.8 mm against 19.2, with the first labels at
    round 8; from round 4, the default, the halving gain is still above both floors by then)."""
    clothed = labels is not None and np.mean(np.asarray(labels) > 0) > CLOTHED_SHARE
    unlabelled = options.clothing and round_ < options.label_from
    floor = options.clothed_prior_floor if clothed or unlabelled else options.prior_floor
    return max(floor, 100.0 * 0.5 ** round_)


def may_stop(options: FitOptions, round_: int, stalled: int, score: float, since: int) -> bool:
    """Whether the ICP rounds may stop after round ``round_``: at least ``options.min_rounds``
    run, the fit has stalled for two rounds (``stalled``: the two-way distance on fixed samples
    improved by less than ``options.tolerance_mm``), its mean pair distance ``score`` (mm) is
    below ``options.converged_mm``, and two rounds have passed ``since`` the cost last changed — new
    labels, or a new β prior gain (:func:`beta_prior_gain`). Without the last rule a bare scan
    whose prior dropped to its floor at the first labels (round 8) could stop one round later,
    before β had used it: on the bare bench mild-4 stopped so after 10 rounds at 1.62 mm (skin
    weights 0.048 ½L1); with this rule it runs 18, to 1.23 mm and 0.018."""
    return (round_ + 1 >= options.min_rounds and stalled >= 2 and score < options.converged_mm
            and round_ >= since + 2)


def _score(pairs: Pairs):
    """Mean robust pair distance (mm) and the share of compatible pairs."""
    ok = pairs.weight > 0
    if not ok.any():
        return np.inf, 0.0
    return 1000 * float(np.average(pairs.distance[ok], weights=pairs.weight[ok])), ok.mean()


def fit_points(model, points, normals=None, *, options: FitOptions | None = None,
               pose_init: dict | None = None, progress=None, tree=None, faces=None, failed=()):
    """Fit M(θ, β) to scan points in the model frame (Y up, soles near y = 0).

    Parameters
    ----------
    model : ShapeModel
    points : (n_scan_verts, 3) float array
    normals : (n_scan_verts, 3) float array or None
    options : FitOptions
    pose_init : dict of str -> (n_pose_bones, 3) array
        Starting poses besides ``"rest"``: ``"t-pose"`` (the model's own) joins
        :func:`pose_candidates`; others are tried as given.
    tree : scipy.spatial.cKDTree, optional
        A k-d tree of ``points``, if the caller has one (built here otherwise).
    faces : (n_scan_faces, 3) int array, optional
        The scan's triangles: the neighbourhoods the skin / garment labels are smoothed over
        (a point cloud uses its nearest neighbours).
    failed : list of (yaw degrees, start name, arm sides), optional
        Fits of these points that failed their check with an arm where the scan has none
        (``"l"``, ``"r"``): fitted again with the starts whose arms are posed apart too
        (:func:`mixed_arms`), but none that poses a failed side's arm as a failed start did.

    Returns
    -------
    (params, history, info), or None when ``failed`` leaves no start to try
    params : dict
        Final global rotation, translation, log scale, pose (posable bones) and β.
    history : list of dict
        One entry per round and hypothesis trial (after a refit's ``"retry"`` entry, the
        refit's own, in :func:`fit_scan`).
    info : dict
        Chosen hypothesis, pose bone names, timings.
    """
    from .._jax import enable_compilation_cache

    enable_compilation_cache()
    options = options or FitOptions()
    fitter = _Fitter(model, points, normals, options, dict(pose_init or {}), tree, faces)
    history = []
    tic = time.perf_counter()

    # 1. hypotheses: facing (1-2) x the starting poses that overlap the scan best
    trials = []
    yaws = facing_yaws(fitter.points)
    starts = _ranked_starts(fitter, model, yaws, options, history, failed)
    if not starts:
        return None
    with steps(progress, total=len(starts) + options.max_rounds, desc="fitting", unit="step") as step:
        return _fit_rounds(fitter, options, starts, trials, history, tic, step)


def _arm_poses(name):
    """The pose each arm of a start takes, by side: ``"a|b+legs"`` → ``{"l": "a", "r": "b"}``."""
    left, _, right = name.removesuffix("+legs").partition("|")
    return {"l": left, "r": right or left}


def _ranked_starts(fitter, model, yaws, options, history, failed=()):
    """``(yaw, pose name)`` starts to try: per facing the pose with the best overlap, the next
    one when its overlap is within :data:`TIED_OVERLAP` of it, and the rest pose. After
    ``failed`` fits (:func:`fit_points`), the :data:`MIXED_STARTS` best starts whose arms are
    posed apart (:func:`mixed_arms`) too, and none whose arm on a failed side takes the pose
    that failed there."""
    extra = {k: v for k, v in fitter.pose_init.items() if k != "t-pose"}
    bones = pose_bones(list(model.bone_names))
    candidates = pose_candidates(model, bones, fitter.pose_init.get("t-pose"),
                                 names=options.hypotheses, legs_apart=options.legs_apart)
    fitter.pose_init.update(candidates)
    starts = []
    for yaw in yaws:
        ranked = sorted((_overlap(fitter, yaw, fitter.pose_init[n]), n) for n in (*candidates, *extra))
        mixed = []
        if failed:
            apart = mixed_arms(fitter.pose_init, [n for _, n in ranked], bones)
            fitter.pose_init.update(apart)
            mixed = sorted((_overlap(fitter, yaw, pose), n) for n, pose in apart.items())
            here = [(_arm_poses(arms), sides) for deg, arms, sides in failed
                    if abs((np.degrees(yaw) - deg + 180) % 360 - 180) < 1.0]
            ok = lambda n: not any(_arm_poses(n)[s] == arms[s] for arms, sides in here for s in sides)  # noqa: E731
            ranked, mixed = [(o, n) for o, n in ranked if ok(n)], [(o, n) for o, n in mixed if ok(n)]
            if not ranked:
                continue
        history.append({"stage": "starts", "yaw_deg": float(np.degrees(yaw)),
                        "overlap_mm": {n: 1000 * o for o, n in sorted([*ranked, *mixed])}})
        names = [ranked[0][1], *(n for _, n in mixed[:MIXED_STARTS])]
        # a runner-up within TIED_OVERLAP of the best is tried too: on a body far from the
        # mean (a stylised T-posed character in long sleeves: hands on hips 75.3 mm, T-pose
        # 75.9 mm) the overlap of a mean body cannot tell them apart; the trials can
        close = [n for o, n in ranked[1:] if o <= (1 + TIED_OVERLAP) * ranked[0][0] and n != "rest"]
        if close:
            names.append(close[0])
        # the template's own A-pose is always tried too: it is where most scans start from,
        # and the overlap of a mean body is a coarse cue on a body far from the mean
        if "rest" not in names and "rest" in candidates and any(n == "rest" for _, n in ranked):
            names.append("rest")
        starts.extend((yaw, n) for n in names)
    return starts


#: fitting again after a failed check, the starts with the arms apart tried per facing
MIXED_STARTS = 2


def _fit_rounds(fitter, options, starts, trials, history, tic, step):
    """The hypothesis trials and the pose/shape rounds of :func:`fit_points`; ``step`` is
    called once per trial and per round."""
    for yaw, arms in starts:
        params = fitter.start(yaw, arms)
        params["pose_mean"] = params["pose"]  # stiff about the start, not about the rest pose
        for r in range(options.hypothesis_rounds):
            params, pairs = fitter.pose_round(params, stiffness=0.3)
            # β explains height and build, held close to the mean while pairs are rough
            params = fitter.shape_round(params, pairs, prior_gain=100.0)
        params["pose_mean"] = jnp.zeros_like(params["pose"])
        score, share = _score(fitter.pairs(params, contact=False).scan)
        two_way = _two_way(fitter, fitter.posed(params)[0], tree=fitter.body_tree(params))
        history.append({"stage": "hypothesis", "yaw_deg": float(np.degrees(yaw)), "arms": arms,
                        "mean_pair_mm": score, "compatible": share, "two_way_mm": 1000 * two_way})
        trials.append((two_way, params, yaw, arms))
        step(f"hypothesis yaw {np.degrees(yaw):6.1f}°, pose {arms:12s}: "
             f"{score:.1f} mm mean pair distance, {100 * share:.0f}% compatible")
    trials.sort(key=lambda t: t[0])
    _, params, yaw, arms = trials[0]
    if options.scale_into_shape:
        params = fitter.scale_into_shape(params)
        # from here β carries the stature: the global scale only absorbs what it cannot
        params["scale_sigma"] = jnp.asarray(options.rounds_scale_sigma, fitter.dtype)
    hypothesis_s = time.perf_counter() - tic

    # 2. alternate pose and shape; under clothing, label the scan and fit the cloth asymmetrically
    previous = np.inf
    stalled = 0
    relabelled = -10
    settled, last_gain = -10, None
    deflating = 0
    for round_ in range(options.max_rounds):
        deflate = deflating > 0
        deflating -= 1
        if (options.clothing and round_ >= options.label_from
                and (round_ - options.label_from) % options.label_every == 0):
            had, was_shod = fitter.labels, fitter.shod
            labels, grew = fitter.relabel(params)
            # the body had grown into the soles: shortened; lengthened back if the feet are
            # found bare after all (a body not yet fitted at its first labels)
            if fitter.shod != was_shod:
                params = fitter.stand_on_soles(params, sign=1.0 if fitter.shod else -1.0)
            if grew:  # two rounds in which the new cloth does not pull the body out
                deflate, deflating = True, 1
            if grew or (had is not None and fitter.labels is None):
                relabelled, stalled, previous = round_, 0, np.inf  # the weights changed: start afresh
            history.append({"stage": "labels", "round": round_, "garment": float(np.mean(labels == 1)),
                            "hair": float(np.mean(labels == 2)), "shod": fitter.shod,
                            "feet_cloth": fitter.feet_share,
                            "sunk_mm": None if fitter.sunk is None else 1000 * fitter.sunk})
        # coarse to fine: a stiff skeleton first, so the body turns and scales as a whole
        params, pairs = fitter.pose_round(params, stiffness=min(1.0, 0.4 + 0.15 * round_), deflate=deflate)
        gain = beta_prior_gain(options, round_, fitter.labels)
        if gain != last_gain:
            settled, last_gain = round_, gain
        params = fitter.shape_round(params, pairs, prior_gain=gain, damping=options.shape_damping)
        score, share = _score(pairs.scan)
        history.append({"stage": "fit", "round": round_, "mean_pair_mm": score, "compatible": share,
                        "scale": float(np.exp(params["log_scale"])), "prior_gain": gain})
        step(f"round {round_ + 1:2d}: {score:.2f} mm mean pair distance, "
             f"{100 * share:.0f}% pairs compatible")
        # progress is measured on fixed samples, deterministic for given parameters
        two_way = 1000 * _two_way(fitter, fitter.posed(params)[0], tree=fitter.body_tree(params))
        history[-1]["two_way_mm"] = two_way
        stalled = stalled + 1 if previous - two_way < options.tolerance_mm else 0
        previous = min(previous, two_way)
        if may_stop(options, round_, stalled, score, since=max(relabelled, settled)):
            break
    info = {"yaw_deg": float(np.degrees(yaw)), "arms": arms, "pose_bones": fitter.pose_bones,
            "hypothesis_s": hypothesis_s, "fit_s": time.perf_counter() - tic - hypothesis_s,
            "rounds": round_ + 1, "clothed_rounds": int(fitter.labels is not None) * (round_ + 1 - max(relabelled, 0))}
    return params, history, info


#: a point cloud needs this many points to be fitted; a mesh with fewer vertices (a low-poly
#: character has a few hundred) is fitted on its surface subdivided (:func:`measured_surface`;
#: anny's 369-vertex ``notoes_collapse3pc``, bench/bench_lowpoly.py: on its vertices alone the
#: surface fitted at 6.0 mm, the joints 20.3 mm from the template's own, the elbows and knees
#: 20.6; on its surface 2.9, 19.3 and 17.7 mm), down to this many
MIN_POINTS = 500
MIN_VERTICES = 200
#: a scan mesh whose median edge is longer than this (metres) — a low-poly artist mesh — is
#: measured on its surface subdivided until no edge is (:func:`measured_surface`)
SURFACE_EDGE = 0.025


def measured_surface(points, faces, normals):
    """The points a fitted scan mesh is measured on: its vertices, and on a coarse mesh (median
    edge over :data:`SURFACE_EDGE`: a low-poly artist mesh) the surface between them too.

    The coverage tests, the labels and the unexplained parts see a scan through its points; a
    low-poly mesh's vertices lie centimetres apart, and the body's surface between them counted
    as uncovered (anny's 615-vertex ``notoes_collapse5pc`` body: 87 % of the fitted body within
    3 cm of a vertex, on a fit 3 mm from the surface; measured on its surface, 100 %). The fit
    itself stays on the vertices (of a mesh with :data:`MIN_POINTS` of them): fitted on the
    subdivided surface too, the elbows and knees of that mesh and of its 1,229-vertex sibling
    landed farther from the template's own (bench/bench_lowpoly.py's truth, means of seeds
    0-2: 16.7 mm against 13.0, 12.1 against 8.5; with the facets curved by Phong tessellation,
    farther still). Midpoint subdivision (trimesh's ``subdivide_to_size``) keeps the vertices
    first and in order, so the results for the scan's own vertices are the first
    ``len(points)``; they keep their own normals. A finer mesh is returned as it is.
    """
    faces = np.asarray(faces)
    if not len(faces):
        return points, faces, normals
    sides = np.linalg.norm(points[faces] - points[np.roll(faces, -1, axis=1)], axis=2)  # each edge once per side
    if np.median(sides) <= SURFACE_EDGE:
        return points, faces, normals
    import trimesh

    V, F = trimesh.remesh.subdivide_to_size(points, faces, max_edge=SURFACE_EDGE, max_iter=12)
    V = np.asarray(V, dtype=np.float64)
    N = vertex_normals(V, F)
    N[:len(points)] = normals
    return V, np.asarray(F), N


def fit_scan(scan, model=None, *, options: FitOptions | None = None, progress=None):
    """Fit the morphable model to a loaded scan (no landmarks) and assess the result.

    Parameters
    ----------
    scan : scapekit.scan.Scan
        From :func:`scapekit.scan.load_scan` (model frame: metres, Y up, soles at y = 0).
    model : ShapeModel, optional
        Default: :func:`scapekit.model.load_or_build_model`.

    Returns
    -------
    Fit
        With ``scan_labels`` (skin / garment / hair per scan vertex, from the exact signed
        distance to M') and the verdict of :func:`scapekit.fit.stage.assess`. A coarse mesh
        (a low-poly character) is measured on its surface (:func:`measured_surface`), and one
        of fewer than :data:`MIN_POINTS` vertices fitted on it too; ``residuals`` and
        ``scan_labels`` are still its own vertices', and ``info["measured_points"]`` says how
        many points were measured. A fit refused for an arm posed where the scan has none is
        fitted again (``options.retry``): ``info["refits"]`` says how many times, and
        ``history``'s ``"retry"`` entries what each refused answer was.
    """
    from ..assets import load_template
    from ..errors import BadInputError
    from ..model import load_or_build_model
    from scipy.spatial.transform import Rotation

    from .stage import Fit

    progress = as_progress(progress)
    model = model or load_or_build_model(progress=progress)
    points = np.asarray(scan.vertices, dtype=np.float64)
    faces = None if scan.is_point_cloud else np.asarray(scan.faces)
    normals = None if faces is None else np.asarray(scan.normals, dtype=np.float64)
    least = MIN_POINTS if faces is None else MIN_VERTICES
    if len(points) < least:
        what = "points are" if faces is None else "vertices are"
        raise BadInputError(f"{scan.path}: {len(points)} {what} too few to fit a body (need {least}+)")
    n_scan = len(points)
    surface = (points, faces, normals) if faces is None else measured_surface(points, faces, normals)
    # the fit runs on the scan's own points, or on its surface when a mesh has too few vertices
    sample, sample_faces, sample_normals = surface if n_scan < MIN_POINTS else (points, faces, normals)
    names = list(model.bone_names)
    pose_init = {}
    full = model.info.get("t_pose")
    if full is None:  # a model built before the T-pose was kept in it
        template = load_template()
        if model.skeleton in [p["skeleton"] for p in template.poses.values()]:
            full = template.pose_axis_angles("t-pose", model.skeleton)
    if full is not None:
        pose_init["t-pose"] = np.asarray(full)[[names.index(b) for b, _ in pose_bones(names)]]
    tic = time.perf_counter()
    tree = cKDTree(sample)
    options = options or FitOptions()
    params, history, info = fit_points(model, sample, sample_normals, options=options, pose_init=pose_init,
                                       progress=progress, tree=tree, faces=sample_faces)
    if surface[0] is not sample:  # measured on the scan's surface: a coarse mesh's between its vertices too
        measured_tree = cKDTree(surface[0])
    else:
        measured_tree = tree
    result = _assessed(model, params, info, surface, measured_tree, options)
    failed, attempt, tried = [], result, info
    while options.retry and not result.quality["passed"] and len(failed) < MAX_REFITS:
        # an arm posed where the scan has none (a hand on a hip, the other arm down): fitted
        # again from starts whose arms are posed apart too, none posing a failed arm as a failed
        # start did; the first answer that passes the check is kept, else the first answer
        sides = _misposed_arms(attempt.limbs)
        if not sides:
            break
        failed.append((tried["yaw_deg"], tried["arms"], sides))
        history.append({"stage": "retry", "failed": {"yaw_deg": tried["yaw_deg"], "arms": tried["arms"],
                                                     "verdict": attempt.quality["verdict"],
                                                     "reasons": attempt.quality["reasons"]}})
        again = fit_points(model, sample, sample_normals, options=options, pose_init=pose_init,
                           progress=progress, tree=tree, faces=sample_faces, failed=failed)
        if again is None:
            break
        again_params, again_history, tried = again
        attempt = _assessed(model, again_params, tried, surface, measured_tree, options)
        history.extend(again_history)
        if attempt.quality["passed"]:
            params, info, result = again_params, tried, attempt
    if failed:
        info["refits"] = len(failed)
    info["total_s"] = time.perf_counter() - tic
    residuals, labels = result.residuals, result.labels
    if len(surface[0]) > n_scan:  # measured on the subdivided surface: the scan's own vertices come first
        info["measured_points"] = len(surface[0])
        residuals, labels = residuals[:n_scan], labels[:n_scan]
    frame = scan.frame
    return Fit(
        pose=result.pose, betas=result.betas,
        # (SciPy's Rodrigues: JAX's run op by op in a fresh process costs 0.3 s)
        rotation=Rotation.from_rotvec(np.array(params["rotation"], dtype=np.float64)).as_matrix(),
        translation=np.asarray(params["translation"], dtype=np.float64), scale=result.scale,
        vertices=result.vertices, joints=result.joints, residuals=residuals, stats=result.stats,
        quality=result.quality, history=history,
        scan_frame={"scale": float(frame.scale), "rotation": np.asarray(frame.rotation),
                    "translation": np.asarray(frame.translation)},
        info=info, scan_labels=labels,
    )


#: how many times a fit with an arm posed wrong is fitted again (:func:`fit_scan`)
MAX_REFITS = 2


def _misposed_arms(limbs):
    """The sides (``"l"``, ``"r"``) whose upper arm or forearm the scan does not cover, when the
    legs are covered (a scan missing its legs too is a partial scan: no start mends that)."""
    from .stage import LIMB_COVERED

    bare = [limb for limb, share in limbs.items() if share < LIMB_COVERED]
    if any(limb.startswith(("thigh", "shank")) for limb in bare):
        return ()
    return tuple(side[0] for side in ("left", "right") if any(limb.endswith(f"({side})") for limb in bare))


class _Assessed(NamedTuple):
    vertices: np.ndarray
    joints: np.ndarray
    residuals: np.ndarray
    labels: np.ndarray
    stats: dict
    quality: dict
    pose: np.ndarray
    scale: float
    betas: np.ndarray
    limbs: dict


def _assessed(model, params, info, surface, tree, options):
    """A fit's body, its distances and labels on the measured ``surface`` (``tree`` over its
    points) and the check's verdict (:func:`~scapekit.fit.stage.assess`)."""
    from .labels import describe_garments
    from .report import limb_coverage
    from .skeleton import skeleton_report
    from .stage import assess

    names = list(model.bone_names)
    jm = model.to_jax()
    pose_index = jnp.asarray([names.index(b) for b in info["pose_bones"]])
    vertices, joints = posed_model(jm, pose_index, params)
    vertices = np.asarray(vertices, dtype=np.float64)
    joints = np.asarray(joints, dtype=np.float64)
    points, faces, normals = surface
    offsets, nearest = surface_offsets(points, vertices, model.faces)
    residuals = np.abs(offsets)
    labels = np.zeros(len(points), np.int8)
    if options.clothing:
        labels = label_scan(points, offsets, nearest, model.weights, names, faces=faces,
                            garment_mm=options.garment_mm, grow_mm=options.grow_mm)
    stats, explained, covered = fit_stats(residuals, offsets, labels, vertices, model.faces, points, tree, nearest,
                                          normals)
    hands = hand_weight(model.weights, names) > 0.5
    stats["self_intersection"] = self_intersection(vertices, model.faces, exclude=hands)
    full_pose = np.zeros((model.n_joints, 3))
    full_pose[np.asarray(pose_index)] = np.asarray(params["pose"])
    scale = float(np.exp(params["log_scale"]))
    betas = np.asarray(params["betas"], dtype=np.float64)
    garments = describe_garments(labels, nearest, model.weights, names)
    found = unexplained_parts(points, faces, explained, joints, names, cloth=labels > 0)
    limbs = limb_coverage(covered, model.weights, names)
    stats["limb_coverage"] = min(limbs.values(), default=1.0)
    quality = assess(stats, betas, scale, float(np.ptp(vertices[:, 1])), garments=garments,
                     skeleton=skeleton_report(model, betas, pose=full_pose), found=found, limbs=limbs)
    return _Assessed(vertices, joints, residuals, labels, stats, quality, full_pose, scale, betas, limbs)

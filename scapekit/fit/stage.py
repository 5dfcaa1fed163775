"""The fit stage value: what fitting produces and rigging consumes, with its quality report."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._stage import Stage
from ..errors import QualityError

#: 2: every field stored by :class:`scapekit._stage.Stage` (``scan_frame``'s arrays as arrays)
SCHEMA_VERSION = 2

__all__ = ["Fit", "surface_distances", "surface_offsets", "assess", "VERDICTS"]

#: The verdicts of :func:`assess`: the first two pass.
VERDICTS = ("passed", "passed with clothing", "partial scan", "not a person")
#: Farthest a garment lies outside the body (metres): a skirt's hem, a loose coat.
CLOTH_MAX = 0.15
#: a limb of the fitted body less covered than this by the scan (:func:`assess`'s ``limbs``)
#: lies where the scan has none
LIMB_COVERED = 0.6
#: Most of its surface (a share, hands left out) a fitted body may have inside itself: hands on
#: the thighs reach 6 %, a body swollen into a statue's drapery 25 % and more
#: (:func:`scapekit.fit.report.self_intersection`).
SELF_INTERSECTION_MAX = 0.12


def surface_distances(points, vertices, faces):
    """Exact distance from each point to a triangle mesh (libigl's AABB closest points)."""
    import igl

    sq, _, _ = igl.point_mesh_squared_distance(np.asarray(points, dtype=np.float64),
                                               np.asarray(vertices, dtype=np.float64),
                                               np.asarray(faces, dtype=np.int64))
    return np.sqrt(np.maximum(sq, 0.0))


def surface_offsets(points, vertices, faces):
    """Exact signed distance from each point to a closed triangle mesh, positive outside.

    libigl's AABB closest points, signed by the angle-weighted pseudonormal there (Bærentzen
    & Aanæs 2005), which is exact for points off a closed, consistently wound surface; the
    same cost as :func:`surface_distances`, whose values are its absolute values.

    Parameters
    ----------
    points : (n, 3) float array
    vertices : (n_verts, 3) float array
    faces : (n_faces, 3) int array

    Returns
    -------
    offset : (n,) float array
        Metres.
    nearest : (n,) int array
        The vertex of the closest triangle nearest to each point's closest point.
    """
    import igl

    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    S, face, closest, _ = igl.signed_distance(np.asarray(points, dtype=np.float64), V, F,
                                              sign_type=igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_PSEUDONORMAL)
    corners = F[np.asarray(face, dtype=np.int64)]
    nearest = corners[np.arange(len(corners)), np.argmin(np.linalg.norm(V[corners] - closest[:, None], axis=2), axis=1)]
    return np.asarray(S, dtype=np.float64), nearest


@dataclass(frozen=True)
class Fit(Stage, stage="fit", schema=SCHEMA_VERSION):
    """The morphable model fitted to one scan: M' = M(θ', β') and how well it fits.

    All positions are in the model frame (metres, Y up); ``scan_frame`` maps the scan's file
    coordinates there (``to_model``) and back (``to_scan``).

    Attributes
    ----------
    pose : (n_joints, 3) float array
        θ': axis-angle per bone in its rest frame (zeros for bones the fit does not pose).
    betas : (n_components,) float array
        β': shape, standard deviations.
    rotation : (3, 3) float array
    translation : (3,) float array
    scale : float
        The global similarity placing the model on the scan: p ↦ scale · R p + t.
    vertices : (n_verts, 3) float array
        M', posed and placed.
    joints : (n_joints, 3) float array
        Its posed joints (bone heads).
    residuals : (n_scan_verts,) float array
        Distance, metres, from each scan vertex to the surface of M'.
    stats : dict
        ``mean_mm``, ``rms_mm``, ``p95_mm``, ``max_mm`` of ``residuals``; ``scan_coverage``
        (share of scan vertices within 3 cm of M'), ``body_coverage`` (share of M' within
        3 cm of the scan).
    quality : dict
        ``passed`` (bool), ``verdict`` (one of :data:`VERDICTS`), ``reasons`` (list of str),
        ``garments`` (where clothing and hair were found, e.g. ``["hair", "torso"]``) and
        ``skeleton`` (segment ratios against the database's range): :func:`assess`.
    history : list of dict
        One entry per hypothesis trial and ICP round.
    scan_frame : dict
        ``scale``, ``rotation``, ``translation`` of the scan's file → model frame similarity.
    info : dict
    scan_labels : (n_scan_verts,) int8 array
        Per scan vertex: 0 skin, 1 garment, 2 hair (:mod:`scapekit.fit.labels`); empty for a
        fit made without labelling.

    ``save(path)`` / ``Fit.load(path)`` store every field (:class:`scapekit._stage.Stage`).
    """

    pose: np.ndarray
    betas: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    scale: float
    vertices: np.ndarray
    joints: np.ndarray
    residuals: np.ndarray = field(repr=False)
    stats: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)
    history: list = field(default_factory=list, repr=False)
    scan_frame: dict = field(default_factory=dict, repr=False)
    info: dict = field(default_factory=dict, repr=False)
    scan_labels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8), repr=False)

    @property
    def passed(self) -> bool:
        return bool(self.quality.get("passed", False))

    def raise_if_failed(self, consequence: str | None = None) -> "Fit":
        """This fit if it passed its quality check, else a one-line
        :class:`~scapekit.errors.QualityError` (a :class:`BadInputError`) giving the reasons.

        The one place the refusal of a failed fit is worded: every stage that consumes a fit
        under ``throw=True`` calls this. ``fit_scan(scan, model).raise_if_failed()`` for a fit
        that must be good.

        Parameters
        ----------
        consequence : str, optional
            What is not done, e.g. ``"the scan is not rigged"``.
        """
        if not self.passed:
            told = f"; {consequence}" if consequence else ""
            raise QualityError("the fit failed its quality check (" + "; ".join(self.quality.get("reasons", []))
                               + f"){told} — pass --force (throw=False in Python) to go on anyway")
        return self

    def posed_bones(self, model):
        """The fitted skeleton's bones: rest-relative rotations and translations of θ′ on the
        joints of β′ (model frame, before the global placement), and the bind frames — each
        bone's orientation in M′ (``rotation @ R @ rest_frames``), as the rig and the GLB use.

        Returns
        -------
        rotations : (n_joints, 3, 3) float array
        translations : (n_joints, 3) float array
        bind_frames : (n_joints, 3, 3) float array
        """
        from ..model import pose_skeleton

        R, t, _ = pose_skeleton(self.pose, model.rest_frames, model.joints(self.betas), model.parents)
        return R, t, self.rotation @ R @ model.rest_frames

    def to_scan(self, points):
        """Model-frame points in the scan file's own coordinates."""
        f = self.scan_frame
        return ((np.asarray(points) - f["translation"]) @ np.asarray(f["rotation"])) / f["scale"]

    @property
    def verdict(self) -> str:
        """One of :data:`VERDICTS` (older fits: ``"passed"`` or ``"not a person"``)."""
        return self.quality.get("verdict", "passed" if self.passed else "not a person")

    def summary(self) -> str:
        s = self.stats
        q = self.quality
        if self.passed:
            verdict = self.verdict
            if q.get("garments"):
                verdict += " (skin fitted, clothing away from the body: " + ", ".join(q["garments"]) + ")"
        else:
            verdict = f"FAILED ({self.verdict}): " + "; ".join(q.get("reasons", []))
        return (f"scan-to-model distance mean {s['mean_mm']:.2f} mm, RMS {s['rms_mm']:.2f} mm, "
                f"95th percentile {s['p95_mm']:.2f} mm, max {s['max_mm']:.1f} mm; "
                f"scan coverage {100 * s['scan_coverage']:.1f}%, body coverage "
                f"{100 * s['body_coverage']:.1f}%; quality {verdict}")


def assess(stats, betas, scale, height, *, garments=(), skeleton=None, found=(), limbs=None):
    """The verdict on a fit: could the scan be a (whole) human body in this pose, dressed or not?

    ``verdict`` is one of :data:`VERDICTS`:

    * ``"passed"``; ``"passed with clothing"`` when garments or hair were found (``garments``:
      where; the skin fitted, the clothing away from the body);
    * ``"partial scan"``: most of the body has no scan near it, nor clothing over it (a torso
      alone, a bust), or a limb of it has none (``limbs``: a limb posed where the scan has
      none, or one the scan lacks);
    * ``"not a person"``: the body cannot explain the scan (a chair, a sphere: large
      distances where the scan is skin, scan far from the body beyond any clothing), the shape
      is far outside the database (RMS β > 2.5σ or any |β_c| > 8σ), the fitted body passes
      through itself (``stats["self_intersection"]`` above :data:`SELF_INTERSECTION_MAX`:
      limbs merged into each other, into drapery), the skeleton's proportions
      are outside the database's range or a foot, the neck or the head is turned further than
      a living one turns (``skeleton``: :func:`scapekit.fit.skeleton.skeleton_report` — an
      impossible skeleton whose surface matches still fails), or the scale or height is
      implausible.

    Parameters
    ----------
    stats : dict
        ``Fit.stats``. With clothing the distance test uses ``skin_mean_mm`` (the skin's own
        distance) and the coverage tests ``explained_coverage`` and ``covered_body`` (a scan
        point on a garment within :data:`CLOTH_MAX` outside the body is explained; a body point
        under a garment is covered) where present.
    betas : (n_components,) float array
    scale, height : float
    garments : sequence of str
        Where clothing was found (:func:`scapekit.fit.labels.describe_garments`).
    skeleton : dict, optional
    found : sequence of str
        What else the fit found in the scan (e.g. "a large object at the hands"), said in the
        reasons when the scan is not explained.
    limbs : dict of str -> float, optional
        The share of each limb of the fitted body the scan covers
        (:func:`scapekit.fit.report.limb_coverage`): one under :data:`LIMB_COVERED` was posed
        where the scan has no limb (a partial scan, the fit's own verdict kind for a body the
        scan leaves uncovered), though the rest of the body may fit it well.
    """
    reasons = []
    kind = "passed"
    clothed = bool(garments)
    on_skin = clothed and stats.get("skin_mean_mm") is not None
    mean = stats["skin_mean_mm"] if on_skin else stats["mean_mm"]
    if mean > 15.0:
        where = "the skin's mean" if on_skin else "mean"
        reasons.append(f"the body model cannot explain the scan ({where} distance {mean:.0f} mm > 15 mm): is it a "
                       "person, standing?")
    explained = stats.get("explained_coverage", stats["scan_coverage"])
    if explained < 0.9:
        what = "; ".join(found) if found else "props, another person, or not a person"
        cloth = " or clothing within 15 cm" if "explained_coverage" in stats else ""
        reasons.append(f"{100 * (1 - explained):.0f}% of the scan is neither within 3 cm of the fitted body{cloth} "
                       f"({what})")
    if reasons:
        kind = "not a person"
    covered = stats.get("covered_body", stats["body_coverage"])
    if covered < 0.8:
        reasons.append(f"only {100 * covered:.0f}% of the fitted body lies within 3 cm of the scan or under its "
                       "clothing: a partial scan (a torso, a bust) or a poor fit cannot be rigged")
        kind = "partial scan" if kind == "passed" else kind
    bare = {limb: share for limb, share in (limbs or {}).items() if share < LIMB_COVERED}
    if bare:
        shares = ", ".join(f"{100 * share:.0f}%" for share in bare.values())
        reasons.append(f"the fitted {', '.join(bare)} {'lies' if len(bare) == 1 else 'lie'} where the scan has no "
                       f"limb ({shares} within 3 cm of the scan or under its clothing): the fit posed "
                       f"{'it' if len(bare) == 1 else 'them'} wrong (a hand on a hip or at the face, the other arm "
                       "down?), or the scan lacks it")
        kind = "partial scan" if kind == "passed" else kind
    # Held-out database bodies project to max |β_c| up to ~6 and RMS β up to ~1.8
    # (bench: 100 bodies), so these bounds only catch shapes no database body resembles.
    rms = float(np.sqrt(np.mean(np.square(betas))))
    if rms > 2.5 or np.max(np.abs(betas)) > 8.0:
        reasons.append(f"shape far outside the body database (RMS β {rms:.1f}σ, max "
                       f"{np.max(np.abs(betas)):.1f}σ)")
    crossing = stats.get("self_intersection")
    if crossing is not None and crossing > SELF_INTERSECTION_MAX:
        reasons.append(f"the fitted body passes through itself over {100 * crossing:.0f}% of its surface (legs "
                       "merged into one, an arm sunk into the trunk): the body model does not explain this pose or "
                       "this drapery")
    if skeleton and skeleton.get("implausible"):
        reasons.append("anatomically impossible skeleton: " + ", ".join(skeleton["implausible"]))
    if not 0.75 <= scale <= 1.33:
        reasons.append(f"global scale {scale:.2f} is implausible for a human body")
    if not 1.0 <= height <= 2.3:
        reasons.append(f"fitted body is {height:.2f} m tall")
    if reasons and kind == "passed":
        kind = "not a person"
    if not reasons:
        kind = "passed with clothing" if clothed else "passed"
    quality = {"passed": not reasons, "verdict": kind, "reasons": reasons, "garments": list(garments)}
    if skeleton:
        quality["skeleton"] = skeleton
    return quality

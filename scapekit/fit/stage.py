"""The fit stage value: what fitting produces and rigging consumes, with its quality report."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._stage import Stage
from ..errors import QualityError

#: 2: every field stored by :class:`scapekit._stage.Stage` (``scan_frame``'s arrays as arrays)
SCHEMA_VERSION = 2

__all__ = ["Fit", "surface_distances", "assess"]


def surface_distances(points, vertices, faces):
    """Exact distance from each point to a triangle mesh (libigl's AABB closest points)."""
    import igl

    sq, _, _ = igl.point_mesh_squared_distance(np.asarray(points, dtype=np.float64),
                                               np.asarray(vertices, dtype=np.float64),
                                               np.asarray(faces, dtype=np.int64))
    return np.sqrt(np.maximum(sq, 0.0))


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
        ``passed`` (bool) and ``reasons`` (list of str): whether this can be a human body fit.
    history : list of dict
        One entry per hypothesis trial and ICP round.
    scan_frame : dict
        ``scale``, ``rotation``, ``translation`` of the scan's file → model frame similarity.
    info : dict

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

    def summary(self) -> str:
        s = self.stats
        verdict = "passed" if self.passed else "FAILED: " + "; ".join(self.quality.get("reasons", []))
        return (f"scan-to-model distance mean {s['mean_mm']:.2f} mm, RMS {s['rms_mm']:.2f} mm, "
                f"95th percentile {s['p95_mm']:.2f} mm, max {s['max_mm']:.1f} mm; "
                f"scan coverage {100 * s['scan_coverage']:.1f}%, body coverage "
                f"{100 * s['body_coverage']:.1f}%; quality {verdict}")


def assess(stats, betas, scale, height):
    """Pass/fail of a fit: could the scan be a (whole) human body in this pose?

    Fails with a plain reason when the body cannot explain the scan (a chair, a sphere:
    large residuals, scan far from the body), when most of the body has no scan near it
    (a torso alone, a bust), or when the shape is far outside the database (RMS β > 2.5σ or
    any |β_c| > 8σ) or the scale implausible.
    """
    reasons = []
    if stats["mean_mm"] > 15.0:
        reasons.append(f"the body model cannot explain the scan (mean distance {stats['mean_mm']:.0f} mm "
                       "> 15 mm): is it a person, standing?")
    if stats["scan_coverage"] < 0.9:
        reasons.append(f"{100 * (1 - stats['scan_coverage']):.0f}% of the scan is more than 3 cm from "
                       "the fitted body (clothing, props, or not a person)")
    if stats["body_coverage"] < 0.8:
        reasons.append(f"only {100 * stats['body_coverage']:.0f}% of the fitted body lies within 3 cm "
                       "of the scan: a partial scan (a torso, a bust) or a poor fit cannot be rigged")
    # Held-out database bodies project to max |β_c| up to ~6 and RMS β up to ~1.8
    # (bench: 100 bodies), so these bounds only catch shapes no database body resembles.
    rms = float(np.sqrt(np.mean(np.square(betas))))
    if rms > 2.5 or np.max(np.abs(betas)) > 8.0:
        reasons.append(f"shape far outside the body database (RMS β {rms:.1f}σ, max "
                       f"{np.max(np.abs(betas)):.1f}σ)")
    if not 0.75 <= scale <= 1.33:
        reasons.append(f"global scale {scale:.2f} is implausible for a human body")
    if not 1.0 <= height <= 2.3:
        reasons.append(f"fitted body is {height:.2f} m tall")
    return {"passed": not reasons, "reasons": reasons}

"""One synthetic scan through the pipeline, with its truth: what Figs. 4–9 measure and draw."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..pipeline import WEIGHT_METHODS

__all__ = ["SCAN_SEED", "FINGERS", "SINGLE_CHANGES", "COMBINED_CHANGES", "TEST_POSES", "LEG_CHANGES",
           "PaperStages", "prepare_paper_stages"]

SCAN_SEED = 1003  # seeds >= 1000 are held out of the model's database
#: Bone-name prefixes of the fingers: not posed by a fit, so not graded.
FINGERS = ("thumb", "index", "middle", "ring", "pinky")

#: Fig. 5: one attribute at a time (label, changes in cm, correlated).
SINGLE_CHANGES = (("height −8 cm", {"height": -8.0}, False), ("height +8 cm", {"height": 8.0}, False),
                  ("weight +4 cm", {"weight": 4.0}, False), ("hip +4 cm", {"hip": 4.0}, False),
                  ("legs +6 cm", {"leg_length": 6.0}, False))
#: Fig. 7: several at once; the last lets the unnamed attributes follow the database.
COMBINED_CHANGES = (("taller, heavier", {"height": 6.0, "weight": 4.0}, False),
                    ("shorter, slimmer hips", {"height": -6.0, "hip": -3.0}, False),
                    ("longer legs and arms", {"leg_length": 5.0, "arm_length": 4.0}, False),
                    ("fuller chest and hips", {"chest": 3.0, "hip": 3.0}, False),
                    ("taller, others follow", {"height": 8.0}, True))
#: Fig. 8: test poses (arms raised, elbows bent, left knee bent; radians); the last is drawn.
TEST_POSES = {"arms raised": (1.4, 0.0, 0.0), "elbows bent": (0.3, 1.4, 0.0),
              "knee bent": (0.0, 0.0, 1.5), "everything": (1.2, 1.2, 1.2)}
#: Fig. 9: leg-length changes (cm) of the walkers.
LEG_CHANGES = (-6.0, 0.0, 6.0)


@dataclass(frozen=True)
class PaperStages:
    """One synthetic scan through the pipeline, with its truth: what Figs. 4–9 draw.

    Attributes
    ----------
    model : scapekit.model.ShapeModel
    scan : scapekit.scan.Scan
        Model frame: metres, Y up.
    fit : scapekit.fit.Fit
    rigs : dict of str -> scapekit.rig.Rig
        One per weight method (:data:`scapekit.pipeline.WEIGHT_METHODS`), and
        ``"eq7_printed"``: the harmonic weights with eq. 7's pins as printed (only the model
        vertices' partners, ``harmonic_weights(..., pairing="model")``; ``rig_scan`` pins every
        compatible scan vertex). All share the eq. 6 joints.
    true_joints : (n_joints, 3) float array
        The scan's true skeleton, model frame.
    true_weights : (n_scan_verts, n_joints) float array
        The template's weights at each scan vertex's closest point on the true body.
    reshaper : scapekit.reshape.Reshaper
        Set up with the harmonic rig.
    timings : dict of str -> float
        Seconds per stage.
    """

    model: object
    scan: object
    fit: object
    rigs: dict
    true_joints: np.ndarray
    true_weights: np.ndarray
    reshaper: object
    timings: dict = field(default_factory=dict)

    @property
    def bone_names(self) -> list:
        return list(self.model.bone_names)

    @property
    def graded(self) -> np.ndarray:
        """Joints graded against the truth: not the (unposed) fingers, not the floor-level Root."""
        return np.array([i for i, n in enumerate(self.bone_names)
                         if n.split("_")[0] not in FINGERS and n != "Root"])

    def upright(self, points) -> np.ndarray:
        """Points turned about the vertical by minus the fitted yaw, so the body faces +Z."""
        R = np.asarray(self.fit.rotation)
        yaw = np.arctan2(-R[2, 0], R[0, 0])
        c, s = np.cos(yaw), np.sin(yaw)
        turn = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        centre = self.scan.vertices.mean(axis=0) * np.array([1.0, 0.0, 1.0])
        return (np.asarray(points, dtype=np.float64) - centre) @ turn.T + centre


def prepare_paper_stages(model, *, scan_verts=60_000, seed=SCAN_SEED, fit_options=None,
                         progress=None) -> PaperStages:
    """Scan → fit → rigs (four sets of weights) → reshaper, and the truth to grade them by.

    The scan is ``make_synthetic_scan(seed, pose="mild")`` with 1 mm noise, two holes, the
    soles cropped and a 20° turn, written to PLY and read back as any scan is. The stages are
    :class:`scapekit.pipeline.Pipeline`'s with ``throw=False``: a fit that fails its quality
    check is recorded (``fit.passed``), not fatal, so that a small model still draws every
    figure. The baselines' rigs are made beside the pipeline's harmonic one.
    """
    import tempfile

    from ..pipeline import Pipeline
    from ..rig import harmonic_weights, interpolation_matrix, rig_scan
    from ..synthetic import make_synthetic_scan

    say = progress or (lambda message: None)
    timings, tic = {}, time.perf_counter()

    def lap(name):
        nonlocal tic
        timings[name] = time.perf_counter() - tic
        tic = time.perf_counter()

    syn = make_synthetic_scan(seed, pose="mild", target_verts=scan_verts, noise_mm=1.0, holes=2,
                              crop_soles_mm=10, yaw=0.35)
    with tempfile.TemporaryDirectory(prefix="scapekit-figures-") as folder:
        pipeline = Pipeline(syn.write(Path(folder) / "scan.ply"), model=model, fit_options=fit_options,
                            throw=False, progress=say)
        scan = pipeline.scan
    lap("scan_s")
    say(f"scan (synthetic, seed {seed}, mild pose): {scan.n_scan_verts:,} vertices")
    fit = pipeline.fit
    lap("fit_s")
    rigs = {"harmonic": pipeline.rig, **{m: rig_scan(scan, fit, model, method=m, throw=False)
                                         for m in WEIGHT_METHODS if m != "harmonic"}}
    printed = harmonic_weights(scan.vertices, scan.faces, fit.vertices, model.faces, model.weights,
                               pairing="model")
    rigs["eq7_printed"] = dataclasses.replace(rigs["harmonic"], weights=printed.weights.astype(np.float32),
                                              report=dict(printed.report))
    rigs = {m: rigs[m] for m in ("harmonic", "eq7_printed", "barycentric", "boneheat")}
    lap("rig_s")
    say(f"rigged four ways ({', '.join(rigs)}) in {timings['rig_s']:.1f} s")
    true_joints = scan.frame.to_model(syn.model_to_file(syn.true_joints))
    true_body = scan.frame.to_model(syn.model_to_file(syn.true_vertices_model_frame))
    P, _ = interpolation_matrix(scan.vertices, true_body, model.faces)
    true_weights = np.asarray(P @ model.weights)
    from ..reshape import Reshaper

    reshaper = Reshaper(scan, fit, model, pipeline.regression, rigs["harmonic"], throw=False,
                        attributes="paper")  # the paper's six attributes, for its figures
    lap("reshaper_s")
    return PaperStages(model, scan, fit, rigs, true_joints, true_weights, reshaper, timings)

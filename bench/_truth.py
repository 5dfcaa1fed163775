"""What the fit and rig benchmarks grade against a synthetic scan's ground truth.

:func:`scored_joints` picks the joints a benchmark grades; :func:`truth_in_scan_frame` carries
the truth (saved by :meth:`scapekit.synthetic.SyntheticScan.save_truth`, model frame) into a
loaded scan's model frame, through the case's file frame (``bench/data/scans/manifest.json``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["scored_joints", "truth_in_scan_frame"]


def scored_joints(bone_names) -> list[int]:
    """Joints a benchmark grades: every bone but the fingers and the skinless floor-level Root."""
    fingers = ("thumb", "index", "middle", "ring", "pinky")
    return [i for i, n in enumerate(bone_names) if n != "Root" and not n.startswith(fingers)]


def truth_in_scan_frame(points, case: dict, scan) -> np.ndarray:
    """Ground-truth points (truth model frame) in a loaded scan's model frame.

    ``case`` is a ``bench/data/scans/manifest.json`` entry (its ``yaw``, ``up``, ``units``);
    the points go to the file's frame, then through the loader's recorded similarity.
    """
    from scapekit.synthetic import model_to_file

    return scan.frame.to_model(model_to_file(points, case["yaw"], case["up"], case["units"]))

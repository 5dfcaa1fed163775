"""Rig-transfer benchmark (issue: rigging), on the synthetic scans with ground truth.

    python bench/make_scans.py && python bench/bench_rig.py [--only mild-1 ...]

Per case: joints placed on the scan by eq. 6 vs the true joints (posed bones, no fingers, no
Root); skin weights vs the truth (the template's weights interpolated at each scan vertex's
closest point on the true posed body), as mean per-vertex ½·L1, for harmonic (eq. 7) and
barycentric weights. Targets (issue #4): joints ≤ 12 mm; harmonic ½·L1 ≤ 0.08 and below the
baselines. Bone-heat and posed-vertex errors are not measured yet.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--scans", type=Path, default=HERE / "data" / "scans")
    parser.add_argument("--only", nargs="*")
    args = parser.parse_args(argv)

    from scapekit.assets import load_template
    from scapekit.fit import fit_scan
    from scapekit.model import load_or_build_model
    from scapekit.rig import barycentric_weights, interpolation_matrix, rig_scan
    from scapekit.scan import load_scan
    from scapekit.synthetic import load_truth, scored_joints, truth_in_scan_frame

    model = load_or_build_model()
    template = load_template()
    scored = scored_joints(model.bone_names)
    manifest = json.loads((args.scans / "manifest.json").read_text())
    rows = []
    for case in manifest["cases"]:
        if args.only and case["name"] not in args.only:
            continue
        scan = load_scan(args.scans / case["file"])
        fit = fit_scan(scan, model)
        tic = time.perf_counter()
        rig = rig_scan(scan, fit, model, force=True)
        rig_s = time.perf_counter() - tic
        truth = load_truth(args.scans / case["truth"])
        joints = truth_in_scan_frame(truth["true_joints"], case, scan)
        true_body = truth_in_scan_frame(truth["true_vertices_model_frame"], case, scan)
        P, _ = interpolation_matrix(scan.vertices, true_body, template.faces)
        true_w = np.asarray(P @ model.weights)
        bary = barycentric_weights(scan.vertices, fit.vertices, model.faces, model.weights)
        half_l1 = lambda w: float(0.5 * np.abs(w - true_w).sum(axis=1).mean())  # noqa: E731
        rows.append({
            "case": case["name"], "fit_mm": fit.stats["mean_mm"],
            "joints_mm": float(1000 * np.linalg.norm(rig.joints - joints, axis=1)[scored].mean()),
            "fit_joints_mm": float(1000 * np.linalg.norm(fit.joints - joints, axis=1)[scored].mean()),
            "harmonic_l1": half_l1(rig.weights), "barycentric_l1": half_l1(bary), "rig_s": rig_s,
        })
        print(rows[-1], flush=True)
    print("\n| case | fit mean mm | joints eq. 6 mm | fit joints mm | harmonic ½L1 | barycentric ½L1 | rig s |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['fit_mm']:.2f} | {r['joints_mm']:.1f} | {r['fit_joints_mm']:.1f} | "
              f"{r['harmonic_l1']:.3f} | {r['barycentric_l1']:.3f} | {r['rig_s']:.1f} |")
    if rows:
        print(f"\nmean: joints {np.mean([r['joints_mm'] for r in rows]):.1f} mm, harmonic "
              f"{np.mean([r['harmonic_l1'] for r in rows]):.3f}, barycentric "
              f"{np.mean([r['barycentric_l1'] for r in rows]):.3f}")


if __name__ == "__main__":
    main()

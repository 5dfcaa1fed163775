"""Fitting benchmark (issue: fitting). Prints a markdown table per case and overall.

    python bench/make_scans.py        # once: the synthetic set with ground truth
    python bench/fetch_real.py        # once: CGAL man.off and a Danish statue
    python bench/bench_fit.py         # fits every case in one process
    python bench/bench_fit.py --cold  # also times `scapekit fit` on one 100K scan, fresh process

Per case: fit time (in this process, after the first case has compiled the solvers),
scan-to-model distance (mean / 95th percentile, exact point-to-surface), joint error against
the ground truth (posed bones, excluding fingers and the skinless Root), and the quality
verdict. Targets (issue #3): every synthetic case converges; mean ≤ 3 mm on noise-free cases;
joints ≤ 15 mm mean; a 100K-vertex fit ≤ 8 s in a fresh process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--scans", type=Path, default=HERE / "data" / "scans")
    parser.add_argument("--real", type=Path, default=HERE / "data" / "real")
    parser.add_argument("--cold", action="store_true")
    parser.add_argument("--only", nargs="*")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "fit.json")
    args = parser.parse_args(argv)

    from scapekit.fit import FitOptions, fit_scan
    from scapekit.model import load_or_build_model
    from scapekit.scan import load_scan
    from scapekit.synthetic import load_truth, scored_joints, truth_in_scan_frame

    model = load_or_build_model()
    scored = scored_joints(model.bone_names)
    manifest = json.loads((args.scans / "manifest.json").read_text())
    rows = []
    for case in manifest["cases"]:
        if args.only and case["name"] not in args.only:
            continue
        tic = time.perf_counter()
        scan = load_scan(args.scans / case["file"])
        fit = fit_scan(scan, model, options=FitOptions())
        seconds = time.perf_counter() - tic
        truth = load_truth(args.scans / case["truth"])
        joints = truth_in_scan_frame(truth["true_joints"], case, scan)
        joint_mm = 1000 * np.linalg.norm(fit.joints - joints, axis=1)[scored].mean()
        rows.append({"case": case["name"], "verts": scan.n_scan_verts, "noise_mm": case["noise_mm"],
                     "seconds": seconds, "mean_mm": fit.stats["mean_mm"], "p95_mm": fit.stats["p95_mm"],
                     "joint_mm": float(joint_mm), "rounds": fit.info["rounds"], "passed": fit.passed,
                     "units": f"{scan.units}/{case['units']}", "up": f"{scan.up}/{case['up']}",
                     "yaw_found": fit.info["yaw_deg"], "yaw_true": case["yaw_deg"]})
        print(f"{case['name']}: {seconds:.1f} s, {fit.stats['mean_mm']:.2f} mm, joints {joint_mm:.1f} mm", flush=True)

    real = []
    for name, kwargs in (("cgal-man.off", {"units": "m"}), ("DancingGirl.ply", {})):
        path = args.real / name
        if not path.exists() or (args.only and name not in args.only):
            continue
        tic = time.perf_counter()
        try:
            scan = load_scan(path, **kwargs)
            fit = fit_scan(scan, model)
            real.append({"case": name, "verts": scan.n_scan_verts, "seconds": time.perf_counter() - tic,
                         "height_m": scan.height, **{k: fit.stats[k] for k in ("mean_mm", "p95_mm", "scan_coverage")},
                         "passed": fit.passed, "reasons": fit.quality["reasons"]})
        except Exception as exc:  # report, don't hide
            real.append({"case": name, "error": f"{type(exc).__name__}: {exc}"})
        print(real[-1], flush=True)

    cold = None
    if args.cold:
        case = next(c for c in manifest["cases"] if c["name"] == "rest-noisy")
        tic = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "scapekit", "fit", str(args.scans / case["file"]),
                            "-o", str(HERE / "results" / "cold.glb")], capture_output=True, text=True)
        cold = {"seconds": time.perf_counter() - tic, "rc": r.returncode, "stdout": r.stdout[-400:]}

    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"synthetic": rows, "real": real, "cold": cold}, indent=2))
    print("\n| case | verts | noise mm | time s | mean mm | p95 mm | joints mm | rounds | units found/true | up | quality |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['verts']} | {r['noise_mm']:g} | {r['seconds']:.1f} | {r['mean_mm']:.2f} | "
              f"{r['p95_mm']:.2f} | {r['joint_mm']:.1f} | {r['rounds']} | {r['units']} | {r['up']} | "
              f"{'pass' if r['passed'] else 'FAIL'} |")
    if rows:
        print(f"\noverall: mean {np.mean([r['mean_mm'] for r in rows]):.2f} mm, joints "
              f"{np.mean([r['joint_mm'] for r in rows]):.1f} mm, time {np.mean([r['seconds'] for r in rows]):.1f} s per case")
    for r in real:
        print(f"real {r}")
    if cold:
        print(f"\n`scapekit fit` on rest-noisy (100K vertices), fresh process: {cold['seconds']:.1f} s (rc {cold['rc']})")


if __name__ == "__main__":
    main()

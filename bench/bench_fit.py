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

A missing input (manifest, case file, real mesh, ``--only`` name) is a printed error, a case
that raises is an ERROR row with the exception's type, and either makes the exit code 1
(``bench/_inputs.py``). A real mesh the loader refuses (``BadInputError``) is a refused row.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _inputs import REAL, SCANS, Inputs, error_row
from _truth import scored_joints, truth_in_scan_frame

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scans", type=Path, default=SCANS)
    parser.add_argument("--real", type=Path, default=REAL)
    parser.add_argument("--cold", action="store_true")
    parser.add_argument("--only", nargs="*")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "fit.json")
    args = parser.parse_args(argv)
    inputs = Inputs(args.only)
    cases, real_meshes = inputs.synthetic(args.scans), inputs.real(args.real)
    inputs.check_only()
    cold_scan = args.scans / "rest-noisy.ply" if args.cold else None  # bench/make_scans.py's name
    if cold_scan is not None and not cold_scan.is_file():
        inputs.error(f"--cold times {cold_scan}, which is missing: run python bench/make_scans.py")
        cold_scan = None
    if not cases and not real_meshes and cold_scan is None:
        return inputs.exit_code()  # nothing to run

    from scapekit.errors import BadInputError
    from scapekit.fit import FitOptions, fit_scan
    from scapekit.model import load_or_build_model
    from scapekit.scan import load_scan
    from scapekit.synthetic import load_truth

    model = load_or_build_model()
    scored = scored_joints(model.bone_names)
    rows = []
    for case in cases:
        try:
            tic = time.perf_counter()
            scan = load_scan(args.scans / case["file"])
            fit = fit_scan(scan, model, options=FitOptions())
            seconds = time.perf_counter() - tic
            truth = load_truth(args.scans / case["truth"])
            joints = truth_in_scan_frame(truth["true_joints"], case, scan)
            joint_mm = 1000 * np.linalg.norm(fit.joints - joints, axis=1)[scored].mean()
        except Exception as exc:  # a synthetic case must fit: any exception is an ERROR row
            rows.append(error_row(case["name"], exc))
            continue
        rows.append({"case": case["name"], "verts": scan.n_scan_verts, "noise_mm": case["noise_mm"],
                     "seconds": seconds, "mean_mm": fit.stats["mean_mm"], "p95_mm": fit.stats["p95_mm"],
                     "joint_mm": float(joint_mm), "rounds": fit.info["rounds"], "passed": fit.passed,
                     "units": f"{scan.units}/{case['units']}", "up": f"{scan.up}/{case['up']}",
                     "yaw_found": fit.info["yaw_deg"], "yaw_true": case["yaw_deg"]})
        print(f"{case['name']}: {seconds:.1f} s, {fit.stats['mean_mm']:.2f} mm, joints {joint_mm:.1f} mm", flush=True)

    real = []
    for name, path, kwargs in real_meshes:
        tic = time.perf_counter()
        try:
            scan = load_scan(path, **kwargs)
            fit = fit_scan(scan, model)
            real.append({"case": name, "verts": scan.n_scan_verts, "seconds": time.perf_counter() - tic,
                         "height_m": scan.height, **{k: fit.stats[k] for k in ("mean_mm", "p95_mm", "scan_coverage")},
                         "passed": fit.passed, "reasons": fit.quality["reasons"]})
        except BadInputError as exc:  # the loader or the fit refused the mesh: a result
            real.append({"case": name, "refused": str(exc)})
        except Exception as exc:  # anything else is a failure of scapekit, not a refusal
            real.append(error_row(name, exc))
        print(real[-1], flush=True)

    cold = None
    if cold_scan is not None:
        tic = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "scapekit", "fit", str(cold_scan),
                            "-o", str(HERE / "results" / "cold.glb")], capture_output=True, text=True)
        cold = {"case": "cold", "seconds": time.perf_counter() - tic, "rc": r.returncode, "stdout": r.stdout[-400:]}
        if r.returncode != 0:
            cold["error"] = f"scapekit fit exited {r.returncode}: {r.stderr.strip()[-400:]}"

    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"synthetic": rows, "real": real, "cold": cold}, indent=2))
    print("\n| case | verts | noise mm | time s | mean mm | p95 mm | joints mm | rounds | units found/true | up | quality |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['case']} | ERROR {r['error']} |" + " |" * 9)
            continue
        print(f"| {r['case']} | {r['verts']} | {r['noise_mm']:g} | {r['seconds']:.1f} | {r['mean_mm']:.2f} | "
              f"{r['p95_mm']:.2f} | {r['joint_mm']:.1f} | {r['rounds']} | {r['units']} | {r['up']} | "
              f"{'pass' if r['passed'] else 'FAIL'} |")
    ok = [r for r in rows if "error" not in r]
    if ok:
        print(f"\noverall ({len(ok)} of {len(rows)} cases): mean {np.mean([r['mean_mm'] for r in ok]):.2f} mm, joints "
              f"{np.mean([r['joint_mm'] for r in ok]):.1f} mm, time {np.mean([r['seconds'] for r in ok]):.1f} s per case")
    for r in real:
        print(f"real {r}")
    if cold:
        print(f"\n`scapekit fit` on rest-noisy (100K vertices), fresh process: {cold['seconds']:.1f} s (rc {cold['rc']})")
    return inputs.exit_code([*rows, *real, *([cold] if cold else [])])


if __name__ == "__main__":
    sys.exit(main())

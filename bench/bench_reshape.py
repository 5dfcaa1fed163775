"""Reshaping benchmark (issue #5), on the synthetic scans and the real meshes.

    python bench/make_scans.py && python bench/fetch_real.py   # once
    python bench/bench_reshape.py [--only rest-clean mild-1 ...] [--deltas -10 -5 5 10]

Per scan: fit, rig, set up a Reshaper (correspondence + factorisation timed), then

* for every attribute and every change Δ: the achieved change on the *scan* (measured on the
  reshaped scan through the landmarks carried onto it) minus the requested one, and the
  largest drift of the five attributes that were to be held; changes the database does not
  span are refused and shown as "—" (the depths — weight, chest — cannot shrink by 10 cm);
* target mode: height = before + 7 cm and hip = before − 2 cm, error of each;
* the slider path: median time of one update (vertices, joints, six measurements) and its
  drift from the full solve of the same β, mm;
* distortion: per scan vertex, its displacement vs the fitted model's displacement at its
  closest point (mean / 95th percentile, mm, over the ±10 cm height change), and the largest
  scan displacement where the model moved less than 1 mm (outside the edited region, for an
  arm-length change);
* identity: the written GLB read back has the scan's vertex count, faces and UVs unchanged.

Targets (issue #5): |achieved − requested| ≤ 1 cm; target mode within 1 cm; slider ≤ 16 ms on
a 100K-vertex scan; setup ≤ 3 s.

A missing input (manifest, case file, real mesh, ``--only`` name) is a printed error, a case
that raises is an ERROR row with the exception's type, and either makes the exit code 1
(``bench/_inputs.py``). A real mesh the loader or a stage refuses (``ScapekitError``) is a
refused row, not an error; a change outside the database (``BadInputError``) is "—".
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _inputs import REAL, SCANS, Inputs, error_row

HERE = Path(__file__).resolve().parent


def _glb_identity(scan, parts, vertices, joints):
    import trimesh

    from scapekit.export._avatar import write_avatar

    with tempfile.TemporaryDirectory() as tmp:
        path = write_avatar(Path(tmp) / "v.glb", parts, vertices, joints)
        mesh = trimesh.load(path, force="mesh", process=False)
    same_faces = mesh.faces.shape == scan.faces.shape and bool(np.array_equal(mesh.faces, scan.faces))
    uv = getattr(mesh.visual, "uv", None)
    uv_err = None if scan.uvs is None or uv is None else float(np.abs(uv - scan.uvs).max())
    return {"verts_equal": len(mesh.vertices) == scan.n_scan_verts, "faces_equal": same_faces, "uv_max_diff": uv_err}


def bench_case(name, scan, model, regression, deltas):
    from scapekit.errors import BadInputError
    from scapekit.export._avatar import AvatarParts
    from scapekit.fit import fit_scan
    from scapekit.reshape import ATTRIBUTES, Reshaper
    from scapekit.rig import interpolation_matrix, rig_scan

    tic = time.perf_counter()
    fit = fit_scan(scan, model)
    rig = rig_scan(scan, fit, model, throw=False)
    fit_rig_s = time.perf_counter() - tic
    tic = time.perf_counter()
    R = Reshaper(scan, fit, model, regression, rig, throw=False)
    setup_s = time.perf_counter() - tic
    row = {"case": name, "verts": scan.n_scan_verts, "fit_mm": fit.stats["mean_mm"], "fit_passed": fit.passed,
           "setup_s": setup_s, "correspondence_s": R.transfer.report["correspondence_s"],
           "factor_s": R.transfer.report["factor_s"], "fit_rig_s": fit_rig_s, "changes": {}}
    for a in ATTRIBUTES:
        for d in deltas:
            try:
                r = R.reshape({a: d})
            except BadInputError as exc:  # outside what the database spans: refused, reported
                row["changes"][f"{a}{d:+g}"] = {"refused": str(exc)}
                continue
            got = r.achieved[a] - r.before[a]
            held = max(abs(r.achieved[b] - r.before[b]) for b in ATTRIBUTES if b != a)
            row["changes"][f"{a}{d:+g}"] = {"error_cm": got - d, "held_drift_cm": held,
                                           "iterations": r.report["iterations"], "seconds": r.report["seconds"]}
    t = R.reshape(targets={"height": R.before[0] + 7.0, "hip": R.before[3] - 2.0})
    row["target_error_cm"] = max(abs(t.achieved[k] - t.requested[k]) for k in ("height", "hip"))

    d = np.array([5.0, 1.0, -1.0, 2.0, 3.0, -2.0])
    X, _ = R.preview(d)
    full = R.transfer.apply(R.body(fit.betas + R.directions @ d)[0])
    row["slider_drift_mm"] = 1000 * float(np.abs(X - full).max())
    times = []
    rng = np.random.default_rng(0)
    for _ in range(60):
        t0 = time.perf_counter()
        Xs, js = R.preview(rng.uniform(-5, 5, 6))
        R.measure(Xs)
        times.append(time.perf_counter() - t0)
    row["slider_ms"] = 1000 * float(np.median(times[10:]))

    # distortion: scan displacement vs the model's displacement at each scan vertex's closest point
    P, _ = interpolation_matrix(scan.vertices, fit.vertices, model.faces)
    dists = []
    for a, dv in (("height", 10.0), ("height", -10.0)):
        r = R.reshape({a: dv})
        dM = R.body(r.betas)[0] - fit.vertices
        dm = np.asarray(P @ dM)
        dm -= dm[R.transfer.soles].mean(axis=0)
        dists.append(np.linalg.norm((r.vertices - R.vertices0) - dm, axis=1))
    dist = np.concatenate(dists)
    row["distortion_mean_mm"], row["distortion_p95_mm"] = 1000 * float(dist.mean()), 1000 * float(np.percentile(dist, 95))
    r = R.reshape({"arm_length": 5.0})
    dM = R.body(r.betas)[0] - fit.vertices
    dm = np.asarray(P @ dM)
    dm -= dm[R.transfer.soles].mean(axis=0)
    still = np.linalg.norm(dm, axis=1) < 1e-3
    row["outside_edit_max_mm"] = 1000 * float(np.linalg.norm(r.vertices - R.vertices0, axis=1)[still].max()) if still.any() else None
    row["outside_edit_share"] = float(still.mean())
    row.update(_glb_identity(scan, AvatarParts.from_rig(scan, rig, animate=False), r.vertices, r.joints))
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scans", type=Path, default=SCANS)
    parser.add_argument("--real", type=Path, default=REAL)
    parser.add_argument("--only", nargs="*")
    parser.add_argument("--deltas", nargs="*", type=float, default=[-10.0, -5.0, 5.0, 10.0])
    parser.add_argument("--json", type=Path, default=HERE / "results" / "reshape.json")
    args = parser.parse_args(argv)
    inputs = Inputs(args.only)
    synthetic = [(c["name"], args.scans / c["file"], {}) for c in inputs.synthetic(args.scans)]
    real = inputs.real(args.real)
    cases = synthetic + real
    inputs.check_only()
    if not cases:
        return inputs.exit_code()

    from scapekit.errors import ScapekitError
    from scapekit.model import load_or_build_model
    from scapekit.reshape import ATTRIBUTES, load_or_build_regression
    from scapekit.scan import load_scan

    model = load_or_build_model()
    regression = load_or_build_regression(model)
    print(regression.summary(), flush=True)
    rows = []
    for name, path, kwargs in cases:
        try:
            rows.append(bench_case(name, load_scan(path, **kwargs), model, regression, args.deltas))
        except ScapekitError as exc:
            if (name, path, kwargs) in real:  # a real mesh the loader or a stage refused: a result
                rows.append({"case": name, "refused": f"{type(exc).__name__}: {exc}"})
            else:  # the synthetic scans are made to be reshaped
                rows.append(error_row(name, exc))
        except Exception as exc:  # anything else is a failure of scapekit, not a refusal
            rows.append(error_row(name, exc))
        print(json.dumps({k: v for k, v in rows[-1].items() if k != "changes"}), flush=True)

    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rows, indent=2))
    ok = [r for r in rows if "error" not in r and "refused" not in r]
    keys = [f"{a}{d:+g}" for a in ATTRIBUTES for d in args.deltas]
    print("\nRequested vs achieved change on the scan, |error| cm (held attributes' largest drift), per case")
    print("| case | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for r in ok:
        cells = []
        for k in keys:
            c = r["changes"][k]
            cells.append("—" if "refused" in c else f"{abs(c['error_cm']):.2f} ({c['held_drift_cm']:.2f})")
        print(f"| {r['case']} | " + " | ".join(cells) + " |")
    print("\n| case | verts | fit mm | setup s (corr + factor) | slider ms | slider drift mm | target err cm | "
          "distortion mean/p95 mm | outside-edit max mm | topology/UV |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in ok:
        outside = "—" if r["outside_edit_max_mm"] is None else f"{r['outside_edit_max_mm']:.2f}"
        identity = "same" if r["verts_equal"] and r["faces_equal"] else "CHANGED"
        if r["uv_max_diff"] is not None:
            identity += f", uv max diff {r['uv_max_diff']:.1e}"
        print(f"| {r['case']} | {r['verts']} | {r['fit_mm']:.2f} | {r['setup_s']:.2f} ({r['correspondence_s']:.2f} + "
              f"{r['factor_s']:.2f}) | {r['slider_ms']:.2f} | {r['slider_drift_mm']:.4f} | {r['target_error_cm']:.3f} | "
              f"{r['distortion_mean_mm']:.2f}/{r['distortion_p95_mm']:.2f} | {outside} | {identity} |")
    errs = [abs(c["error_cm"]) for r in ok for c in r["changes"].values() if "refused" not in c]
    held = [c["held_drift_cm"] for r in ok for c in r["changes"].values() if "refused" not in c]
    refused = sum("refused" in c for r in ok for c in r["changes"].values())
    if errs:
        print(f"\noverall: {len(errs)} changes, max |error| {max(errs):.3f} cm, mean {np.mean(errs):.3f} cm; "
              f"held drift max {max(held):.3f} cm; {refused} refused as outside the database; "
              f"target max error {max(r['target_error_cm'] for r in ok):.3f} cm; "
              f"slider median {np.median([r['slider_ms'] for r in ok]):.2f} ms; "
              f"setup max {max(r['setup_s'] for r in ok):.2f} s")
    for r in rows:
        if "refused" in r:
            print(f"{r['case']}: refused ({r['refused']})")
    return inputs.exit_code(rows)


if __name__ == "__main__":
    sys.exit(main())

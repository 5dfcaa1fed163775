"""Reshaping benchmark (issues #5 and #15), on the synthetic scans and the real meshes.

    python bench/make_scans.py && python bench/fetch_real.py   # once
    python bench/bench_reshape.py [--only rest-clean mild-1 ...] [--grid-timing]
    python bench/bench_reshape.py --report bench/results/reshape.json   # a saved run's tables again

Per scan: fit, rig, set up a Reshaper (ISO measurements; correspondence + factorisation timed),
then — every "achieved" value measured **on the written GLB read back**, by the definitions
(:meth:`scapekit.reshape.Reshaper.measure_file`: floor, crown and sections found afresh on the
file's vertices, the holes closed by the model at the variant's β), not the solver's reading:

* stature: the scan's stature (floor to crown, the fit closing its holes and cropped soles)
  against the truth's vertical extent from the floor to the crown (synthetic cases);
* targets: stature = before + 5 cm, waist girth = before − 2 cm and BMI = before + 1.5, at once;
* changes, one request each: stature ±5 cm, mass ±4 kg, BMI +10 % / −10 %, waist ±3 cm,
  hip +3 cm, chest +2 cm, thigh +2 cm, inseam −3 cm, arm length +2 cm, shoulder breadth +1.5 cm,
  neck +1 cm, upper arm +1 cm, and waist +3 cm with mass held (``mass=+0``); the error of what
  was asked and the largest drift of what was held (cm / kg);
* the slider: median time of one update (vertices, joints, the ISO readout of all twelve
  measurements) and its drift from the full solve of the same β, mm;
* identity: the written GLB has the scan's vertex count, faces and UVs unchanged.

``--grid-timing`` also times a 30-variant BMI grid (``bmi=-14.5%:+14.5%:1%``: GLB + front and
left 1024² PNG + manifest each) of the first case, with the load average beside it.

Targets (issue #15): stature within 0.3 cm of the truth on standing scans; targets achieved
within 0.5 cm (lengths, girths), 0.5 kg and 0.2 BMI on the written GLB; held dimensions drift
≤ 0.5 cm / 0.5 kg; slider ≤ 16 ms on a 100K-vertex scan; the 30-variant grid ≤ 60 s on 2 cores.

A missing input (manifest, case file, real mesh, ``--only`` name) is a printed error, a case
that raises is an ERROR row with the exception's type, and either makes the exit code 1
(``bench/_inputs.py``). A real mesh the loader or a stage refuses (``ScapekitError``) is a
refused row, not an error; a change outside the database (``BadInputError``) is "—".
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _inputs import REAL, SCANS, Inputs, error_row

HERE = Path(__file__).resolve().parent

#: one request each: (label, changes, targets)
CHANGES = (("stature+5", {"stature": 5.0}), ("stature-5", {"stature": -5.0}), ("mass+4", {"mass": 4.0}),
           ("mass-4", {"mass": -4.0}), ("bmi+10%", {"bmi": "+10%"}), ("bmi-10%", {"bmi": "-10%"}),
           ("waist+3", {"waist_girth": 3.0}), ("waist-3", {"waist_girth": -3.0}), ("hip+3", {"hip_girth": 3.0}),
           ("chest+2", {"chest_girth": 2.0}), ("thigh+2", {"thigh_girth": 2.0}), ("inseam-3", {"inseam": -3.0}),
           ("arm+2", {"arm_length": 2.0}), ("shoulder+1.5", {"shoulder_breadth": 1.5}), ("neck+1", {"neck_girth": 1.0}),
           ("upper_arm+1", {"upper_arm_girth": 1.0}), ("waist+3,mass held", {"waist_girth": 3.0, "mass": 0.0}))
TOLERANCE = {"cm": 0.5, "kg": 0.5, "kg/m²": 0.2}


def _truth_stature(case, scans: Path):
    from scapekit.synthetic import load_truth

    truth = load_truth(scans / case["truth"])
    return 100.0 * float(np.ptp(truth["true_vertices_model_frame"][:, 1]))


def _written(R, parts, result, folder, name):
    from scapekit.export._avatar import write_avatar

    path = write_avatar(Path(folder) / f"{name}.glb", parts, result.vertices, result.joints)
    return path, R.measure_file(path, result.betas, shift=parts.shift)


def _grade(result, got):
    """(largest |achieved − asked| in units of the tolerance, worst named line, held drift cm, kg)."""
    from scapekit.reshape import unit_of

    worst, line = 0.0, ""
    for k in result.named:
        err = got[k] - (result.requested[k])
        score = abs(err) / TOLERANCE[unit_of(k)]
        if score >= worst:
            worst, line = score, f"{k} {err:+.2f} {unit_of(k)}"
    held_cm = max((abs(got[k] - result.before[k]) for k in result.held if unit_of(k) == "cm"), default=0.0)
    held_kg = max((abs(got[k] - result.before[k]) for k in result.held if unit_of(k) == "kg"), default=0.0)
    return worst, line, held_cm, held_kg


def bench_case(name, scan, model, regression, truth_stature=None):
    import trimesh

    from scapekit.errors import BadInputError
    from scapekit.export._avatar import AvatarParts
    from scapekit.fit import fit_scan
    from scapekit.reshape import Reshaper, unit_of
    from scapekit.rig import rig_scan

    tic = time.perf_counter()
    fit = fit_scan(scan, model)
    rig = rig_scan(scan, fit, model, throw=False)
    fit_rig_s = time.perf_counter() - tic
    tic = time.perf_counter()
    R = Reshaper(scan, fit, model, regression, rig, throw=False)
    setup_s = time.perf_counter() - tic
    parts = AvatarParts.from_rig(scan, rig, animate=False)
    before = dict(zip(R.names, map(float, R.before)))
    row = {"case": name, "verts": scan.n_scan_verts, "fit_mm": fit.stats["mean_mm"], "fit_passed": fit.passed,
           "setup_s": setup_s, "correspondence_s": R.transfer.report["correspondence_s"],
           "factor_s": R.transfer.report["factor_s"], "fit_rig_s": fit_rig_s, "before": before,
           "notes": R.notes, "changes": {}}
    if truth_stature is not None:
        row["stature_truth_cm"] = truth_stature
        row["stature_error_cm"] = before["stature"] - truth_stature
    with tempfile.TemporaryDirectory() as tmp:
        goal = {"stature": before["stature"] + 5.0, "waist_girth": before["waist_girth"] - 2.0}
        if "bmi" in before:
            goal["bmi"] = round(before["bmi"] + 1.5, 2)
        try:
            t = R.reshape(targets=goal)
            _, got = _written(R, parts, t, tmp, "targets")
            worst, line, held_cm, held_kg = _grade(t, got)
            row["targets"] = {"score": worst, "worst": line, "held_cm": held_cm, "held_kg": held_kg,
                              "errors": {k: got[k] - t.requested[k] for k in t.named}}
        except BadInputError as exc:
            row["targets"] = {"refused": str(exc)}
        for label, change in CHANGES:
            try:
                r = R.reshape(change)
            except BadInputError as exc:
                row["changes"][label] = {"refused": str(exc)}
                continue
            path, got = _written(R, parts, r, tmp, "change")
            worst, line, held_cm, held_kg = _grade(r, got)
            row["changes"][label] = {"score": worst, "worst": line, "held_cm": held_cm, "held_kg": held_kg,
                                     "iterations": r.report["iterations"], "seconds": r.report["seconds"],
                                     "solver_vs_file": max(abs(r.achieved[k] - got[k]) / TOLERANCE[unit_of(k)]
                                                           for k in r.requested)}
        mesh = trimesh.load(path, force="mesh", process=False)
        row["verts_equal"] = len(mesh.vertices) == scan.n_scan_verts
        row["faces_equal"] = mesh.faces.shape == scan.faces.shape and bool(np.array_equal(mesh.faces, scan.faces))
        uv = getattr(mesh.visual, "uv", None)
        row["uv_max_diff"] = None if scan.uvs is None or uv is None else float(np.abs(uv - scan.uvs).max())

    # the slider: preview + joints + the ISO readout
    delta = {"stature": 3.0, "waist_girth": 2.0, "inseam": -1.0}
    X, _ = R.preview(delta)
    u = np.array([delta.get(k, 0.0) for k in R.controls]) @ R._sliders
    full = R.transfer.apply(R.body(fit.betas + R.directions @ u)[0])
    row["slider_drift_mm"] = 1000 * float(np.abs(X - full).max())
    rng = np.random.default_rng(0)
    times, cpu = [], []
    for _ in range(40):
        t0, c0 = time.perf_counter(), time.process_time()
        Xs, js = R.preview(rng.uniform(-2, 2, len(R.controls)))
        R.measure(Xs)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    row["slider_ms"] = 1000 * float(np.median(times[5:]))
    row["slider_cpu_ms"] = 1000 * float(np.median(cpu[5:]))
    row["load"] = os.getloadavg()[0]
    return row, (scan, fit, rig, R, parts)


def grid_timing(stages, out: Path) -> dict:
    """A 30-variant BMI grid of the case: GLB + front/left 1024² PNG + manifest, timed."""
    from scapekit.reshape.stimuli import make_stimuli, parse_grid

    _, _, _, R, parts = stages
    grid = parse_grid("bmi=-14.5%:+14.5%:1%")
    assert len(grid.values) == 30
    load0 = os.getloadavg()[0]
    tic = time.perf_counter()
    rows = make_stimuli(R, parts, [grid], out, workers=2)
    wall = time.perf_counter() - tic
    misses = [abs(float(r["achieved_bmi_kg_m2"]) - float(r["requested_bmi_kg_m2"])) for r in rows]
    return {"variants": len(rows), "wall_s": wall, "load_before": load0, "load_after": os.getloadavg()[0],
            "max_bmi_error": max(misses)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scans", type=Path, default=SCANS)
    parser.add_argument("--real", type=Path, default=REAL)
    parser.add_argument("--only", nargs="*")
    parser.add_argument("--grid-timing", action="store_true", help="also time a 30-variant BMI grid")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "reshape.json")
    parser.add_argument("--report", type=Path, metavar="JSON", help="print the tables of a saved run (its --json) and stop")
    args = parser.parse_args(argv)
    if args.report:
        saved = json.loads(args.report.read_text())
        print_report(saved["rows"], saved["grid"])
        return 0
    inputs = Inputs(args.only)
    synthetic = [(c["name"], args.scans / c["file"], {}, c) for c in inputs.synthetic(args.scans)]
    real = [(n, p, o, None) for n, p, o in inputs.real(args.real)]
    cases = synthetic + real
    inputs.check_only()
    if not cases:
        return inputs.exit_code()

    from scapekit.errors import ScapekitError
    from scapekit.model import load_or_build_model
    from scapekit.reshape import load_or_build_regression
    from scapekit.scan import load_scan

    model = load_or_build_model()
    regression = load_or_build_regression(model)
    print(regression.summary(), flush=True)
    rows, first = [], None
    for name, path, kwargs, case in cases:
        try:
            truth = _truth_stature(case, args.scans) if case is not None else None
            row, stages = bench_case(name, load_scan(path, **kwargs), model, regression, truth)
            rows.append(row)
            first = first or stages
        except ScapekitError as exc:
            if case is None:  # a real mesh the loader or a stage refused: a result
                rows.append({"case": name, "refused": f"{type(exc).__name__}: {exc}"})
            else:  # the synthetic scans are made to be reshaped
                rows.append(error_row(name, exc))
        except Exception as exc:  # anything else is a failure of scapekit, not a refusal
            rows.append(error_row(name, exc))
        print(json.dumps({k: v for k, v in rows[-1].items() if k not in ("changes", "before")}, default=str),
              flush=True)
    grid = None
    if args.grid_timing and first is not None:
        with tempfile.TemporaryDirectory() as tmp:
            grid = grid_timing(first, Path(tmp) / "grid")
        print(json.dumps({"grid": grid}), flush=True)

    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"rows": rows, "grid": grid}, indent=2, default=str))
    print_report(rows, grid)
    return inputs.exit_code(rows)


def print_report(rows, grid) -> None:
    """The tables and the overall lines of a run (``--report JSON`` prints a saved run's)."""
    ok = [r for r in rows if "error" not in r and "refused" not in r]
    labels = [label for label, _ in CHANGES]
    print("\nStature on the scan (floor to crown; the fit closes holes and cropped soles) vs the truth's "
          "vertical extent, cm; targets (stature +5, waist −2, BMI +1.5 at once) and changes as measured on "
          "the written GLB: worst error of what was asked, as a share of its tolerance (0.5 cm, 0.5 kg, "
          "0.2 BMI; ≤ 1 passes), and the largest drift of what was held, cm / kg")
    print("| case | verts | fit mm | stature truth | stature err | targets: worst (share) | held cm/kg | "
          "changes: worst (share) | held cm/kg | slider ms (cpu) | topology/UV |")
    print("|---" * 11 + "|")
    for r in ok:
        st = ("—" if "stature_error_cm" not in r else f"{r['stature_truth_cm']:.2f}")
        se = ("—" if "stature_error_cm" not in r else f"{r['stature_error_cm']:+.2f}")
        t = r["targets"]
        tcell = "refused" if "refused" in t else f"{t['worst']} ({t['score']:.2f})"
        theld = "—" if "refused" in t else f"{t['held_cm']:.2f} / {t['held_kg']:.2f}"
        done = [c for c in r["changes"].values() if "refused" not in c]
        worst = max(done, key=lambda c: c["score"]) if done else None
        ccell = "—" if worst is None else f"{worst['worst']} ({worst['score']:.2f})"
        cheld = "—" if not done else (f"{max(c['held_cm'] for c in done):.2f} / "
                                      f"{max(c['held_kg'] for c in done):.2f}")
        identity = "same" if r["verts_equal"] and r["faces_equal"] else "CHANGED"
        if r["uv_max_diff"] is not None:
            identity += f", uv {r['uv_max_diff']:.1e}"
        print(f"| {r['case']} | {r['verts']} | {r['fit_mm']:.2f} | {st} | {se} | {tcell} | {theld} | {ccell} | "
              f"{cheld} | {r['slider_ms']:.1f} ({r['slider_cpu_ms']:.1f}) | {identity} |")
    synthetic = [r for r in ok if "stature_error_cm" in r]
    real = [r for r in ok if "stature_error_cm" not in r]
    print("\nPer change, worst share of tolerance and largest held drift over the synthetic scans; the real "
          "meshes' worst share apart (— refused on some case)")
    print("| change | worst share | held cm max | held kg max | refused on | real meshes: worst share (refused on) |")
    print("|---|---|---|---|---|---|")
    for label in labels:
        cells = [r["changes"][label] for r in synthetic]
        done = [c for c in cells if "refused" not in c]
        refused = ", ".join(r["case"] for r, c in zip(synthetic, cells) if "refused" in c) or "—"
        real_cells = [r["changes"][label] for r in real]
        real_done = [c["score"] for c in real_cells if "refused" not in c]
        real_refused = ", ".join(r["case"] for r, c in zip(real, real_cells) if "refused" in c)
        real_cell = (f"{max(real_done):.2f}" if real_done else "—") + (f" ({real_refused})" if real_refused else "")
        if done:
            print(f"| {label} | {max(c['score'] for c in done):.2f} | {max(c['held_cm'] for c in done):.2f} | "
                  f"{max(c['held_kg'] for c in done):.2f} | {refused} | {real_cell if real else '—'} |")
        else:
            print(f"| {label} | — | — | — | {refused} | {real_cell if real else '—'} |")
    synthetic = [r for r in ok if "stature_error_cm" in r]
    for label, group in (("the synthetic bench (issue 15's targets)", synthetic), ("the real meshes", real)):
        _overall(label, group)
    for r in ok:
        if "stature_error_cm" not in r:
            print(f"{r['case']}: fit {r['fit_mm']:.1f} mm, {'passed' if r['fit_passed'] else 'FAILED (reshaped forced)'}"
                  + "".join(f"; {n}" for n in r["notes"]))
    hundred = [r["slider_ms"] for r in synthetic if 90_000 <= r["verts"] <= 110_000]
    if hundred:
        print(f"slider on the {len(hundred)} scans of 90K–110K vertices: max {max(hundred):.1f} ms wall")
    if grid:
        print(f"30-variant BMI grid (GLB + 2 PNG + manifest): {grid['wall_s']:.1f} s wall at load "
              f"{grid['load_before']:.1f} → {grid['load_after']:.1f}; BMI error max {grid['max_bmi_error']:.3f}")
    for r in rows:
        if "refused" in r:
            print(f"{r['case']}: refused ({r['refused']})")


def _overall(label, rows) -> None:
    standing = [abs(r["stature_error_cm"]) for r in rows if "stature_error_cm" in r]
    scores = [c["score"] for r in rows for c in r["changes"].values() if "refused" not in c]
    scores += [r["targets"]["score"] for r in rows if "refused" not in r["targets"]]
    held_cm = [c["held_cm"] for r in rows for c in r["changes"].values() if "refused" not in c]
    held_kg = [c["held_kg"] for r in rows for c in r["changes"].values() if "refused" not in c]
    if not scores:
        return
    stature = (f"stature |error| max {max(standing):.2f} cm over {len(standing)} scans with truth; "
               if standing else "")
    print(f"\noverall, {label}: {stature}{len(scores)} requests, worst share of tolerance {max(scores):.2f} "
          f"(≤ 1 passes); held drift max {max(held_cm):.2f} cm / {max(held_kg):.2f} kg; "
          f"slider median {np.median([r['slider_ms'] for r in rows]):.1f} ms wall, "
          f"{np.median([r['slider_cpu_ms'] for r in rows]):.1f} ms CPU at load "
          f"{np.median([r['load'] for r in rows]):.1f}; setup max {max(r['setup_s'] for r in rows):.1f} s")


if __name__ == "__main__":
    sys.exit(main())

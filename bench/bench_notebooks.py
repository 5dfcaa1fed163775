"""Full-size runs of the course notebooks, timed (issue 17 item 2). Prints a markdown table.

    python bench/bench_notebooks.py                 # all six, as a student runs them
    python bench/bench_notebooks.py --only 02 05    # some of them
    python bench/bench_notebooks.py --solutions     # the instructor's copy, solutions run too

Each notebook runs top to bottom at its defaults (the 1,000-body model; 100,000-vertex scans;
notebook 01 builds its own 300-body model, as that lab is about building one), in a fresh
kernel, in a copy of the course made the way ``scapekit lab`` makes it (solution cells left
out unless ``--solutions``). The 1,000-body model and its regression are built into the
cache first and not counted, and so are the fit's compiled programs (one short fit): a
student's first notebook builds them once (the bench prints that time too), every later
notebook loads them. Timed per notebook: wall time from
kernel start to the last cell, the kernel process's CPU time (user + system; less sensitive
to a busy machine than wall time, and on these 2 cores a quiet run's wall time lies between
half of it and all of it), and the slowest cells.

Budgets (issue 17): each notebook ≤ 90 s, the six ≤ 6 min, on these 2 cores. The load
average is printed beside every time: the machine is shared, and a busy machine's times are
not the notebooks' (rerun on a quiet one). The environment variables the CI uses to run
small (``SCAPEKIT_BODIES``, ``SCAPEKIT_SCAN_VERTS``, ``SCAPEKIT_MAX_ROUNDS``) are removed.
Results: ``bench/results/notebooks.json``; the executed notebooks, outputs included, in
``bench/results/notebooks/``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EACH_S, ALL_S = 90.0, 360.0
SMALL_KNOBS = ("SCAPEKIT_BODIES", "SCAPEKIT_SCAN_VERTS", "SCAPEKIT_MAX_ROUNDS")


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.1f}/{five:.1f}/{fifteen:.1f}"


def _cell_seconds(cell) -> float | None:
    timing = cell.get("metadata", {}).get("execution", {})
    try:
        start = datetime.fromisoformat(timing["iopub.execute_input"].replace("Z", "+00:00"))
        end = datetime.fromisoformat(timing["shell.execute_reply"].replace("Z", "+00:00"))
    except (KeyError, ValueError):
        return None
    return (end - start).total_seconds()


def run_notebook(path: Path, workdir: Path, timeout: int, keep: Path | None = None) -> dict:
    """Execute one notebook (jupytext text) in ``workdir``; its wall time and slowest cells.
    ``keep``: a folder to write the executed notebook into (``.ipynb``, outputs included)."""
    import jupytext
    import nbclient

    nb = jupytext.read(path)
    cpu: dict[int, float] = {}  # cell index -> the kernel's CPU seconds (user + system) after it

    def kernel_cpu(cell_index=None, **_):
        try:
            import psutil

            times = psutil.Process(client.km.provisioner.pid).cpu_times()
            cpu[cell_index] = times.user + times.system + times.children_user + times.children_system
        except Exception:  # no psutil, or the kernel is gone: the wall times still stand
            pass

    client = nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3", record_timing=True,
                                     resources={"metadata": {"path": str(workdir)}},
                                     on_notebook_start=lambda **_: kernel_cpu(-1),
                                     on_cell_executed=kernel_cpu)
    load_before = _load()
    tic = time.perf_counter()
    error = None
    try:
        client.execute()
    except Exception as exc:  # CellExecutionError, timeouts: reported, the bench goes on
        error = f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}"
    seconds = time.perf_counter() - tic
    if keep is not None:
        import nbformat

        keep.mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, keep / f"{path.stem}.ipynb")
    cells = []
    previous_cpu = cpu.get(-1)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        s = _cell_seconds(cell)
        cell_cpu = None
        if i in cpu and previous_cpu is not None:
            cell_cpu = round(cpu[i] - previous_cpu, 2)
        previous_cpu = cpu.get(i, previous_cpu)
        if s is not None:
            first = next((line for line in cell.source.splitlines()
                          if line.strip() and not line.startswith("#")), "")
            cells.append({"cell": i, "seconds": round(s, 2), "cpu_s": cell_cpu, "source": first[:70]})
    total_cpu = round(max(cpu.values()) - cpu[-1], 1) if -1 in cpu and len(cpu) > 1 else None
    cells.sort(key=lambda c: -c["seconds"])
    return {"notebook": path.name, "seconds": round(seconds, 1), "kernel_cpu_s": total_cpu,
            "load_before": load_before, "load_after": _load(), "slowest_cells": cells[:4],
            "cells": sorted(cells, key=lambda c: c["cell"]), "error": error}


def _write(path: Path, rows: list[dict], solutions: bool) -> None:
    """The results so far (rewritten after every notebook, so a long run leaves them)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"cores": os.cpu_count(), "solutions": solutions,
                                "total_s": round(sum(r["seconds"] for r in rows), 1),
                                "notebooks": rows}, indent=1))


def _warm_fit(model) -> None:
    """One short fit and rig with the 1,000-body model, so the fit's jitted programs are in the
    cache (``scapekit._jax.saved_program``; they depend on the model and the fixed pair
    counts, not on the scan), as they are for a student after their first fit."""
    from scapekit.fit import FitOptions, fit_scan
    from scapekit.rig import rig_scan
    from scapekit.scan import load_scan
    from scapekit.synthetic import make_synthetic_scan

    folder = Path(tempfile.mkdtemp(prefix="scapekit-bench-warm-"))
    scan = load_scan(make_synthetic_scan(1999, target_verts=15_000).write(folder / "scan.ply"))
    fit = fit_scan(scan, model, options=FitOptions(max_rounds=2, min_rounds=2))
    rig_scan(scan, fit, model, throw=False)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help="notebook numbers (01 … 06)")
    parser.add_argument("--solutions", action="store_true", help="run the solution cells too")
    parser.add_argument("--timeout", type=int, default=900, help="seconds per cell before giving up")
    parser.add_argument("--json", type=Path, default=ROOT / "bench" / "results" / "notebooks.json")
    parser.add_argument("--keep", type=Path, default=ROOT / "bench" / "results" / "notebooks",
                        help="folder for the executed notebooks (.ipynb with their outputs)")
    args = parser.parse_args(argv)

    for knob in SMALL_KNOBS:
        os.environ.pop(knob, None)
    sys.path.insert(0, str(ROOT))
    from scapekit.lab import copy_course, course_notebooks
    from scapekit.model import load_or_build_model
    from scapekit.reshape import load_or_build_regression

    print(f"machine: {os.cpu_count()} cores, load average {_load()} (1/5/15 min) at start")
    tic = time.perf_counter()
    model = load_or_build_model(1000)
    load_or_build_regression(model)
    print(f"1,000-body model and regression ready (cached) in {time.perf_counter() - tic:.1f} s "
          f"(a cold build is the first notebook's extra cost, once)")
    tic = time.perf_counter()
    _warm_fit(model)
    print(f"the fit's compiled programs ready (cached) in {time.perf_counter() - tic:.1f} s "
          f"(traced and saved once per model, by the first fit)")

    work = Path(tempfile.mkdtemp(prefix="scapekit-bench-notebooks-"))
    copy_course(work, solutions=args.solutions)
    folder = work / "solutions" if args.solutions else work
    notebooks = course_notebooks(folder)
    if args.only:
        notebooks = [p for p in notebooks if p.name[:2] in {o.zfill(2) for o in args.only}]

    rows = []
    for path in notebooks:
        print(f"running {path.name} ...", flush=True)
        rows.append(run_notebook(path, folder, args.timeout, args.keep))
        r = rows[-1]
        print(f"  {r['seconds']:.1f} s, kernel CPU {r['kernel_cpu_s']} s (load {r['load_before']} -> "
              f"{r['load_after']})" + (f"  ERROR {r['error']}" if r["error"] else ""), flush=True)
        for c in r["slowest_cells"]:
            print(f"    cell {c['cell']:3d}: {c['seconds']:6.1f} s (CPU {c['cpu_s']} s)  {c['source']}", flush=True)
        _write(args.json, rows, args.solutions)

    total = sum(r["seconds"] for r in rows)
    print()
    print("| notebook | seconds | ≤ 90 s | kernel CPU s | load before → after (1/5/15 min) | slowest cells (s) |")
    print("|---|---:|:---:|---:|---|---|")
    for r in rows:
        slow = "; ".join(f"{c['seconds']:.1f} `{c['source']}`" for c in r["slowest_cells"][:3])
        ok = "ERROR" if r["error"] else ("yes" if r["seconds"] <= EACH_S else "NO")
        print(f"| {r['notebook']} | {r['seconds']:.1f} | {ok} | {r['kernel_cpu_s']} | {r['load_before']} → "
              f"{r['load_after']} | {slow} |")
    verdict = "yes" if total <= ALL_S else "NO"
    print(f"| all {len(rows)} | {total:.1f} | ≤ 360 s: {verdict} | | | |")

    _write(args.json, rows, args.solutions)
    print(f"\nwrote {args.json}")
    failed = any(r["error"] or r["seconds"] > EACH_S for r in rows) or (len(rows) == 6 and total > ALL_S)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

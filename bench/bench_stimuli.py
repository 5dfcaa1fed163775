"""Stimulus-set benchmark (issue #16): a 3 × 3 grid of a 100K-vertex scan, each variant a GLB,
two 1024² views and a 4 s turntable clip, on local processes and on a Dask cluster.

    python bench/bench_stimuli.py                 # the issue's case
    python bench/bench_stimuli.py --verts 30000 --clip none --out /tmp/s   # smaller / keep files

Timed from loading the scan (the model and regression cached, as after any first run): fit,
rig, reshaper set-up, then ``make_stimuli`` with 2 local worker processes; then the same batch
again on a 2-worker Dask ``LocalCluster`` (processes), and every file of the two compared
byte for byte. Target: ≤ 90 s for the local run on 2 cores; identical bytes.

``python bench/compare_renderers.py`` measured the renderer candidates (see
:mod:`scapekit.viz.render`).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import tempfile
import time
from pathlib import Path


def _cpu_s() -> float:
    """CPU seconds of this process and of every child process it has waited for (the writers,
    their ffmpeg, the Dask workers)."""
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _hashes(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--verts", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1016)
    ap.add_argument("--clip", default="turntable", help="turntable, walk or none")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask run")
    ap.add_argument("--out", type=Path, help="keep the stimuli here (default: a temporary folder)")
    args = ap.parse_args(argv)

    import numpy as np

    from scapekit.demo import _clothing_colours
    from scapekit.export import AvatarParts
    from scapekit.fit import fit_scan
    from scapekit.model import load_or_build_model
    from scapekit.reshape import Reshaper, load_or_build_regression
    from scapekit.reshape.stimuli import StimulusRendering, make_stimuli, parse_grid
    from scapekit.rig import rig_scan
    from scapekit.scan import load_scan
    from scapekit.synthetic import make_synthetic_scan

    model = load_or_build_model(progress=print)
    regression = load_or_build_regression(model)
    root = args.out or Path(tempfile.mkdtemp(prefix="scapekit-bench-stimuli-"))
    root.mkdir(parents=True, exist_ok=True)
    scan_path = root / f"scan-{args.verts}.ply"
    if not scan_path.exists():
        import trimesh

        syn = make_synthetic_scan(args.seed, target_verts=args.verts, noise_mm=0.5)
        colours = _clothing_colours(syn.to_model_frame())
        trimesh.Trimesh(syn.vertices, syn.faces, vertex_colors=colours, process=False).export(scan_path)
    grids = [parse_grid("height=-6:6:6"), parse_grid("bmi=-10%:+10%:10%")]
    rendering = StimulusRendering(views=("front", "left"), resolution=1024, look="scan",
                                  clip=None if args.clip == "none" else args.clip, duration=4.0, fps=24)

    tic, cpu0 = time.perf_counter(), _cpu_s()
    scan = load_scan(scan_path)
    fit = fit_scan(scan, model)
    rig = rig_scan(scan, fit, model, throw=False)
    reshaper = Reshaper(scan, fit, model, regression, rig, throw=False)
    parts = AvatarParts.from_rig(scan, rig)
    setup_s, setup_cpu = time.perf_counter() - tic, _cpu_s() - cpu0
    local = root / "local"
    t, cpu1 = time.perf_counter(), _cpu_s()
    rows = make_stimuli(reshaper, parts, grids, local, workers=args.workers, rendering=rendering)
    batch_s, batch_cpu = time.perf_counter() - t, _cpu_s() - cpu1
    total_s = time.perf_counter() - tic
    load = os.getloadavg()[0]
    result = {"verts": scan.n_scan_verts, "variants": len(rows), "setup_s": round(setup_s, 1),
              "local_batch_s": round(batch_s, 1), "total_s": round(total_s, 1), "target_s": 90,
              "setup_cpu_s": round(setup_cpu, 1), "batch_cpu_s": round(batch_cpu, 1),
              "load_average_1min": round(load, 1),
              "files_per_variant": sum(k.endswith("_sha256") for k in rows[0]), "cores": os.cpu_count()}
    if not args.no_dask:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            t = time.perf_counter()
            make_stimuli(reshaper, parts, grids, root / "dask", scheduler=client, rendering=rendering)
            result["dask_batch_s"] = round(time.perf_counter() - t, 1)
        a, b = _hashes(local), _hashes(root / "dask")
        result["local_equals_dask"] = a == b
        result["files"] = len(a)
    print(json.dumps(result))
    clip = "" if args.clip == "none" else f" + {rendering.duration:g} s {args.clip} {512}² @ {rendering.fps:g} fps"
    print(f"bench_stimuli: 3x3 grid of a {scan.n_scan_verts:,}-vertex scan, 2 views 1024²{clip} per variant: "
          f"{total_s:.1f} s (fit+rig+reshaper {setup_s:.1f} s, batch {batch_s:.1f} s on {args.workers} local "
          f"processes; target 90 s)" + (f"; Dask {result['dask_batch_s']:.1f} s, identical bytes: "
                                        f"{result['local_equals_dask']}" if not args.no_dask else ""))
    print(f"CPU: set-up {setup_cpu:.1f} s, batch {batch_cpu:.1f} s (all processes; the batch's work spread "
          f"over 2 cores is {batch_cpu / 2:.1f} s); 1-minute load average at the end {load:.1f} on "
          f"{os.cpu_count()} cores (other jobs make the wall times longer)")
    print(f"files in {local}")
    return 0 if total_s <= 90 and result.get("local_equals_dask", True) else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""Long-batch benchmark (issue 18 item 3): a 200-variant stimulus batch against a 20-variant one.

    python bench/bench_batch.py                      # 20 and 200 variants, 2 local writer processes
    python bench/bench_batch.py --dask               # the same on a 2-worker Dask LocalCluster
    python bench/bench_batch.py --sizes 20 200 400 --scan-verts 60000
    python bench/bench_batch.py --unbounded           # the runners before issue 18, to compare

Each batch runs in a fresh process: a synthetic scan (seed 1010, rest pose; written beforehand)
fitted with short settings to the 40-body model (built beforehand into a private cache, so each
batch only loads it), rigged (barycentric), then ``scapekit.reshape.stimuli.make_stimuli``
writes the grid (``height`` x ``hip``, within what the
database spans). While the batch runs, a thread samples every 50 ms the resident memory of the
process and of all its descendants (the writer processes, or the Dask nannies and workers);
``resource.getrusage(RUSAGE_CHILDREN)`` gives the largest writer's peak as a cross-check. The
table: variants, seconds, the parent's memory before the batch, its peak during it and the
difference (what the batch itself holds), the largest writer's peak, the peak of parent + writers together, and that total against the
smallest batch's. Issue 18 asks the 200-variant total to stay within 10 % of the 20-variant one.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
MB = 1 << 20


def grid(n: int):
    """``n`` variants: height steps x hip steps, all within a few centimetres."""
    import numpy as np

    hips = 10 if n >= 100 else (n // 5 if n >= 10 else 1)
    heights = -(-n // hips)
    return [("height", [round(float(v), 3) for v in np.linspace(-4, 4, heights)]),
            ("hip_girth", [round(float(v), 3) for v in np.linspace(-1.5, 1.5, hips)])]


class Sampler(threading.Thread):
    """Peak resident memory of this process and of its descendants, sampled every 50 ms."""

    def __init__(self):
        super().__init__(daemon=True)
        import psutil

        self.me = psutil.Process()
        self.parent_peak = self.total_peak = self.child_peak = 0
        self.children_seen: set[int] = set()
        self.stop = threading.Event()

    def sample(self):
        import psutil

        parent = self.me.memory_info().rss
        total = parent
        for child in self.me.children(recursive=True):
            try:
                rss = child.memory_info().rss
            except psutil.Error:
                continue
            self.children_seen.add(child.pid)
            self.child_peak = max(self.child_peak, rss)
            total += rss
        self.parent_peak = max(self.parent_peak, parent)
        self.total_peak = max(self.total_peak, total)

    def run(self):
        while not self.stop.wait(0.05):
            self.sample()


def run_batch(n: int, out: Path, workers: int, dask: bool, scan_verts: int, resolution: int,
              unbounded: bool) -> dict:
    """In this process: set up the reshaper, then write an ``n``-variant batch while sampling."""
    from scapekit.export import AvatarParts
    from scapekit.fit import FitOptions, fit_scan
    from scapekit.model import load_or_build_model
    from scapekit.reshape import Reshaper, build_regression, stimuli
    from scapekit.rig import rig_scan
    from scapekit.scan import load_scan

    model = load_or_build_model(40)
    scan = load_scan(out.parent / f"scan-{scan_verts}.ply")
    fit = fit_scan(scan, model, options=FitOptions(max_rounds=4, min_rounds=4, hypothesis_rounds=2, seed=7))
    rig = rig_scan(scan, fit, model, method="barycentric", throw=False)
    reshaper = Reshaper(scan, fit, model, build_regression(model), rig, throw=False)
    parts = AvatarParts.from_rig(scan, rig)
    grids = grid(n)
    rendering = stimuli.StimulusRendering(resolution=resolution)
    if unbounded:  # every variant solved and handed out at once, as the runners did before
        stimuli._window = lambda workers: 10**9
    sampler = Sampler()
    sampler.sample()
    before = sampler.parent_peak
    sampler.start()
    lines = []
    tic = time.perf_counter()
    if dask:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=50) as cluster, Client(cluster) as client:
            rows = stimuli.make_stimuli(reshaper, parts, grids, out, scheduler=client, allow_many=True,
                                        progress=lines.append, rendering=rendering)
            sampler.sample()
    else:
        rows = stimuli.make_stimuli(reshaper, parts, grids, out, workers=workers, allow_many=True,
                                    progress=lines.append, rendering=rendering)
    seconds = time.perf_counter() - tic
    sampler.stop.set()
    sampler.join()
    return {"variants": len(rows), "seconds": seconds, "parent_before_mb": before / MB,
            "parent_peak_mb": sampler.parent_peak / MB, "writer_peak_mb": sampler.child_peak / MB,
            "total_peak_mb": sampler.total_peak / MB, "writers_seen": len(sampler.children_seen),
            "rusage_children_max_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
            "progress_lines": len(lines), "last_progress": str(lines[-1]) if lines else ""}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[20, 200])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--dask", action="store_true", help="a Dask LocalCluster instead of local processes")
    parser.add_argument("--scan-verts", type=int, default=30_000)
    parser.add_argument("--resolution", type=int, default=256, help="pixels a side of each view (default 256)")
    parser.add_argument("--unbounded", action="store_true",
                        help="solve and hand out every variant at once (the runners before issue 18), to compare")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "batch.json")
    parser.add_argument("--run", type=int, help=argparse.SUPPRESS)   # one batch, in a child process
    parser.add_argument("--prepare", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.prepare:  # the model and the fit's saved programs cached, the scan on disk: each
        from scapekit.fit import FitOptions, fit_scan   # batch then starts from the same state
        from scapekit.model import load_or_build_model
        from scapekit.scan import load_scan
        from scapekit.synthetic import make_synthetic_scan

        scan_path = args.out / f"scan-{args.scan_verts}.ply"
        make_synthetic_scan(1010, pose="rest", target_verts=args.scan_verts, noise_mm=0.5, yaw=0.2).write(scan_path)
        fit_scan(load_scan(scan_path), load_or_build_model(40),
                 options=FitOptions(max_rounds=4, min_rounds=4, hypothesis_rounds=2, seed=7))
        return 0
    if args.run:
        print(json.dumps(run_batch(args.run, args.out, args.workers, args.dask, args.scan_verts,
                                   args.resolution, args.unbounded)))
        return 0

    results = []
    with tempfile.TemporaryDirectory() as folder:
        env = {**os.environ, "SCAPEKIT_CACHE": os.environ.get("SCAPEKIT_CACHE", str(Path(folder) / "cache"))}
        subprocess.run([sys.executable, __file__, "--prepare", "--out", folder, "--scan-verts", str(args.scan_verts)],
                       env=env, check=True, capture_output=True)
        for n in args.sizes:
            command = [sys.executable, __file__, "--run", str(n), "--out", str(Path(folder) / f"batch-{n}"),
                       "--workers", str(args.workers), "--scan-verts", str(args.scan_verts),
                       "--resolution", str(args.resolution)]
            command += ["--dask"] * args.dask + ["--unbounded"] * args.unbounded
            done = subprocess.run(command, env=env,
                                  capture_output=True, text=True)
            if done.returncode:
                print(done.stderr[-3000:], file=sys.stderr)
                return 1
            results.append(json.loads(done.stdout.strip().splitlines()[-1]))
            print(f"  {n} variants done in {results[-1]['seconds']:.0f} s", file=sys.stderr)
    base = results[0]["total_peak_mb"]
    runner = f"Dask LocalCluster, {args.workers} workers" if args.dask else f"{args.workers} local processes"
    runner += ", every variant handed out at once" if args.unbounded else ""
    print(f"stimulus batches, {runner}, {args.scan_verts:,}-vertex scan, two {args.resolution} px views")
    print(f"{'variants':>8} {'s':>7} {'s/var':>6} {'parent before':>14} {'parent peak':>12} {'growth':>8} "
          f"{'writer peak':>12} {'total peak':>11} {'vs first':>9}")
    for r in results:
        print(f"{r['variants']:>8} {r['seconds']:>7.1f} {r['seconds'] / r['variants']:>6.2f} "
              f"{r['parent_before_mb']:>11.0f} MB {r['parent_peak_mb']:>9.0f} MB "
              f"{r['parent_peak_mb'] - r['parent_before_mb']:>5.0f} MB {r['writer_peak_mb']:>9.0f} MB "
              f"{r['total_peak_mb']:>8.0f} MB {100 * (r['total_peak_mb'] / base - 1):>+8.1f}%")
    print(f"progress: {results[-1]['progress_lines']} lines, the last: {results[-1]['last_progress']}")
    args.json.parent.mkdir(exist_ok=True)
    args.json.write_text(json.dumps({"dask": args.dask, "workers": args.workers, "unbounded": args.unbounded,
                                     "results": results}, indent=1))
    worst = max(r["total_peak_mb"] for r in results) / base - 1
    return 0 if worst <= 0.10 else 1


if __name__ == "__main__":
    sys.exit(main())

"""Write the fitting benchmark's synthetic scans, with their ground truth and a manifest.

    python bench/make_scans.py                      # 13 cases into bench/data/scans/
    python bench/make_scans.py --out /tmp/scans --scale 0.3   # quicker, smaller scans

Each case is a scan file ``<name>.ply`` (the mesh in its own frame and units) and
``<name>.truth.npz`` (:meth:`scapekit.synthetic.SyntheticScan.save_truth`: true posed vertices
and joints in the model frame, pose θ, rest body and joints, MakeHuman parameters, seed, yaw,
units, up; read it with :func:`scapekit.synthetic.load_truth`). ``manifest.json`` lists the
cases. Bodies use seeds 1000 and up, so none is in the model's database (seed 0). The true
shape coefficients β are not stored, since they depend on the model build:
``model.project(truth["body_rest"][None])`` gives them.

Prints a markdown table of the cases and the time taken.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

DEFAULT_OUT = Path(__file__).parent / "data" / "scans"
SCHEMA_VERSION = 1

# name, options of make_synthetic_scan (seed = 1000 + position; every yaw random).
CASES = (
    ("rest-clean", dict(pose="rest")),
    ("rest-noisy", dict(pose="rest", noise_mm=1.0)),
    ("tpose-clean", dict(pose="t-pose")),
    ("tpose-noisy-holes", dict(pose="t-pose", noise_mm=1.0, holes=4)),
    ("mild-1", dict(pose="mild", noise_mm=1.0, holes=3, crop_soles_mm=10.0)),
    ("mild-2", dict(pose="mild", noise_mm=1.0, holes=3, crop_soles_mm=10.0)),
    ("mild-3", dict(pose="mild", noise_mm=1.0, holes=5, crop_soles_mm=15.0)),
    ("mild-4", dict(pose="mild", noise_mm=1.0, holes=5, crop_soles_mm=15.0)),
    ("mild-mm", dict(pose="mild", noise_mm=1.0, units="mm")),
    ("mild-zup", dict(pose="mild", noise_mm=1.0, up="z")),
    ("mild-mm-zup", dict(pose="mild", noise_mm=1.0, holes=3, units="mm", up="z")),
    ("lowres-80k", dict(pose="mild", noise_mm=1.0, target_verts=80_000)),
    ("highres-250k", dict(pose="mild", noise_mm=1.0, holes=3, target_verts=250_000)),
)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder to write into")
    parser.add_argument("--verts", type=int, default=100_000, help="default vertex count")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="multiply every vertex count (e.g. 0.3 for a quick set)")
    parser.add_argument("--first-seed", type=int, default=1000)
    args = parser.parse_args(argv)

    from scapekit import __version__
    from scapekit._io import atomic_write_bytes
    from scapekit.assets import load_template
    from scapekit.synthetic import make_synthetic_scan

    start = time.perf_counter()
    template = load_template()
    args.out.mkdir(parents=True, exist_ok=True)
    entries = []
    for k, (name, options) in enumerate(CASES):
        options = dict(options)
        target = int(round(options.pop("target_verts", args.verts) * args.scale))
        target = max(target, template.n_verts)
        seed = args.first_seed + k
        tic = time.perf_counter()
        scan = make_synthetic_scan(seed, target_verts=target, template=template, **options)
        made = time.perf_counter() - tic
        scan.write(args.out / f"{name}.ply")
        scan.save_truth(args.out / f"{name}.truth.npz")
        entry = {
            "name": name, "file": f"{name}.ply", "truth": f"{name}.truth.npz", "seed": seed,
            "pose": options.get("pose", "rest"), "target_verts": target,
            "n_scan_verts": int(len(scan.vertices)), "n_scan_faces": int(len(scan.faces)),
            "noise_mm": options.get("noise_mm", 0.0), "holes": options.get("holes", 0),
            "crop_soles_mm": options.get("crop_soles_mm", 0.0), "units": scan.units,
            "up": scan.up, "yaw": scan.yaw, "yaw_deg": float(np.degrees(scan.yaw)),
            "height_m": float(np.ptp(scan.true_vertices_model_frame[:, 1])),
            "description": scan.description, "seconds": round(made, 2),
        }
        entries.append(entry)
        print(f"  {name}: {entry['n_scan_verts']} verts in {made:.1f} s", flush=True)

    manifest = {
        "schema_version": SCHEMA_VERSION, "generator": "bench/make_scans.py",
        "scapekit_version": __version__, "skeleton": "game_engine",
        "frames": ("truth arrays: metres, model frame (Y up, facing +Z, no yaw); scan files: "
                   "model frame turned by yaw about Y, then for up='z' (x, y, z) -> "
                   "(x, -z, y), then in 'units'"),
        "cases": entries,
    }
    atomic_write_bytes(args.out / "manifest.json",
                       (json.dumps(manifest, indent=2) + "\n").encode())
    total = time.perf_counter() - start
    print()
    print(table(entries))
    print(f"\n{len(entries)} cases written to {args.out} in {total:.1f} s")


def table(rows) -> str:
    """The cases as a markdown table."""
    head = "| name | verts | faces | pose | noise mm | holes | crop mm | units | up | yaw° | height m | s |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(
            f"| {r['name']} | {r['n_scan_verts']:,} | {r['n_scan_faces']:,} | {r['pose']} | "
            f"{r['noise_mm']:g} | {r['holes']} | {r['crop_soles_mm']:g} | {r['units']} | "
            f"{r['up'].upper()} | {r['yaw_deg']:.1f} | {r['height_m']:.3f} | {r['seconds']:.1f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()

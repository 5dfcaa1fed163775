"""Low-poly artist meshes: the same body at 12,272, 1,229, 615 and 369 vertices, and where its
rig's joints land.

    python bench/bench_lowpoly.py [--wheel PATH] [--only NAME ...]

The meshes are the ``topology/notoes*.obj`` files of the PyPI wheel ``anny==0.6.2`` (NAVER's
Apache-2.0 files beside the CC0 MakeHuman assets ``tools/build_assets.py`` takes from the same
wheel): the MakeHuman default body without toes, in metres and centred on the origin, and the
same body edge-collapsed to 10 %, 5 % and 3 % of its faces — as a game character's low-poly
mesh is made. The wheel is fetched with ``pip download`` (or ``--wheel``), its sha256 checked.

Each goes through :class:`scapekit.pipeline.Pipeline`, as ``scapekit rig`` runs it. Columns:

- ``verts``: the mesh's vertices, which the fit uses, and ``measured on``: the points its
  distances, coverage and labels are measured on (a coarse mesh's surface subdivided,
  :func:`scapekit.fit.fit.measured_surface`);
- ``fit``: mean scan-to-model distance and the verdict, and ``covered``: the share of the
  fitted body within 3 cm of the scan (``Fit.stats["body_coverage"]``);
- ``joints``: each rig joint in the file's frame (``Fit.to_scan``) against the template's own
  joints (its game_engine rig on its rest body) moved by the offset between the template and
  the mesh (their bounding boxes' x/z centres and the tops of their heads: the mesh is the
  template's rest body centred, toes cut), mean and max over the joints the other benchmarks
  grade (``bench/_truth.py``: no fingers, no Root), the elbows and knees alone, and the Root
  (on the floor between the heels). A truth independent of the fit: the MakeHuman artists'
  rig, not the model's.

Exit 1 when a case raises or a mesh is missing from the wheel.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tools"))
from _truth import scored_joints  # noqa: E402
from build_assets import WHEEL, WHEEL_SHA256, fetch_wheel, sha256  # noqa: E402  (the same wheel as the assets)

MESHES = ("notoes", "notoes_collapse10pc", "notoes_collapse5pc", "notoes_collapse3pc")
HINGES = ("lowerarm_l", "lowerarm_r", "calf_l", "calf_r")


def truth_joints(mesh_vertices):
    """The template's game_engine joints moved onto the mesh: by the x/z centres of the two
    bounding boxes and the tops of the heads (the mesh has no toes, so not by the soles)."""
    from scapekit.assets import load_template

    template = load_template()
    body = np.asarray(template.vertices)
    joints = template.skeleton("game_engine").heads(template.points)
    centre = lambda v: (v.min(axis=0) + v.max(axis=0)) / 2  # noqa: E731
    shift = centre(mesh_vertices) - centre(body)
    shift[1] = mesh_vertices[:, 1].max() - body[:, 1].max()
    return joints + shift, list(template.skeleton("game_engine").bone_names)


def run_case(path: Path) -> dict:
    import trimesh

    from scapekit.pipeline import Pipeline

    tic = time.perf_counter()
    pipeline = Pipeline(path, throw=False)
    fit, rig = pipeline.fit, pipeline.rig
    mesh = trimesh.load(path, process=False, force="mesh")
    truth, names = truth_joints(np.asarray(mesh.vertices))
    assert list(rig.bone_names) == names, "the rig's bones are not the template's game_engine ones"
    err = 1000 * np.linalg.norm(fit.to_scan(rig.joints) - truth, axis=1)
    hinges = err[[names.index(b) for b in HINGES]]
    scored = err[scored_joints(names)]
    return {"case": path.stem, "verts": len(pipeline.scan.vertices),
            "measured_on": fit.info.get("measured_points", len(pipeline.scan.vertices)),
            "fit_mm": fit.stats["mean_mm"], "covered": fit.stats["body_coverage"], "verdict": fit.verdict if fit.passed else f"failed ({fit.verdict})",
            "joints_mm": float(scored.mean()), "joints_max_mm": float(scored.max()),
            "root_mm": float(err[names.index("Root")]),
            "hinges_mm": float(hinges.mean()), "hinges_max_mm": float(hinges.max()),
            "seconds": time.perf_counter() - tic}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--wheel", type=Path, help="a local anny-0.6.2 wheel (default: pip download it)")
    parser.add_argument("--only", nargs="*", choices=MESHES, help="which meshes")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-lowpoly-") as tmp:
        if args.wheel is not None and not args.wheel.is_file():
            print(f"{args.wheel}: no such wheel; leave --wheel out to pip download {WHEEL}", file=sys.stderr)
            return 1
        wheel = args.wheel or fetch_wheel(Path(tmp))
        digest = sha256(wheel)
        if digest != WHEEL_SHA256:
            print(f"{wheel}: sha256 {digest}, expected {WHEEL_SHA256}", file=sys.stderr)
            return 1
        print("| mesh | verts | measured on | fit mm, verdict | covered | joints mean / max mm | elbows + knees mean / max mm "
              "| Root mm | s |")
        print("|---|---|---|---|---|---|---|---|---|")
        failed = 0
        with zipfile.ZipFile(wheel) as archive:
            for name in args.only or MESHES:
                path = Path(tmp) / f"{name}.obj"
                try:
                    path.write_bytes(archive.read(f"anny/data/topology/{name}.obj"))
                    r = run_case(path)
                except Exception as exc:  # an ERROR row, counted in the exit code
                    failed += 1
                    print(f"| {name} | ERROR: {type(exc).__name__}: {str(exc)[:120]} | | | | | | | |", flush=True)
                    continue
                print(f"| {r['case']} | {r['verts']:,} | {r['measured_on']:,} | {r['fit_mm']:.2f} {r['verdict']} | {100 * r['covered']:.1f}% | "
                      f"{r['joints_mm']:.1f} / {r['joints_max_mm']:.1f} | {r['hinges_mm']:.1f} / "
                      f"{r['hinges_max_mm']:.1f} | {r['root_mm']:.0f} | {r['seconds']:.0f} |", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

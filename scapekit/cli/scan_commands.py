"""The commands on a user's scan: ``fit``, ``rig``, ``reshape``, ``stimuli``.

Each checks its outputs and options first, then runs the stages it needs through one
:class:`~scapekit.pipeline.Pipeline` and writes all its outputs or none.
"""

from __future__ import annotations

import time
from pathlib import Path

from ..errors import ScapekitError
from ._common import add_scan_command, check_output_file, check_writable, progress, scan_pipeline, write_outputs


def cmd_fit(args) -> int:
    """Fit the morphable model to a scan (no landmarks) and write it as a skinned GLB."""
    from ..export import write_fit

    out = check_output_file(Path(args.output), ".glb")
    save = check_output_file(Path(args.save_fit), ".npz") if args.save_fit else None
    pipeline = scan_pipeline(args, verbose=args.verbose)
    fit = pipeline.checked_fit("nothing written")
    return write_outputs((out, lambda path: write_fit(path, fit, pipeline.model)), (save, fit.save))


def cmd_rig(args) -> int:
    """Fit, then rig the scan itself (eq. 6 joints, eq. 7 weights) and write a skinned GLB."""
    from ..export import write_avatar

    out = check_output_file(Path(args.output), ".glb")
    save = check_output_file(Path(args.save_rig), ".npz") if args.save_rig else None
    tic = time.perf_counter()
    pipeline = scan_pipeline(args, weights=args.weights)
    rig = pipeline.rig
    progress(f"done in {time.perf_counter() - tic:.1f} s")
    return write_outputs((out, lambda path: write_avatar(path, pipeline.parts, pipeline.scan.vertices, rig.joints)),
                         (save, rig.save))


def _reshaper(pipeline, args):
    """The pipeline's reshaper, or one on its stages for ``--attributes paper`` / ``--density``."""
    from ..reshape import DEFAULT_DENSITY, Reshaper

    if args.attributes == "iso" and args.density == DEFAULT_DENSITY:
        return pipeline.reshaper
    return Reshaper(pipeline.scan, pipeline.fit, pipeline.model, pipeline.regression, pipeline.rig,
                    throw=pipeline.throw, attributes=args.attributes, density=args.density)


def cmd_reshape(args) -> int:
    """Reshape the scan itself to measurements (changes or targets in cm, kg, kg/m², or a % change)
    and write an animated GLB; the table's achieved column is that GLB read back and measured."""
    from ..export import write_avatar
    from ..reshape.stimuli import parse_change, parse_target

    out = check_output_file(Path(args.output), ".glb")
    save = check_output_file(Path(args.save_reshape), ".npz") if args.save_reshape else None
    deltas = dict(parse_change(s, args.attributes) for s in args.set or [])
    targets = dict(parse_target(s, args.attributes) for s in args.target or [])
    if not deltas and not targets:
        raise ScapekitError("nothing to change: give --set NAME=VALUE (a change, e.g. bmi=+10%) or "
                            "--target NAME=VALUE (e.g. stature=180)")
    tic = time.perf_counter()
    pipeline = scan_pipeline(args)
    reshaper = _reshaper(pipeline, args)
    result = reshaper.reshape(deltas, targets, correlated=args.correlated)
    if "warning" in result.report:
        progress("warning: " + result.report["warning"])
    for note in result.report.get("notes", []):
        progress("note: " + note)
    progress(f"reshaped in {time.perf_counter() - tic:.1f} s")
    code = write_outputs((out, lambda path: write_avatar(path, pipeline.parts, result.vertices, result.joints)),
                         (save, result.save))
    if code == 0:
        print(result.table(reshaper.measure_file(out, result.betas, shift=pipeline.parts.shift)), flush=True)
        progress("achieved: the written GLB read back and measured by the definitions")
    return code


def cmd_stimuli(args) -> int:
    """Write a grid of reshaped variants (GLB, 1024² renders, optional clip each) and a manifest CSV."""
    from ..reshape.stimuli import MAX_VARIANTS, StimulusRendering, grid_variants, make_stimuli, parse_grid

    out = Path(args.output)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise ScapekitError(f"cannot write into {out}: folder {out.parent} does not exist; create it first")
    if out.exists() and not out.is_dir():
        raise ScapekitError(f"{out} is a file; give a folder for the stimuli")
    check_writable(out if out.is_dir() else parent, out)
    grids = [parse_grid(g, args.attributes) for g in args.grid or []]
    if not grids:
        raise ScapekitError("no variants: give at least one --grid NAME=START:STOP:STEP (e.g. bmi=-20%:+20%:10%)")
    n = len(grid_variants(grids))
    if n > MAX_VARIANTS and not args.yes:
        raise ScapekitError(f"the grid makes {n} variants (more than {MAX_VARIANTS}); pass --yes to write them all")
    rendering = StimulusRendering(
        views=tuple(v.strip() for v in args.views.split(",") if v.strip()), resolution=args.resolution,
        look=args.look, background=args.background, sheet=args.sheet, samples=args.samples, clip=args.clip,
        clip_resolution=args.clip_resolution, fps=args.fps, duration=args.duration,
        clip_format=args.clip_format).checked()          # refused before any work
    tic = time.perf_counter()
    pipeline = scan_pipeline(args)
    rows = make_stimuli(_reshaper(pipeline, args), pipeline.parts, grids, out, correlated=args.correlated,
                        scheduler=args.scheduler, workers=args.workers, allow_many=args.yes, seed=args.seed,
                        progress=progress, rendering=rendering)
    progress(f"wrote {len(rows)} variants and {out / 'manifest.csv'} in {time.perf_counter() - tic:.1f} s")
    return 0


def add_fit(sub) -> None:
    p = add_scan_command(sub, cmd_fit, output_help="fitted model, .glb",
                         force_help="write the result even if the fit fails its check", avatar=False)
    p.add_argument("--save-fit", help="also save the fit stage (.npz) for later stages")
    p.add_argument("-v", "--verbose", action="store_true", help="print every ICP round")


def add_rig(sub) -> None:
    from ..pipeline import WEIGHT_METHODS

    p = add_scan_command(sub, cmd_rig, output_help="rigged avatar, .glb",
                         force_help="rig even if the fit fails its check")
    p.add_argument("--save-rig", help="also save the rig stage (.npz)")
    p.add_argument("--weights", choices=WEIGHT_METHODS, default="harmonic",
                   help="skin weights: eq. 7 (default), the barycentric or the bone-heat baseline")


def add_reshape(sub) -> None:
    p = add_scan_command(sub, cmd_reshape, output_help="reshaped avatar, .glb",
                         force_help="reshape even if the fit fails its check")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a measurement in its unit or by a percentage, e.g. stature=+5, mass=+3, "
                        "bmi=+10%% (repeatable)")
    p.add_argument("--target", action="append", metavar="NAME=VALUE",
                   help="set a measurement, e.g. stature=180 (cm), bmi=22 (kg/m²), waist_girth=80 (repeatable)")
    p.add_argument("--correlated", action="store_true",
                   help="let measurements not named follow the database's correlations (default: held)")
    _measurement_options(p)
    p.add_argument("--save-reshape", help="also save the reshape stage (.npz)")


def _measurement_options(p) -> None:
    from ..reshape import DEFAULT_DENSITY

    p.add_argument("--attributes", choices=("iso", "paper"), default="iso",
                   help="iso: stature, mass, bmi, ISO 8559-1 girths, inseam, arm_length, shoulder_breadth "
                        "(default); paper: the paper's six (height, weight, chest, hip, leg_length, arm_length)")
    p.add_argument("--density", type=float, default=DEFAULT_DENSITY, metavar="KG_M3",
                   help=f"body density for mass and BMI (default {DEFAULT_DENSITY:g} kg/m³)")


def add_stimuli(sub) -> None:
    p = add_scan_command(sub, cmd_stimuli, output_help="output folder (created; resumed if present)",
                         force_help="make stimuli even if the fit fails its check")
    p.add_argument("--grid", action="append", metavar="NAME=START:STOP:STEP",
                   help="one measurement's values: changes (signed or %%), e.g. bmi=-20%%:+20%%:10%% or "
                        "stature=-10:10:5, or targets (unsigned), e.g. bmi=18.5,22,25,30 (repeatable)")
    p.add_argument("--correlated", action="store_true", help="as for reshape")
    _measurement_options(p)
    p.add_argument("--workers", type=int, help="local writer processes (default 2; 1 = in this process)")
    p.add_argument("--scheduler", help="Dask scheduler address; the variants are written on that cluster")
    p.add_argument("--yes", action="store_true", help="allow a grid of more than 100 variants")
    g = p.add_argument_group("pictures and clips (recorded in render.json)")
    g.add_argument("--views", default="front,left",
                   help="comma-separated views: front, back, left, right, three_quarter, three_quarter_right "
                        "(default front,left)")
    g.add_argument("--resolution", "--size", default="1024", metavar="N|WxH",
                   help="pixels per view image (default 1024; at most 8192)")
    g.add_argument("--look", default="scan",
                   help="scan: the scan's texture or vertex colours (default); neutral: a uniform clay")
    g.add_argument("--background", default="white", help="white (default), grey, black, transparent or #rrggbb")
    g.add_argument("--sheet", action="store_true", help="one PNG per variant with the views side by side")
    g.add_argument("--samples", type=int, default=3, help="supersampling per axis of the stills (default 3)")
    g.add_argument("--clip", help="also a clip per variant: turntable or walk")
    g.add_argument("--clip-resolution", default="512", metavar="N|WxH", help="clip frame size (default 512)")
    g.add_argument("--fps", type=float, default=24.0, help="clip frame rate (default 24)")
    g.add_argument("--duration", type=float, default=4.0, help="clip length in seconds (default 4; at most 60)")
    g.add_argument("--clip-format", default="mp4", help="mp4 (H.264, default) or gif")

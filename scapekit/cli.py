"""The ``scapekit`` command line.

Exit codes: 0 success, 2 bad input (one line saying what is wrong and what to do), 1 an
internal failure. ``--debug`` (before or after the command) shows the traceback of either.
Defects in a scan that are worked around are printed as ``scapekit: warning: ...`` lines on
stderr; no output file is left behind by a command that fails.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import traceback
import warnings
from pathlib import Path

from .errors import ScapekitError


def _progress(message: str) -> None:
    print(f"[scapekit] {message}", flush=True)


def _output_folder(path: Path) -> Path:
    if path.exists() and not path.is_dir():
        raise ScapekitError(f"{path} exists and is not a folder; choose another -o")
    if not path.parent.exists():
        raise ScapekitError(f"cannot create {path}: folder {path.parent} does not exist")
    path.mkdir(exist_ok=True)
    return path


def cmd_model(args) -> int:
    """Build (or load the cached) morphable model and write its pictures."""
    from .database import synthesize_bodies
    from .model import load_or_build_model

    if args.bodies < 2:
        raise ScapekitError(f"--bodies must be at least 2, got {args.bodies}")
    out = _output_folder(Path(args.output))
    tic = time.perf_counter()
    model = load_or_build_model(args.bodies, args.seed, explained=args.explained,
                                cache=not args.no_cache, progress=_progress)
    _progress(f"model ready in {time.perf_counter() - tic:.1f} s: {model.n_components} components "
              f"explain {100 * model.info['explained']:.2f}% of deformation-gradient variance "
              f"({model.info['n_bodies']} bodies)")
    path = Path(model.save(out / "model.npz"))
    _progress(f"wrote {path}")
    from .figures import write_model_pictures

    sample = synthesize_bodies(6, args.seed)  # the database's first bodies (same seed)
    for picture in write_model_pictures(model, sample, out):
        _progress(f"wrote {picture}")
    return 0


def _check_output_file(path: Path, suffix: str) -> Path:
    """Fail before any work if the output cannot be written."""
    import os

    if path.suffix.lower() != suffix:
        raise ScapekitError(f"{path}: the output must be a {suffix} file")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ScapekitError(f"cannot write {path}: folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK):
        raise ScapekitError(f"cannot write {path}: no write permission in {folder}")
    if path.is_dir():
        raise ScapekitError(f"{path} is a folder; give a file name")
    _check_writable(folder, path)
    return path


def _check_writable(folder: Path, path: Path) -> None:
    """Try a file in ``folder``: permission bits do not bind root, and some folders refuse
    files anyway (read-only mounts, /proc)."""
    import tempfile

    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".scapekit-probe-"):
            pass
    except OSError as exc:
        raise ScapekitError(f"cannot write {path}: {folder} takes no new files "
                            f"({exc.strerror or exc}); choose another -o") from None


def _load_scan(args):
    """Load ``args.scan`` with the scan options and print what the loader worked around."""
    from .scan import load_scan

    scan = load_scan(args.scan, units=args.units, up=args.up, max_faces=args.max_faces)
    for line in scan.warnings:
        print(f"scapekit: warning: {line}", file=sys.stderr, flush=True)
    return scan


def _write_outputs(*writes) -> int:
    """Run each ``(path, write)`` (paths may be None: not asked for); when one fails, remove
    those already written, so a command leaves all its outputs or none."""
    done = []
    try:
        for path, write in writes:
            if path:
                write(path)
                done.append(Path(path))
                _progress(f"wrote {path}")
    except BaseException as exc:
        for written in done:
            written.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise ScapekitError(f"cannot write {path}: {exc.strerror or exc}; nothing was "
                                "written") from exc
        raise
    return 0


def _save_stage(stage, path) -> int:
    """Save a stage value if the user asked for it (``--save-fit`` / ``--save-rig``)."""
    return _write_outputs((path, stage.save))


def cmd_fit(args) -> int:
    """Fit the morphable model to a scan (no landmarks) and write it as a skinned GLB."""
    from .export import write_fit
    from .fit import fit_scan

    out = _check_output_file(Path(args.output), ".glb")
    save = _check_output_file(Path(args.save_fit), ".npz") if args.save_fit else None
    tic = time.perf_counter()
    scan = _load_scan(args)
    _progress(f"loaded {args.scan}: {scan.n_scan_verts} vertices, {scan.n_scan_faces} faces, "
              f"units {scan.units} ({scan.detected['units']}), up {scan.up} ({scan.detected['up']}), "
              f"height {scan.height:.3f} m")
    from .fit import FitOptions
    from .model import load_or_build_model

    model = load_or_build_model()
    fit = fit_scan(scan, model, options=FitOptions(seed=args.seed),
                   progress=_progress if args.verbose else None)
    _progress(f"fitted in {time.perf_counter() - tic:.1f} s ({fit.info['rounds']} rounds, "
              f"facing {fit.info['yaw_deg']:.0f}°, arms {fit.info['arms']})")
    print(fit.summary(), flush=True)
    if not args.force:
        fit.raise_if_failed("nothing written")
    return _write_outputs((out, lambda path: write_fit(path, fit, model)), (save, fit.save))


def rig_to_glb(scan, rig, path):
    """Write the rigged scan as a GLB: its own vertices, faces, UVs, texture and colours, and
    the CC0 walk cycle retargeted to its skeleton."""
    from .export._avatar import AvatarParts, write_avatar

    return write_avatar(path, AvatarParts.from_rig(scan, rig), scan.vertices, rig.joints)


def cmd_rig(args) -> int:
    """Fit, then rig the scan itself (eq. 6 joints, eq. 7 weights) and write a skinned GLB."""
    from .fit import FitOptions, fit_scan
    from .model import load_or_build_model
    from .rig import rig_scan

    out = _check_output_file(Path(args.output), ".glb")
    save = _check_output_file(Path(args.save_rig), ".npz") if args.save_rig else None
    tic = time.perf_counter()
    scan = _load_scan(args)
    if scan.is_point_cloud:
        raise ScapekitError(f"{args.scan}: a point cloud has no surface to skin; mesh it first")
    _progress(f"loaded {args.scan}: {scan.n_scan_verts} vertices, {scan.n_scan_faces} faces, "
              f"units {scan.units}, up {scan.up}")
    model = load_or_build_model()
    fit = fit_scan(scan, model, options=FitOptions(seed=args.seed))
    print(fit.summary(), flush=True)
    rig = rig_scan(scan, fit, model, method=args.weights, throw=not args.force)
    _progress(f"rigged: {len(rig.bone_names)} joints by eq. 6, {rig.method} weights "
              f"({rig.report.get('weights_s', 0):.1f} s)")
    _progress(f"done in {time.perf_counter() - tic:.1f} s")
    return _write_outputs((out, lambda path: rig_to_glb(scan, rig, path)), (save, rig.save))


def _rigged_reshaper(args, scan):
    """Fit, rig and set up reshaping for a loaded scan (the common head of reshape and stimuli)."""
    from .fit import FitOptions, fit_scan
    from .model import load_or_build_model
    from .reshape import Reshaper, load_or_build_regression
    from .rig import rig_scan

    if scan.is_point_cloud:
        raise ScapekitError(f"{args.scan}: a point cloud has no surface to reshape; mesh it first")
    model = load_or_build_model()
    fit = fit_scan(scan, model, options=FitOptions(seed=args.seed))
    print(fit.summary(), flush=True)
    rig = rig_scan(scan, fit, model, throw=not args.force)
    regression = load_or_build_regression(model, progress=_progress)
    return Reshaper(scan, fit, model, regression, rig, throw=not args.force), rig


def _attribute_table(result) -> str:
    lines = [f"{'attribute':<12} {'before':>8} {'asked':>8} {'achieved':>9}   (cm)"]
    for k in result.requested:
        lines.append(f"{k:<12} {result.before[k]:8.2f} {result.requested[k]:8.2f} {result.achieved[k]:9.2f}")
    return "\n".join(lines)


def cmd_reshape(args) -> int:
    """Reshape the scan itself by attribute changes or targets (cm) and write an animated GLB."""
    from .export._avatar import AvatarParts, write_avatar
    from .reshape.stimuli import parse_change

    out = _check_output_file(Path(args.output), ".glb")
    save = _check_output_file(Path(args.save_reshape), ".npz") if args.save_reshape else None
    deltas = dict(parse_change(s) for s in args.set or [])
    targets = dict(parse_change(s) for s in args.target or [])
    if not deltas and not targets:
        raise ScapekitError("nothing to change: give --set NAME=CM (a change) or --target NAME=CM")
    tic = time.perf_counter()
    scan = _load_scan(args)
    reshaper, rig = _rigged_reshaper(args, scan)
    result = reshaper.reshape(deltas, targets, correlated=args.correlated)
    print(_attribute_table(result), flush=True)
    if "warning" in result.report:
        _progress("warning: " + result.report["warning"])
    parts = AvatarParts.from_rig(scan, rig)
    _progress(f"reshaped in {time.perf_counter() - tic:.1f} s")
    return _write_outputs((out, lambda path: write_avatar(path, parts, result.vertices, result.joints)),
                          (save, result.save))


def cmd_stimuli(args) -> int:
    """Write a grid of reshaped variants (GLB + front/side PNG each) and a manifest CSV."""
    from .export._avatar import AvatarParts
    from .reshape.stimuli import make_stimuli, parse_grid

    out = Path(args.output)
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise ScapekitError(f"cannot write into {out}: folder {out.parent} does not exist; create it first")
    if out.exists() and not out.is_dir():
        raise ScapekitError(f"{out} is a file; give a folder for the stimuli")
    _check_writable(out if out.is_dir() else (out.parent if str(out.parent) else Path(".")), out)
    grids = [parse_grid(g) for g in args.grid or []]
    if not grids:
        raise ScapekitError("no variants: give at least one --grid NAME=START:STOP:STEP")
    from .reshape.stimuli import MAX_VARIANTS, grid_variants

    n = len(grid_variants(grids))
    if n > MAX_VARIANTS and not args.yes:
        raise ScapekitError(f"the grid makes {n} variants (more than {MAX_VARIANTS}); pass --yes to write them all")
    tic = time.perf_counter()
    scan = _load_scan(args)
    reshaper, rig = _rigged_reshaper(args, scan)
    rows = make_stimuli(reshaper, AvatarParts.from_rig(scan, rig), grids, out, correlated=args.correlated,
                        scheduler=args.scheduler, workers=args.workers, allow_many=args.yes, seed=args.seed,
                        progress=_progress)
    _progress(f"wrote {len(rows)} variants and {out / 'manifest.csv'} in {time.perf_counter() - tic:.1f} s")
    return 0


def cmd_demo(args) -> int:
    """The whole pipeline on the bundled scan: fit, rig, three reshaped variants, a web page."""
    from .demo import run_demo

    if args.bodies < 2:
        raise ScapekitError(f"--bodies must be at least 2, got {args.bodies}")
    out = _output_folder(Path(args.output))
    files = run_demo(out, n_bodies=args.bodies, progress=_progress)
    _progress(f"wrote {len(files)} files into {out}/:")
    for f in files:
        print(f"  {f}", flush=True)
    return 0


def cmd_figures(args) -> int:
    """Regenerate the paper's Figures 3-9 as PNGs, with the measured numbers beside them."""
    from .figures import PAPER_FIGURES, write_paper_figures

    if args.bodies < 2:
        raise ScapekitError(f"--bodies must be at least 2, got {args.bodies}")
    if args.scan_verts < 13_380:
        raise ScapekitError(f"--scan-verts must be at least the template's 13,380, got {args.scan_verts}")
    out = _output_folder(Path(args.output))
    tic = time.perf_counter()
    write_paper_figures(out, n_bodies=args.bodies, scan_verts=args.scan_verts, progress=_progress)
    _progress(f"done in {time.perf_counter() - tic:.1f} s:")
    for name in [f for f, _, _ in PAPER_FIGURES] + ["figures.json", "README.md"]:
        print(f"  {out / name}", flush=True)
    return 0


def _scan_options(p, force_help):
    """Options every command that reads a scan takes."""
    p.add_argument("--units", choices=["m", "dm", "cm", "mm", "in", "km"], help="override unit detection")
    p.add_argument("--up", choices=["y", "-y", "z", "-z", "x", "-x"], help="override up-axis detection")
    p.add_argument("--seed", type=int, default=0, help="seed of the random pair sampling")
    p.add_argument("--force", action="store_true", help=force_help)
    p.add_argument("--max-faces", type=int, default=3_000_000, metavar="N",
                   help="refuse scans with more triangles than this (default 3,000,000)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scapekit", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, func, default_out in (("model", cmd_model, "scapekit-model"),
                                    ("demo", cmd_demo, "demo-output")):
        p = sub.add_parser(name, help=func.__doc__.splitlines()[0])
        p.add_argument("-o", "--output", default=default_out, help="output folder")
        p.add_argument("--bodies", type=int, default=1000, help="database size (default 1000)")
        p.add_argument("--seed", type=int, default=0, help="database seed (default 0)")
        p.add_argument("--explained", type=float, default=0.998,
                       help="fraction of variance the PCA keeps (default 0.998)")
        p.add_argument("--no-cache", action="store_true", help="rebuild even if cached")
        p.set_defaults(func=func)
    p = sub.add_parser("fit", help=cmd_fit.__doc__.splitlines()[0])
    p.add_argument("scan", help="scan file (.obj .ply .stl .off .glb .gltf)")
    p.add_argument("-o", "--output", required=True, help="fitted model, .glb")
    p.add_argument("--save-fit", help="also save the fit stage (.npz) for later stages")
    _scan_options(p, force_help="write the result even if the fit fails its check")
    p.add_argument("-v", "--verbose", action="store_true", help="print every ICP round")
    p.set_defaults(func=cmd_fit)
    p = sub.add_parser("rig", help=cmd_rig.__doc__.splitlines()[0])
    p.add_argument("scan", help="scan file (.obj .ply .stl .off .glb .gltf)")
    p.add_argument("-o", "--output", required=True, help="rigged avatar, .glb")
    p.add_argument("--save-rig", help="also save the rig stage (.npz)")
    p.add_argument("--weights", choices=["harmonic", "barycentric", "boneheat"], default="harmonic",
                   help="skin weights: eq. 7 (default), the barycentric or the bone-heat baseline")
    _scan_options(p, force_help="rig even if the fit fails its check")
    p.set_defaults(func=cmd_rig)
    p = sub.add_parser("reshape", help=cmd_reshape.__doc__.splitlines()[0])
    p.add_argument("scan", help="scan file (.obj .ply .stl .off .glb .gltf)")
    p.add_argument("-o", "--output", required=True, help="reshaped avatar, .glb")
    p.add_argument("--set", action="append", metavar="NAME=CM",
                   help="change an attribute by CM centimetres, e.g. height=+10 (repeatable)")
    p.add_argument("--target", action="append", metavar="NAME=CM",
                   help="set an attribute to CM centimetres, e.g. height=180 (repeatable)")
    p.add_argument("--correlated", action="store_true",
                   help="let attributes not named follow the database's correlations (default: held)")
    p.add_argument("--save-reshape", help="also save the reshape stage (.npz)")
    _scan_options(p, force_help="reshape even if the fit fails its check")
    p.set_defaults(func=cmd_reshape)
    p = sub.add_parser("stimuli", help=cmd_stimuli.__doc__.splitlines()[0])
    p.add_argument("scan", help="scan file (.obj .ply .stl .off .glb .gltf)")
    p.add_argument("-o", "--output", required=True, help="output folder (created; resumed if present)")
    p.add_argument("--grid", action="append", metavar="NAME=START:STOP:STEP",
                   help="centimetre changes of one attribute, e.g. height=-10:10:5 or hip=-2,0,2 (repeatable)")
    p.add_argument("--correlated", action="store_true", help="as for reshape")
    p.add_argument("--workers", type=int, help="local writer processes (default 2; 1 = in this process)")
    p.add_argument("--scheduler", help="Dask scheduler address; the variants are written on that cluster")
    p.add_argument("--yes", action="store_true", help="allow a grid of more than 100 variants")
    _scan_options(p, force_help="make stimuli even if the fit fails its check")
    p.set_defaults(func=cmd_stimuli)
    p = sub.add_parser("figures", help=cmd_figures.__doc__.splitlines()[0])
    p.add_argument("-o", "--output", default="paper-figures", help="output folder (default paper-figures)")
    p.add_argument("--bodies", type=int, default=1000, help="database size of the model (default 1000)")
    p.add_argument("--scan-verts", type=int, default=60_000, metavar="N",
                   help="vertices of the synthetic scan the figures use (default 60,000)")
    p.set_defaults(func=cmd_figures)
    for p in sub.choices.values():  # `scapekit fit SCAN --debug` works as well
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"scapekit: warning: {' '.join(str(message).split())}", file=sys.stderr, flush=True)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        if not args.debug:
            warnings.showwarning = _one_line_warning
        try:
            return args.func(args)
        except ScapekitError as exc:
            if args.debug:
                traceback.print_exc()
            print(f"scapekit: error: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
        except MemoryError:
            if args.debug:
                traceback.print_exc()
            print("scapekit: error: out of memory; decimate the scan or lower --max-faces",
                  file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("scapekit: interrupted", file=sys.stderr)
            return 130
        except Exception as exc:  # an internal failure, not the user's
            if args.debug:
                traceback.print_exc()
            print(f"scapekit: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
                  "(rerun with --debug for the traceback)", file=sys.stderr)
            return 1


#: Commands that run in this one process and have written and closed every output when
#: ``main`` returns (``stimuli`` may leave worker processes or a Dask client to shut down).
_FAST_EXIT = {"model", "demo", "fit", "rig", "reshape", "figures"}


def run() -> None:
    """The ``scapekit`` command: :func:`main`, then exit.

    After a single-process command the interpreter's own teardown (freeing the model, JAX's
    runtime) takes ~0.45 s of a ~6 s ``scapekit fit``; every file is written atomically and
    closed by then, so the streams are flushed and the process ends at once.
    """
    code = main()
    command = next((a for a in sys.argv[1:] if not a.startswith("-")), None)
    if command not in _FAST_EXIT:
        sys.exit(code)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    run()

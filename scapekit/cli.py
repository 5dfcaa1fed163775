"""The ``scapekit`` command line.

Exit codes: 0 success, 2 bad input (one line saying what is wrong and what to do), 1 an
internal failure (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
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
    return path


def _save_stage(stage, path) -> int:
    """Save a stage value if the user asked for it (``--save-fit`` / ``--save-rig``)."""
    if path:
        stage.save(path)
        _progress(f"wrote {path}")
    return 0


def fit_to_glb(fit, model, path):
    """Write the fitted model M' as a skinned GLB: metres, Y up, in the scan's own placement."""
    import jax.numpy as jnp
    import numpy as np

    from .export import write_glb
    from .model import axis_angle_to_matrix, forward_kinematics

    rest_joints = model.joints(fit.betas)
    R, _, _ = forward_kinematics(axis_angle_to_matrix(jnp.asarray(fit.pose)),
                                 jnp.asarray(model.rest_frames), jnp.asarray(rest_joints), model.parents)
    bone_world = fit.rotation @ np.asarray(R, dtype=np.float64) @ model.rest_frames
    shift = np.asarray(fit.scan_frame["translation"])  # undo only the loader's translation
    return write_glb(path, fit.vertices - shift, model.faces, bone_names=list(model.bone_names),
                     parents=model.parents, joint_positions=fit.joints - shift,
                     bone_rotations=bone_world, weights=model.weights, name="scapekit fit")


def cmd_fit(args) -> int:
    """Fit the morphable model to a scan (no landmarks) and write it as a skinned GLB."""
    from .fit import fit_scan
    from .scan import load_scan

    out = _check_output_file(Path(args.output), ".glb")
    save = _check_output_file(Path(args.save_fit), ".npz") if args.save_fit else None
    tic = time.perf_counter()
    scan = load_scan(args.scan, units=args.units, up=args.up)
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
    if not fit.passed and not args.force:
        raise ScapekitError("the fit failed its quality check (" + "; ".join(fit.quality["reasons"])
                            + "); nothing written — pass --force to write it anyway")
    fit_to_glb(fit, model, out)
    _progress(f"wrote {out}")
    return _save_stage(fit, save)


def rig_to_glb(scan, rig, path):
    """Write the rigged scan as a GLB: its own vertices, faces, UVs, texture and colours."""
    import numpy as np

    from .export import write_glb

    shift = np.asarray(scan.frame.translation)  # metres, Y up, the scan's own placement
    return write_glb(path, scan.vertices - shift, scan.faces, bone_names=list(rig.bone_names),
                     parents=rig.parents, joint_positions=rig.joints - shift,
                     bone_rotations=rig.bone_rotations, weights=rig.weights, uvs=scan.uvs,
                     texture=scan.texture, vertex_colors=scan.vertex_colors, name="scapekit avatar")


def cmd_rig(args) -> int:
    """Fit, then rig the scan itself (eq. 6 joints, eq. 7 weights) and write a skinned GLB."""
    from .fit import FitOptions, fit_scan
    from .model import load_or_build_model
    from .rig import rig_scan
    from .scan import load_scan

    out = _check_output_file(Path(args.output), ".glb")
    save = _check_output_file(Path(args.save_rig), ".npz") if args.save_rig else None
    tic = time.perf_counter()
    scan = load_scan(args.scan, units=args.units, up=args.up)
    if scan.is_point_cloud:
        raise ScapekitError(f"{args.scan}: a point cloud has no surface to skin; mesh it first")
    _progress(f"loaded {args.scan}: {scan.n_scan_verts} vertices, {scan.n_scan_faces} faces, "
              f"units {scan.units}, up {scan.up}")
    model = load_or_build_model()
    fit = fit_scan(scan, model, options=FitOptions(seed=args.seed))
    print(fit.summary(), flush=True)
    rig = rig_scan(scan, fit, model, method=args.weights, force=args.force)
    _progress(f"rigged: {len(rig.bone_names)} joints by eq. 6, {rig.method} weights "
              f"({rig.report.get('weights_s', 0):.1f} s)")
    rig_to_glb(scan, rig, out)
    _progress(f"wrote {out} in {time.perf_counter() - tic:.1f} s")
    return _save_stage(rig, save)


def cmd_demo(args) -> int:
    """The main job on the bundled data. Today: the model stage (fitting, rigging and
    reshaping join it as they land)."""
    return cmd_model(args)


def _scan_options(p, force_help):
    """Options every command that reads a scan takes."""
    p.add_argument("--units", choices=["m", "dm", "cm", "mm", "in"], help="override unit detection")
    p.add_argument("--up", choices=["y", "-y", "z", "-z", "x", "-x"], help="override up-axis detection")
    p.add_argument("--seed", type=int, default=0, help="seed of the random pair sampling")
    p.add_argument("--force", action="store_true", help=force_help)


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
    p.add_argument("--weights", choices=["harmonic", "barycentric"], default="harmonic")
    _scan_options(p, force_help="rig even if the fit fails its check")
    p.set_defaults(func=cmd_rig)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ScapekitError as exc:
        print(f"scapekit: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("scapekit: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal failure, not the user's
        if args.debug:
            traceback.print_exc()
        print(f"scapekit: internal error: {type(exc).__name__}: {exc} (rerun with --debug "
              "for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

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


def cmd_demo(args) -> int:
    """The main job on the bundled data. Today: the model stage (fitting, rigging and
    reshaping join it as they land)."""
    return cmd_model(args)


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

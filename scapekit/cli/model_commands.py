"""The commands that need no scan of the user's: ``model``, ``demo``, ``figures``."""

from __future__ import annotations

import time
from pathlib import Path

from ..errors import ScapekitError
from ._common import command_help, output_folder, progress


def _check_bodies(n: int) -> None:
    if n < 2:
        raise ScapekitError(f"--bodies must be at least 2, got {n}")


def cmd_model(args) -> int:
    """Build (or load the cached) morphable model and write its pictures."""
    from ..database import synthesize_bodies
    from ..model import load_or_build_model

    _check_bodies(args.bodies)
    out = output_folder(Path(args.output))
    tic = time.perf_counter()
    model = load_or_build_model(args.bodies, args.seed, explained=args.explained,
                                cache=not args.no_cache, progress=progress)
    progress(f"model ready in {time.perf_counter() - tic:.1f} s: {model.n_components} components "
             f"explain {100 * model.info['explained']:.2f}% of deformation-gradient variance "
             f"({model.info['n_bodies']} bodies)")
    path = Path(model.save(out / "model.npz"))
    progress(f"wrote {path}")
    from ..paper import write_model_pictures

    sample = synthesize_bodies(6, args.seed)  # the database's first bodies (same seed)
    for picture in write_model_pictures(model, sample, out):
        progress(f"wrote {picture}")
    return 0


def cmd_demo(args) -> int:
    """The whole pipeline on the bundled scan: fit, rig, three reshaped variants, a web page."""
    from ..demo import run_demo

    _check_bodies(args.bodies)
    out = output_folder(Path(args.output))
    files = run_demo(out, n_bodies=args.bodies, skeleton=args.skeleton, progress=progress)
    progress(f"wrote {len(files)} files into {out}/:")
    for f in files:
        print(f"  {f}", flush=True)
    return 0


def cmd_figures(args) -> int:
    """Regenerate the paper's Figures 3-9 as PNGs, with the measured numbers beside them."""
    from ..paper import PAPER_FIGURES, write_paper_figures

    _check_bodies(args.bodies)
    if args.scan_verts < 13_380:
        raise ScapekitError(f"--scan-verts must be at least the template's 13,380, got {args.scan_verts}")
    out = output_folder(Path(args.output))
    tic = time.perf_counter()
    write_paper_figures(out, n_bodies=args.bodies, scan_verts=args.scan_verts, progress=progress)
    progress(f"done in {time.perf_counter() - tic:.1f} s:")
    for name in [f for f, _, _ in PAPER_FIGURES] + ["figures.json", "README.md"]:
        print(f"  {out / name}", flush=True)
    return 0


def _add_model_command(sub, func, default_out: str):
    p = sub.add_parser(func.__name__.removeprefix("cmd_"), help=command_help(func))
    p.add_argument("-o", "--output", default=default_out, help="output folder")
    p.add_argument("--bodies", type=int, default=1000, help="database size (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="database seed (default 0)")
    p.add_argument("--explained", type=float, default=0.998,
                   help="fraction of variance the PCA keeps (default 0.998)")
    p.add_argument("--no-cache", action="store_true", help="rebuild even if cached")
    p.set_defaults(func=func)
    return p


def add_model(sub) -> None:
    _add_model_command(sub, cmd_model, "scapekit-model")


def add_demo(sub) -> None:
    from ..pipeline import SKELETONS

    p = _add_model_command(sub, cmd_demo, "demo-output")
    p.add_argument("--skeleton", choices=SKELETONS, default="game_engine",
                   help="skeleton of the model and the avatars: game_engine (default) or mixamo")


def add_figures(sub) -> None:
    p = sub.add_parser("figures", help=command_help(cmd_figures))
    p.add_argument("-o", "--output", default="paper-figures", help="output folder (default paper-figures)")
    p.add_argument("--bodies", type=int, default=1000, help="database size of the model (default 1000)")
    p.add_argument("--scan-verts", type=int, default=60_000, metavar="N",
                   help="vertices of the synthetic scan the figures use (default 60,000)")
    p.set_defaults(func=cmd_figures)

"""What every command shares: progress lines, output checks made before any work, writing
all outputs or none, and the scan commands' options and pipeline."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from .._progress import Progress
from ..errors import ScapekitError
from ..pipeline import SKELETONS

SCAN_FORMATS = "scan file (.obj .ply .stl .off .glb .gltf .dae)"


def _line(message: str) -> None:
    print(f"[scapekit] {message}", flush=True)


#: The command line's one progress sink: ``progress(message)`` prints ``[scapekit] message`` on
#: stdout; passed to the library (``progress=progress``), its long loops (model build, fit,
#: stimuli batch) draw a tqdm bar on stderr when stderr is a terminal, lines otherwise
#: (:mod:`scapekit._progress`).
progress = Progress(write=_line, bars="auto")


def output_folder(path: Path) -> Path:
    """``path`` as an output folder, created if its parent exists."""
    if path.exists() and not path.is_dir():
        raise ScapekitError(f"{path} exists and is not a folder; choose another -o")
    if not path.parent.exists():
        raise ScapekitError(f"cannot create {path}: folder {path.parent} does not exist")
    path.mkdir(exist_ok=True)
    return path


def check_output_file(path: Path, suffix: str) -> Path:
    """Fail before any work if the output cannot be written."""
    if path.suffix.lower() != suffix:
        raise ScapekitError(f"{path}: the output must be a {suffix} file")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ScapekitError(f"cannot write {path}: folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK):
        raise ScapekitError(f"cannot write {path}: no write permission in {folder}")
    if path.is_dir():
        raise ScapekitError(f"{path} is a folder; give a file name")
    check_writable(folder, path)
    return path


def check_writable(folder: Path, path: Path) -> None:
    """Try a file in ``folder``: permission bits do not bind root, and some folders refuse
    files anyway (read-only mounts, /proc)."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".scapekit-probe-"):
            pass
    except OSError as exc:
        raise ScapekitError(f"cannot write {path}: {folder} takes no new files "
                            f"({exc.strerror or exc}); choose another -o") from None


def write_outputs(*writes) -> int:
    """Run each ``(path, write)`` (paths may be None: not asked for); when one fails, remove
    those already written, so a command leaves all its outputs or none."""
    done = []
    try:
        for path, write in writes:
            if path:
                write(path)
                done.append(Path(path))
                progress(f"wrote {path}")
    except BaseException as exc:
        for written in done:
            written.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise ScapekitError(f"cannot write {path}: {exc.strerror or exc}; nothing was "
                                "written") from exc
        raise
    return 0


def command_help(func) -> str:
    """A command's one-line help: its docstring's first line, ``%`` escaped for argparse (which
    %-formats help strings: an unescaped ``%`` broke ``scapekit --help``)."""
    return func.__doc__.splitlines()[0].replace("%", "%%")


def add_scan_command(sub, func, *, output_help: str, force_help: str, avatar: bool = True):
    """The parser of a command that reads a scan: the scan, ``-o``, and the scan options
    (``avatar``: the command writes the scan itself, so ``--keep-support`` applies)."""
    p = sub.add_parser(func.__name__.removeprefix("cmd_"), help=command_help(func))
    p.add_argument("scan", help=SCAN_FORMATS)
    p.add_argument("-o", "--output", required=True, help=output_help)
    p.add_argument("--units", choices=["m", "dm", "cm", "mm", "in", "km"], help="override unit detection")
    p.add_argument("--up", choices=["y", "-y", "z", "-z", "x", "-x"], help="override up-axis detection")
    p.add_argument("--height", type=float, metavar="CM", dest="height_cm",
                   help="the person's known height in cm: sets the scale (instead of --units)")
    p.add_argument("--skeleton", choices=SKELETONS, default="game_engine",
                   help="skeleton of the model and the avatar: game_engine (default) or mixamo "
                        "(mixamorig:Hips ... as Mixamo names them)")
    if avatar:
        p.add_argument("--keep-support", action="store_true",
                       help="keep the floor or plinth the scan stood on in the avatar, unskinned "
                            "(it is removed by default)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random pair sampling")
    p.add_argument("--force", action="store_true", help=force_help)
    p.add_argument("--max-faces", type=int, default=3_000_000, metavar="N",
                   help="refuse scans with more triangles than this (default 3,000,000)")
    p.set_defaults(func=func)
    return p


def scan_pipeline(args, **settings):
    """The :class:`~scapekit.pipeline.Pipeline` of a scan command, its scan loaded (and what
    the loader worked around printed as warnings); ``--force`` is ``throw=False``."""
    from ..fit import FitOptions
    from ..pipeline import Pipeline

    pipeline = Pipeline(args.scan, units=args.units, up=args.up, max_faces=args.max_faces,
                        height_cm=args.height_cm, skeleton=args.skeleton,
                        keep_support=getattr(args, "keep_support", False),
                        fit_options=FitOptions(seed=args.seed), throw=not args.force, progress=progress,
                        **settings)
    for line in pipeline.scan.warnings:
        print(f"scapekit: warning: {line}", file=sys.stderr, flush=True)
    return pipeline

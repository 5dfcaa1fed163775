"""``scapekit lab [FOLDER]``: the course, copied into a folder the student owns, opened in JupyterLab.

The course is the six text notebooks (jupytext py:percent) of ``notebooks/`` in a source
checkout, or of ``<prefix>/share/scapekit/notebooks`` where scapekit was installed from a
wheel. The student's copy leaves out the solution cells (cells tagged ``solution``, kept
in the course files for the instructor and run by the tests); ``solutions=True`` writes the
full notebooks, solutions included, into ``FOLDER/solutions/`` as well — the hand-out.

Copying never overwrites a student's work. A manifest (``FOLDER/.scapekit-course.json``)
records what was written; on a later run a file is

- ``copied`` when it is missing,
- ``unchanged`` when it already equals the course's,
- ``updated`` when the course changed and the student's file is still exactly what was
  written last time (nothing of theirs is lost),
- ``kept`` when the student edited it (or it was not written by scapekit): left alone.

JupyterLab then starts in ``FOLDER``. A double-click opens a course notebook as a
notebook: the ``scapekit-course`` JupyterLab extension, installed with scapekit into
``<prefix>/share/jupyter/labextensions/``, gives the course's file names (``01_model_building.py``
… ``06_animation_export.py``) jupytext's notebook as their default viewer, and leaves every
other ``.py`` to the editor.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from .errors import BadInputError

__all__ = ["SOLUTION_TAG", "course_source", "course_notebooks", "student_version",
           "copy_course", "lab_extension_installed", "start_lab", "run_lab", "add_command"]

#: Cells with this tag are an exercise's solution: left out of the student's copy.
SOLUTION_TAG = "solution"
MANIFEST = ".scapekit-course.json"
DEFAULT_FOLDER = "scapekit-course"
EXTENSION = "scapekit-course"


def course_source() -> Path:
    """The folder holding the course notebooks: the checkout's ``notebooks/`` (a source or
    editable install), else ``<sys.prefix>/share/scapekit/notebooks`` (a wheel install)."""
    candidates = [Path(__file__).resolve().parents[1] / "notebooks",
                  Path(sys.prefix) / "share" / "scapekit" / "notebooks"]
    for folder in candidates:
        if any(folder.glob("0*.py")):
            return folder
    raise BadInputError("the course notebooks are not installed (looked in "
                        + ", ".join(map(str, candidates)) + "); reinstall scapekit")


def course_notebooks(source: Path | None = None) -> list[Path]:
    """The course's notebooks, in order (``01_model_building.py`` … ``06_animation_export.py``)."""
    return sorted((source or course_source()).glob("0[0-9]_*.py"))


def _jupytext():
    try:
        import jupytext
    except ImportError:
        raise BadInputError("jupytext is not installed; pip install 'scapekit[notebooks]'") from None
    return jupytext


def student_version(text: str) -> str:
    """A course notebook's text (py:percent) without its solution cells.

    Parameters
    ----------
    text : str
        The notebook as jupytext py:percent text.

    Returns
    -------
    str
        The same notebook, py:percent, less every cell tagged :data:`SOLUTION_TAG`.
    """
    jupytext = _jupytext()
    nb = jupytext.reads(text, fmt="py:percent")
    keep = [c for c in nb.cells if SOLUTION_TAG not in c.metadata.get("tags", [])]
    if len(keep) == len(nb.cells):
        return text
    nb.cells = keep
    return jupytext.writes(nb, fmt="py:percent")


@dataclass(frozen=True)
class Copied:
    """What :func:`copy_course` did with one file: ``action`` is ``copied``, ``unchanged``,
    ``updated`` or ``kept``."""

    path: Path
    action: str


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def copy_course(folder: str | os.PathLike, *, solutions: bool = False,
                source: Path | None = None) -> list[Copied]:
    """Copy the course into ``folder`` (created if missing), never overwriting the student's edits.

    Parameters
    ----------
    folder : path
        The student's working folder.
    solutions : bool
        Also write the full notebooks, solutions included, into ``folder/solutions/``.
    source : path, optional
        The course folder (default :func:`course_source`).

    Returns
    -------
    list of Copied
        One entry per course file, in order.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise BadInputError(f"{folder} is a file; give a folder for the course")
    if not folder.parent.is_dir():
        raise BadInputError(f"cannot make {folder}: folder {folder.parent} does not exist")
    notebooks = course_notebooks(source)
    if not notebooks:
        raise BadInputError(f"no course notebooks (0N_*.py) in {source or course_source()}")
    folder.mkdir(exist_ok=True)
    manifest_path = folder / MANIFEST
    try:
        written = json.loads(manifest_path.read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        written = {}
    wanted = [(nb.name, student_version(nb.read_text(encoding="utf-8")).encode()) for nb in notebooks]
    if solutions:
        wanted += [(f"solutions/{nb.name}", nb.read_bytes()) for nb in notebooks]
    report = []
    for name, data in wanted:
        target = folder / name
        new = _sha(data)
        if not target.exists():
            action = "copied"
        else:
            have = _sha(target.read_bytes())
            if have == new:
                action = "unchanged"
            elif written.get(name) == have:
                action = "updated"
            else:
                report.append(Copied(target, "kept"))
                continue
        if action != "unchanged":
            target.parent.mkdir(exist_ok=True)
            tmp = target.with_name(f".{target.name}.tmp")
            tmp.write_bytes(data)
            tmp.replace(target)
        written[name] = new
        report.append(Copied(target, action))
    from . import __version__

    manifest_path.write_text(json.dumps({"scapekit_version": __version__, "files": written},
                                        indent=1, sort_keys=True) + "\n")
    return report


def lab_extension_installed() -> bool:
    """Whether JupyterLab will find the ``scapekit-course`` extension (the double-click rule)."""
    from jupyter_core.paths import jupyter_path

    return any((Path(p) / EXTENSION / "package.json").is_file() for p in jupyter_path("labextensions"))


def start_lab(folder: str | os.PathLike, lab_args: list[str] | tuple[str, ...] = ()) -> int:
    """Run JupyterLab (this environment's) in ``folder``.

    On POSIX this process *becomes* JupyterLab (``os.execv``), so Ctrl-C and a kill reach
    the server itself and nothing is left running; elsewhere JupyterLab runs as a child and
    its exit code is returned.
    """
    import importlib.util

    if importlib.util.find_spec("jupyterlab") is None:
        raise BadInputError("JupyterLab is not installed; pip install 'scapekit[notebooks]'")
    folder = Path(folder).resolve()
    cmd = [sys.executable, "-m", "jupyterlab", f"--ServerApp.root_dir={folder}", *lab_args]
    if os.name == "posix":
        sys.stdout.flush()
        sys.stderr.flush()
        os.chdir(folder)
        os.execv(sys.executable, cmd)
    proc = subprocess.Popen(cmd, cwd=folder)
    while True:
        try:
            return proc.wait()
        except KeyboardInterrupt:  # JupyterLab handles Ctrl-C itself (it asks to confirm)
            continue


def run_lab(folder: str | os.PathLike = DEFAULT_FOLDER, *, solutions: bool = False,
            start: bool = True, lab_args=(), write=print) -> int:
    """``scapekit lab``: copy the course into ``folder``, report each file, start JupyterLab.

    Returns the exit code (JupyterLab's, or 0 when ``start`` is false).
    """
    report = copy_course(folder, solutions=solutions)
    for entry in report:
        note = {"kept": "kept: you edited it (a fresh copy: scapekit lab ANOTHER_FOLDER)"}.get(
            entry.action, entry.action)
        write(f"{entry.path}: {note}")
    try:
        installed = lab_extension_installed()
    except ImportError:
        installed = False
    if not installed:
        write("warning: the scapekit-course JupyterLab extension is not installed, so a "
              "double-click opens a notebook as text; reinstall scapekit, or right-click → "
              "Open With → Jupytext Notebook")
    if not start:
        return 0
    write(f"starting JupyterLab in {folder} (Ctrl-C twice to stop)")
    return start_lab(folder, lab_args)


def main(argv: list[str] | None = None) -> int:
    """``python -m scapekit.lab [FOLDER] [--solutions] [--no-start] [--lab-args='ARGS']``."""
    import argparse

    parser = argparse.ArgumentParser(prog="scapekit lab", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return _cmd_lab(parser.parse_args(argv))


def add_arguments(parser) -> None:
    """The ``lab`` command's arguments, for the ``scapekit`` command line."""
    parser.add_argument("folder", nargs="?", default=DEFAULT_FOLDER,
                        help=f"your working folder (default ./{DEFAULT_FOLDER}); created if missing")
    parser.add_argument("--solutions", action="store_true",
                        help="also write the notebooks with their solutions into FOLDER/solutions/")
    parser.add_argument("--no-start", action="store_true", help="copy the course, do not start JupyterLab")
    parser.add_argument("--lab-args", default="", metavar="'ARGS'",
                        help="arguments for JupyterLab, e.g. --lab-args='--no-browser --port 8899'")


def add_command(sub) -> None:
    """``scapekit lab``, for the ``scapekit`` command line's subparsers (``COMMANDS``)."""
    p = sub.add_parser("lab", help="copy the course into your folder and open it in JupyterLab",
                       description=__doc__.splitlines()[0])
    add_arguments(p)
    p.set_defaults(func=_cmd_lab)


def _cmd_lab(args) -> int:
    return run_lab(args.folder, solutions=args.solutions, start=not args.no_start,
                   lab_args=shlex.split(args.lab_args),
                   write=lambda line: print(f"[scapekit] {line}", flush=True))


if __name__ == "__main__":
    sys.exit(main())

"""The ``scapekit`` command line.

Exit codes: 0 success, 2 bad input (one line saying what is wrong and what to do), 1 an
internal failure (one line: what failed, the scapekit version, the command, and the file in
the temporary folder its traceback was written to, to attach to a report). ``--debug``
(before or after the command) prints the traceback of either.
Defects in a scan that are worked around are printed as ``scapekit: warning: ...`` lines on
stderr; no output file is left behind by a command that fails.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import traceback
import warnings

from ..errors import ScapekitError
from ..lab import add_command as add_lab
from .cache_commands import add_cache, cmd_cache
from .model_commands import add_demo, add_figures, add_model, cmd_demo, cmd_figures, cmd_model
from .scan_commands import add_fit, add_reshape, add_rig, add_stimuli, cmd_fit, cmd_reshape, cmd_rig, cmd_stimuli

__all__ = ["build_parser", "main", "run", "cmd_model", "cmd_demo", "cmd_fit", "cmd_rig", "cmd_reshape",
           "cmd_stimuli", "cmd_figures", "cmd_cache"]

#: The commands, in the order ``scapekit --help`` lists them (the pipeline's order). Each adds
#: its parser; the commands themselves live in one module per group.
COMMANDS = (add_model, add_demo, add_fit, add_rig, add_reshape, add_stimuli, add_figures, add_lab, add_cache)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scapekit", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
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
            with _nothing_left_on_failure(args):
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
            print(_internal_error_line(exc, args.command, argv), file=sys.stderr)
            return 1


#: Commands that write several files into their ``-o`` folder. ``stimuli`` is not one: a batch
#: that stops keeps its complete variants (listed in its manifest) and resumes.
_FOLDER_COMMANDS = {"model", "demo", "figures"}


@contextlib.contextmanager
def _nothing_left_on_failure(args):
    """A folder command that fails (or is interrupted) removes what it added to its ``-o``
    folder, and the folder if it made it; what was there before is left as it was. (The
    file commands' ``write_outputs`` does the same for their files.)"""
    import shutil
    from pathlib import Path

    folder = Path(args.output) if args.command in _FOLDER_COMMANDS else None
    existed = folder is not None and folder.is_dir()
    before = set(folder.iterdir()) if existed else set()
    try:
        yield
    except BaseException:
        if folder is not None and folder.is_dir():
            for path in set(folder.iterdir()) - before:
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)
            if not existed and not any(folder.iterdir()):
                folder.rmdir()
        raise


def _internal_error_line(exc: BaseException, command: str, argv) -> str:
    """The one line an internal failure prints: what failed, the scapekit version, the command,
    and the file its traceback was written to (a report to attach), or else how to see it."""
    from .. import __version__

    what = f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:300]
    report = _write_report(exc, sys.argv[1:] if argv is None else list(argv), __version__)
    where = (f"the traceback is in {report}; please report it with that file" if report
             else "rerun with --debug for the traceback and please report it")
    return f"scapekit: internal error: {what} (scapekit {__version__}, command '{command}'); {where}"


def _write_report(exc: BaseException, argv, version: str):
    """Write the traceback, the command line and the versions to a new file in the temporary
    folder (nothing of the user's is touched); its path, or None when it cannot be written."""
    import platform
    import shlex
    import tempfile
    import time
    from pathlib import Path

    try:
        fd, name = tempfile.mkstemp(prefix=f"scapekit-error-{time.strftime('%Y%m%d-%H%M%S')}-", suffix=".txt")
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(f"scapekit {version} internal error\ncommand: scapekit {shlex.join(map(str, argv))}\n"
                         f"python {platform.python_version()} on {platform.platform()}\n\n")
            handle.write("".join(traceback.format_exception(exc)))
    except OSError:
        return None
    return Path(name)


#: Commands that run in this one process and have written and closed every output when
#: ``main`` returns (``stimuli`` may leave worker processes or a Dask client to shut down).
_FAST_EXIT = {"model", "demo", "fit", "rig", "reshape", "figures", "cache"}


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

"""What the scan benchmarks share: their cases, and the rule that nothing goes missing quietly.

A benchmark asks :class:`Inputs` for its cases: the synthetic scans of ``bench/make_scans.py``
(``manifest.json`` and each case's scan and truth files) and the real meshes of
``bench/fetch_real.py``. A missing manifest, a missing file, or an ``--only`` name that is no
case is an error: printed when found, printed again at the end, and the benchmark exits 1
(:meth:`Inputs.exit_code`). The cases that are there still run.

A case that fails is an ``ERROR`` row with the exception's type (:func:`error_row`), also
counted in the exit code; only :class:`scapekit.errors.BadInputError` (or, where a refusal is
the point, :class:`scapekit.errors.ScapekitError`) is a refusal.
"""

from __future__ import annotations

import json
import sys
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCANS = HERE / "data" / "scans"
REAL = HERE / "data" / "real"

#: The real meshes of ``bench/fetch_real.py`` and the ``load_scan`` options each needs.
REAL_MESHES = (("cgal-man.off", {"units": "m"}), ("DancingGirl.ply", {}))


class Inputs:
    """The cases one benchmark run uses, and the errors met finding them.

    Parameters
    ----------
    only : list of str or None
        ``--only``: case names (synthetic case names or real mesh file names); None or
        empty for all.
    """

    def __init__(self, only=None):
        self.only = list(only or [])
        self.errors: list[str] = []
        self._known: set[str] = set()

    def error(self, message: str) -> None:
        """Record an error and print it now (stderr)."""
        self.errors.append(message)
        print(f"ERROR: {message}", file=sys.stderr, flush=True)

    def _wanted(self, name: str) -> bool:
        self._known.add(name)
        return not self.only or name in self.only

    def synthetic(self, scans: Path = SCANS) -> list[dict]:
        """The manifest's cases (``--only`` applied) whose scan and truth files exist.

        Returns
        -------
        list of dict
            Manifest entries (``name``, ``file``, ``truth``, ``units``, ``up``, ...); paths
            are relative to ``scans``.
        """
        manifest = scans / "manifest.json"
        if self.only and set(self.only) <= {name for name, _ in REAL_MESHES}:
            return []  # only real meshes asked for
        if not manifest.is_file():
            self.error(f"{manifest} is missing: run python bench/make_scans.py (or pass --scans)")
            return []
        cases = []
        for case in json.loads(manifest.read_text())["cases"]:
            if not self._wanted(case["name"]):
                continue
            absent = [str(scans / case[k]) for k in ("file", "truth") if not (scans / case[k]).is_file()]
            if absent:
                self.error(f"case {case['name']}: {', '.join(absent)} missing; rerun python bench/make_scans.py")
            else:
                cases.append(case)
        return cases

    def real(self, real: Path = REAL) -> list[tuple[str, Path, dict]]:
        """``(name, path, load_scan options)`` of the real meshes (``--only`` applied) that exist."""
        found = []
        for name, options in REAL_MESHES:
            if not self._wanted(name):
                continue
            if (real / name).is_file():
                found.append((name, real / name, options))
            else:
                self.error(f"{real / name} is missing: run python bench/fetch_real.py (or pass --real)")
        return found

    def check_only(self) -> None:
        """Record every ``--only`` name that matched no case looked at so far."""
        for name in self.only:
            if name not in self._known:
                self.error(f"--only {name}: no such case (cases: {', '.join(sorted(self._known)) or 'none found'})")

    def exit_code(self, rows=()) -> int:
        """1 if any input was missing or any row is an ``ERROR`` row (each listed again), else 0."""
        failed = [r for r in rows if "error" in r]
        for message in self.errors:
            print(f"ERROR: {message}", file=sys.stderr)
        for r in failed:
            print(f"ERROR: {r['case']}: {r['error']}", file=sys.stderr)
        return 1 if self.errors or failed else 0


def error_row(name: str, exc: BaseException) -> dict:
    """An ``ERROR`` row for a case that raised ``exc``; its traceback goes to stderr."""
    traceback.print_exception(exc, file=sys.stderr)
    return {"case": name, "error": f"{type(exc).__name__}: {exc}"}

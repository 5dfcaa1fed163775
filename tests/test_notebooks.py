"""Every tutorial notebook (``notebooks/*.py``, jupytext py:percent) runs top to bottom, its
exercises' solutions included, and every exercise has a solution.

Each notebook is converted with jupytext and executed with nbclient in a temporary copy of
the notebooks folder, on small data (``SCAPEKIT_BODIES=60``) and with a private model cache
shared by the notebooks, so a notebook — or a solution — that silently breaks with the
library fails CI. The solution cells (tagged ``solution``) run in the same kernel, after the
lab, as an instructor's copy runs them; the students' copies (``scapekit lab``) leave them
out. Full-size times: ``bench/bench_notebooks.py``. Run only these with
``pytest tests/test_notebooks.py``.
"""

import re
import shutil
from pathlib import Path

import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.py"))
SOLUTION = "solution"


def _cells(path):
    jupytext = pytest.importorskip("jupytext")
    return jupytext.read(path).cells


def _is_solution(cell):
    return SOLUTION in cell.metadata.get("tags", [])


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_every_exercise_has_a_solution(path):
    cells = _cells(path)
    exercise = [c for c in cells if c.cell_type == "markdown" and re.search(r"^## Exercises?\b", c.source, re.M)]
    assert len(exercise) == 1, f"{path.name}: one '## Exercise' cell expected"
    numbers = [int(n) for n in re.findall(r"^(\d+)\. \*\*", exercise[0].source, re.M)]
    assert numbers == list(range(1, len(numbers) + 1)) and numbers, numbers
    solutions = [c for c in cells if _is_solution(c)]
    first = cells.index(solutions[0])
    # the solutions come last, after everything a student runs, so they cannot change the lab
    assert all(_is_solution(c) for c in cells[first:]), f"{path.name}: a non-solution cell after the solutions"
    answered = [int(n) for c in solutions if c.cell_type == "markdown"
                for n in re.findall(r"^\*\*(\d+)\. ", c.source, re.M)]
    assert answered == numbers, f"{path.name}: exercises {numbers}, solutions to {answered}"
    code = [c for c in solutions if c.cell_type == "code"]
    assert len(code) >= len(numbers), f"{path.name}: {len(code)} solution code cells for {len(numbers)} exercises"
    assert all(c.metadata.get("jupyter", {}).get("source_hidden") for c in code), (
        f"{path.name}: solution code cells should be collapsed (jupyter.source_hidden)")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_student_version_is_the_notebook_without_its_solutions(path):
    jupytext = pytest.importorskip("jupytext")
    from scapekit.lab import student_version

    full = jupytext.read(path).cells
    student = jupytext.reads(student_version(path.read_text()), fmt="py:percent").cells
    kept = [c for c in full if not _is_solution(c)]
    assert len(student) == len(kept) < len(full)
    assert [(c.cell_type, c.source) for c in student] == [(c.cell_type, c.source) for c in kept]


@pytest.fixture(scope="module")
def shared_cache(course_cache):
    """The course's model cache (conftest.py): built once, by the first notebook to run."""
    return course_cache


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch, shared_cache):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")

    workdir = tmp_path / "notebooks"
    shutil.copytree(NOTEBOOK_DIR, workdir, ignore=shutil.ignore_patterns("*.ipynb", ".ipynb_checkpoints"))
    # The kernel inherits this process's environment.
    monkeypatch.setenv("SCAPEKIT_BODIES", "60")
    monkeypatch.setenv("SCAPEKIT_CACHE", str(shared_cache))

    nb = jupytext.read(workdir / path.name)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3",
        resources={"metadata": {"path": str(workdir)}},
    )
    # execute() raises CellExecutionError, naming the cell and its traceback, on the first
    # cell that raises; check the outputs too in case errors were allowed somewhere.
    client.execute()
    errors = [
        (i, out.get("ename"), out.get("evalue"))
        for i, cell in enumerate(nb.cells) if cell.cell_type == "code"
        for out in cell.get("outputs", []) if out.get("output_type") == "error"
    ]
    assert errors == [], f"{path.name}: cells raised {errors}"

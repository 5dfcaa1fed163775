"""Every tutorial notebook (``notebooks/*.py``, jupytext py:percent) runs top to bottom.

Each notebook is converted with jupytext and executed with nbclient in a temporary copy of
the notebooks folder, on small data (``SCAPEKIT_BODIES=60``) and with a private model cache shared by the notebooks,
so a notebook that silently breaks fails CI. Run only these with
``pytest tests/test_notebooks.py``.
"""

import shutil
from pathlib import Path

import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.py"))


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory):
    """One private model cache for all the notebooks: the first builds the 60-body model, the
    others load it (as a student's later notebooks do)."""
    return tmp_path_factory.mktemp("scapekit-cache")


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

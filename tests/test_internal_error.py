"""Issue 18 item 4: an internal error is reportable, and touches nothing else of the user's.

Exit code 1 prints one line: what failed, the scapekit version, the command, and the file the
traceback was written to (in the temporary folder); ``--debug`` prints the traceback as well.
No output of the command is left behind.
"""

import contextlib
import io
import sys
from pathlib import Path

import pytest

import scapekit
import scapekit.scan
from scapekit.cli import main


def _body(path: Path) -> Path:
    """A small loadable body scan (the fuzz harness's clustered template)."""
    import trimesh

    sys.path.insert(0, str(Path(__file__).parent))
    import fuzz_inputs

    v, f = fuzz_inputs.small_body()
    trimesh.Trimesh(v, f, process=False).export(path)
    return path


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def broken(monkeypatch, tmp_path):
    """A scan and a folder for outputs; loading the scan fails inside scapekit (a bug)."""
    scan = _body(tmp_path / "scan.ply")
    before = scan.read_bytes()

    def bug(*args, **kwargs):
        raise RuntimeError("an invariant\nbroke")

    monkeypatch.setattr(scapekit.scan, "load_scan", bug)
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr("tempfile.tempdir", None)  # re-read TMPDIR
    yield scan, tmp_path
    assert scan.read_bytes() == before


def test_an_internal_error_is_one_line_with_version_command_and_report(broken):
    scan, folder = broken
    argv = ["fit", str(scan), "-o", str(folder / "fitted.glb"), "--save-fit", str(folder / "fit.npz")]
    code, _, err = _run(argv)
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith("scapekit: internal error: RuntimeError: an invariant broke")
    assert f"scapekit {scapekit.__version__}" in line and "'fit'" in line
    reports = list((folder / "tmp").glob("scapekit-error-*.txt"))
    assert len(reports) == 1 and str(reports[0]) in line
    text = reports[0].read_text()
    assert "Traceback (most recent call last)" in text and "RuntimeError: an invariant" in text
    assert scapekit.__version__ in text and str(scan) in text   # the command line, for the report
    assert "Traceback" not in err
    # nothing of the user's touched: no output, no probe file, only the scan in its folder
    assert sorted(p.name for p in folder.iterdir()) == ["scan.ply", "tmp"]


def test_debug_also_prints_the_traceback(broken):
    scan, folder = broken
    code, _, err = _run(["--debug", "fit", str(scan), "-o", str(folder / "fitted.glb")])
    assert code == 1 and "Traceback (most recent call last)" in err
    assert err.strip().splitlines()[-1].startswith("scapekit: internal error: RuntimeError")


def test_without_a_writable_temporary_folder_the_line_says_use_debug(broken, monkeypatch):
    scan, folder = broken
    monkeypatch.setattr("tempfile.tempdir", str(folder / "no-such-folder"))
    code, _, err = _run(["fit", str(scan), "-o", str(folder / "fitted.glb")])
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and "--debug" in lines[0]


def test_outputs_already_written_are_removed_when_a_later_one_fails(tmp_path):
    """A command writes all its outputs or none: an internal failure in the second write
    removes the first (``write_outputs``, which every file-writing command goes through)."""
    from scapekit.cli._common import write_outputs

    first, second = tmp_path / "a.glb", tmp_path / "b.npz"

    def fails(path):
        raise RuntimeError("a bug while writing")

    with contextlib.redirect_stdout(io.StringIO()), pytest.raises(RuntimeError):
        write_outputs((first, lambda path: Path(path).write_bytes(b"glTF")), (second, fails))
    assert not first.exists() and not second.exists()


@pytest.mark.parametrize("existing", [False, True])
def test_a_folder_command_that_fails_leaves_the_folder_as_it_was(model, tmp_path, monkeypatch, existing):
    """``scapekit model -o DIR`` failing after its first files: what it added goes, what the
    user had there stays, and a folder it made is removed."""
    import scapekit.database
    import scapekit.model
    import scapekit.paper

    def pictures(model, sample, out):
        (Path(out) / "database.png").write_bytes(b"\x89PNG half")
        raise RuntimeError("a bug while drawing")

    monkeypatch.setattr(scapekit.model, "load_or_build_model", lambda *a, **k: model)
    monkeypatch.setattr(scapekit.database, "synthesize_bodies", lambda *a, **k: None)
    monkeypatch.setattr(scapekit.paper, "write_model_pictures", pictures)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    out = tmp_path / "model-out"
    if existing:
        out.mkdir()
        (out / "notes.txt").write_text("the user's")
    code, _, err = _run(["model", "-o", str(out), "--bodies", "40"])
    assert code == 1 and "internal error: RuntimeError: a bug while drawing" in err
    if existing:
        assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
        assert (out / "notes.txt").read_text() == "the user's"
    else:
        assert not out.exists()

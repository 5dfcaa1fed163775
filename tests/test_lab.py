"""``scapekit lab``: the course copied into a student's folder without ever overwriting their
work, and what makes a double-click open a course notebook as a notebook (the JupyterLab
extension and the files that install it). The browser side is tests/test_browser.py."""

import json
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from scapekit.errors import BadInputError
from scapekit.lab import (MANIFEST, SOLUTION_TAG, copy_course, course_notebooks, course_source,
                          run_lab, student_version)

ROOT = Path(__file__).resolve().parents[1]
EXTENSION = ROOT / "jupyter" / "labextension"


def _actions(report):
    return {entry.path.name: entry.action for entry in report}


SOLUTION_CELLS = (f'\n# %% [markdown] tags=["{SOLUTION_TAG}"]\n# ## Solutions\n\n'
                  f'# %% tags=["{SOLUTION_TAG}"] jupyter={{"source_hidden": true}}\nprint("the answer")\n')


@pytest.fixture
def course(tmp_path):
    """A private copy of the course, so a test can 'release' a new version of it; notebook
    01 ends with solution cells whatever the real course holds."""
    source = tmp_path / "course-source"
    shutil.copytree(course_source(), source, ignore=shutil.ignore_patterns("*.ipynb", ".*"))
    first = source / "01_model_building.py"
    if f'tags=["{SOLUTION_TAG}"]' not in first.read_text():
        first.write_text(first.read_text() + SOLUTION_CELLS)
    return source


def test_the_course_is_the_six_notebooks_of_the_checkout():
    names = [p.name for p in course_notebooks()]
    assert names == ["01_model_building.py", "02_fitting.py", "03_rig_transfer.py",
                     "04_skin_weights.py", "05_reshaping.py", "06_animation_export.py"]
    assert course_source() == ROOT / "notebooks"


def test_first_copy_has_no_solutions_and_a_rerun_changes_nothing(tmp_path, course):
    folder = tmp_path / "student"
    report = copy_course(folder, source=course)
    assert set(_actions(report).values()) == {"copied"} and len(report) == 6
    for entry in report:
        text = entry.path.read_text()
        assert f'tags=["{SOLUTION_TAG}"]' not in text and "## Solutions" not in text
        assert text == student_version((course / entry.path.name).read_text())
    assert not (folder / "solutions").exists()
    assert set(json.loads((folder / MANIFEST).read_text())["files"]) == {p.name for p in folder.glob("*.py")}
    assert set(_actions(copy_course(folder, source=course)).values()) == {"unchanged"}


def test_edits_are_kept_and_untouched_copies_follow_a_new_course(tmp_path, course):
    folder = tmp_path / "student"
    copy_course(folder, source=course)
    mine = folder / "02_fitting.py"
    mine.write_text(mine.read_text() + "\n# %%\nprint('my answer')\n")
    (folder / "04_skin_weights.py").unlink()
    # the course is released again with a changed notebook 01 and 02
    for name in ("01_model_building.py", "02_fitting.py"):
        (course / name).write_text((course / name).read_text() + "\n# %%\nprint('new in the course')\n")
    actions = _actions(copy_course(folder, source=course))
    assert actions["01_model_building.py"] == "updated"   # untouched by the student: follows the course
    assert actions["02_fitting.py"] == "kept"             # edited: left exactly as the student has it
    assert actions["04_skin_weights.py"] == "copied"      # deleted: back
    assert actions["03_rig_transfer.py"] == "unchanged"
    assert mine.read_text().endswith("print('my answer')\n") and "new in the course" not in mine.read_text()
    assert "new in the course" in (folder / "01_model_building.py").read_text()
    # and a file of the student's own that was never ours is never replaced
    (folder / "05_reshaping.py").write_text("# my own\n")
    (folder / MANIFEST).unlink()
    assert _actions(copy_course(folder, source=course))["05_reshaping.py"] == "kept"
    assert (folder / "05_reshaping.py").read_text() == "# my own\n"


def test_solutions_are_handed_out_into_their_own_folder(tmp_path, course):
    folder = tmp_path / "student"
    copy_course(folder, source=course)
    report = copy_course(folder, solutions=True, source=course)
    handed = [e for e in report if e.path.parent.name == "solutions"]
    assert len(handed) == 6 and {e.action for e in handed} == {"copied"}
    for entry in handed:
        assert entry.path.read_bytes() == (course / entry.path.name).read_bytes()
    assert "## Solutions" in (folder / "solutions" / "01_model_building.py").read_text()
    assert "## Solutions" not in (folder / "01_model_building.py").read_text()
    assert {e.action for e in report if e not in handed} == {"unchanged"}


def test_bad_folders_are_refused(tmp_path, course):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(BadInputError, match="is a file"):
        copy_course(tmp_path / "afile", source=course)
    with pytest.raises(BadInputError, match="does not exist"):
        copy_course(tmp_path / "missing" / "deeper", source=course)


def test_run_lab_without_starting_reports_every_file(tmp_path):
    lines = []
    assert run_lab(tmp_path / "course", start=False, write=lines.append) == 0
    assert sum(": copied" in line for line in lines) == 6
    assert not any("extension is not installed" in line for line in lines), lines


def test_module_command_line_copies(tmp_path):
    out = subprocess.run([sys.executable, "-m", "scapekit.lab", str(tmp_path / "c"), "--no-start"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert len(list((tmp_path / "c").glob("0*.py"))) == 6


def test_lab_extension_is_a_valid_prebuilt_extension():
    package = json.loads((EXTENSION / "package.json").read_text())
    assert package["name"] == "scapekit-course"
    entry = EXTENSION / package["jupyterlab"]["_build"]["load"]
    assert entry.is_file() and package["jupyterlab"]["_build"]["extension"] == "./extension"
    source = entry.read_text()
    # the container JupyterLab's loader expects, and the file type the double-click uses
    assert '_JUPYTERLAB["scapekit-course"]' in source and '"./extension"' in source
    assert '"Jupytext Notebook"' in source and "addFileType" in source
    node = shutil.which("node")
    if node:
        check = subprocess.run([node, "--check", str(entry)], capture_output=True, text=True)
        assert check.returncode == 0, check.stderr


def test_course_file_pattern_matches_the_course_only():
    """The pattern in remoteEntry.js, read back and run on names (JavaScript's and Python's
    regular expressions agree on this subset)."""
    import re

    source = (EXTENSION / "static" / "remoteEntry.js").read_text()
    course = re.search(r"var COURSE = \[(.*?)\];", source, re.S).group(1)
    stems = re.findall(r'"([a-z_]+)"', course)
    pattern = "^0[1-9]_(" + "|".join(stems) + r")[^/]*\.py$"
    assert 'pattern: "^0[1-9]_(" + COURSE.join("|") + ")[^/]*\\\\.py$"' in source
    for name in [p.name for p in course_notebooks()] + ["02_fitting_mine.py"]:
        assert re.match(pattern, name), name
    for name in ["helper.py", "setup.py", "01_setup.py", "main.py", "01_model_building.ipynb",
                 "notes_02_fitting.py", "02_fitting.txt"]:
        assert not re.match(pattern, name), name


def test_pyproject_installs_the_extension_and_the_course():
    data_files = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["data-files"]
    installed = {Path(target) / Path(f).name for target, files in data_files.items()
                 for pattern in files for f in ROOT.glob(pattern)}
    for f in ("package.json", "install.json", "static/remoteEntry.js"):
        assert Path("share/jupyter/labextensions/scapekit-course") / f in installed
    for nb in course_notebooks():
        assert Path("share/scapekit/notebooks") / nb.name in installed


def test_build_backend_puts_the_data_files_into_an_editable_wheel(tmp_path):
    """tools/build_backend.py on a wheel shaped like setuptools' editable one: the data files
    land under <name>.data/data/ with RECORD lines pip can verify; a second pass adds nothing."""
    import base64
    import hashlib
    import zipfile

    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import build_backend
    finally:
        sys.path.remove(str(ROOT / "tools"))
    wheel = tmp_path / "scapekit-0.1.0-0.editable-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as z:
        z.writestr("__editable__.scapekit-0.1.0.pth", "import finder\n")
        z.writestr("scapekit-0.1.0.dist-info/METADATA", "Name: scapekit\n")
        z.writestr("scapekit-0.1.0.dist-info/RECORD",
                   "__editable__.scapekit-0.1.0.pth,sha256=x,14\nscapekit-0.1.0.dist-info/RECORD,,\n")
    added = build_backend.add_data_files(wheel, ROOT)
    expected = {f"scapekit-0.1.0.data/data/{target}" for target, _ in build_backend.data_files(ROOT)}
    assert set(added) == expected
    assert "scapekit-0.1.0.data/data/share/jupyter/labextensions/scapekit-course/static/remoteEntry.js" in expected
    with zipfile.ZipFile(wheel) as z:
        record = z.read("scapekit-0.1.0.dist-info/RECORD").decode().splitlines()
        assert record[0].startswith("__editable__") and record[-1] == "scapekit-0.1.0.dist-info/RECORD,,"
        rows = {line.split(",")[0]: line.split(",")[1:] for line in record}
        for name in added:
            data = z.read(name)
            digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
            assert rows[name] == [f"sha256={digest}", str(len(data))]
        assert z.read("__editable__.scapekit-0.1.0.pth") == b"import finder\n"
    assert build_backend.add_data_files(wheel, ROOT) == []


def test_scapekit_lab_command_copies_without_starting(tmp_path, capsys):
    from scapekit.cli import main

    assert main(["lab", str(tmp_path / "mine"), "--no-start", "--solutions"]) == 0
    out = capsys.readouterr().out
    assert out.count(": copied") == 12 and "[scapekit]" in out
    assert main(["lab", str(tmp_path / "afile" / "x"), "--no-start"]) == 2  # a bad folder: one line
    assert "does not exist" in capsys.readouterr().err

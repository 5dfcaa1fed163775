import subprocess
import sys

import pytest


def run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "scapekit", *args], capture_output=True, text=True, env=env)


def test_too_few_bodies_is_a_one_line_error(tmp_path):
    r = run("model", "--bodies", "1", "-o", str(tmp_path / "out"))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "--bodies must be at least 2" in r.stderr
    assert "Traceback" not in r.stderr


def test_output_in_a_missing_folder_fails_before_work(tmp_path):
    r = run("model", "--bodies", "4", "-o", str(tmp_path / "missing" / "out"))
    assert r.returncode == 2 and "does not exist" in r.stderr
    assert not (tmp_path / "missing").exists()


def test_model_command_writes_model_and_pictures(tmp_path):
    import os

    env = dict(os.environ, SCAPEKIT_CACHE=str(tmp_path / "cache"))
    out = tmp_path / "out"
    r = run("model", "--bodies", "12", "-o", str(out), env=env)
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["database.png", "explained_variance.png", "model.npz", "skeleton_morphing.png"]
    for png in out.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # second run loads the cached model
    r2 = run("model", "--bodies", "12", "-o", str(out), env=env)
    assert r2.returncode == 0 and "loading cached model" in r2.stdout


@pytest.mark.parametrize("argv", [["model", "--bodies", "x"], ["nosuchcommand"]])
def test_usage_errors_exit_2(argv):
    r = run(*argv)
    assert r.returncode == 2


def test_top_level_help_lists_every_command(capsys):
    # argparse %-formats help strings: a '%' in a command's docstring once broke `scapekit --help`
    from scapekit.cli import build_parser

    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for command in ("model", "demo", "fit", "rig", "reshape", "stimuli", "figures", "lab", "cache"):
        assert f"    {command} " in out
    assert "% change" in out

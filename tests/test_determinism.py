"""Determinism and atomic batches (issue #7): the same input and seed give byte-identical GLB
and manifest output in two processes; a batch killed half-way leaves only complete files and
a manifest listing exactly them, and resumes to the same bytes."""

import csv
import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

# One process: a small model (built by the first process into SCAPEKIT_CACHE, loaded by the
# others: the model's own determinism is test_model's), a synthetic scan, a short fit, the rig,
# then a stimulus grid written in this process (workers=1), slowly if SLOW is set so a test can
# kill it between two variants.
JOB = textwrap.dedent('''
    import os, sys, time
    from pathlib import Path
    import numpy as np
    from scapekit.export import AvatarParts
    from scapekit.fit import FitOptions, fit_scan
    from scapekit.model import load_or_build_model
    from scapekit.reshape import Reshaper, build_regression
    from scapekit.reshape import stimuli
    from scapekit.rig import rig_scan
    from scapekit.scan import load_scan
    from scapekit.synthetic import make_synthetic_scan

    out, scan_path = Path(sys.argv[1]), Path(sys.argv[2])
    if not scan_path.exists():
        make_synthetic_scan(1010, pose="rest", target_verts=15000, noise_mm=0.5, yaw=0.2).write(scan_path)
    model = load_or_build_model(40, seed=3, explained=0.95)
    scan = load_scan(scan_path)
    fit = fit_scan(scan, model, options=FitOptions(max_rounds=4, min_rounds=4, hypothesis_rounds=2, seed=7))
    rig = rig_scan(scan, fit, model, method="barycentric", throw=False)
    reshaper = Reshaper(scan, fit, model, build_regression(model), rig, throw=False)
    if os.environ.get("SLOW"):
        export = stimuli._export
        def slow(*args):  # the previous variant is complete and listed while this one waits
            print("starting", args[1], flush=True)
            time.sleep(float(os.environ["SLOW"]))
            return export(*args)
        stimuli._export = slow
    grids = [("height", [-2.0, 0.0, 2.0]), ("hip_girth", [1.0])]   # three variants
    stimuli.make_stimuli(reshaper, AvatarParts.from_rig(scan, rig), grids, out, workers=1, seed=7)
    print("done", flush=True)
''')


def _run(job, out, scan, env, **kwargs):
    return subprocess.Popen([sys.executable, str(job), str(out), str(scan)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def _files(folder: Path):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    root = tmp_path_factory.mktemp("determinism")
    path = root / "job.py"
    path.write_text(JOB)
    env = {**os.environ, "SCAPEKIT_CACHE": str(root / "cache"), "PYTHONHASHSEED": "0"}
    return path, root, env


def test_two_processes_write_identical_bytes(job):
    path, root, env = job
    scan = root / "scan.ply"
    for name in ("a", "b"):
        p = _run(path, root / name, scan, env)
        stdout, stderr = p.communicate(timeout=600)
        assert p.returncode == 0, stderr[-2000:]
    a, b = _files(root / "a"), _files(root / "b")
    # a GLB and front + left PNGs per variant, manifest.csv, render.json, fit.npz
    assert len(a) == 3 * 3 + 3 and "fit.npz" in a
    assert a == b


def test_a_killed_batch_leaves_complete_files_and_resumes(job):
    path, root, env = job
    scan = root / "scan.ply"
    out = root / "killed"
    p = _run(path, out, scan, {**env, "SLOW": "1"}, start_new_session=True)
    deadline = time.time() + 600
    started = 0
    while time.time() < deadline and started < 3:   # two variants complete, the third waiting
        line = p.stdout.readline()
        assert line, p.stderr.read()[-2000:]
        started += line.startswith("starting")
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    with (out / "manifest.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    listed = {r[k[:-len("_sha256")]] for r in rows for k in r if k.endswith("_sha256")}
    on_disk = {f.name for f in out.iterdir()} - {"manifest.csv", "render.json"}  # fit.npz is listed
    assert len(rows) == 2 and on_disk == listed  # only complete files, all of them listed
    for r in rows:
        assert hashlib.sha256((out / r["glb"]).read_bytes()).hexdigest() == r["glb_sha256"]

    p = _run(path, out, scan, env)
    _, stderr = p.communicate(timeout=600)
    assert p.returncode == 0, stderr[-2000:]
    reference = root / "a"
    if not reference.exists():
        pytest.skip("run together with test_two_processes_write_identical_bytes for the byte check")
    assert _files(out) == _files(reference)

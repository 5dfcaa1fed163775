"""Issue #7: every bad input meets the contract, from the command line and the Python API.

The cases and the contract are in ``tests/bad_inputs.py`` (``bench/bench_bad_input.py`` prints
the table). To keep CI fast:

* cases the loader or the command line's early checks decide run with the model patched to
  fail if reached — which also proves they are decided before any fitting;
* cases the fit decides (a chair, a sphere, a torso, the clean body, scanner dust,
  non-manifold fins) run for real on the 40-body test model with short fits (4 rounds): they
  test the contract, not accuracy (the bench runs them with the real model and settings);
* handled cases that the loader repairs are shown to give the clean body's scan (same
  model-frame vertices and normals), so fitting them is fitting the clean scan; their
  command line run then reuses the clean body's fit.
"""

import contextlib
import functools
import io
import subprocess
import sys
import time

import numpy as np
import pytest

import bad_inputs as bi
import scapekit.fit
import scapekit.model
from scapekit.cli import main
from scapekit.errors import BadInputError, ScapekitError
from scapekit.scan import load_scan

QUICK = {"max_rounds": 4, "min_rounds": 2, "hypothesis_rounds": 1}
EARLY = [c for c in bi.CASES if c.expect == "refused" and not c.fits]
FITTED = [c for c in bi.CASES if c.fits]
REPAIRED = [c for c in bi.CASES if c.equivalent]
LOADER = [c for c in EARLY if c.output is None and c.command == "fit"]  # refused by load_scan


def names(cases):
    return [c.name for c in cases]


def test_the_suite_covers_issue_7():
    assert len(bi.CASES) >= 30 and len(bi.BY_NAME) == len(bi.CASES)
    assert {c.expect for c in bi.CASES} == {"handled", "refused"}
    assert all(c in FITTED or c in EARLY or c in REPAIRED for c in bi.CASES)


@pytest.fixture(scope="module")
def bodies():
    return bi.Bodies()


def _no_fit(*args, **kwargs):
    raise AssertionError("this case should be decided before the model is loaded")


@pytest.fixture(scope="module")
def fitted(model, bodies, tmp_path_factory):
    """``run(name) -> (Result, Fit)``: a fit-level case through the command line, once."""
    cache = {}

    def run(name):
        if name not in cache:
            fits = []
            real = scapekit.fit.fit_scan

            def spy(*args, **kwargs):
                fits.append(real(*args, **kwargs))
                return fits[-1]

            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(scapekit.model, "load_or_build_model", lambda *a, **k: model)
                mp.setattr(scapekit.fit, "FitOptions", functools.partial(scapekit.fit.FitOptions, **QUICK))
                mp.setattr(scapekit.fit, "fit_scan", spy)
                result = bi.run_case(bi.BY_NAME[name], tmp_path_factory.mktemp("case"), bodies)
            cache[name] = result, (fits[0] if fits else None)
        return cache[name]

    return run


# --- decided before fitting ----------------------------------------------------------------

@pytest.mark.parametrize("name", names(EARLY))
def test_refused_before_fitting(name, bodies, tmp_path, monkeypatch):
    monkeypatch.setattr(scapekit.model, "load_or_build_model", _no_fit)
    result = bi.run_case(bi.BY_NAME[name], tmp_path / "case", bodies)
    assert bi.violations(result) == [], result.stderr
    assert result.seconds < 5.0


@pytest.mark.parametrize("name", names(LOADER))
def test_python_api_raises_the_same_one_line_error(name, bodies, tmp_path):
    case = bi.BY_NAME[name]
    scan = case.make(tmp_path, bodies)
    with pytest.raises(BadInputError) as info:
        load_scan(scan, **bi.load_options(case))
    message = str(info.value)
    assert "\n" not in message and case.needle.lower() in message.lower()
    assert str(scan) in message  # names the file


def test_five_million_triangles_are_refused_from_the_header(bodies, tmp_path):
    scan = bi.big_ply(tmp_path / "huge.ply")
    tic = time.perf_counter()
    with pytest.raises(BadInputError, match=r"5,113,602 triangles .*max_faces=3,000,000.*decimate"):
        load_scan(scan)
    assert time.perf_counter() - tic < 0.5  # the header says it: nothing is parsed
    small = bi.write_ply(tmp_path / "body.ply", *bodies.scan)
    with pytest.raises(BadInputError, match="--max-faces"):
        load_scan(small, max_faces=10_000)
    code = main(["fit", str(small), "-o", str(tmp_path / "out.glb"), "--max-faces", "10000"])
    assert code == 2 and not (tmp_path / "out.glb").exists()


# --- decided by the fit --------------------------------------------------------------------

@pytest.mark.parametrize("name", names(FITTED))
def test_decided_by_the_fit(name, fitted):
    result, fit = fitted(name)
    assert bi.violations(result) == [], result.stderr
    assert fit is not None  # the fit really ran
    if result.case.expect == "refused":
        assert not fit.passed
        with pytest.raises(BadInputError, match="quality check") as info:
            fit.raise_if_failed()
        assert "\n" not in str(info.value)
    else:
        assert fit.raise_if_failed() is fit


def test_rig_refuses_the_fit_of_a_chair(fitted, model, bodies, tmp_path):
    from scapekit.rig import rig_scan

    result, fit = fitted("chair")
    scan = load_scan(result.scan, **bi.load_options(result.case))
    with pytest.raises(ScapekitError, match="quality check"):
        rig_scan(scan, fit, model)


# --- repaired by the loader ----------------------------------------------------------------

def _same_as(case, scan, ref):
    """The case's scan positions and normals, in the order of the reference's vertices."""
    if case.name == "duplicate vertices":
        return scan.vertices, scan.normals, ref.faces.ravel()  # one vertex per corner
    if case.name == "lying down":  # stood up facing the other way: 180° about the vertical
        return scan.vertices * [-1, 1, -1], scan.normals * [-1, 1, -1], slice(None)
    return scan.vertices[: ref.n_scan_verts], scan.normals[: ref.n_scan_verts], slice(None)


@pytest.mark.parametrize("name", names(REPAIRED))
def test_repaired_scan_is_the_clean_scan(name, bodies, tmp_path):
    case = bi.BY_NAME[name]
    (tmp_path / "ref").mkdir()
    ref = load_scan(bi.REFERENCES[case.equivalent](tmp_path / "ref", bodies))
    assert ref.warnings == ()
    scan = load_scan(case.make(tmp_path, bodies))
    vertices, normals, order = _same_as(case, scan, ref)
    offset = vertices - ref.vertices[order]  # the same shape, at most moved (fins move the centroid)
    np.testing.assert_allclose(offset, np.broadcast_to(offset[0], offset.shape), atol=2e-6)
    assert np.abs(offset[0]).max() < 1e-3
    assert np.einsum("ij,ij->i", normals, ref.normals[order]).min() > 1 - 1e-6
    if case.needle:
        assert any(case.needle.lower() in w.lower() for w in scan.warnings), scan.warnings
    else:
        assert scan.warnings == ()
    assert all("\n" not in w and str(scan.path) in w for w in scan.warnings)


@pytest.mark.parametrize("name", names(REPAIRED))
def test_repaired_scan_goes_through_the_command_line(name, bodies, fitted, model, tmp_path,
                                                     monkeypatch):
    _, clean_fit = fitted("clean body")  # what fitting this scan gives (see the test above)
    monkeypatch.setattr(scapekit.model, "load_or_build_model", lambda *a, **k: model)
    monkeypatch.setattr(scapekit.fit, "fit_scan", lambda *a, **k: clean_fit)
    result = bi.run_case(bi.BY_NAME[name], tmp_path / "case", bodies)
    assert bi.violations(result) == [], result.stderr


# --- the process itself, and --debug -------------------------------------------------------

def _cli(*args):
    return subprocess.run([sys.executable, "-m", "scapekit", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("name", ["empty file", "PLY named .obj", "5 million triangles"])
def test_in_a_fresh_process_stderr_is_one_line(name, bodies, tmp_path):
    case = bi.BY_NAME[name]
    scan = case.make(tmp_path, bodies)
    before = bi.digest(scan)
    r = _cli("fit", str(scan), "-o", str(tmp_path / "out.glb"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("scapekit: error: "), r.stderr
    assert case.needle.lower() in r.stderr.lower() and "Traceback" not in r.stderr
    assert bi.digest(scan) == before and not (tmp_path / "out.glb").exists()


def test_debug_shows_the_traceback_before_or_after_the_command(bodies, tmp_path):
    scan = bi.BY_NAME["truncated GLB"].make(tmp_path, bodies)
    r = _cli("--debug", "fit", str(scan), "-o", str(tmp_path / "out.glb"))
    assert r.returncode == 2 and "Traceback" in r.stderr and "_load.py" in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("scapekit: error: ")
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["rig", str(scan), "-o", str(tmp_path / "out.glb"), "--debug"])
    assert code == 2 and "Traceback" in err.getvalue()
    assert not (tmp_path / "out.glb").exists()

"""The one pipeline (scan → fit → rig → reshaper) and the one failure policy, ``throw=``."""

import dataclasses

import numpy as np
import pytest
import trimesh

import scapekit.fit
import scapekit.model
import scapekit.reshape
from scapekit.errors import BadInputError, QualityError
from scapekit.fit import FitOptions
from scapekit.pipeline import Pipeline
from scapekit.reshape import Reshaper, build_regression
from scapekit.rig import rig_scan

QUICK = FitOptions(max_rounds=4, min_rounds=2, hypothesis_rounds=1, seed=7)
TAIL = " — pass --force (throw=False in Python) to go on anyway"


@pytest.fixture(scope="module")
def scan_path(tmp_path_factory):
    from scapekit.synthetic import make_synthetic_scan

    path = tmp_path_factory.mktemp("pipeline") / "scan.ply"
    return make_synthetic_scan(1010, pose="rest", target_verts=15_000, noise_mm=0.5, yaw=0.2).write(path)


@pytest.fixture(scope="module")
def run(model, scan_path):
    """A pipeline taken to its reshaper, with every fit, every regression asked for and every
    progress line recorded (the regression is built in memory: nothing is cached by the test)."""
    fits, regressions, messages = [], [], []
    real = scapekit.fit.fit_scan

    def spy(*args, **kwargs):
        fits.append(real(*args, **kwargs))
        return fits[-1]

    def regression(model_, *, progress=None, **kwargs):
        regressions.append((model_, progress))
        return build_regression(model_)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(scapekit.fit, "fit_scan", spy)
        mp.setattr(scapekit.reshape, "load_or_build_regression", regression)
        p = Pipeline(scan_path, model=model, fit_options=QUICK, weights="barycentric", throw=False,
                     progress=messages.append)
        before = repr(p)
        fit, rig, reshaper = p.fit, p.rig, p.reshaper
        again = p.fit, p.rig, p.reshaper
    return dict(pipeline=p, fits=fits, regressions=regressions, messages=messages, before=before,
                stages=(fit, rig, reshaper), again=again)


def test_stages_are_made_once_in_order_and_reported(run, model):
    p, (fit, rig, reshaper) = run["pipeline"], run["stages"]
    assert "computed: model" in run["before"] and "fit" not in run["before"]  # nothing ran yet
    assert len(run["fits"]) == 1 and run["fits"][0] is fit
    assert run["regressions"] == [(model, p.progress)]  # for this model, reporting the same way
    assert all(a is b for a, b in zip(run["again"], run["stages"]))
    assert p.model is model and "reshaper" in repr(p)
    kinds = [m.split()[0] for m in run["messages"]]
    for kind in ("loaded", "fitted", "fit:", "rigged:", "reshaper"):
        assert kind in kinds, run["messages"]
    assert kinds.index("loaded") < kinds.index("fitted") < kinds.index("rigged:") < kinds.index("reshaper")
    assert any(fit.summary() in m for m in run["messages"])  # the verdict is reported either way


def test_the_stages_fit_together(run, model):
    p, (fit, rig, reshaper) = run["pipeline"], run["stages"]
    n = p.scan.n_scan_verts
    assert fit.vertices.shape == (len(model.template_vertices), 3)
    assert rig.method == "barycentric" and rig.weights.shape == (n, model.n_joints)
    assert np.allclose(rig.weights.sum(axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(p.parts.faces, p.scan.faces)
    np.testing.assert_array_equal(p.parts.weights, rig.weights)
    assert reshaper.rig is rig and reshaper.fit is fit and reshaper.regression is p.regression
    result = reshaper.reshape({"stature": 2.0})
    assert result.vertices.shape == (n, 3) and result.joints.shape == (model.n_joints, 3)
    assert result.requested["stature"] == pytest.approx(result.before["stature"] + 2.0)


def test_settings_are_fixed_and_checked(scan_path):
    p = Pipeline(scan_path)
    with pytest.raises(AttributeError, match="fixed"):
        p.throw = False
    with pytest.raises(BadInputError, match="weights should be one of 'harmonic', 'barycentric', 'boneheat'"):
        Pipeline(scan_path, weights="heat")


def _failed(fit):
    return dataclasses.replace(fit, quality={"passed": False, "reasons": ["a test says so"]})


def test_throw_true_raises_where_a_failed_fit_is_first_consumed(run, model, scan_path):
    p_ok = run["pipeline"]
    failed = _failed(p_ok.fit)
    p = Pipeline(scan_path, model=model, regression=p_ok.regression, fit=failed)  # throw=True
    assert p.throw and p.fit is failed  # the fit itself is returned: it is what is judged
    messages = {}
    for stage, consequence in (("rig", "the scan is not rigged"), ("reshaper", "the scan is not rigged")):
        with pytest.raises(QualityError) as info:
            getattr(p, stage)
        messages[stage] = str(info.value)
        assert messages[stage] == f"the fit failed its quality check (a test says so); {consequence}{TAIL}"
    with pytest.raises(QualityError, match=r"\(a test says so\); nothing written — pass --force"):
        p.checked_fit("nothing written")
    # the stages themselves, called alone, say the same
    with pytest.raises(QualityError) as info:
        rig_scan(p.scan, failed, model)
    assert str(info.value) == messages["rig"]
    with pytest.raises(QualityError, match=r"^the fit failed .*; the scan is not reshaped — pass --force"):
        Reshaper(p.scan, failed, model, p_ok.regression, p_ok.rig)
    with pytest.raises(QualityError, match=r"^the fit failed its quality check \(a test says so\) — pass"):
        failed.raise_if_failed()
    assert issubclass(QualityError, BadInputError)  # exit code 2 on the command line


def test_throw_false_goes_on_and_the_fit_keeps_its_verdict(run, model, scan_path):
    p_ok = run["pipeline"]
    failed = _failed(p_ok.fit)
    p = Pipeline(scan_path, model=model, regression=p_ok.regression, fit=failed, weights="barycentric",
                 throw=False)
    assert p.checked_fit("nothing written") is failed and not p.fit.passed
    np.testing.assert_array_equal(p.rig.weights, p_ok.rig.weights)  # same fit, same rig
    assert p.reshaper.fit is failed


def test_a_point_cloud_is_refused_before_the_model_is_loaded(tmp_path, scan_path, monkeypatch):
    def no_model(*args, **kwargs):
        raise AssertionError("a point cloud should be refused before the model is loaded")

    monkeypatch.setattr(scapekit.model, "load_or_build_model", no_model)
    cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(trimesh.load(scan_path, process=False).vertices).export(cloud)
    p = Pipeline(cloud)
    with pytest.raises(BadInputError, match="point cloud has no surface to skin"):
        p.rig
    with pytest.raises(BadInputError, match="point cloud has no surface to reshape"):
        p.reshaper


def test_the_command_line_maps_force_to_throw_false(run, model, scan_path, tmp_path, monkeypatch, capsys):
    from scapekit.cli import main

    failed = _failed(run["pipeline"].fit)
    monkeypatch.setattr(scapekit.model, "load_or_build_model", lambda *a, **k: model)
    monkeypatch.setattr(scapekit.fit, "fit_scan", lambda *a, **k: failed)
    out = tmp_path / "fit.glb"
    assert main(["fit", str(scan_path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"scapekit: error: the fit failed its quality check (a test says so); nothing written{TAIL}"
    assert not out.exists()
    assert main(["fit", str(scan_path), "-o", str(out), "--force"]) == 0
    assert out.read_bytes()[:4] == b"glTF"
    assert "quality FAILED (not a person): a test says so" in capsys.readouterr().out

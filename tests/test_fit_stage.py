import subprocess
import sys

import numpy as np
import pytest
import trimesh

from _stages import assert_same_stage
from scapekit.fit import Fit, FitOptions, fit_scan
from scapekit.fit.stage import assess
from scapekit.scan import load_scan

QUICK = FitOptions(max_rounds=4, min_rounds=2, hypothesis_rounds=1)


def _stats(mean=2.0, scan=1.0, body=1.0):
    return {"mean_mm": mean, "rms_mm": mean, "p95_mm": mean, "max_mm": mean,
            "scan_coverage": scan, "body_coverage": body}


def test_assess_passes_a_good_fit_and_names_each_failure():
    ok = assess(_stats(), np.zeros(10), 1.0, 1.7)
    assert ok == {"passed": True, "verdict": "passed", "reasons": [], "garments": []}
    bad = assess(_stats(mean=40, scan=0.5, body=0.3), np.full(10, 9.0), 2.0, 3.0)
    assert not bad["passed"] and len(bad["reasons"]) == 6
    assert any("partial scan" in r for r in bad["reasons"])


@pytest.fixture(scope="module")
def sphere_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("sphere") / "sphere.ply"
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.85)
    mesh.apply_translation([0, 0.85, 0])
    mesh.export(path)
    return path


def test_a_sphere_is_not_a_body(model, sphere_path):
    fit = fit_scan(load_scan(sphere_path, up="y", units="m"), model, options=QUICK)
    assert not fit.passed and fit.quality["reasons"]


def test_fit_save_load_round_trip(model, sphere_path, tmp_path):
    fit = fit_scan(load_scan(sphere_path, up="y", units="m"), model, options=QUICK)
    back = Fit.load(fit.save(tmp_path / "fit.npz"))
    assert_same_stage(fit, back)  # every field, by value and type
    np.testing.assert_allclose(back.to_scan(back.vertices), fit.to_scan(fit.vertices))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "scapekit", *args], capture_output=True, text=True)


def test_cli_fit_bad_inputs_exit_2_with_one_line(tmp_path, sphere_path):
    (tmp_path / "scan.xyz").write_text("1 2 3\n")
    cases = [
        (["fit", str(tmp_path / "scan.xyz"), "-o", str(tmp_path / "a.glb")], "scan.xyz"),
        (["fit", str(tmp_path / "missing.ply"), "-o", str(tmp_path / "a.glb")], "missing.ply"),
        (["fit", str(sphere_path), "-o", str(tmp_path / "no" / "a.glb")], "does not exist"),
        (["fit", str(sphere_path), "-o", str(tmp_path / "a.obj")], ".glb"),
    ]
    for argv, needle in cases:
        r = _cli(*argv)
        assert r.returncode == 2, (argv, r.stderr)
        assert needle in r.stderr and r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert not list(tmp_path.glob("*.glb"))


def test_rig_refuses_a_failed_fit_and_forced_rig_is_valid(model, sphere_path, tmp_path):
    from scapekit.errors import ScapekitError
    from scapekit.rig import Rig, rig_scan

    scan = load_scan(sphere_path, up="y", units="m")
    fit = fit_scan(scan, model, options=QUICK)
    with pytest.raises(ScapekitError, match="quality check"):
        rig_scan(scan, fit, model)
    rig = rig_scan(scan, fit, model, throw=False)
    assert rig.weights.shape == (scan.n_scan_verts, model.n_joints)
    assert rig.weights.min() >= 0 and np.allclose(rig.weights.sum(axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(rig.joints_for(scan.vertices), rig.joints, atol=1e-5)
    back = Rig.load(rig.save(tmp_path / "rig.npz"))
    assert_same_stage(rig, back)


def test_cli_rig_output_checked_before_work(tmp_path, sphere_path):
    r = _cli("rig", str(sphere_path), "-o", str(tmp_path / "missing" / "avatar.glb"))
    assert r.returncode == 2 and "does not exist" in r.stderr

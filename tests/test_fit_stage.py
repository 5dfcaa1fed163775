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


# ---------------------------------------------------------------------------------------
# A low-poly mesh is measured on its surface, and its results are its own vertices'


def test_a_coarse_mesh_is_measured_on_its_surface_subdivided_keeping_its_vertices_first():
    from scapekit.fit.fit import SURFACE_EDGE, measured_surface
    from scapekit.geometry import vertex_normals

    coarse = trimesh.creation.icosphere(subdivisions=1, radius=0.3)     # edges ~20 cm
    V, F = np.asarray(coarse.vertices), np.asarray(coarse.faces)
    N = vertex_normals(V, F)
    P, G, M = measured_surface(V, F, N)
    assert len(P) > 20 * len(V) and np.array_equal(P[:len(V)], V) and np.array_equal(M[:len(V)], N)
    edges = np.linalg.norm(P[G[:, [0, 1, 2]]] - P[G[:, [1, 2, 0]]], axis=2)
    assert edges.max() <= SURFACE_EDGE + 1e-9
    assert np.allclose(np.linalg.norm(M, axis=1), 1.0)
    fine = trimesh.creation.icosphere(subdivisions=5, radius=0.3)        # edges ~1 cm
    V, F = np.asarray(fine.vertices), np.asarray(fine.faces)
    P, G, M = measured_surface(V, F, vertex_normals(V, F))
    assert P is V and G is F


def _low_poly_body(template, cell=0.05):
    """The template's body by vertex clustering (each 5 cm cell's vertices merged into their
    mean): some 1,200 vertices centimetres apart, as a low-poly character's."""
    V = np.asarray(template.vertices)
    key = np.floor(V / cell).astype(np.int64)
    _, cluster = np.unique(key, axis=0, return_inverse=True)
    cluster = cluster.ravel()
    P = np.zeros((cluster.max() + 1, 3))
    np.add.at(P, cluster, V)
    P /= np.bincount(cluster)[:, None]
    F = cluster[np.asarray(template.faces)]
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    _, first = np.unique(np.sort(F, axis=1), axis=0, return_index=True)   # each triangle once, wound as it was
    return P, F[np.sort(first)]


def test_a_low_poly_body_is_fitted_and_rigged_per_vertex(model, template, tmp_path):
    from scapekit.rig import rig_scan

    P, F = _low_poly_body(template)
    path = tmp_path / "low-poly.ply"
    trimesh.Trimesh(P, F, process=False).export(path)
    scan = load_scan(path, units="m", up="y")
    n = len(scan.vertices)
    assert n < 2000 and np.median(scan.mesh.edges_unique_length) > 0.025
    fit = fit_scan(scan, model, options=FitOptions(max_rounds=8, min_rounds=4))
    assert fit.info["measured_points"] > 5 * n
    assert len(fit.residuals) == len(fit.scan_labels) == n
    assert fit.passed, fit.quality["reasons"]
    assert fit.stats["body_coverage"] > 0.99     # the surface between its vertices counts (on them alone: 0.97)
    rig = rig_scan(scan, fit, model)
    assert rig.weights.shape == (n, model.n_joints)


def test_a_mesh_of_too_few_vertices_is_refused_saying_how_many_it_needs(template, tmp_path):
    from scapekit.errors import BadInputError
    from scapekit.fit.fit import MIN_VERTICES

    P, F = _low_poly_body(template, cell=0.12)
    path = tmp_path / "tiny.ply"
    trimesh.Trimesh(P, F, process=False).export(path)
    scan = load_scan(path, units="m", up="y")
    assert len(scan.vertices) < MIN_VERTICES
    with pytest.raises(BadInputError, match=rf"{len(scan.vertices)} vertices are too few to fit a body \(need {MIN_VERTICES}\+\)"):
        fit_scan(scan)

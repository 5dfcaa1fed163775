"""scapekit.paper: each figure's numbers computed without drawing, on cases whose answer is
known, and one view table for every picture. The drawn figures: tests/test_figures.py."""

from types import SimpleNamespace

import numpy as np
import pytest

from scapekit.paper import (TEST_POSES, fig3_numbers, fig4_numbers, reshape_numbers, weight_errors)
from scapekit.paper.draw import _horizontal
from scapekit.viz.render import VIEWS, view_basis


def _reshape(before, asked, achieved):
    return SimpleNamespace(before=before, requested=asked, achieved=achieved)


def test_reshape_numbers_are_the_misses_the_held_moves_and_the_refusals():
    before = {"height": 170.0, "weight": 20.0, "hip": 34.0}
    taller = _reshape(before, {"height": 178.0, "weight": 20.0, "hip": 34.0},
                      {"height": 177.7, "weight": 20.1, "hip": 33.8})
    heavier = _reshape(before, {"height": 170.0, "weight": 24.0, "hip": 34.0},
                       {"height": 170.05, "weight": 24.4, "hip": 34.0})
    variants = [("taller", {"height": 8.0}, False, taller), ("heavier", {"weight": 4.0}, False, heavier),
                ("huge", {"weight": 40.0}, False, "outside the database")]
    measured = reshape_numbers(variants)
    n = measured.numbers
    assert n["max_error_named_cm"] == pytest.approx(0.4)        # heavier: 24.4 for 24
    assert n["max_change_held_cm"] == pytest.approx(0.2)        # taller: hip 34 -> 33.8
    assert n["n_refused"] == 1 and n["variants"][2] == {
        "label": "huge", "change_cm": {"weight": 40.0}, "correlated": False, "refused": "outside the database"}
    assert "2 variants: achieved within 0.40 cm" in n["summary"] and "1 refused" in n["summary"]
    assert [v[0] for v in measured.arrays["variants"]] == ["taller", "heavier"]  # what is drawn


def test_correlated_variants_do_not_count_as_held():
    before = {"height": 170.0, "leg_length": 80.0}
    free = _reshape(before, {"height": 178.0, "leg_length": 84.0}, {"height": 178.0, "leg_length": 84.0})
    n = reshape_numbers([("taller, legs follow", {"height": 8.0}, True, free)]).numbers
    assert n["max_error_named_cm"] == 0.0 and "max_change_held_cm" not in n


def _stages(n_verts=5, bone_names=("Root", "pelvis", "thigh_l", "index_01_l")):
    """A stand-in for PaperStages: truth and two rigs whose errors are known."""
    rng = np.random.default_rng(0)
    true_w = rng.dirichlet(np.ones(len(bone_names)), size=n_verts)
    true_joints = rng.normal(size=(len(bone_names), 3))
    exact = SimpleNamespace(weights=true_w.copy(), joints=true_joints + [0.003, 0.0, 0.004])  # 5 mm off
    swapped = SimpleNamespace(weights=true_w[:, ::-1].copy(), joints=true_joints)
    fit = SimpleNamespace(joints=true_joints + [0.0, 0.01, 0.0], stats={"mean_mm": 1.5}, passed=True)
    graded = np.array([i for i, n in enumerate(bone_names) if n != "Root" and not n.startswith("index")])
    return SimpleNamespace(rigs={"harmonic": exact, "barycentric": swapped}, true_weights=true_w,
                           true_joints=true_joints, fit=fit, bone_names=list(bone_names), graded=graded)


def test_weight_errors_are_half_l1_per_vertex():
    s = _stages()
    errors = weight_errors(s)
    assert errors["harmonic"] == {"mean": 0.0, "p99": 0.0}
    expected = 0.5 * np.abs(s.true_weights[:, ::-1] - s.true_weights).sum(axis=1)
    assert errors["barycentric"]["mean"] == pytest.approx(expected.mean())
    assert 0.0 < errors["barycentric"]["mean"] <= 1.0


def test_fig4_numbers_grade_only_the_body_joints():
    n = fig4_numbers(_stages()).numbers
    assert n["n_joints_graded"] == 2                       # pelvis, thigh_l: not Root, not a finger
    assert n["eq6_mean_mm"] == pytest.approx(5.0) and n["eq6_max_mm"] == pytest.approx(5.0)
    assert n["copied_mean_mm"] == pytest.approx(10.0)
    assert n["fit_passed"] is True and "eq. 6 joints 5.0 mm" in n["summary"]


def test_fig3_numbers_follow_the_component_without_drawing(model, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    measured = fig3_numbers(model, component=0, steps=(-2.0, 0.0, 2.0))
    n, a = measured.numbers, measured.arrays
    assert a["bodies"].shape == (3, len(model.template_vertices), 3) and a["joints"].shape[0] == 3
    assert n["component"] == 1 and list(n["steps_sigma"]) == [-2.0, 0.0, 2.0]
    stature = np.asarray(n["stature_m"])
    assert np.all(np.isfinite(stature)) and 1.0 < stature[1] < 2.2
    # the skeleton follows the body: the hip joints rise and fall with stature and stay at
    # mid-height of each body (a skeleton that stayed put would not)
    hips = np.asarray(n["hip_joint_height_m"])
    assert np.all(np.sign(np.diff(hips)) == np.sign(np.diff(stature)))
    assert np.all((0.35 < np.asarray(n["hip_height_over_stature"])) & (np.asarray(n["hip_height_over_stature"]) < 0.65))
    assert list(tmp_path.iterdir()) == []                   # nothing drawn, nothing written


def test_test_poses_are_named_radians():
    assert set(TEST_POSES) >= {"everything"} and all(len(v) == 3 for v in TEST_POSES.values())


def test_one_view_table_for_the_renderer_the_figures_and_plot_bodies():
    import scapekit.viz._figures as figures2d
    from scapekit.viz import plot_bodies

    assert not hasattr(figures2d, "VIEWS")  # no second table to disagree
    points = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for view in VIEWS:
        right, up, toward = view_basis(view)
        assert np.allclose(np.cross(right, up), toward) and np.allclose(up, [0, 1, 0])
        assert np.allclose(_horizontal(points, view), points @ right)
        plot_bodies(None, [np.array([[0, 0, 0], [0.1, 1.7, 0.0], [-0.1, 1.7, 0.1]])], np.array([[0, 1, 2]]),
                    view=view)
    # "side" is the body's left side (seen from +X): its front (+Z) is on the viewer's left
    assert _horizontal(np.array([[0.0, 0.0, 1.0]]), "side")[0] < 0
    assert _horizontal(np.array([[0.0, 0.0, 1.0]]), "right")[0] > 0
    with pytest.raises(ValueError, match="view should be one of"):
        plot_bodies(None, [np.zeros((3, 3))], np.array([[0, 1, 2]]), view="sideways")

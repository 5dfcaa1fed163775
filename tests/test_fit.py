import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from scapekit.fit import FitOptions, compatible_pairs, fit_points
from scapekit.fit.solver import (POSE_BONES, FitWeights, _pose_residuals, initial_params, posed_model,
                                 solve_pose, solve_shape, sparse_weights)
from scapekit.geometry import vertex_normals


@pytest.fixture(scope="module")
def jm(model):
    return model.to_jax()


@pytest.fixture(scope="module")
def pose_index(model):
    names = list(model.bone_names)
    return jnp.asarray([names.index(b) for b in POSE_BONES])


def _exact_pairs(vertices, normals, index):
    return (jnp.asarray(index), jnp.asarray(vertices[index]), jnp.asarray(normals[index]),
            jnp.ones(len(index)))


def test_compatible_pairs_reject_back_facing_points():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.5, 0.5, (2000, 2))
    top = np.c_[xy, np.full(2000, 0.005)]       # model: a sheet facing +z
    bottom = np.c_[xy, np.full(2000, -0.005)]   # scan: the other side of a 1 cm plate, facing -z
    up, down = np.tile([0, 0, 1.0], (2000, 1)), np.tile([0, 0, -1.0], (2000, 1))
    pairs = compatible_pairs(top, up, bottom, down, rng, n_model=256, n_scan=256)
    assert pairs.n_compatible == 0 and np.all(pairs.weight == 0)
    pairs = compatible_pairs(top, up, bottom, up, rng, n_model=256, n_scan=256)
    assert pairs.n_compatible == 2 * 200  # a tenth of 2000 on each side, all compatible
    assert np.all((pairs.weight > 0) <= (pairs.distance < 0.15))


def test_pairs_drawn_by_density_follow_it():
    """With a density the draw favours points in proportion to it: a half of the points
    carrying 9 parts of 10 of the weight gives ~90 % of a small draw."""
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.5, 0.5, (4000, 2))
    sheet, up = np.c_[xy, np.zeros(4000)], np.tile([0, 0, 1.0], (4000, 1))
    density = np.where(xy[:, 0] > 0, 9.0, 1.0)
    heavy = []
    for _ in range(20):
        pairs = compatible_pairs(sheet, up, sheet, up, rng, n_model=200, n_scan=200, fraction=0.05,
                                 model_density=density, scan_density=density)
        heavy.append(np.mean(xy[pairs.model_index[:200], 0] > 0))
        assert len(np.unique(pairs.model_index[:200])) == 200      # without replacement
    assert abs(np.mean(heavy) - 0.9) < 0.03
    uniform = compatible_pairs(sheet, up, sheet, up, rng, n_model=2000, n_scan=200, fraction=0.5)
    assert abs(np.mean(xy[uniform.model_index[:2000], 0] > 0) - 0.5) < 0.05


def test_pose_residual_gradients_match_finite_differences(model, jm, pose_index):
    rng = np.random.default_rng(1)
    params = initial_params(jm, len(pose_index), dtype=jnp.float64)
    params["pose"] = jnp.asarray(rng.normal(scale=0.2, size=(len(pose_index), 3)))
    params["betas"] = jnp.asarray(rng.normal(size=model.n_components))
    v, _ = posed_model(jm, pose_index, params)
    v = np.asarray(v)
    index = rng.choice(len(v), 300, replace=False)
    pairs = _exact_pairs(v + 0.01, vertex_normals(v, model.faces), index)
    rest = jm.mean_vertices[index] + jnp.tensordot(params["betas"], jm.basis[:, index], axes=1)
    joints = jm.mean_joints + jnp.tensordot(params["betas"], jm.joint_basis, axes=1)
    keys = ("rotation", "translation", "log_scale", "pose")
    y = {k: params[k] for k in keys}
    fixed = {k: params[k] for k in params if k not in keys}
    sigma = jnp.full((len(pose_index), 3), 0.6)
    args = (jm, pose_index, fixed, rest, joints, jm.weights[pairs[0]], pairs, FitWeights(), sigma)
    f = lambda yy: _pose_residuals(yy, args)  # noqa: E731
    J = jax.jacfwd(f)(y)
    h = 1e-6
    for key, where in [("rotation", (1,)), ("translation", (0,)), ("pose", (3, 2)), ("pose", (10, 0))]:
        e = jax.tree_util.tree_map(jnp.zeros_like, y)
        e[key] = e[key].at[where].set(h)
        plus = jax.tree_util.tree_map(lambda a, b: a + b, y, e)
        minus = jax.tree_util.tree_map(lambda a, b: a - b, y, e)
        fd = (f(plus) - f(minus)) / (2 * h)
        np.testing.assert_allclose(J[key][(slice(None),) + where], fd, rtol=1e-5, atol=1e-5)


def test_shape_step_recovers_shape_exactly_for_known_pose(model, jm, pose_index):
    """θ fixed makes eq. 5 linear in β: one solve lands on the truth (weak prior)."""
    rng = np.random.default_rng(2)
    truth = initial_params(jm, len(pose_index), dtype=jnp.float64)
    truth["pose"] = jnp.asarray(rng.normal(scale=0.2, size=(len(pose_index), 3)))
    truth["betas"] = jnp.asarray(rng.normal(size=model.n_components))
    truth["translation"] = jnp.asarray([0.1, -0.05, 0.2])
    v, _ = posed_model(jm, pose_index, truth)
    v = np.asarray(v)
    pairs = _exact_pairs(v, vertex_normals(v, model.faces), rng.choice(len(v), 3000, replace=False))
    start = {**truth, "betas": jnp.zeros(model.n_components), "translation": jnp.zeros(3)}
    out = solve_shape(jm, pose_index, start, pairs, sparse_weights(model.weights), FitWeights(betas=1e3))
    np.testing.assert_allclose(out["betas"], truth["betas"], atol=2e-3)
    np.testing.assert_allclose(out["translation"], truth["translation"], atol=1e-6)


def test_pose_step_recovers_a_known_pose(model, jm, pose_index):
    rng = np.random.default_rng(3)
    truth = initial_params(jm, len(pose_index), yaw=0.3, dtype=jnp.float64)
    truth["pose"] = jnp.asarray(rng.normal(scale=0.1, size=(len(pose_index), 3)))
    v, _ = posed_model(jm, pose_index, truth)
    v = np.asarray(v)
    pairs = _exact_pairs(v, vertex_normals(v, model.faces), np.arange(len(v))[::4])
    start = initial_params(jm, len(pose_index), yaw=0.2, dtype=jnp.float64)
    out, _ = solve_pose(jm, pose_index, start, pairs, sparse_weights(model.weights),
                        FitWeights(pose=100.0), 30)
    fitted, _ = posed_model(jm, pose_index, out)
    assert np.abs(np.asarray(fitted) - v).max() < 1e-4


def test_a_foot_past_its_range_of_motion_is_turned_back_onto_it_and_nothing_else_moves(model, pose_index):
    """The pose step's answer is projected onto the joint limits: a foot the pairs turned 115°
    round (a hem on the floor pulling at it) is turned back to its 75° about the same axis,
    and every bone inside its range keeps its θ bit for bit."""
    from scapekit.fit.skeleton import ROTATION_LIMITS, hold_in_range, solver_limits

    names = [model.bone_names[int(i)] for i in pose_index]
    limits = solver_limits(names)
    assert np.degrees(limits[names.index("foot_l")]) == ROTATION_LIMITS["foot"] == 75.0
    assert np.degrees(limits[names.index("head")]) == 80.0 and limits[names.index("thigh_l")] > 6.0
    rng = np.random.default_rng(5)
    pose = rng.normal(scale=0.3, size=(len(names), 3)).astype(np.float32)
    axis = np.array([0.6, 0.8, 0.0], np.float32)
    foot = names.index("foot_l")
    pose[foot] = np.radians(115.0) * axis
    held = np.asarray(hold_in_range(jnp.asarray(pose), jnp.asarray(limits, jnp.float32)))
    np.testing.assert_allclose(held[foot], np.radians(75.0) * axis, rtol=1e-6)
    inside = np.linalg.norm(pose, axis=1) <= limits
    assert inside.sum() == len(names) - 1 and np.array_equal(held[inside], pose[inside])


BETA_SCALE = 0.7


def _model_scan(model, jm, pose_index, seed, yaw):
    rng = np.random.default_rng(seed)
    truth = initial_params(jm, len(pose_index), yaw=yaw, dtype=jnp.float64)
    mild = np.zeros((len(pose_index), 3))
    names = [model.bone_names[int(i)] for i in pose_index]
    for bone in ("lowerarm_l", "lowerarm_r"):
        mild[names.index(bone), 0] = rng.uniform(0.1, 0.5)
    for bone in ("calf_l", "calf_r"):
        mild[names.index(bone), 0] = rng.uniform(0.0, 0.25)
    truth["pose"] = jnp.asarray(mild)
    truth["betas"] = jnp.asarray(rng.normal(scale=BETA_SCALE, size=model.n_components))
    v, j = posed_model(jm, pose_index, truth)
    v, j = np.array(v), np.array(j)
    shift = np.array([v[:, 0].mean(), v[:, 1].min(), v[:, 2].mean()])
    mesh = trimesh.Trimesh(v - shift, model.faces, process=False).subdivide()  # other topology
    return mesh, truth, j - shift


def test_fit_recovers_a_known_body_from_a_synthetic_scan(model, jm, pose_index):
    mesh, truth, joints = _model_scan(model, jm, pose_index, seed=4, yaw=2.0)
    points = np.asarray(mesh.vertices)
    params, history, info = fit_points(model, points, vertex_normals(points, np.asarray(mesh.faces)),
                                       options=FitOptions(max_rounds=14, min_rounds=6))
    fitted, fitted_joints = posed_model(jm, pose_index, params)
    from scapekit.fit import surface_distances

    d = surface_distances(points, np.asarray(fitted), model.faces)
    assert 1000 * d.mean() < 3.0
    assert 1000 * np.linalg.norm(np.asarray(fitted_joints) - joints, axis=1).mean() < 15.0
    assert abs(info["yaw_deg"] - np.degrees(2.0)) < 30 or abs(info["yaw_deg"] - np.degrees(2.0) + 360) < 30
    scored = [h["mean_pair_mm"] for h in history if "mean_pair_mm" in h]   # hypothesis and ICP rounds
    assert scored[-1] < scored[0]

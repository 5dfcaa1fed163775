import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from _stages import assert_same_stage
from scapekit.errors import BadInputError
from scapekit.geometry import PoissonReconstruction, linear_blend_skinning
from scapekit.model import ShapeModel, axis_angle_to_matrix, build_model


def _centred(solver, vertices):
    return vertices - solver.centroid(vertices)


def test_full_rank_pca_reproduces_its_training_set(model, database, template):
    solver = PoissonReconstruction(template.vertices, template.faces)
    betas = model.project(database.vertices)
    rebuilt = model.body(betas)
    for body, again in zip(database.vertices, rebuilt):
        # float32 features: reproduction to well under a micrometre
        np.testing.assert_allclose(_centred(solver, again), _centred(solver, body), atol=2e-6)


def test_components_are_ordered_and_explain_everything(model):
    assert np.all(np.diff(model.variances) <= 0)
    assert model.cumulative_explained_variance[-1] == pytest.approx(1.0)
    assert model.n_components == len(model.variances)  # explained=1.0 keeps every rank


def test_fewer_components_by_explained_variance(database, template):
    small = build_model(database, template=template, explained=0.9)
    assert small.n_components < database.n_bodies - 1
    assert small.cumulative_explained_variance[small.n_components - 1] >= 0.9
    assert small.cumulative_explained_variance[small.n_components - 2] < 0.9


def test_mvc_give_the_template_joints_exactly(model, template):
    rig = template.skeleton(model.skeleton)
    np.testing.assert_allclose(model.joint_regressor @ template.vertices, rig.heads(template.points), atol=1e-9)
    np.testing.assert_allclose(model.joint_regressor.sum(axis=1), 1.0, atol=1e-12)


def test_corrected_joints_beat_pure_mvc_on_held_out_bodies(database, template):
    from scapekit.database import synthesize_bodies

    held_out = synthesize_bodies(10, seed=99, template=template)
    m = build_model(database, template=template, explained=0.999)
    solver = PoissonReconstruction(template.vertices, template.faces)
    betas = m.project(held_out.vertices)
    errors = {}
    for corrected in (False, True):
        joints = m.joints(betas, corrected=corrected)
        shift = np.array([solver.centroid(b) - solver.centroid(v)
                          for b, v in zip(held_out.vertices, m.body(betas))])
        errors[corrected] = np.linalg.norm(joints + shift[:, None] - held_out.joints, axis=2).mean()
    assert errors[True] < errors[False]


def test_save_load_round_trip(model, tmp_path):
    path = model.save(tmp_path / "model.npz")
    back = ShapeModel.load(path)
    assert_same_stage(model, back)  # every field, by value and type
    assert not back.basis.flags.writeable  # memory-mapped, not read
    assert path.read_bytes() == back.to_bytes()  # deterministic


def test_load_rejects_other_files(tmp_path, database):
    path = database.save(tmp_path / "db.npz")
    with pytest.raises(BadInputError, match="database"):
        ShapeModel.load(path)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(BadInputError, match="junk"):
        ShapeModel.load(tmp_path / "junk.npz")


def test_build_rejects_bodies_of_another_topology(database, template):
    bad = database.subset(slice(0, 3))
    object.__setattr__(bad, "vertices", bad.vertices[:, :100])
    with pytest.raises(BadInputError, match="registered to the template"):
        build_model(bad, template=template)


def test_jax_rest_pose_matches_numpy(model):
    jm = model.to_jax()
    betas = np.linspace(-1, 1, model.n_components)
    verts, joints = jm(jnp.zeros((model.n_joints, 3)), jnp.asarray(betas))
    np.testing.assert_allclose(verts, model.body(betas), atol=1e-10)
    np.testing.assert_allclose(joints, model.joints(betas), atol=1e-10)


def test_jax_pose_matches_numpy_lbs(model):
    """Posing through the hierarchy equals eq. 2 with transforms composed by hand."""
    jm = model.to_jax()
    rng = np.random.default_rng(4)
    pose = rng.normal(scale=0.3, size=(model.n_joints, 3))
    betas = rng.normal(size=model.n_components)
    verts, posed_joints = jm(jnp.asarray(pose), jnp.asarray(betas))
    heads = model.joints(betas)
    C = model.rest_frames
    R_glob, t_glob = [], []
    for j, p in enumerate(model.parents):
        A = C[j] @ Rotation.from_rotvec(pose[j]).as_matrix() @ C[j].T
        R = A if p < 0 else R_glob[p] @ A
        h = heads[j] if p < 0 else R_glob[p] @ heads[j] + t_glob[p]
        R_glob.append(R)
        t_glob.append(h - R @ heads[j])
    expected = linear_blend_skinning(model.body(betas), model.weights, np.array(R_glob), np.array(t_glob))
    np.testing.assert_allclose(verts, expected, atol=1e-10)
    np.testing.assert_allclose(posed_joints, np.array(R_glob) @ heads[..., None][..., 0] if False else
                               np.einsum("jab,jb->ja", np.array(R_glob), heads) + np.array(t_glob), atol=1e-10)


def test_root_rotation_moves_the_body_rigidly(model):
    jm = model.to_jax()
    root = int(np.flatnonzero(model.parents < 0)[0])
    pose = np.zeros((model.n_joints, 3))
    pose[root] = [0.2, -0.4, 0.1]
    verts, _ = jm(jnp.asarray(pose), jnp.zeros(model.n_components))
    R = model.rest_frames[root] @ Rotation.from_rotvec(pose[root]).as_matrix() @ model.rest_frames[root].T
    h = model.joints()[root]
    np.testing.assert_allclose(verts, (model.body() - h) @ R.T + h, atol=1e-10)


def test_axis_angle_matches_scipy_and_is_smooth_at_zero():
    rng = np.random.default_rng(5)
    vecs = rng.normal(size=(20, 3))
    np.testing.assert_allclose(axis_angle_to_matrix(jnp.asarray(vecs)), Rotation.from_rotvec(vecs).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(axis_angle_to_matrix(jnp.zeros(3)), np.eye(3), atol=0)
    jac = jax.jacobian(axis_angle_to_matrix)(jnp.zeros(3))
    assert np.all(np.isfinite(jac))
    # d/dθ_x R at 0 is the generator [e_x]_×
    np.testing.assert_allclose(jac[..., 0], [[0, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


def test_model_gradients_match_finite_differences(model):
    jm = model.to_jax()
    rng = np.random.default_rng(6)
    pose0 = jnp.asarray(rng.normal(scale=0.2, size=(model.n_joints, 3)))
    betas0 = jnp.asarray(rng.normal(size=model.n_components))
    target = jnp.asarray(model.body() + 0.01)

    def loss(pose, betas):
        verts, joints = jm(pose, betas)
        return jnp.sum((verts - target) ** 2) + jnp.sum(joints**2)

    g_pose, g_betas = jax.grad(loss, argnums=(0, 1))(pose0, betas0)
    h = 1e-6
    for (j, k) in [(0, 0), (5, 1), (20, 2), (40, 0)]:
        e = jnp.zeros_like(pose0).at[j, k].set(h)
        fd = (loss(pose0 + e, betas0) - loss(pose0 - e, betas0)) / (2 * h)
        assert float(g_pose[j, k]) == pytest.approx(float(fd), rel=1e-5, abs=1e-7)
    for c in [0, 3, model.n_components - 1]:
        e = jnp.zeros_like(betas0).at[c].set(h)
        fd = (loss(pose0, betas0 + e) - loss(pose0, betas0 - e)) / (2 * h)
        assert float(g_betas[c]) == pytest.approx(float(fd), rel=1e-5, abs=1e-7)

"""Bone-heat weights (Baran & Popović 2007): valid weights, visibility, heat, messy scans."""

import numpy as np
import pytest
import trimesh

from scapekit.errors import BadInputError
from scapekit.rig import BoneHeatSolver, barycentric_weights, bone_heat_weights
from scapekit.rig.boneheat import SOURCE_FALLBACK, SOURCE_HEATED, segment_distances


def _check_valid(weights, n_verts, n_joints):
    assert weights.shape == (n_verts, n_joints)
    assert np.all(np.isfinite(weights))
    assert weights.min() >= 0.0 and weights.max() <= 1.0
    assert np.allclose(weights.sum(axis=1), 1.0, atol=1e-12)


def _tube(n_rings=101, sections=32, radius=0.05, length=1.0):
    """A closed tube along Z (rings of vertices, a centre vertex closing each end)."""
    angle = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    z = np.linspace(-length / 2, length / 2, n_rings)
    ring = np.stack([radius * np.cos(angle), radius * np.sin(angle), np.zeros(sections)], axis=1)
    V = np.concatenate([ring + [0, 0, zk] for zk in z] + [[[0, 0, z[0]], [0, 0, z[-1]]]])
    i, k = np.meshgrid(np.arange(n_rings - 1), np.arange(sections), indexing="ij")
    a, b = i * sections + k, i * sections + (k + 1) % sections
    F = [np.stack([a, b, b + sections], -1).reshape(-1, 3),
         np.stack([a, b + sections, a + sections], -1).reshape(-1, 3)]
    k = np.arange(sections)
    bottom, top, last = len(V) - 2, len(V) - 1, (n_rings - 1) * sections
    F += [np.stack([np.full(sections, bottom), (k + 1) % sections, k], 1),
          np.stack([np.full(sections, top), last + k, last + (k + 1) % sections], 1)]
    return V, np.concatenate(F)


@pytest.fixture(scope="module")
def tube():
    """A closed tube along Z, length 1 m, radius 5 cm, two bones end to end on its axis."""
    V, F = _tube()
    heads = np.array([[0.0, 0, -0.5], [0, 0, 0]])
    tails = np.array([[0.0, 0, 0], [0, 0, 0.5]])
    return V, F, heads, tails


def test_tube_is_closed_and_outward(tube):
    mesh = trimesh.Trimesh(tube[0], tube[1], process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0


def test_segment_distances_match_brute_force(rng):
    points = rng.normal(size=(50, 3))
    heads, tails = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    tails[3] = heads[3]  # a zero-length bone is its head
    distance, t = segment_distances(points, heads, tails)
    s = np.linspace(0.0, 1.0, 20001)
    for b in range(4):
        samples = heads[b] + s[:, None] * (tails[b] - heads[b])
        brute = np.linalg.norm(points[:, None] - samples[None], axis=2).min(axis=1)
        assert np.allclose(distance[:, b], brute, atol=1e-4)
        closest = heads[b] + t[:, b, None] * (tails[b] - heads[b])
        assert np.allclose(np.linalg.norm(points - closest, axis=1), distance[:, b], atol=1e-12)


def test_two_bones_in_a_tube(tube):
    V, F, heads, tails = tube
    result = bone_heat_weights(V, F, heads, tails)
    w = result.weights
    _check_valid(w, len(V), 2)
    z = V[:, 2]
    # each half follows its own bone; the blend is centred on the joint, by symmetry
    assert w[z < -0.15, 0].min() > 0.95 and w[z > 0.15, 1].min() > 0.95
    middle = np.abs(z) < 1e-9
    assert middle.sum() > 0 and np.allclose(w[middle], 0.5, atol=0.02)
    # the weight of the lower bone falls monotonically along the tube, the same all round
    wall = w[:-2, 0].reshape(101, 32)
    assert np.all(np.diff(wall, axis=0) <= 1e-9) and np.allclose(wall, wall[:, :1], atol=1e-9)
    # every vertex of a convex tube sees its nearest bone
    assert np.all(result.source == SOURCE_HEATED) and result.report["n_fallback"] == 0
    assert np.array_equal(result.nearest_bone[z < -0.01], np.zeros((z < -0.01).sum(), int))
    assert result.report["factorization"] in ("cholespy", "splu")


def test_more_heat_follows_the_nearest_bone(tube):
    V, F, heads, tails = tube
    soft = bone_heat_weights(V, F, heads, tails).weights
    hard = bone_heat_weights(V, F, heads, tails, heat_constant=1e4).weights
    z = V[:, 2]
    away = np.abs(z) > 0.02
    nearest = (z > 0).astype(int)
    # as c grows, (L + c M H) w = c M H p drives w to p (the nearest bone's indicator)
    assert np.abs(hard[away, nearest[away]] - 1).max() < 0.05
    blend = np.abs(z) < 0.1
    assert np.abs(hard[blend] - 0.5).mean() > np.abs(soft[blend] - 0.5).mean()


def test_a_hidden_bone_gives_no_heat():
    """A thick box next to a thin one: the thick box's facing side is nearer the thin box's
    bone, which its own surface hides; the thick box must take its own bone only."""
    thick = trimesh.creation.box(extents=(0.2, 0.2, 0.6)).subdivide().subdivide().subdivide()
    thin = trimesh.creation.box(extents=(0.02, 0.02, 0.6)).subdivide().subdivide().subdivide()
    # slightly turned and offset, so that no segment runs exactly through a grid edge
    thin.apply_transform(trimesh.transformations.rotation_matrix(0.05, (0.3, 0.2, 1.0)))
    thin.apply_translation((0.12, 0.0031, 0.0017))
    V = np.concatenate([thick.vertices, thin.vertices])
    F = np.concatenate([thick.faces, thin.faces + len(thick.vertices)])
    heads = np.array([[0.0, 0, -0.25], [0.12, 0, -0.25]])
    tails = np.array([[0.0, 0, 0.25], [0.12, 0, 0.25]])
    n_thick = len(thick.vertices)
    distance, _ = segment_distances(V[:n_thick], heads, tails)
    assert (distance[:, 1] < distance[:, 0]).sum() > 50  # the trap is set
    result = bone_heat_weights(V, F, heads, tails)
    _check_valid(result.weights, len(V), 2)
    assert np.all(result.nearest_bone[:n_thick] == 0) and np.all(result.nearest_bone[n_thick:] == 1)
    assert np.allclose(result.weights[:n_thick, 0], 1.0, atol=1e-6)
    assert np.allclose(result.weights[n_thick:, 1], 1.0, atol=1e-6)


def test_bone_heat_on_the_template(template):
    skeleton = template.skeleton("game_engine")
    V, F = template.vertices, template.faces
    W = skeleton.weights.toarray()
    heads, tails = skeleton.heads(template.points), skeleton.tails(template.points)
    deform = W.sum(axis=0) > 0
    result = bone_heat_weights(V, F, heads, tails, deform=deform)
    _check_valid(result.weights, len(V), len(heads))
    assert np.all(result.weights[:, ~deform] == 0)
    r = result.report
    # the mouth cavity, nostrils and ears hide the head bone from ~10% of the vertices, which
    # take their weights from their neighbours (the diffusion), as Pinocchio intends
    assert r["n_visible"] > 0.85 * len(V) and r["n_fallback"] == 0
    # the heated vertices' largest weight is mostly their own heat source
    heated = result.source == SOURCE_HEATED
    own = result.weights[heated].argmax(axis=1) == result.nearest_bone[heated]
    assert own.mean() > 0.8
    # not the artist's weights, but the same body parts (a bone's region, broadly)
    assert (result.weights.argmax(axis=1) == W.argmax(axis=1)).mean() > 0.6
    print(f"\nbone heat on the template: {r['seconds']:.2f} s (visibility {r['visibility_seconds']:.2f} s, "
          f"{r['n_rays']} segments; factor + solve {r['solve_seconds']:.2f} s); argmax agrees with "
          f"the template weights on {100 * (result.weights.argmax(1) == W.argmax(1)).mean():.0f}%")


def test_islands_without_heat_get_the_fallback(tube):
    V, F, heads, tails = tube
    n = len(V)
    # a zero-area triangle (collinear points) and a vertex in no triangle: no heat can reach them
    extra_v = np.array([[1.0, 0, 0.3], [1.01, 0, 0.3], [1.02, 0, 0.3], [2.0, 0, 0.3]])
    Vm = np.concatenate([V, extra_v])
    Fm = np.concatenate([F, [[n, n + 1, n + 2]]])
    result = bone_heat_weights(Vm, Fm, heads, tails)
    _check_valid(result.weights, len(Vm), 2)
    far = np.arange(n, n + 4)
    assert np.all(result.source[far] == SOURCE_FALLBACK)
    assert np.array_equal(result.weights[far], np.array([[0.0, 1]] * 4))  # nearest bone: the upper
    assert result.report["n_degenerate_faces"] == 1 and result.report["n_fallback"] == 4
    # with the fitted model, the fallback is the barycentric baseline
    model_w = np.stack([V[:, 2] < 0, V[:, 2] >= 0], axis=1).astype(float)
    result = bone_heat_weights(Vm, Fm, heads, tails, model_vertices=V, model_faces=F,
                               model_weights=model_w)
    _check_valid(result.weights, len(Vm), 2)
    assert np.allclose(result.weights[far], barycentric_weights(Vm[far], V, F, model_w), atol=1e-12)
    # the tube itself is unharmed by the junk
    assert np.allclose(result.weights[:n], bone_heat_weights(V, F, heads, tails).weights, atol=1e-8)


def test_bone_heat_rejects_bad_input(tube):
    V, F, heads, tails = tube
    with pytest.raises(BadInputError, match="same shape"):
        bone_heat_weights(V, F, heads, tails[:1])
    with pytest.raises(BadInputError, match="deform"):
        bone_heat_weights(V, F, heads, tails, deform=[False, False])
    with pytest.raises(BadInputError, match="faces"):
        bone_heat_weights(V, F + len(V), heads, tails)
    with pytest.raises(BadInputError, match="model_weights"):
        bone_heat_weights(V, F, heads, tails, model_vertices=V, model_faces=F,
                          model_weights=np.ones((len(V), 3)))


def test_solver_prepared_once_gives_the_one_shot_weights_for_each_skeleton(tube):
    """BoneHeatSolver(V, F).solve(...) is bone_heat_weights(V, F, ...), skeleton after skeleton,
    and the split point follows the joint."""
    V, F, heads, tails = tube
    solver = BoneHeatSolver(V, F)
    assert solver.n_islands == 1 and solver.n_degenerate_faces == 0
    for joint in (-0.2, 0.0, 0.25):
        moved_heads, moved_tails = heads.copy(), tails.copy()
        moved_heads[1, 2] = moved_tails[0, 2] = joint
        for options in ({}, {"heat_constant": 4.0}, {"deform": [False, True]}):
            solved = solver.solve(moved_heads, moved_tails, **options)
            once = bone_heat_weights(V, F, moved_heads, moved_tails, **options)
            assert np.array_equal(solved.weights, once.weights)
            assert np.array_equal(solved.source, once.source)
            assert np.array_equal(solved.nearest_bone, once.nearest_bone)
        weights = solver.solve(moved_heads, moved_tails).weights
        _check_valid(weights, len(V), 2)
        half = np.abs(weights[:, 0] - 0.5) < 0.1  # the blend zone sits at the joint
        assert abs(np.median(V[half, 2]) - joint) < 0.03


def test_solver_rejects_bad_input(tube):
    V, F, heads, tails = tube
    with pytest.raises(BadInputError, match="faces"):
        BoneHeatSolver(V, F + len(V))
    with pytest.raises(BadInputError, match="factorization"):
        BoneHeatSolver(V, F, factorization="qr")
    solver = BoneHeatSolver(V, F)
    with pytest.raises(BadInputError, match="heat_constant"):
        solver.solve(heads, tails, heat_constant=0.0)
    with pytest.raises(BadInputError, match="same shape"):
        solver.solve(heads, tails[:1])

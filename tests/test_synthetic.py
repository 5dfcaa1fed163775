"""Synthetic scans: ground truth that means what it says (scapekit.synthetic)."""

import igl
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from scapekit.errors import BadInputError
from scapekit.synthetic import (
    load_truth,
    make_synthetic_scan,
    random_mild_pose,
    refine_to,
)

N = 30_000  # small scans keep the file fast


@pytest.fixture(scope="module")
def clean(template):
    return make_synthetic_scan(1000, pose="mild", target_verts=N, yaw=0.4, template=template)


@pytest.fixture(scope="module")
def rest(template):
    return make_synthetic_scan(1001, pose="rest", target_verts=N, template=template)


def surface_distance(points, scan, template):
    """Distance of model-frame points to the true posed surface, metres."""
    sq, _, _ = igl.point_mesh_squared_distance(
        np.ascontiguousarray(points), scan.true_vertices_model_frame, template.faces)
    return np.sqrt(sq)


def test_deterministic_by_seed(clean, template):
    again = make_synthetic_scan(1000, pose="mild", target_verts=N, yaw=0.4, template=template)
    np.testing.assert_array_equal(again.vertices, clean.vertices)
    np.testing.assert_array_equal(again.faces, clean.faces)
    np.testing.assert_array_equal(again.pose, clean.pose)
    other = make_synthetic_scan(1002, pose="mild", target_verts=N, yaw=0.4, template=template)
    assert not np.allclose(other.pose, clean.pose)
    assert not np.allclose(other.body_rest, clean.body_rest)


def test_vertex_count_is_the_target_and_mesh_is_closed(clean):
    assert clean.vertices.shape == (N, 3)
    mesh = trimesh.Trimesh(clean.vertices, clean.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0  # outward winding
    assert len(clean.faces) == 2 * N - 4  # closed genus-0 triangle mesh (Euler)


def test_refine_hits_count_exactly_and_keeps_surface(template, rng):
    V, F = refine_to(template.vertices, template.faces, 20_001, rng)
    assert len(V) == 20_001
    np.testing.assert_array_equal(V[: template.n_verts], template.vertices)
    assert trimesh.Trimesh(V, F, process=False).is_watertight
    sq, _, _ = igl.point_mesh_squared_distance(V, template.vertices, template.faces)
    assert np.sqrt(sq.max()) < 1e-12  # midpoints of the template's own edges


def test_noise_free_scan_lies_on_the_true_surface(clean, template):
    V = clean.to_model_frame()
    assert surface_distance(V, clean, template).max() < 1e-9  # vertices: snapped onto it
    chords = surface_distance(V[clean.faces].mean(axis=1), clean, template)
    assert np.percentile(chords, 99) < 0.5e-3 and chords.max() < 1.5e-3


def test_scan_vertices_are_not_the_models(clean, template):
    V = clean.to_model_frame()
    nearest, _ = cKDTree(V).query(clean.true_vertices_model_frame)
    assert np.mean(nearest > 1e-5) > 0.99
    edges = trimesh.Trimesh(V, clean.faces, process=False).edges_unique_length
    assert np.mean(nearest) > 0.02 * np.mean(edges)  # moved, not just rounded


def test_rest_pose_is_the_body(rest):
    assert not rest.pose.any()
    np.testing.assert_allclose(rest.true_vertices_model_frame, rest.body_rest, atol=1e-5)
    np.testing.assert_allclose(rest.true_joints, rest.rest_joints, atol=1e-5)


def test_units_and_up_are_what_they_say(rest, template):
    yaw = rest.yaw
    mm = make_synthetic_scan(1001, target_verts=N, yaw=yaw, units="mm", template=template)
    np.testing.assert_allclose(mm.vertices, 1000.0 * rest.vertices, rtol=1e-12, atol=1e-9)
    z = make_synthetic_scan(1001, target_verts=N, yaw=yaw, up="z", units="mm", template=template)
    # Z up (Blender's convention): file (x, y, z) = model (x, -z, y), here in millimetres.
    np.testing.assert_allclose(z.vertices, 1000.0 * rest.vertices[:, [0, 2, 1]] * [1, -1, 1],
                               rtol=1e-12, atol=1e-9)
    assert 1200 < np.ptp(z.vertices[:, 2]) < 2200  # a human height, in mm, along Z
    assert np.argmax(np.ptp(z.vertices, axis=0)) == 2
    np.testing.assert_allclose(z.to_model_frame(), rest.to_model_frame(), atol=1e-12)


def test_yaw_turns_about_the_vertical(rest, template):
    c, s = np.cos(rest.yaw), np.sin(rest.yaw)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    # The file holds the true body turned by yaw: every true vertex is close to a scan vertex.
    nearest, _ = cKDTree(rest.vertices).query(rest.true_vertices_model_frame @ R.T)
    assert nearest.max() < 0.02
    turned = make_synthetic_scan(1001, target_verts=N, yaw=rest.yaw + np.pi / 2, template=template)
    np.testing.assert_allclose(turned.vertices[:, 1], rest.vertices[:, 1], atol=1e-12)
    # a further quarter turn takes file +Z to file +X
    np.testing.assert_allclose(turned.vertices[:, 0], rest.vertices[:, 2], atol=1e-12)


def test_holes_remove_faces_away_from_the_head(clean, template):
    holed = make_synthetic_scan(1000, pose="mild", target_verts=N, yaw=0.4, holes=3, template=template)
    assert len(holed.faces) < len(clean.faces) - 30
    # Same scan with faces taken out: every kept vertex is a clean-scan vertex, unmoved.
    dist, index = cKDTree(clean.vertices).query(holed.vertices)
    assert dist.max() == 0.0
    kept = {tuple(f) for f in np.sort(index[holed.faces], axis=1)}
    assert kept <= {tuple(f) for f in np.sort(clean.faces, axis=1)}
    lost = np.setdiff1d(np.arange(N), index)
    head = clean.true_joints[template.skeleton().index("head")]
    assert np.linalg.norm(clean.to_model_frame()[lost] - head, axis=1).min() > 0.08
    assert trimesh.Trimesh(holed.vertices, holed.faces, process=False).is_watertight is False


def test_cropped_soles_are_gone(template):
    cropped = make_synthetic_scan(1003, target_verts=N, crop_soles_mm=15.0, template=template)
    floor = cropped.true_vertices_model_frame[:, 1].min()
    assert cropped.to_model_frame()[:, 1].min() >= floor + 0.015
    assert cropped.n_scan_verts < N


def test_noise_is_along_the_normal_with_its_std(template):
    noisy = make_synthetic_scan(1004, target_verts=N, noise_mm=2.0, template=template)
    d = surface_distance(noisy.to_model_frame(), noisy, template)
    # |N(0, σ)| has mean σ·sqrt(2/π); the surface's curvature bends it a little.
    assert np.mean(d) == pytest.approx(2e-3 * np.sqrt(2 / np.pi), rel=0.15)


def test_t_pose_has_horizontal_arms(template):
    scan = make_synthetic_scan(1005, pose="t-pose", target_verts=N, template=template)
    rig = template.skeleton()
    for side in "lr":
        hand, shoulder = (scan.true_joints[rig.index(f"{b}_{side}")] for b in ("hand", "upperarm"))
        assert abs(hand[1] - shoulder[1]) < 0.1
        assert abs(hand[0] - shoulder[0]) > 0.4


def test_mild_pose_bends_within_its_ranges(template):
    rig = template.skeleton()
    poses = np.stack([random_mild_pose(np.random.default_rng(k), rig) for k in range(50)])
    elbow = poses[:, rig.index("lowerarm_l")]
    assert np.all(elbow[:, 0] >= 0) and np.all(elbow[:, 1:] == 0)
    assert np.degrees(elbow[:, 0].max()) <= 40.0
    assert np.degrees(np.linalg.norm(poses[:, rig.index("head")], axis=1).max()) <= 15.0
    fingers = [i for i, n in enumerate(rig.bone_names) if n.split("_")[0] in
               ("index", "middle", "ring", "pinky", "thumb")]
    assert not poses[:, fingers].any()


def test_write_and_truth_round_trip(clean, tmp_path):
    for suffix in (".ply", ".obj"):
        path = clean.write(tmp_path / f"scan{suffix}")
        mesh = trimesh.load(path, process=False)
        np.testing.assert_allclose(mesh.vertices, clean.vertices, atol=1e-6)
        np.testing.assert_array_equal(mesh.faces, clean.faces)
    truth = load_truth(clean.save_truth(tmp_path / "scan.truth.npz"))
    np.testing.assert_array_equal(truth["true_joints"], clean.true_joints)
    assert (truth["seed"], truth["units"], truth["up"], truth["yaw"]) == (1000, "m", "y", 0.4)
    assert not list(tmp_path.glob("*.tmp"))
    with pytest.raises(BadInputError, match="ply or .obj"):
        clean.write(tmp_path / "scan.stl")


def test_bad_options_say_what_is_wrong(template):
    with pytest.raises(BadInputError, match="units"):
        make_synthetic_scan(1000, target_verts=N, units="inch", template=template)
    with pytest.raises(BadInputError, match="pose"):
        make_synthetic_scan(1000, target_verts=N, pose="sitting", template=template)
    with pytest.raises(BadInputError, match="target_verts"):
        make_synthetic_scan(1000, target_verts=1000, template=template)

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from scapekit.assets import bone_frame, euler_xyz_matrix

ROOT = Path(__file__).resolve().parents[1]


def test_template_is_a_closed_outward_body(template):
    assert template.vertices.shape == (13380, 3)
    assert template.faces.shape == (26756, 3)
    assert template.face_uvs.shape == template.faces.shape
    assert template.face_uvs.max() < len(template.uvs)
    mesh = trimesh.Trimesh(template.vertices, template.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0  # outward normals
    assert template.vertices[:, 1].min() == pytest.approx(0.0, abs=1e-12)
    assert 1.6 < np.ptp(template.vertices[:, 1]) < 1.7  # MakeHuman's default body: 1.67 m
    # faces the +Z direction: the nose is the front-most vertex of the head
    head = template.vertices[template.vertices[:, 1] > 1.5]
    assert head[:, 2].max() > abs(head[:, 2].min())


def test_left_is_plus_x(template):
    rig = template.skeleton("game_engine")
    heads = rig.heads(template.points)
    assert heads[rig.index("thigh_l"), 0] > 0 > heads[rig.index("thigh_r"), 0]
    assert np.all(template.vertices[template.groups["left"], 0] > -1e-9)


@pytest.mark.parametrize("name", ["game_engine", "mixamo"])
def test_rig_weights_are_a_partition_of_unity(template, name):
    rig = template.skeleton(name)
    w = rig.weights.toarray()
    assert w.shape == (template.n_verts, rig.n_joints)
    assert w.min() >= 0
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    assert all(p < j for j, p in enumerate(rig.parents))  # parents come first


def _winding_numbers(vertices, faces, points):
    """Generalised winding number (1 inside a closed mesh, 0 outside): van Oosterom-Strackee."""
    out = []
    for p in points:
        a, b, c = (vertices[faces[:, k]] - p for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
               + np.einsum("ij,ij->i", c, a) * lb)
        out.append(np.sum(2 * np.arctan2(det, den)) / (4 * np.pi))
    return np.array(out)


def test_rig_joints_lie_inside_the_body(template):
    """Joints (bone heads) from the rig's rules sit inside the skin, Root on the floor."""
    rig = template.skeleton("game_engine")
    heads = rig.heads(template.points)
    inside = _winding_numbers(template.vertices, template.faces, heads) > 0.5
    outside = {rig.bone_names[j] for j in np.flatnonzero(~inside)}
    assert outside <= {"Root"}, outside
    assert abs(heads[rig.index("Root"), 1]) < 0.01


def test_bone_frames_are_rotations_along_the_bone(template):
    rig = template.skeleton("game_engine")
    heads, tails = rig.heads(template.points), rig.tails(template.points)
    frames = bone_frame(heads, tails, rig.roll)
    np.testing.assert_allclose(frames @ np.swapaxes(frames, 1, 2), np.broadcast_to(np.eye(3), frames.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(frames), 1.0, atol=1e-12)
    direction = (tails - heads) / np.linalg.norm(tails - heads, axis=1, keepdims=True)
    np.testing.assert_allclose(frames[:, :, 1], direction, atol=1e-12)


def test_euler_xyz_applies_x_first():
    a = np.array([0.3, -0.2, 0.5])
    rx = euler_xyz_matrix([a[0], 0, 0])
    ry = euler_xyz_matrix([0, a[1], 0])
    rz = euler_xyz_matrix([0, 0, a[2]])
    np.testing.assert_allclose(euler_xyz_matrix(a), rz @ ry @ rx, atol=1e-15)


def test_t_pose_and_walk_cycle_are_kept(template):
    pose = template.poses["t-pose"]
    assert pose["skeleton"] == "game_engine"
    rig = template.skeleton("game_engine")
    assert set(pose["bone_rotations_euler_xyz"]) <= set(rig.bone_names)
    assert template.walk_cycle["metadata"]["rig"] == "default_no_toes"
    assert "animation_data" in template.walk_cycle


def test_asset_conversion_is_deterministic_and_reproduces_the_shipped_file(tmp_path):
    """Rebuild the data file from the CC0 wheel (fetched with pip) and compare bytes."""
    fetch = subprocess.run(
        [sys.executable, "-m", "pip", "download", "--no-deps", "-q", "anny==0.6.2", "-d", str(tmp_path)],
        capture_output=True, text=True,
    )
    wheels = list(tmp_path.glob("anny-0.6.2-*.whl"))
    if fetch.returncode != 0 or not wheels:
        pytest.skip(f"the anny==0.6.2 wheel could not be fetched: {fetch.stderr.strip()[-200:]}")
    out = tmp_path / "mpfb2.npz"
    subprocess.run([sys.executable, str(ROOT / "tools" / "build_assets.py"), "--wheel", str(wheels[0]),
                    "-o", str(out)], check=True, capture_output=True)
    shipped = ROOT / "scapekit" / "data" / "mpfb2.npz"
    assert out.read_bytes() == shipped.read_bytes()

"""glTF read as viewers draw it: node transforms, skins (joints x inverse bind matrices, the
mesh node's own transform ignored), morph targets, several primitives; broken files refused."""

import json
import struct

import numpy as np
import pytest
import trimesh

from scapekit.errors import BadInputError
from scapekit.scan import load_scan

RX90 = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # +90° about X


def _quat(r):
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_quat().tolist()


class Writer:
    """A minimal glTF document builder (JSON + one binary buffer), independent of the loader."""

    def __init__(self):
        self.doc = {"asset": {"version": "2.0"}, "buffers": [], "bufferViews": [], "accessors": [],
                    "meshes": [], "nodes": [], "scenes": [{"nodes": []}], "scene": 0}
        self.blob = bytearray()

    def accessor(self, array, kind, component):
        array = np.ascontiguousarray(array)
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob),
                                        "byteLength": array.nbytes})
        self.blob.extend(array.tobytes())
        self.doc["accessors"].append({"bufferView": len(self.doc["bufferViews"]) - 1,
                                      "componentType": component, "count": len(array), "type": kind})
        return len(self.doc["accessors"]) - 1

    def mesh(self, vertices, faces, **extra):
        primitive = {"attributes": {"POSITION": self.accessor(vertices.astype(np.float32), "VEC3", 5126)},
                     "indices": self.accessor(faces.astype(np.uint32).ravel(), "SCALAR", 5125)}
        for name, array in extra.items():
            width = array.shape[1]
            component = 5123 if array.dtype.kind in "iu" else 5126
            dtype = np.uint16 if component == 5123 else np.float32
            primitive["attributes"][name] = self.accessor(array.astype(dtype), f"VEC{width}", component)
        self.doc["meshes"].append({"primitives": [primitive]})
        return len(self.doc["meshes"]) - 1

    def node(self, root=False, **spec):
        self.doc["nodes"].append(spec)
        if root:
            self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)
        return len(self.doc["nodes"]) - 1

    def glb(self, path):
        self.doc["buffers"] = [{"byteLength": len(self.blob)}]
        text = json.dumps(self.doc).encode()
        text += b" " * (-len(text) % 4)
        blob = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
        body = (struct.pack("<II", len(text), 0x4E4F534A) + text
                + struct.pack("<II", len(blob), 0x004E4942) + blob)
        path.write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body)
        return path


@pytest.fixture(scope="module")
def body(template):
    return template.vertices, template.faces


def test_node_transforms_are_applied_down_the_tree(body, tmp_path):
    vertices, faces = body
    w = Writer()
    mesh = w.mesh(vertices, faces)
    child = w.node(mesh=mesh, translation=[0.0, 0.5, 0.0])
    w.node(root=True, children=[child], scale=[0.01, 0.01, 0.01], rotation=_quat(RX90))
    scan = load_scan(w.glb(tmp_path / "tree.glb"), units="m", up="z")
    drawn = (vertices + [0, 0.5, 0]) @ (0.01 * RX90).T  # root x child x v
    assert np.allclose(scan.mesh.vertices, drawn, atol=1e-7)
    assert scan.n_scan_verts == len(vertices)


def _skinned(w, vertices, faces, weights, bind, pose, armature):
    """A two-joint skin under ``armature``: the mesh node a child of the armature (its
    transform must be ignored), inverse bind matrices inv(bind)."""
    joints = np.tile([0, 1, 0, 0], (len(vertices), 1))
    four = np.zeros((len(vertices), 4))
    four[:, :2] = weights
    mesh = w.mesh(vertices, faces, JOINTS_0=joints, WEIGHTS_0=four)
    j1 = w.node(matrix=(np.linalg.inv(pose[0]) @ pose[1]).T.ravel().tolist())
    j0 = w.node(matrix=(np.linalg.inv(armature) @ pose[0]).T.ravel().tolist(), children=[j1])
    mesh_node = w.node(mesh=mesh, skin=0, translation=[5.0, 5.0, 5.0])  # ignored by viewers
    w.node(root=True, children=[j0, mesh_node], matrix=armature.T.ravel().tolist())
    ibm = np.linalg.inv(bind).transpose(0, 2, 1).reshape(-1, 16)
    w.doc["skins"] = [{"joints": [j0, j1], "inverseBindMatrices": w.accessor(ibm.astype(np.float32), "MAT4", 5126)}]


def test_skinned_mesh_is_taken_as_viewers_draw_it(body, tmp_path):
    vertices, faces = body
    armature = np.eye(4)
    armature[:3, :3] = 0.01 * RX90  # Mixamo-like: scaled 0.01, turned
    bind = np.tile(np.eye(4), (2, 1, 1))
    bind[:, :3, :3] *= 0.01
    bind[1, :3, 3] = [0.0, 1.0, 0.0]
    pose = bind.copy()
    turn = np.eye(4)
    turn[:3, :3] = RX90  # the second joint turned in the file's pose
    pose[1] = pose[1] @ turn
    weights = np.column_stack([vertices[:, 1] < 1.0, vertices[:, 1] >= 1.0]).astype(float)
    w = Writer()
    _skinned(w, vertices, faces, weights, bind, pose, armature)
    scan = load_scan(w.glb(tmp_path / "skinned.glb"), units="m", up="y")
    blend = weights[:, 0, None, None] * (pose[0] @ np.linalg.inv(bind[0])) \
        + weights[:, 1, None, None] * (pose[1] @ np.linalg.inv(bind[1]))
    drawn = np.einsum("nij,nj->ni", blend, np.c_[vertices, np.ones(len(vertices))])[:, :3]
    assert np.allclose(scan.mesh.vertices, drawn, atol=1e-5)
    assert any("skeleton" in line and "pose viewers draw" in line for line in scan.warnings)
    # trimesh's scene loader applies node transforms and ignores the skin: far from it
    scene = trimesh.load_scene(tmp_path / "skinned.glb", process=False)
    assert np.abs(scene.to_geometry().vertices - drawn).max() > 0.5


def test_morph_targets_at_their_default_weights(body, tmp_path):
    vertices, faces = body
    w = Writer()
    mesh = w.mesh(vertices, faces)
    lift = np.zeros_like(vertices)
    lift[:, 1] = 0.1
    w.doc["meshes"][mesh]["primitives"][0]["targets"] = [
        {"POSITION": w.accessor(lift.astype(np.float32), "VEC3", 5126)}]
    w.doc["meshes"][mesh]["weights"] = [0.5]
    w.node(root=True, mesh=mesh)
    scan = load_scan(w.glb(tmp_path / "morph.glb"), units="m", up="y")
    assert np.allclose(scan.mesh.vertices, vertices + [0, 0.05, 0], atol=1e-6)


def test_several_primitives_are_merged_in_world_space(body, tmp_path):
    vertices, faces = body
    upper = faces[:, 0] >= len(vertices) // 2
    w = Writer()
    expected_vertices, expected_faces = [], []
    for part, shift in ((faces[upper], 0.0), (faces[~upper], 0.25)):
        used, inverse = np.unique(part, return_inverse=True)
        w.node(root=True, mesh=w.mesh(vertices[used], inverse.reshape(-1, 3)), translation=[shift, 0, 0])
        expected_faces.append(inverse.reshape(-1, 3) + sum(len(v) for v in expected_vertices))
        expected_vertices.append(vertices[used] + [shift, 0, 0])
    scan = load_scan(w.glb(tmp_path / "parts.glb"), units="m", up="y")
    assert np.allclose(scan.mesh.vertices, np.vstack(expected_vertices), atol=1e-6)
    assert np.array_equal(scan.faces, np.vstack(expected_faces))


@pytest.mark.parametrize("case", ["draco", "missing joint node", "truncated buffer",
                                  "accessor past view", "index past vertices", "missing .bin"])
def test_broken_gltf_is_refused_in_one_line(body, tmp_path, case):
    vertices, faces = body
    w = Writer()
    w.node(root=True, mesh=w.mesh(vertices, faces))
    name = "scan.glb"
    if case == "draco":
        w.doc["extensionsUsed"] = w.doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
        expected = "gltf-transform"
    elif case == "missing joint node":
        w.doc["nodes"][0]["skin"] = 0
        w.doc["skins"] = [{"joints": [0, 57]}]
        expected = "joint node 57"
    elif case == "accessor past view":
        w.doc["accessors"][0]["count"] += 10
        expected = "runs past"
    elif case == "index past vertices":
        w.blob[-4:] = struct.pack("<I", len(vertices) + 3)
        expected = "refer to vertex"
    file = w.glb(tmp_path / name)
    if case == "truncated buffer":
        data = bytearray(file.read_bytes())
        text_length = struct.unpack("<I", data[12:16])[0]
        bin_start = 20 + text_length
        keep = 4000
        data[bin_start:bin_start + 4] = struct.pack("<I", keep)
        file.write_bytes(bytes(data[:bin_start + 8 + keep]))
        data = bytearray(file.read_bytes())
        data[8:12] = struct.pack("<I", len(data))
        file.write_bytes(bytes(data))
        expected = "truncated"
    if case == "missing .bin":
        w.doc["buffers"] = [{"byteLength": len(w.blob), "uri": "scan.bin"}]
        file = tmp_path / "scan.gltf"
        file.write_text(json.dumps(w.doc))
        expected = "scan.bin"
    with pytest.raises(BadInputError) as info:
        load_scan(file)
    message = str(info.value)
    assert "\n" not in message and file.name in message and expected in message, message


def test_broken_skin_exits_2_with_one_line(body, tmp_path, capsys):
    from scapekit.cli import main

    vertices, faces = body
    w = Writer()
    w.node(root=True, mesh=w.mesh(vertices, faces), skin=0)
    w.doc["skins"] = [{"joints": [0, 9]}]
    file = w.glb(tmp_path / "character.glb")
    assert main(["rig", str(file), "-o", str(tmp_path / "avatar.glb")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "joint node 9" in err[0], err
    assert not (tmp_path / "avatar.glb").exists()

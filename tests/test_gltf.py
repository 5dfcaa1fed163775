"""glTF export: round trips through pygltflib and the Khronos glTF-Validator.

The validator runs in Node from ``tools/`` (``tools/package.json`` pins ``gltf-validator``,
``tools/package-lock.json`` locks it). ``.ci/run`` installs Node.js and npm (Debian's) and runs
``npm ci --prefix tools``; elsewhere the tests run ``npm ci`` themselves when the validator is
not installed. Without Node.js or npm, or when npm cannot install it, the validator tests skip
outside CI and fail under ``CI=true`` (``tests/_ci.py``, the browser tests' rule).
"""

import json
import os
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from _ci import missing as _missing
from scapekit.errors import BadInputError
from scapekit.export import read_glb_skin, write_glb

TOOLS = Path(__file__).resolve().parents[1] / "tools"
NETWORK_ERRORS = ("ENOTFOUND", "EAI_AGAIN", "ECONNREFUSED", "ECONNRESET", "ETIMEDOUT",
                  "ENETUNREACH", "EHOSTUNREACH", "ERR_SOCKET_TIMEOUT", "network")


# --------------------------------------------------------------------------------------------
# Fixtures


@pytest.fixture(scope="module")
def avatar(template):
    """The game_engine-rigged template as write_glb's keyword arguments (plus its frames)."""
    from scapekit.assets import bone_frame

    rig = template.skeleton("game_engine")
    heads = rig.heads(template.points)
    frames = bone_frame(heads, rig.tails(template.points), rig.roll)
    # Per-vertex UVs: the UV of one face corner that references the vertex.
    uv_of_vertex = np.zeros(template.n_verts, dtype=np.int64)
    uv_of_vertex[template.faces.ravel()] = template.face_uvs.ravel()
    return dict(
        vertices=template.vertices, faces=template.faces, bone_names=rig.bone_names,
        parents=rig.parents, joint_positions=heads, weights=rig.weights,
        uvs=template.uvs[uv_of_vertex], frames=frames,
    )


def _mesh(avatar):
    return {k: avatar[k] for k in ("vertices", "faces", "bone_names", "parents",
                                   "joint_positions", "weights")}


def _texture():
    from PIL import Image

    y, x = np.mgrid[0:256, 0:256]
    rgb = np.stack([x, y, (x ^ y) & 0xFF], axis=-1).astype(np.uint8)
    return Image.fromarray(rgb)


def _arm_animation(avatar, degrees=45.0):
    """upperarm_l turning ``degrees`` about its local Z over 1 s (3 keys) on top of its rest
    local rotation, and the Root bobbing 2 cm."""
    names, parents, frames = avatar["bone_names"], avatar["parents"], avatar["frames"]
    j = names.index("upperarm_l")
    rest_local = frames[parents[j]].T @ frames[j]
    angles = np.radians([0.0, degrees / 2, degrees])
    keys = Rotation.from_matrix(rest_local[None] @ Rotation.from_rotvec(
        np.outer(angles, [0.0, 0.0, 1.0])).as_matrix()).as_quat()
    root = avatar["joint_positions"][0]
    return {"name": "wave", "times": [0.0, 0.5, 1.0], "rotations": {"upperarm_l": keys},
            "translations": {"Root": root + [[0, 0, 0], [0, 0.02, 0], [0, 0, 0]]}}


def _rest_matrices(rotations, positions):
    m = np.zeros((len(positions), 4, 4))
    m[:, :3, :3], m[:, :3, 3], m[:, 3, 3] = rotations, positions, 1.0
    return m


def _top_k_dense(weights, k=4):
    dense = weights.toarray() if hasattr(weights, "toarray") else np.asarray(weights, float)
    out = np.zeros_like(dense)
    keep = np.argsort(-dense, axis=1, kind="stable")[:, :k]
    rows = np.arange(len(dense))[:, None]
    out[rows, keep] = dense[rows, keep]
    return out / out.sum(axis=1, keepdims=True)


def _skin_dense(back, n_joints):
    dense = np.zeros((len(back["joints"]), n_joints))
    np.add.at(dense, (np.arange(len(dense))[:, None], back["joints"]), back["weights"])
    return dense


def _toy(**overrides):
    """A two-bone strip: 6 vertices, 4 triangles, bone 1 above bone 0."""
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 2, 0], [1, 2, 0]], float)
    faces = np.array([[0, 1, 3], [0, 3, 2], [2, 3, 5], [2, 5, 4]])
    w = np.array([[1, 0], [1, 0], [0.5, 0.5], [0.5, 0.5], [0, 1], [0, 1]], float)
    args = dict(vertices=vertices, faces=faces, bone_names=["hip", "chest"], parents=[-1, 0],
                joint_positions=[[0.5, 0, 0], [0.5, 1, 0]], weights=w)
    args.update(overrides)
    return args


# --------------------------------------------------------------------------------------------
# Round trips


def test_round_trip_mesh_skeleton_and_skin(avatar, tmp_path):
    out = write_glb(tmp_path / "avatar.glb", **_mesh(avatar), uvs=avatar["uvs"])
    assert out == tmp_path / "avatar.glb"
    back = read_glb_skin(out)

    np.testing.assert_array_equal(back["positions"], avatar["vertices"].astype(np.float32))
    np.testing.assert_array_equal(back["faces"], avatar["faces"])
    np.testing.assert_allclose(back["uvs"], avatar["uvs"], atol=1e-6)
    assert back["bone_names"] == tuple(avatar["bone_names"])
    np.testing.assert_array_equal(back["parents"], avatar["parents"])
    np.testing.assert_allclose(back["joint_positions"], avatar["joint_positions"], atol=1e-9)
    np.testing.assert_allclose(back["joint_rotations"], np.broadcast_to(np.eye(3), (53, 3, 3)))

    rest = _rest_matrices(back["joint_rotations"], back["joint_positions"])
    np.testing.assert_allclose(back["inverse_bind_matrices"] @ rest,
                               np.broadcast_to(np.eye(4), rest.shape), atol=1e-6)
    assert (back["inverse_bind_matrices"][:, 3] == [0, 0, 0, 1]).all()

    joints, weights = back["joints"], back["weights"]
    assert joints.shape == weights.shape == (len(avatar["vertices"]), 4)
    assert ((weights > 0).sum(axis=1) <= 4).all()
    np.testing.assert_allclose(weights.sum(axis=1, dtype=np.float64), 1.0, atol=1e-6)
    assert (joints[weights == 0] == 0).all()  # unused slots: joint 0, weight 0
    np.testing.assert_allclose(_skin_dense(back, 53), _top_k_dense(avatar["weights"]), atol=1e-6)
    assert avatar["weights"].getnnz(axis=1).max() > 4  # the test really truncates

    normals = back["normals"].astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    assert back["animations"] == [] and back["n_animation_channels"] == 0


def test_skinned_mesh_node_sits_at_the_root_untransformed(avatar, tmp_path):
    import pygltflib

    gltf = pygltflib.GLTF2.load_binary(write_glb(tmp_path / "a.glb", **_mesh(avatar)))
    (mesh_node,) = [i for i, n in enumerate(gltf.nodes) if n.mesh is not None]
    node = gltf.nodes[mesh_node]
    assert node.skin == 0 and node.matrix is None
    assert node.translation is None and node.rotation is None and node.scale is None
    assert mesh_node in gltf.scenes[gltf.scene].nodes
    assert all(mesh_node not in (n.children or []) for n in gltf.nodes)
    skin = gltf.skins[0]
    assert skin.skeleton == 0 and gltf.nodes[0].name == "Root"
    assert [gltf.nodes[j].name for j in skin.joints] == list(avatar["bone_names"])
    assert gltf.asset.generator == "scapekit"


def test_bone_rotations_are_recovered_from_the_hierarchy(avatar, tmp_path):
    frames = avatar["frames"]
    back = read_glb_skin(write_glb(tmp_path / "r.glb", **_mesh(avatar), bone_rotations=frames))
    np.testing.assert_allclose(back["joint_rotations"], frames, atol=1e-9)
    np.testing.assert_allclose(back["joint_positions"], avatar["joint_positions"], atol=1e-9)
    rest = _rest_matrices(frames, avatar["joint_positions"])
    np.testing.assert_allclose(back["inverse_bind_matrices"] @ rest,
                               np.broadcast_to(np.eye(4), rest.shape), atol=1e-6)


def test_animation_round_trip(avatar, tmp_path):
    clip = _arm_animation(avatar)
    out = write_glb(tmp_path / "anim.glb", **_mesh(avatar), bone_rotations=avatar["frames"],
                    animations=[clip])
    back = read_glb_skin(out)
    assert back["n_animation_channels"] == 2
    (anim,) = back["animations"]
    assert anim["name"] == "wave"
    np.testing.assert_array_equal(anim["times"], np.float32([0.0, 0.5, 1.0]))
    keys = anim["rotations"]["upperarm_l"]
    dots = np.abs(np.sum(keys * clip["rotations"]["upperarm_l"], axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-6)  # same rotations (q and -q alike)
    np.testing.assert_allclose(anim["translations"]["Root"], clip["translations"]["Root"],
                               atol=1e-6)
    # The last key turns the bone 45 degrees away from its rest local rotation.
    j = avatar["bone_names"].index("upperarm_l")
    parent = back["parents"][j]
    rest_local = Rotation.from_matrix(back["joint_rotations"][parent].T
                                      @ back["joint_rotations"][j])
    turn = Rotation.from_quat(keys[-1]) * rest_local.inv()
    assert np.degrees(turn.magnitude()) == pytest.approx(45.0, abs=1e-4)


def test_flat_strip_normals_and_colours(tmp_path):
    colours = np.linspace(0, 1, 18).reshape(6, 3)
    back = read_glb_skin(write_glb(tmp_path / "toy.glb", **_toy(), vertex_colors=colours))
    np.testing.assert_allclose(back["normals"], np.tile([0, 0, 1], (6, 1)), atol=1e-7)
    np.testing.assert_allclose(back["colors"], colours, atol=1e-7)
    np.testing.assert_allclose(back["joint_positions"], [[0.5, 0, 0], [0.5, 1, 0]])
    bytes_back = read_glb_skin(write_glb(tmp_path / "toy8.glb", **_toy(),
                                         vertex_colors=(colours * 255).astype(np.uint8)))
    np.testing.assert_array_equal(bytes_back["colors"], (colours * 255).astype(np.uint8))


def test_max_influences_and_weightless_vertices(tmp_path):
    w = np.array([[0.6, 0.4], [1, 0], [0.5, 0.5], [0, 0], [0, 1], [0.3, 0.7]], float)
    with pytest.warns(UserWarning, match="1 vertices have no skin weight"):
        out = write_glb(tmp_path / "one.glb", **_toy(weights=w), max_influences=1)
    back = read_glb_skin(out)
    np.testing.assert_array_equal(back["joints"][:, 0], [0, 0, 0, 0, 1, 1])
    np.testing.assert_array_equal(back["weights"], np.tile([1, 0, 0, 0], (6, 1)))


# --------------------------------------------------------------------------------------------
# Files: determinism, atomicity, errors


def test_same_inputs_same_bytes_and_no_temporary_files(avatar, tmp_path):
    kwargs = dict(**_mesh(avatar), bone_rotations=avatar["frames"], uvs=avatar["uvs"],
                  texture=_texture(), animations=[_arm_animation(avatar)])
    first = write_glb(tmp_path / "a.glb", **kwargs).read_bytes()
    second = write_glb(tmp_path / "b.glb", **kwargs).read_bytes()
    assert first == second
    assert sorted(os.listdir(tmp_path)) == ["a.glb", "b.glb"]
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "a.glb").stat().st_mode & 0o777 == 0o666 & ~umask


def test_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_glb(tmp_path / "x.glb", **_toy())
    assert os.listdir(tmp_path) == []


def test_missing_folder_is_reported_before_any_work(tmp_path):
    target = tmp_path / "nowhere" / "a.glb"
    # Every other input is invalid too: the folder check must come first.
    message = r"cannot write .*a\.glb: folder .*nowhere does not exist"
    with pytest.raises(BadInputError, match=message):
        write_glb(target, vertices=None, faces=None, bone_names=None, parents=None,
                  joint_positions=None, weights=None)
    assert not target.parent.exists()


@pytest.mark.parametrize("overrides, message", [
    (dict(vertices=np.zeros((6, 2))), r"vertices should be an \(n_verts, 3\) float array"),
    (dict(vertices=np.full((6, 3), np.nan)), "vertices contain .*NaN"),
    (dict(faces=[[0, 1, 9]]), "faces index vertices outside 0..5"),
    (dict(faces=np.full((2, 3), 0.5)), r"faces should be an \(n_faces, 3\) integer array"),
    (dict(parents=[1, -1]), "parents should list each bone's parent before it"),
    (dict(parents=[-1, 0, 0]), r"parents should be an \(2,\) integer array"),
    (dict(bone_names=["hip", "hip"]), "bone_names should be unique"),
    (dict(joint_positions=[[0, 0, 0]]), r"joint_positions should be an \(n_joints, 3\) float array"),
    (dict(weights=-np.ones((6, 2))), "weights should be non-negative"),
    (dict(weights=np.ones((5, 2))), r"weights should be an \(n_verts, n_joints\) float array"),
    (dict(bone_rotations=np.ones((2, 3, 3))), r"bone_rotations\[0\] is not a rotation matrix"),
    (dict(max_influences=5), "max_influences should be an integer from 1 to 4"),
    (dict(texture=np.zeros((4, 4, 3), np.uint8)), "a texture needs per-vertex uvs"),
    (dict(vertex_colors=np.full((6, 3), 2.0)), r"float vertex_colors should lie in \[0, 1\]"),
    (dict(animations=[{"name": "a", "times": [0, 1], "rotations": {"knee": [[0, 0, 0, 1]] * 2}}]),
     "animates 'knee', which is not a bone"),
    (dict(animations=[{"name": "a", "times": [0, 0], "rotations": {"hip": [[0, 0, 0, 1]] * 2}}]),
     "strictly increasing"),
    (dict(animations=[{"name": "a", "times": [0, 1], "rotations": {"hip": [[0, 0, 0, 1]] * 3}}]),
     r"rotations\['hip'\] should be an \(n_keys, 4\) float array"),
    (dict(animations=[{"name": "a", "times": [0, 1], "rotations": {"hip": [[0, 0, 0, 0]] * 2}}]),
     "zero quaternion"),
    (dict(animations=[{"name": "a", "times": [0, 1], "scales": {}}]), "unknown keys"),
])
def test_bad_inputs_raise_one_line_errors(tmp_path, overrides, message):
    with pytest.raises(BadInputError, match=message) as info:
        write_glb(tmp_path / "bad.glb", **_toy(**overrides))
    assert "\n" not in str(info.value)
    assert os.listdir(tmp_path) == []


def test_animation_quaternions_are_normalized(tmp_path):
    clip = {"name": "turn", "times": [0, 1], "rotations": {"chest": [[0, 0, 0, 2], [0, 0, 3, 3]]}}
    back = read_glb_skin(write_glb(tmp_path / "q.glb", **_toy(), animations=[clip]))
    keys = back["animations"][0]["rotations"]["chest"]
    np.testing.assert_allclose(keys, [[0, 0, 0, 1], [0, 0, 0.5 ** 0.5, 0.5 ** 0.5]], atol=1e-7)


# --------------------------------------------------------------------------------------------
# Khronos glTF-Validator


def _pinned_validator():
    """The gltf-validator version ``tools/package.json`` pins."""
    return json.loads((TOOLS / "package.json").read_text())["dependencies"]["gltf-validator"]


def _installed_validator():
    """The gltf-validator version in ``tools/node_modules``, or None when it is not there."""
    manifest = TOOLS / "node_modules" / "gltf-validator" / "package.json"
    return json.loads(manifest.read_text())["version"] if manifest.is_file() else None


def _ensure_validator():
    """Node's path once the pinned validator is installed (by ``npm ci`` from the lock file
    when it is not); skips outside CI and fails under ``CI=true`` when that cannot be done."""
    node = shutil.which("node")
    if node is None:
        _missing("the glTF-Validator needs Node.js: node is not on PATH (apt-get install nodejs npm)")
    if _installed_validator() == _pinned_validator():
        return node
    npm = shutil.which("npm")
    if npm is None:
        _missing("the glTF-Validator is not installed in tools/ and npm is not on PATH to install it "
                 "(apt-get install npm; npm ci --prefix tools)")
    command = [npm, "ci", "--prefix", str(TOOLS), "--no-audit", "--no-fund"]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        _missing("npm ci --prefix tools timed out (could npm reach its registry?)")
    if done.returncode != 0:
        log = done.stdout + done.stderr
        lines = [line for line in log.splitlines() if any(c in line for c in NETWORK_ERRORS)]
        if lines:
            _missing(f"npm could not reach its registry to install gltf-validator ({lines[0].strip()})")
        raise RuntimeError(f"{' '.join(command)} failed:\n{log}")
    assert _installed_validator() == _pinned_validator(), "npm ci did not install the pinned validator"
    return node


def _break_weights(path):
    """Halve every skin weight in place, so rows sum to 0.5: a file the validator must reject."""
    import pygltflib

    gltf = pygltflib.GLTF2.load_binary(path)
    accessor = gltf.accessors[gltf.meshes[0].primitives[0].attributes.WEIGHTS_0]
    view = gltf.bufferViews[accessor.bufferView]
    blob = bytearray(gltf.binary_blob())
    start = view.byteOffset + accessor.byteOffset
    weights = np.frombuffer(blob, np.float32, accessor.count * 4, start) * np.float32(0.5)
    blob[start:start + weights.nbytes] = weights.tobytes()
    gltf.set_binary_blob(bytes(blob))
    path.write_bytes(b"".join(gltf.save_to_bytes()))
    return path


@pytest.fixture(scope="module")
def validator_reports(avatar, tmp_path_factory):
    """Khronos validator reports for a textured, a vertex-coloured and an animated avatar."""
    node = _ensure_validator()
    folder = tmp_path_factory.mktemp("validate")
    mesh = _mesh(avatar)
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no weightless vertices on the template
        files = {
            "textured": write_glb(folder / "textured.glb", **mesh, uvs=avatar["uvs"],
                                  texture=_texture(), bone_rotations=avatar["frames"]),
            "vertex_coloured": write_glb(
                folder / "coloured.glb", **mesh,
                vertex_colors=rng.integers(0, 256, (len(avatar["vertices"]), 3), dtype=np.uint8)),
            "animated": write_glb(folder / "animated.glb", **mesh, uvs=avatar["uvs"],
                                  bone_rotations=avatar["frames"],
                                  animations=[_arm_animation(avatar)]),
        }
    files["two_roots"] = write_glb(folder / "two_roots.glb", **_toy(parents=[-1, -1]))
    files["broken"] = _break_weights(write_glb(folder / "broken.glb", **_toy()))
    done = subprocess.run([node, str(TOOLS / "gltf_validate.mjs"), *map(str, files.values())],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode in (0, 1), done.stderr
    reports = dict(zip(files, json.loads(done.stdout), strict=True))
    assert {r["validatorVersion"] for r in reports.values()} == {_pinned_validator()}
    return reports


@pytest.mark.parametrize("case", ["textured", "vertex_coloured", "animated"])
def test_khronos_validator_finds_no_errors(validator_reports, case):
    report = validator_reports[case]
    issues = report["issues"]
    print(f"\nglTF-Validator {report['validatorVersion']} on {case}: {issues['numErrors']} errors, "
          f"{issues['numWarnings']} warnings, {issues['numInfos']} infos, "
          f"{issues['numHints']} hints")
    for message in issues["messages"]:
        print(f"  [{message['severity']}] {message['code']} at {message.get('pointer')}: "
              f"{message['message']}")
    errors = [m for m in issues["messages"] if m["severity"] == 0]
    assert issues["numErrors"] == 0, errors
    info = report["info"]
    assert info["hasSkins"] and info["maxInfluences"] == 4
    assert info["totalVertexCount"] == 13380 and info["totalTriangleCount"] == 26756
    assert info["hasTextures"] == (case == "textured")
    assert info["animationCount"] == (case == "animated")


def test_khronos_validator_rejects_a_broken_skin(validator_reports):
    """The harness is not vacuous: weights summing to 0.5 are errors."""
    issues = validator_reports["broken"]["issues"]
    codes = {m["code"] for m in issues["messages"] if m["severity"] == 0}
    assert issues["numErrors"] > 0 and "ACCESSOR_WEIGHTS_NON_NORMALIZED" in codes, codes


def test_khronos_validator_accepts_a_skeleton_with_two_roots(validator_reports):
    assert validator_reports["two_roots"]["issues"]["numErrors"] == 0


def test_two_roots_get_a_common_armature_node(tmp_path):
    import pygltflib

    out = write_glb(tmp_path / "two.glb", **_toy(parents=[-1, -1]))
    gltf = pygltflib.GLTF2.load_binary(out)
    armature = gltf.nodes[gltf.skins[0].skeleton]
    assert armature.children == [0, 1] and armature.mesh is None
    back = read_glb_skin(out)
    np.testing.assert_array_equal(back["parents"], [-1, -1])
    np.testing.assert_allclose(back["joint_positions"], [[0.5, 0, 0], [0.5, 1, 0]])

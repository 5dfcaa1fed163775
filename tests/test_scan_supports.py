"""Supports under the feet (floor, turntable, plinth) are found and removed, no body vertex
with them; other formats: COLLADA, converters named for FBX and Blender files, a known height."""

import numpy as np
import pytest
import trimesh

from scapekit.errors import BadInputError
from scapekit.scan import load_scan

Z_UP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # model (x, y, z) -> file (x, -z, y)


def _grid(size, n, y):
    u = np.linspace(-size / 2, size / 2, n + 1)
    xx, zz = np.meshgrid(u, u)
    vertices = np.column_stack([xx.ravel(), np.full(xx.size, y), zz.ravel()])
    i = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    return vertices, np.concatenate([np.column_stack([i, i + n + 1, i + 1]),
                                     np.column_stack([i + 1, i + n + 1, i + n + 2])])


def _support(kind, top):
    if kind == "floor":
        return _grid(2.2, 30, top - 0.0005)  # wider than the body is tall
    if kind == "turntable":
        disc = trimesh.creation.cylinder(radius=0.45, height=0.03, sections=64)
        return disc.vertices @ Z_UP + [0, top - 0.015, 0], disc.faces
    box = trimesh.creation.box(extents=(0.6, 0.3, 0.6)).subdivide().subdivide()
    return np.asarray(box.vertices) + [0, top - 0.15, 0], np.asarray(box.faces)


@pytest.mark.parametrize("kind", ["floor", "turntable", "plinth"])
@pytest.mark.parametrize("up", ["y", "z"])
def test_support_is_removed_and_no_body_vertex_with_it(template, tmp_path, kind, up):
    body, faces = template.vertices, template.faces
    top = float(body[:, 1].min())
    sv, sf = _support(kind, top)
    vertices = np.vstack([body, sv])
    if up == "z":
        vertices = vertices @ Z_UP.T
    file = tmp_path / f"{kind}.ply"
    trimesh.Trimesh(vertices * 100, np.vstack([faces, sf + len(body)]), process=False).export(file)
    scan = load_scan(file)
    assert (scan.units, scan.up) == ("cm", up)
    assert scan.support is not None and scan.support.kind == kind
    assert np.array_equal(scan.source_index, np.arange(len(body)))  # every body vertex, only them
    assert np.array_equal(scan.faces, faces)
    assert scan.height == pytest.approx(np.ptp(body[:, 1]), abs=1e-6)  # the body's, not the plinth's
    assert scan.vertices[:, 1].min() == pytest.approx(0.0, abs=1e-12)  # soles on the floor
    assert scan.support.top == pytest.approx(0.0, abs=0.002)
    assert any(f"a {kind} under the feet ({len(sv):,} vertices)" in w for w in scan.warnings)
    # normals still point out of the body (a big floor does not swing the winding test)
    assert scan.normals[np.argmax(scan.vertices[:, 1]), 1] > 0.5
    if kind == "floor":  # without the support search a floor is a second body-sized piece
        with pytest.raises(BadInputError, match="big object"):
            load_scan(file, find_supports=False)
    else:
        kept = load_scan(file, find_supports=False)
        assert kept.support is None and kept.n_scan_verts == len(vertices)


def test_bare_body_has_no_support(template, tmp_path):
    file = tmp_path / "bare.ply"
    trimesh.Trimesh(template.vertices, template.faces, process=False).export(file)
    scan = load_scan(file)
    assert scan.support is None and scan.source_index is None


def test_support_written_unskinned_beside_the_avatar(tmp_path):
    import pygltflib

    from scapekit.export import read_glb_skin, write_glb

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    floor = {"vertices": np.array([[-1, 0, -1], [1, 0, -1], [0, 0, 1.0]]), "faces": [[0, 2, 1]],
             "uvs": None, "vertex_colors": None, "name": "scan floor"}
    out = write_glb(tmp_path / "a.glb", v, [[0, 1, 2]], bone_names=["root"], parents=[-1],
                    joint_positions=[[0, 0, 0]], weights=np.ones((3, 1)), static=floor)
    gltf = pygltflib.GLTF2.load_binary(out)
    static = [n for n in gltf.nodes if n.name == "scan floor"]
    assert len(static) == 1 and static[0].skin is None and static[0].mesh == 1
    assert gltf.nodes.index(static[0]) in gltf.scenes[0].nodes
    assert read_glb_skin(out)["positions"].shape == (3, 3)  # the skinned mesh is still found


def test_collada_with_declared_unit_and_up(template, tmp_path):
    mesh = trimesh.Trimesh(10.0 * template.vertices @ Z_UP.T, template.faces, process=False)
    text = trimesh.exchange.dae.export_collada(mesh).decode()
    text = text.replace("<up_axis>Y_UP</up_axis>", '<unit meter="0.1"/><up_axis>Z_UP</up_axis>')
    file = tmp_path / "body.dae"
    file.write_text(text)
    scan = load_scan(file)
    assert (scan.units, scan.up, scan.detected["units"]) == ("dm", "z", "file")
    assert scan.n_scan_verts == template.n_verts and np.array_equal(scan.faces, template.faces)
    assert np.allclose(scan.frame.to_scan(scan.vertices), mesh.vertices, atol=1e-5)


def test_known_height_sets_the_scale(template, tmp_path):
    file = tmp_path / "tiny.ply"
    trimesh.Trimesh(template.vertices * 0.0113, template.faces, process=False).export(file)
    with pytest.raises(BadInputError, match=r"height_cm= \(--height CM\)"):
        load_scan(file)  # human in no unit: the message names units and the height
    scan = load_scan(file, height_cm=172.5)
    assert scan.height == pytest.approx(1.725, abs=1e-9) and scan.detected["units"] == "height"
    for bad in ({"height_cm": 1.8}, {"height_cm": 180, "units": "m"}, {"height_cm": float("nan")}):
        with pytest.raises(BadInputError, match="height_cm"):
            load_scan(file, **bad)


@pytest.mark.parametrize("name, head, converter", [
    ("avatar.fbx", b"Kaydara FBX Binary  \x00\x1a\x00", "FBX2glTF"),
    ("avatar.fbx", b"; FBX 7.4.0 project file\n", "FBX2glTF"),
    ("scene.blend", b"BLENDER-v402REND", "export_scene.gltf"),
    ("scan.obj", b"Kaydara FBX Binary  \x00\x1a\x00", "FBX2glTF"),  # content wins over the name
    ("scene.usdz", b"PK\x03\x04", "Blender"),
])
def test_unreadable_formats_name_their_converter(tmp_path, name, head, converter):
    file = tmp_path / name
    file.write_bytes(head + bytes(200))
    with pytest.raises(BadInputError) as info:
        load_scan(file)
    message = str(info.value)
    assert "\n" not in message and name in message and converter in message, message


def test_support_found_beside_flat_and_repeated_triangles(template, tmp_path):
    """The support search runs on the usable triangles; a file whose faces also hold flat and
    repeated ones (so the two lists differ in length) must still give the support mesh
    (found by the fuzzer: an IndexError where the usable-face mask indexed the file's faces)."""
    body, faces = template.vertices, template.faces
    sv, sf = _support("plinth", float(body[:, 1].min()))
    extra = np.array([[0, 0, 1], faces[0], faces[1][::-1]])  # flat, repeated, repeated reversed
    all_faces = np.vstack([extra, faces, sf + len(body)])
    file = tmp_path / "plinth-extra.ply"
    trimesh.Trimesh(np.vstack([body, sv]) * 100, all_faces, process=False).export(file)
    scan = load_scan(file)
    assert scan.support is not None and scan.support.kind == "plinth"
    assert np.array_equal(scan.source_index, np.arange(len(body)))
    assert scan.support.faces.max() < len(scan.support.vertices)
    assert len(scan.support.faces) == len(sf)

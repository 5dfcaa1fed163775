"""load_scan: formats round-trip, units and up axis are found, bad files fail in one line."""

import hashlib

import numpy as np
import pytest
import trimesh
from PIL import Image

from scapekit.errors import BadInputError
from scapekit.scan import Scan, ScanFrame, load_scan

# File rotations taking the template's +Y to each up axis (inverses of what load_scan applies).
RX90 = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # +90° about X: +Y -> +Z
UP_ROTATIONS = {
    "y": np.eye(3),
    "-y": RX90 @ RX90,
    "z": RX90,
    "-z": RX90.T,
    "x": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),  # -90° about Z: +Y -> +X
}


@pytest.fixture(scope="module")
def body(template):
    """The template as a per-vertex textured and coloured mesh (one UV per vertex)."""
    uvs = np.zeros((template.n_verts, 2))
    uvs[template.faces.ravel()] = template.uvs[template.face_uvs.ravel()]
    rng = np.random.default_rng(7)
    colors = rng.integers(0, 256, (template.n_verts, 4), dtype=np.uint8)
    colors[:, 3] = 255
    image = Image.fromarray(rng.integers(0, 256, (16, 16, 3), dtype=np.uint8))
    return template.vertices, template.faces, uvs, colors, image


def textured(vertices, faces, uvs, image, factor=(1.0, 1.0, 1.0, 1.0)):
    """A textured mesh whose base colour is the image times ``factor`` (white: the image)."""
    material = trimesh.visual.material.PBRMaterial(baseColorTexture=image, baseColorFactor=list(factor))
    visual = trimesh.visual.TextureVisuals(uv=uvs, material=material)
    return trimesh.Trimesh(vertices, faces, visual=visual, process=False)


def write_ply(path, vertices, faces, colors=None, encoding="binary"):
    mesh = trimesh.Trimesh(vertices, faces, vertex_colors=colors, process=False)
    path.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding=encoding))
    return path


def digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def surface_centroid(vertices, faces):
    tri = vertices[faces]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return area @ tri.mean(axis=1) / area.sum()


# --- formats --------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", [".obj", ".glb"])
def test_textured_round_trip_keeps_order_uvs_and_texture(body, tmp_path, suffix):
    vertices, faces, uvs, _, image = body
    file = tmp_path / f"body{suffix}"
    textured(vertices, faces, uvs, image).export(file)
    before = digest(tmp_path)
    scan = load_scan(file)
    assert digest(tmp_path) == before  # nothing written or changed next to the scan
    assert scan.n_scan_verts == len(vertices) and np.array_equal(scan.faces, faces)
    assert np.allclose(scan.frame.to_scan(scan.vertices), vertices, atol=1e-6)
    assert np.allclose(scan.mesh.vertices, vertices, atol=1e-6)  # the file's frame, untouched
    assert np.allclose(scan.uvs, uvs, atol=1e-6)
    assert np.array_equal(np.asarray(scan.texture.convert("RGB")), np.asarray(image))
    assert scan.vertex_colors is None and not scan.is_point_cloud
    assert (scan.units, scan.up) == ("m", "y")


def test_binary_ply_keeps_vertex_colours(body, tmp_path):
    vertices, faces, _, colors, _ = body
    scan = load_scan(write_ply(tmp_path / "body.ply", vertices, faces, colors))
    assert np.allclose(scan.frame.to_scan(scan.vertices), vertices, atol=1e-6)
    assert np.array_equal(scan.vertex_colors, colors)
    assert scan.uvs is None and scan.texture is None


@pytest.mark.parametrize("suffix", [".off", ".stl"])
def test_plain_formats_round_trip(body, tmp_path, suffix):
    vertices, faces = body[:2]
    file = tmp_path / f"body{suffix}"
    trimesh.Trimesh(vertices, faces, process=False).export(file)
    scan = load_scan(file)
    # STL stores every triangle corner on its own; the order of the corners is kept.
    expected = vertices[faces].reshape(-1, 3) if suffix == ".stl" else vertices
    assert np.allclose(scan.frame.to_scan(scan.vertices), expected, atol=1e-6)
    assert scan.n_scan_faces == len(faces)
    assert scan.uvs is None and scan.vertex_colors is None and scan.texture is None


def test_stl_corners_share_the_normals_of_the_welded_mesh(body, tmp_path):
    vertices, faces = body[:2]
    trimesh.Trimesh(vertices, faces, process=False).export(tmp_path / "body.stl")
    welded = load_scan(write_ply(tmp_path / "body.ply", vertices, faces))
    soup = load_scan(tmp_path / "body.stl")
    assert np.allclose(soup.normals, welded.normals[faces.ravel()], atol=1e-5)


def test_normals_are_unit_and_point_out_of_the_body(body, tmp_path):
    vertices, faces = body[:2]
    scan = load_scan(write_ply(tmp_path / "body.ply", vertices, faces))
    assert np.allclose(np.linalg.norm(scan.normals, axis=1), 1.0)
    # at the body's extreme vertices (crown, soles, hands, nose, heels) they point outwards
    for axis in range(3):
        for sign in (1.0, -1.0):
            extreme = np.argmax(sign * scan.vertices[:, axis])
            assert sign * scan.normals[extreme, axis] > 0.5


def _texel(image, uvs):
    """The texel of ``image`` (h, w, c) each UV (n, 2) falls in (v up, as trimesh reads glTF's
    UVs)."""
    h, w = image.shape[:2]
    x = np.clip(np.floor(uvs[:, 0] * w).astype(int), 0, w - 1)
    y = np.clip(np.floor((1.0 - uvs[:, 1]) * h).astype(int), 0, h - 1)
    return image[y, x].astype(np.int16)


@pytest.mark.parametrize("suffix", [".glb", ".obj"])
def test_scene_meshes_are_concatenated_with_their_transforms(body, tmp_path, suffix):
    vertices, faces, uvs, _, _ = body
    upper = faces[:, 0] >= len(vertices) // 2
    # Two parts, each with its own texture, as a scanner writing one mesh per material does,
    # baseColorFactor white (what the file shows is the texture itself). Smooth ramps, so
    # the half-texel inset of trimesh's atlas moves a read by at most one 4-unit step.
    y, x = np.mgrid[0:64, 0:64]
    images = [np.stack([4 * x, 4 * y, np.full_like(x, 200)], axis=-1).astype(np.uint8),
              np.stack([4 * y, 4 * x, np.full_like(x, 40)], axis=-1).astype(np.uint8)]
    parts = []
    for m, image in zip((upper, ~upper), images):
        material = trimesh.visual.material.PBRMaterial(
            baseColorTexture=Image.fromarray(image), baseColorFactor=[1.0, 1.0, 1.0, 1.0])
        part = trimesh.Trimesh(vertices, faces[m], process=False,
                               visual=trimesh.visual.TextureVisuals(uv=uvs, material=material))
        part.remove_unreferenced_vertices()
        parts.append(part)
    shift = np.eye(4)
    shift[:3, 3] = [0.5, 0.0, 0.0]
    scene = trimesh.Scene()
    scene.add_geometry(parts[0], node_name="upper")
    scene.add_geometry(parts[1], node_name="lower", transform=shift)
    if suffix == ".glb":
        scene.export(tmp_path / "two.glb")
    else:  # one OBJ, a material (and its image) per part, the node transforms applied
        text, files = trimesh.exchange.obj.export_obj(scene, include_texture=True, return_texture=True)
        (tmp_path / "two.obj").write_text(text)
        for name, data in files.items():
            (tmp_path / name).write_bytes(data)
    scan = load_scan(tmp_path / f"two{suffix}")
    assert scan.n_scan_faces == len(faces)
    assert scan.n_scan_verts == sum(len(p.vertices) for p in parts)
    moved = np.vstack([parts[0].vertices, parts[1].vertices + shift[:3, 3]])
    key = {tuple(r): i for i, r in enumerate(np.round(moved, 5))}
    assert len(key) == len(moved)  # every part vertex is told apart by its position
    source = np.array([key[tuple(r)] for r in np.round(scan.mesh.vertices, 5)])
    assert np.array_equal(np.sort(source), np.arange(len(moved)))  # each vertex once, moved
    # The texture: each scan vertex's UV reads, in the loaded texture, what its UV read in its
    # own part's image (the images may be packed into one atlas, the UVs remapped into it).
    assert scan.uvs.shape == (scan.n_scan_verts, 2)
    expected = np.vstack([_texel(image, part.visual.uv) for image, part in zip(images, parts)])
    got = _texel(np.asarray(scan.texture.convert("RGB")), scan.uvs)
    close = (np.abs(got - expected[source]) <= 8).all(axis=1)
    assert close.mean() > 0.99, f"{close.mean():.1%} of the vertices read their own colour"


def test_point_cloud_loads_without_faces(body, tmp_path):
    vertices, _, _, colors, _ = body
    file = tmp_path / "cloud.ply"
    trimesh.PointCloud(vertices, colors=colors).export(file)
    scan = load_scan(file)
    assert scan.is_point_cloud and scan.faces.shape == (0, 3)
    assert np.allclose(scan.frame.to_scan(scan.vertices), vertices, atol=1e-6)
    assert np.array_equal(scan.vertex_colors, colors)
    assert not scan.normals.any()
    assert (scan.units, scan.up) == ("m", "y")


def test_result_is_a_frozen_value(body, tmp_path):
    scan = load_scan(write_ply(tmp_path / "body.ply", *body[:2]))
    assert isinstance(scan, Scan) and isinstance(scan.frame, ScanFrame)
    with pytest.raises(AttributeError):
        scan.units = "cm"
    with pytest.raises(ValueError):
        scan.vertices[0, 0] = 1.0


# --- the model frame ------------------------------------------------------------------------

def test_frame_is_one_similarity_and_its_inverse(body, tmp_path, rng):
    vertices, faces = body[:2]
    file_vertices = 100.0 * vertices @ RX90.T + [3.0, -40.0, 7.0]  # cm, Z up, off-centre
    scan = load_scan(write_ply(tmp_path / "body.ply", file_vertices, faces, encoding="ascii"))
    frame = scan.frame
    assert np.allclose(frame.rotation @ frame.rotation.T, np.eye(3))
    assert np.isclose(np.linalg.det(frame.rotation), 1.0)
    points = rng.normal(size=(50, 3))
    assert np.allclose(frame.to_scan(frame.to_model(points)), points)
    assert np.allclose(frame.to_model(points), (np.c_[points, np.ones(50)] @ frame.matrix.T)[:, :3])
    assert np.allclose(scan.vertices, frame.to_model(scan.mesh.vertices))
    # soles on the floor, surface centroid over the origin, the body back where it was
    assert scan.vertices[:, 1].min() == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(surface_centroid(scan.vertices, faces)[[0, 2]], 0.0, atol=1e-9)
    offset = scan.vertices - vertices
    assert np.allclose(offset, offset[0], atol=1e-6)
    assert scan.height == pytest.approx(np.ptp(vertices[:, 1]), abs=1e-6)


@pytest.mark.parametrize("factor, unit", [(1.0, "m"), (100.0, "cm"), (1000.0, "mm"),
                                          (10.0, "dm"), (1 / 0.0254, "in")])
def test_units_are_detected_from_the_height(body, tmp_path, factor, unit):
    vertices, faces = body[:2]
    scan = load_scan(write_ply(tmp_path / "body.ply", vertices * factor, faces))
    assert scan.units == unit and scan.detected["units"] == "detected"
    assert scan.height == pytest.approx(np.ptp(vertices[:, 1]), rel=1e-6)


def test_units_override_wins(body, tmp_path):
    vertices, faces = body[:2]
    file = write_ply(tmp_path / "body.ply", vertices * 100.0, faces)
    scan = load_scan(file, units="MM")
    assert scan.units == "mm" and scan.detected["units"] == "given"
    assert scan.frame.scale == 0.001
    assert scan.height == pytest.approx(np.ptp(vertices[:, 1]) / 10, rel=1e-6)


def test_no_human_height_asks_for_units(body, tmp_path):
    vertices, faces = body[:2]
    file = write_ply(tmp_path / "body.ply", vertices * 1e-5, faces)  # 17 µm: human in no unit
    with pytest.raises(BadInputError, match=r"body\.ply.*units=") as info:
        load_scan(file)
    assert "\n" not in str(info.value)
    assert load_scan(file, units="m").units == "m"  # the override still loads it


@pytest.mark.parametrize("up", list(UP_ROTATIONS))
@pytest.mark.parametrize("cloud", [False, True], ids=["mesh", "cloud"])
def test_up_axis_is_detected_and_undone(body, tmp_path, up, cloud):
    vertices, faces = body[:2]
    file_vertices = 1000.0 * vertices @ UP_ROTATIONS[up].T
    if cloud:
        file = tmp_path / "body.ply"
        trimesh.PointCloud(file_vertices).export(file)
    else:
        file = write_ply(tmp_path / "body.ply", file_vertices, faces)
    scan = load_scan(file)
    assert (scan.up, scan.units, scan.detected["up"]) == (up, "mm", "detected")
    assert scan.detected["end_spread_ratio"] > 1.1
    offset = scan.vertices - vertices  # upright again, only moved
    assert np.allclose(offset, offset[0], atol=1e-6)
    assert scan.vertices[:, 1].min() == pytest.approx(0.0, abs=1e-12)


def test_upside_down_turned_about_another_axis_still_stands(body, tmp_path):
    vertices, faces = body[:2]
    flipped = vertices @ np.diag([-1.0, -1.0, 1.0])  # 180° about Z: head down, facing +Z
    scan = load_scan(write_ply(tmp_path / "body.ply", flipped, faces))
    assert scan.up == "-y"
    # standing, soles at 0, same heights; only a turn about Y (yaw, left for fitting) remains
    assert np.allclose(scan.vertices[:, 1], vertices[:, 1] - vertices[:, 1].min(), atol=1e-6)
    assert scan.height == pytest.approx(np.ptp(vertices[:, 1]), abs=1e-6)


def test_up_override_wins_and_accepts_a_plus_sign(body, tmp_path):
    vertices, faces = body[:2]
    file = write_ply(tmp_path / "body.ply", vertices @ RX90.T, faces)
    scan = load_scan(file, up="+Z")
    assert scan.up == "z" and scan.detected["up"] == "given"
    assert scan.detected["end_spread_ratio"] is None
    lying = load_scan(file, up="y", units="m")
    assert lying.height == pytest.approx(np.ptp(vertices[:, 2]), abs=1e-6)


def test_symmetric_shape_asks_for_up(tmp_path):
    file = tmp_path / "capsule.ply"
    trimesh.creation.capsule(height=1.4, radius=0.15, count=[24, 24]).export(file)
    with pytest.raises(BadInputError, match=r"capsule\.ply.*up='z'") as info:
        load_scan(file)
    assert "\n" not in str(info.value)
    assert load_scan(file, up="z").height == pytest.approx(1.7, abs=1e-6)


def test_awkward_file_names_load(body, tmp_path):
    folder = tmp_path / "mes scäns"
    folder.mkdir()
    file = write_ply(folder / "scän 1.ply", *body[:2])
    scan = load_scan(str(file))
    assert scan.path == file and scan.n_scan_verts == len(body[0])


# --- bad input ------------------------------------------------------------------------------

def _template_ply_bytes(body, **kw):
    vertices, faces = body[:2]
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    return trimesh.exchange.ply.export_ply(mesh, **kw)


BAD_FILES = {
    "missing": ("scan.ply", None),
    "empty": ("scan.ply", lambda body: b""),
    "unknown extension": ("scan.fbx", lambda body: b"Kaydara FBX Binary"),
    "no extension": ("scan", lambda body: b"ply\n"),
    "truncated ply": ("scan.ply", lambda body: _template_ply_bytes(body)[:40_000]),
    "garbage ply": ("scan.ply", lambda body: b"not a mesh at all\n" * 10),
    "truncated glb": ("scan.glb", None),
    "garbage stl": ("scan.stl", lambda body: bytes(range(256)) * 3),
    "garbage obj": ("scan.obj", lambda body: b"hello world\n" * 10),
    "nan": ("scan.obj", lambda body: b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
    "inf": ("scan.off", lambda body: b"OFF\n3 1 0\n0 0 0\n1 0 inf\n0 1 0\n3 0 1 2\n"),
    "face past vertices (ply)": ("scan.ply", None),
    "face past vertices (obj)": ("scan.obj", lambda body: b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"),
    "face past vertices (off)": ("scan.off", lambda body: b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n"),
    "few triangles": ("scan.stl", None),
    "few points": ("scan.ply", lambda body: trimesh.PointCloud(body[0][:50]).export(file_type="ply")),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_files_fail_in_one_line_naming_the_file(body, tmp_path, case):
    name, make = BAD_FILES[case]
    file = tmp_path / name
    if case == "truncated glb":
        vertices, faces, uvs, _, image = body
        data = textured(vertices, faces, uvs, image).export(file_type="glb")
        file.write_bytes(data[: len(data) // 2])
    elif case == "face past vertices (ply)":
        vertices, faces = body[:2]
        bad = faces.copy()
        bad[10, 1] = len(vertices) + 5
        write_ply(file, vertices, bad, encoding="ascii")
    elif case == "few triangles":
        trimesh.creation.box(extents=(0.4, 1.7, 0.3)).export(file)
    elif make is not None:
        file.write_bytes(make(body))
    before = file.read_bytes() if file.exists() else None
    with pytest.raises(BadInputError) as info:
        load_scan(file)
    message = str(info.value)
    assert name in message and "\n" not in message
    assert (file.read_bytes() if file.exists() else None) == before
    expected = {"missing": "no such file", "empty": "0 bytes", "unknown extension": "FBX2glTF",
                "no extension": ".ply", "nan": "NaN", "inf": "infinite",
                "face past vertices (ply)": "outside", "face past vertices (obj)": "outside",
                "face past vertices (off)": "face", "few triangles": "too small",
                "few points": "too small"}.get(case, "export the scan again")
    assert expected in message


def test_too_many_faces_says_how_many_and_what_to_do(body, tmp_path):
    file = write_ply(tmp_path / "body.ply", *body[:2])
    with pytest.raises(BadInputError, match=r"body\.ply: 26,756 triangles .*max_faces=1,000.*decimate"):
        load_scan(file, max_faces=1000)


@pytest.mark.parametrize("kwargs", [{"units": "furlong"}, {"up": "w"}, {"max_faces": 0}])
def test_bad_options_are_refused(body, tmp_path, kwargs):
    file = write_ply(tmp_path / "body.ply", *body[:2])
    with pytest.raises(BadInputError) as info:
        load_scan(file, **kwargs)
    assert "\n" not in str(info.value) and next(iter(kwargs)) in str(info.value)


def test_folder_is_refused(tmp_path):
    with pytest.raises(BadInputError, match="not a file"):
        load_scan(tmp_path)

"""The offline renderer (scapekit.viz.render): anti-aliasing, determinism, looks, cameras, clips,
bad input."""

import hashlib
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest
import trimesh

from scapekit.errors import BadInputError
from scapekit.viz.render import (MAX_RESOLUTION, VIEWS, Camera, Renderer, check_clip, frame_cameras, png_bytes,
                                 render_views, sheet, write_clip)

SIZE = 256


def _square(angle_deg):
    """A 2 m square in the z = 0 plane turned by angle_deg about the view axis, normal +Z."""
    a = np.radians(angle_deg)
    turn = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) @ turn.T
    return np.c_[corners, np.zeros(4)], np.array([[0, 1, 2], [0, 2, 3]])


def _camera(size=SIZE, view="front"):
    # the image spans 3.2 m with the square's centre in the middle
    return Camera.framing(view, centre=(0, 0, 0), extent=3.2, floor=-1.6 + 0.04 * 3.2, size=size)


def _edge_rms(samples, angle=7.0):
    """RMS (px) of the rendered left edge's position per row minus the true one."""
    V, F = _square(angle)
    camera = _camera()
    img = Renderer(F, look="neutral", samples=samples, n_verts=4).image(V, camera).astype(float).mean(axis=2) / 255
    img = np.where(img <= 0.04045, img / 12.92, ((img + 0.055) / 1.055) ** 2.4)   # blended in linear light
    inner = img[SIZE // 2, SIZE // 2]
    coverage = np.clip((1 - img) / (1 - inner), 0, 1)
    xy, _ = camera.project(V)
    a, b = xy[0], xy[3]                       # the left edge runs from corner 0 to corner 3
    rows = np.arange(SIZE // 3, 2 * SIZE // 3)
    true_x = a[0] + (rows + 0.5 - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
    measured = SIZE // 2 - coverage[rows, :SIZE // 2].sum(axis=1)
    err = measured - true_x
    return float(np.sqrt(np.mean((err - err.mean()) ** 2))), float(abs(err.mean()))


def test_a_tilted_edge_is_antialiased():
    rms, bias = _edge_rms(samples=3)
    assert rms < 0.08 and bias < 0.05, (rms, bias)     # stair-steps are ~0.29 px RMS
    jagged, _ = _edge_rms(samples=1)
    assert jagged > 0.2, jagged                           # the check sees them when they are there


def _body(n=4):
    mesh = trimesh.creation.icosphere(subdivisions=n)
    V = np.asarray(mesh.vertices) * [0.3, 0.9, 0.2] + [0, 0.9, 0]
    colors = np.c_[(V - V.min(0)) / np.ptp(V, axis=0) * 255, np.full(len(V), 255)].astype(np.uint8)
    return V, np.asarray(mesh.faces), colors


def test_same_inputs_give_identical_bytes_in_this_and_another_process():
    V, F, C = _body()
    renderer = Renderer(F, look="scan", vertex_colors=C)
    cameras = frame_cameras(V, ("front", "three_quarter"), size=200)
    first = [png_bytes(renderer.image(V, c)) for c in cameras]
    again = [png_bytes(Renderer(F, look="scan", vertex_colors=C).image(V, c)) for c in cameras]
    assert first == again
    job = textwrap.dedent("""
        import hashlib, numpy as np, trimesh
        from scapekit.viz.render import Renderer, frame_cameras, png_bytes
        mesh = trimesh.creation.icosphere(subdivisions=4)
        V = np.asarray(mesh.vertices) * [0.3, 0.9, 0.2] + [0, 0.9, 0]
        C = np.c_[(V - V.min(0)) / np.ptp(V, axis=0) * 255, np.full(len(V), 255)].astype(np.uint8)
        r = Renderer(np.asarray(mesh.faces), look="scan", vertex_colors=C)
        for c in frame_cameras(V, ("front", "three_quarter"), size=200):
            print(hashlib.sha256(png_bytes(r.image(V, c))).hexdigest())
    """)
    out = subprocess.run([sys.executable, "-c", job], capture_output=True, text=True, timeout=600, check=True)
    assert out.stdout.split() == [hashlib.sha256(b).hexdigest() for b in first]


def test_smooth_shading_has_no_facets():
    """A coarse sphere (320 triangles): smooth-shaded, neighbouring pixels in the middle of the
    body differ by at most about one grey level; shaded with face normals (the same mesh
    unwelded) they jump by several at each facet edge."""
    V, F, _ = _body(n=2)
    camera = frame_cameras(V, ("front",), size=300)[0]

    def largest_step(img):
        grey = img.astype(float).mean(axis=2)
        r, c = np.nonzero(grey < 250)
        (r0, r1), (c0, c1) = np.percentile(r, [25, 75]).astype(int), np.percentile(c, [25, 75]).astype(int)
        return np.abs(np.diff(grey[r0:r1, c0:c1], axis=1)).max()

    smooth = largest_step(Renderer(F, look="neutral").image(V, camera))
    unwelded = V[F].reshape(-1, 3)
    flat = largest_step(Renderer(np.arange(len(unwelded)).reshape(-1, 3), look="neutral").image(unwelded, camera))
    assert smooth <= 1.5 and flat >= 4, (smooth, flat)


def test_scan_look_samples_the_texture_per_pixel_and_interpolates_vertex_colours():
    V, F = _square(0.0)
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    # a 2 × 2 checker: red / green on the top row (v = 1 side), blue / white at the bottom
    texture = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    texture = np.kron(texture, np.ones((32, 32, 1), np.uint8))
    r = Renderer(F, look="scan", uvs=uvs, texture=texture, n_verts=4)
    assert r.look.mode == 2
    img = r.image(V, _camera()).astype(int)
    c = SIZE // 2
    q = int(0.5 / 3.2 * SIZE)                 # half a metre from the centre
    top_left, top_right = img[c - q, c - q], img[c - q, c + q]
    bottom_left, bottom_right = img[c + q, c - q], img[c + q, c + q]
    assert top_left.argmax() == 0 and top_right.argmax() == 1 and bottom_left.argmax() == 2
    assert bottom_right.min() > 150           # white, lit
    # vertex colours: red at the left corners, blue at the right: a gradient across the square
    colors = np.array([[255, 0, 0], [0, 0, 255], [0, 0, 255], [255, 0, 0]], np.uint8)
    img = Renderer(F, look="scan", vertex_colors=colors, n_verts=4).image(V, _camera()).astype(int)
    row = img[c, c - 2 * q:c + 2 * q]
    assert (np.diff(row[:, 0]) <= 0).all() and (np.diff(row[:, 2]) >= 0).all()
    assert row[0, 0] > row[0, 2] and row[-1, 2] > row[-1, 0]


def test_scan_look_without_colours_falls_back_to_neutral_with_a_warning():
    V, F, _ = _body(n=2)
    with pytest.warns(UserWarning, match="no texture and no vertex colours"):
        r = Renderer(F, look="scan", n_verts=len(V))
    assert r.look.name == "neutral" and r.describe()["requested"] == "scan"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Renderer(F, look="neutral", n_verts=len(V)).look.name == "neutral"


def test_views_cameras_and_backgrounds():
    assert {"front", "back", "left", "right", "three_quarter"} <= set(VIEWS)
    # a body with a marker bump on its left (+X) side: the "left" view shows it toward the viewer
    V, F, _ = _body(n=3)
    front, left = frame_cameras(V, ("front", "left"), size=128)
    _, depth = left.project(V)
    assert V[depth.argmin(), 0] > 0.25                    # the nearest point is on the +X side
    # the floor line: the lowest point sits on the stated row, for every view
    for camera in (front, left):
        img = Renderer(F, look="neutral").image(V, camera)
        rows = np.flatnonzero((img < 250).any(axis=(1, 2)))
        assert abs(rows.max() + 1 - camera.size[1] * (1 - camera.margin)) <= 1.5
    rgba = Renderer(F, look="neutral", background="transparent").image(V, front)
    assert rgba.shape == (128, 128, 4) and rgba[0, 0, 3] == 0 and rgba[64, 64, 3] == 255
    grey = Renderer(F, look="neutral", background="#808080").image(V, front)
    assert tuple(grey[0, 0]) == (128, 128, 128)
    joined = sheet([rgba, rgba], gap=4, background="transparent")
    assert joined.shape == (128, 260, 4)
    # the older front/side helper still works (scapekit.paper.draw uses it)
    assert render_views(V, F, height=100).shape[0] == 100


def test_bad_input_names_the_valid_choices_and_limits():
    V, F, _ = _body(n=1)
    with pytest.raises(BadInputError, match="valid views: front, back, left, right, three_quarter"):
        frame_cameras(V, ("top",))
    with pytest.raises(BadInputError, match="valid looks: scan, neutral"):
        Renderer(F, look="shiny")
    with pytest.raises(BadInputError, match=f"limit of {MAX_RESOLUTION}"):
        frame_cameras(V, ("front",), size=MAX_RESOLUTION + 1)
    with pytest.raises(BadInputError, match="WIDTHxHEIGHT"):
        frame_cameras(V, ("front",), size="big")
    with pytest.raises(BadInputError, match="limit of 60 s"):
        check_clip("turntable", duration=61)
    with pytest.raises(BadInputError, match="valid clips: turntable, walk"):
        check_clip("spin")
    with pytest.raises(BadInputError, match="valid: white"):
        Renderer(F, background="sky")
    with pytest.raises(BadInputError, match=r"vertices should be \("):
        Renderer(F).image(V[:-1], frame_cameras(V, ("front",), size=64)[0])


@pytest.mark.parametrize("fmt", ["mp4", "gif"])
def test_a_turntable_clip_is_written_deterministically(tmp_path, fmt):
    V, F, C = _body(n=3)
    r = Renderer(F, look="scan", vertex_colors=C, samples=2)
    camera = frame_cameras(V, ("front",), size=96)[0]
    frames = [r.image(V, camera.turned(360.0 * k / 12)) for k in range(12)]
    assert not np.array_equal(frames[0], frames[3])
    a = write_clip(tmp_path / f"a.{fmt}", iter(frames), fps=12).read_bytes()
    b = write_clip(tmp_path / f"b.{fmt}", iter(frames), fps=12).read_bytes()
    assert a == b and len(a) > 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"a.{fmt}", f"b.{fmt}"]   # no temporaries
    if fmt == "mp4":
        import imageio_ffmpeg

        reader = imageio_ffmpeg.read_frames(str(tmp_path / "a.mp4"))
        meta = next(reader)
        decoded = [np.frombuffer(f, np.uint8).reshape(96, 96, 3) for f in reader]
        assert meta["size"] == (96, 96) and len(decoded) == 12
        assert np.abs(decoded[3].astype(int) - frames[3]).mean() < 4      # H.264 at CRF 16

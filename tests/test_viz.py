"""Property tests for scapekit.viz (pythreejs viewer + matplotlib figures)."""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
import trimesh

from scapekit.viz import MeshViewer, plot_bodies, save_figure, vertex_normals

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


@pytest.fixture
def chain():
    joints = np.array([[0.0, -0.4, 0.0], [0.0, 0.0, 0.05], [0.1, 0.4, 0.0]])
    parents = np.array([-1, 0, 1])
    return joints, parents


@pytest.fixture
def viewer(sphere, chain):
    v, f = sphere
    j, p = chain
    return MeshViewer(v, f, joints=j, parents=p)


# ---------------------------------------------------------------- normals
def test_normals_unit_and_outward(sphere):
    v, f = sphere
    n = vertex_normals(v, f)
    assert n.shape == v.shape
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert np.all(np.einsum("ij,ij->i", n, v) > 0)
    # on a sphere the normal is nearly the radial direction
    radial = v / np.linalg.norm(v, axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", n, radial) > 0.99)


def test_normals_zero_safe(sphere):
    v, f = sphere
    # an isolated vertex plus a degenerate (zero-area) face on new vertices
    extra = np.array([[5.0, 5.0, 5.0], [6.0, 6.0, 6.0], [6.0, 6.0, 6.0], [6.0, 6.0, 6.0]])
    v2 = np.vstack([v, extra])
    k = len(v)
    f2 = np.vstack([f, [[k + 1, k + 2, k + 3]]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        n = vertex_normals(v2, f2)
    assert np.all(np.isfinite(n))
    np.testing.assert_array_equal(n[k:], 0.0)
    np.testing.assert_allclose(np.linalg.norm(n[:k], axis=1), 1.0, atol=1e-12)


# ---------------------------------------------------------------- viewer
def test_viewer_builds(viewer, sphere):
    import pythreejs as p3

    v, f = sphere
    assert isinstance(viewer.widget, p3.Renderer)
    attrs = viewer.geometry.attributes
    assert set(attrs) >= {"position", "normal", "color", "index"}
    for name in ("position", "normal", "color"):
        assert attrs[name].array.dtype == np.float32
        assert attrs[name].array.shape == v.shape
    assert attrs["index"].array.dtype == np.uint32
    np.testing.assert_array_equal(attrs["index"].array, f.ravel())
    assert viewer.material.vertexColors == "VertexColors"
    assert viewer.bones.material.depthTest is False
    assert viewer.joint_points.material.depthTest is False
    # camera in front (+Z) of the mesh, looking at its centre
    assert viewer.camera.position[2] > v[:, 2].max()
    np.testing.assert_allclose(viewer.controls.target, 0.5 * (v.min(0) + v.max(0)), atol=1e-9)


def test_viewer_emits_no_warnings(sphere, chain):
    v, f = sphere
    j, p = chain
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vw = MeshViewer(v, f, joints=j, parents=p)  # float64 input on purpose
        vw.update(vertices=v * 1.1, joints=j + 0.1, colors=np.full(v.shape, 0.5))
        vw.set_scalar(v[:, 1])


def test_update_replaces_buffers_in_place(viewer, sphere):
    v, f = sphere
    geom = viewer.geometry
    pos, nrm, col, idx = (geom.attributes[k] for k in ("position", "normal", "color", "index"))
    mesh, scene, widget = viewer.mesh, viewer.scene, viewer.widget

    rng = np.random.default_rng(0)
    v2 = v * np.array([1.3, 0.8, 1.1]) + rng.normal(scale=1e-3, size=v.shape)
    viewer.update(vertices=v2)

    assert viewer.geometry is geom and viewer.mesh.geometry is geom
    assert viewer.mesh is mesh and viewer.scene is scene and viewer.widget is widget
    assert geom.attributes["position"] is pos
    assert geom.attributes["normal"] is nrm
    assert geom.attributes["color"] is col
    assert geom.attributes["index"] is idx
    np.testing.assert_array_equal(pos.array, v2.astype(np.float32))
    np.testing.assert_allclose(nrm.array, vertex_normals(v2, f), atol=1e-6)

    c = rng.uniform(size=v.shape)
    viewer.update(colors=c)
    assert geom.attributes["color"] is col
    np.testing.assert_array_equal(col.array, c.astype(np.float32))


def test_bones_buffer(viewer, chain):
    j, p = chain
    bones_attr = viewer.bones.geometry.attributes["position"]
    joints_attr = viewer.joint_points.geometry.attributes["position"]
    assert bones_attr.array.shape == (2 * (len(j) - 1), 3)
    # segment k goes parent -> child for child k+1 of the chain
    np.testing.assert_allclose(bones_attr.array[0::2], j[p[1:]], atol=1e-7)
    np.testing.assert_allclose(bones_attr.array[1::2], j[1:], atol=1e-7)
    np.testing.assert_allclose(joints_attr.array, j, atol=1e-7)

    j2 = j + np.array([0.2, -0.1, 0.3])
    viewer.update(joints=j2)
    assert viewer.bones.geometry.attributes["position"] is bones_attr
    assert viewer.joint_points.geometry.attributes["position"] is joints_attr
    np.testing.assert_allclose(bones_attr.array[0::2], j2[p[1:]], atol=1e-6)
    np.testing.assert_allclose(bones_attr.array[1::2], j2[1:], atol=1e-6)
    # every bone endpoint is one of the joints
    for point in bones_attr.array:
        assert np.min(np.linalg.norm(j2 - point, axis=1)) < 1e-6


def test_set_scalar(viewer, sphere):
    import matplotlib

    v, _ = sphere
    values = v[:, 1] * 3.0 + 2.0
    rgb = viewer.set_scalar(values, cmap="viridis")
    col = viewer.geometry.attributes["color"].array
    assert rgb.shape == v.shape and col.dtype == np.float32
    assert col.min() >= 0.0 and col.max() <= 1.0
    np.testing.assert_array_equal(col, rgb)
    cmap = matplotlib.colormaps["viridis"]
    np.testing.assert_allclose(col[np.argmin(values)], cmap(0.0)[:3], atol=1e-6)
    np.testing.assert_allclose(col[np.argmax(values)], cmap(1.0)[:3], atol=1e-6)

    # explicit range: everything below vmin clips to the first colour
    rgb = viewer.set_scalar(values, cmap="magma", vmin=values.max() + 1, vmax=values.max() + 2)
    np.testing.assert_allclose(rgb, np.tile(matplotlib.colormaps["magma"](0.0)[:3], (len(v), 1)),
                               atol=1e-6)
    # constant field does not divide by zero
    rgb = viewer.set_scalar(np.ones(len(v)))
    assert np.all(np.isfinite(rgb))


def test_bad_inputs_raise(sphere, chain, viewer):
    v, f = sphere
    j, p = chain
    with pytest.raises(ValueError, match=r"vertices should be an \(n, 3\) float array, got shape \(642, 2\)"):
        MeshViewer(v[:, :2], f)
    with pytest.raises(ValueError, match="faces"):
        MeshViewer(v, f[:, :2])
    with pytest.raises(ValueError, match="faces index vertices outside"):
        MeshViewer(v, f + len(v))
    with pytest.raises(ValueError, match="joints and parents"):
        MeshViewer(v, f, joints=j)
    with pytest.raises(ValueError, match="parents"):
        MeshViewer(v, f, joints=j, parents=[-1, 0])
    with pytest.raises(ValueError, match="parents"):
        MeshViewer(v, f, joints=j, parents=[-1, 0, 7])
    with pytest.raises(ValueError, match="NaN"):
        MeshViewer(np.where(np.arange(len(v))[:, None] == 3, np.nan, v), f)
    with pytest.raises(ValueError, match="divide by 255"):
        MeshViewer(v, f, colors=np.full(v.shape, 200.0))

    pos_before = viewer.geometry.attributes["position"].array.copy()
    with pytest.raises(ValueError, match="should have 642 rows"):
        viewer.update(vertices=v[:-1])
    with pytest.raises(ValueError, match=r"got shape \(3, 2\)"):
        viewer.update(joints=j[:, :2])
    with pytest.raises(ValueError, match="values should be"):
        viewer.set_scalar(np.ones(10))
    with pytest.raises(ValueError, match="colormap"):
        viewer.set_scalar(np.ones(len(v)), cmap="no-such-map")
    # a failed update (bad joints) must not half-apply the good vertices
    with pytest.raises(ValueError):
        viewer.update(vertices=v * 2, joints=np.ones((5, 3)))
    np.testing.assert_array_equal(viewer.geometry.attributes["position"].array, pos_before)

    plain = MeshViewer(v, f)
    assert plain.bones is None and plain.joint_points is None
    with pytest.raises(ValueError, match="without a skeleton"):
        plain.update(joints=j)


# ---------------------------------------------------------------- figures
def test_plot_bodies_and_save(tmp_path, sphere, chain):
    v, f = sphere
    j, p = chain
    bodies = [v * np.array([0.4, 1.8, 0.3]) * s for s in (0.9, 1.0, 1.1)]
    for view in ("front", "side"):
        ax = plot_bodies(None, bodies, f, joints_list=[j, None, j * 1.1], parents=p,
                         view=view, titles=["a", "b", "c"])
        out = tmp_path / f"bodies_{view}.png"
        assert save_figure(ax.figure, out) == str(out)
        data = out.read_bytes()
        assert len(data) > 1000 and data.startswith(PNG_MAGIC)
    assert sorted(os.listdir(tmp_path)) == ["bodies_front.png", "bodies_side.png"]


def test_plot_bodies_into_axes_and_validation(tmp_path, sphere):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    v, f = sphere
    fig = Figure(figsize=(4, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 2, 1)
    assert plot_bodies(ax, [v], f) is ax
    assert plot_bodies(fig, v, f, view="back").figure is fig
    with pytest.raises(ValueError, match="view should be one of"):
        plot_bodies(None, [v], f, view="top")
    with pytest.raises(ValueError, match="same faces and vertex count"):
        plot_bodies(None, [v, v[:-1]], f)
    with pytest.raises(ValueError, match="parents is required"):
        plot_bodies(None, [v], f, joints_list=[v[:3]])
    with pytest.raises(ValueError, match="titles"):
        plot_bodies(None, [v], f, titles=["a", "b"])


def test_save_figure_failure_leaves_nothing(tmp_path, sphere):
    v, f = sphere
    ax = plot_bodies(None, [v], f)
    target = tmp_path / "keep.png"
    target.write_bytes(b"old")
    with pytest.raises(ValueError):
        save_figure(ax.figure, target, format="no-such-format")
    assert os.listdir(tmp_path) == ["keep.png"]
    assert target.read_bytes() == b"old"  # destination untouched on failure


def test_import_has_no_global_side_effects():
    code = (
        "import sys, warnings, matplotlib\n"
        "raw = lambda: dict.__getitem__(matplotlib.rcParams, 'backend')\n"
        "before = (raw(), list(warnings.filters))\n"
        "import scapekit.viz\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "assert (raw(), list(warnings.filters)) == before\n"
    )
    env = {k: val for k, val in os.environ.items() if k != "MPLBACKEND"}
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=60)

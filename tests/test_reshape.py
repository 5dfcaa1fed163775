"""Reshaping (§5.1): regression, deformation transfer onto a scan, measured changes and targets."""

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from scapekit.errors import BadInputError, ScapekitError
from scapekit.fit import Fit
from scapekit.reshape import (ATTRIBUTES, AttributeRegression, DeformationTransfer, PosedBody, Reshape,
                              Reshaper, build_regression)


def _fit_of(model, betas, pose, passed=True):
    """A Fit whose M' is exactly the model at (pose, betas), placed by a known similarity."""
    c, s = np.cos(0.4), np.sin(0.4)
    rotation = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    base = Fit(pose=pose, betas=betas, rotation=rotation, translation=np.array([0.1, 0.02, -0.05]),
               scale=1.01, vertices=np.zeros((1, 3)), joints=np.zeros((1, 3)), residuals=np.zeros(1),
               quality={"passed": passed, "reasons": [] if passed else ["a test says so"]})
    vertices, joints = PosedBody(model, base)(betas)
    return Fit(**{**base.__dict__, "vertices": vertices, "joints": joints})


@pytest.fixture(scope="module")
def setup(template):
    """A model with fewer components than bodies (as the shipped 137 from 1000), so the
    regression's cross-validated R² means something."""
    from scapekit.database import synthesize_bodies
    from scapekit.model import build_model

    database = synthesize_bodies(150, seed=4, template=template)
    model = build_model(database, template=template, explained=0.95)
    assert model.n_components < len(database) // 3
    rng = np.random.default_rng(5)
    betas = 0.5 * rng.standard_normal(model.n_components)
    pose = np.zeros((model.n_joints, 3))
    names = list(model.bone_names)
    pose[names.index("calf_l")] = [0.25, 0, 0]
    pose[names.index("upperarm_r")] = [0, 0, 0.2]
    fit = _fit_of(model, betas, pose)
    mesh = trimesh.Trimesh(fit.vertices, model.faces, process=False).subdivide()
    scan = SimpleNamespace(vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces))
    regression = build_regression(model, database)
    return SimpleNamespace(fit=fit, scan=scan, regression=regression, model=model)


@pytest.fixture(scope="module")
def reshaper(setup):
    from scapekit.rig import rig_scan

    rig = rig_scan(setup.scan, setup.fit, setup.model, method="barycentric")
    return Reshaper(setup.scan, setup.fit, setup.model, setup.regression, rig)


def test_posed_body_is_affine_in_betas(setup, rng):
    body = PosedBody(setup.model, setup.fit)
    b0, d = setup.fit.betas, rng.standard_normal(setup.model.n_components)
    (m0, j0), (m1, j1), (m2, j2) = body(b0), body(b0 + d), body(b0 + 2 * d)
    np.testing.assert_allclose(m2 - m1, m1 - m0, atol=1e-12)
    np.testing.assert_allclose(j2 - j1, j1 - j0, atol=1e-12)


def test_identity_transfer_gives_the_scan_back(setup):
    dt = DeformationTransfer(setup.scan.vertices, setup.scan.faces, setup.fit.vertices, setup.model.faces)
    assert dt.report["matched_faces"] > 0.99
    np.testing.assert_allclose(dt.apply(setup.fit.vertices), setup.scan.vertices, atol=1e-9)


def test_transfer_is_linear_and_keeps_the_soles(setup, rng):
    dt = DeformationTransfer(setup.scan.vertices, setup.scan.faces, setup.fit.vertices, setup.model.faces)
    a, b = (0.01 * rng.standard_normal(setup.fit.vertices.shape) for _ in range(2))
    da, db, dab = dt.displacement(np.stack([a, b, a + b]))
    np.testing.assert_allclose(dab, da + db, atol=1e-12)
    np.testing.assert_allclose(dt.apply(setup.fit.vertices + a) - setup.scan.vertices, da, atol=1e-9)
    np.testing.assert_allclose(da[dt.soles].mean(axis=0), 0.0, atol=1e-12)


def test_a_scaled_model_scales_the_scan(setup):
    """M* = 1.05 M' (about the soles): the scan follows to well under a millimetre."""
    dt = DeformationTransfer(setup.scan.vertices, setup.scan.faces, setup.fit.vertices, setup.model.faces)
    X = dt.apply(1.05 * setup.fit.vertices)
    expected = 1.05 * setup.scan.vertices
    expected += (setup.scan.vertices[dt.soles] - expected[dt.soles]).mean(axis=0)
    assert np.abs(X - expected).max() < 5e-4


def test_regression_explains_the_attributes(setup, tmp_path):
    reg = setup.regression
    assert reg.names == ATTRIBUTES
    assert np.all(reg.r2 > 0.9), dict(zip(reg.names, reg.r2))
    # f is the minimum-norm inverse when γ is near-linear in β: f's change reproduces Δγ on V'(β)
    from scapekit.reshape import measure_attributes

    b = setup.regression.mean_betas
    d = np.array([2.0, 0, 0, 0, 0, 0])
    before, after = measure_attributes(setup.model.body(np.stack([b, b + reg.delta_betas(d)])))
    assert abs((after - before)[0] - 2.0) < 0.5
    back = AttributeRegression.load(reg.save(tmp_path / "regression.npz"))
    np.testing.assert_array_equal(back.coef, reg.coef)
    assert back.names == reg.names


def test_zero_change_is_the_identity(reshaper, setup):
    r = reshaper.reshape({})
    np.testing.assert_allclose(r.vertices, setup.scan.vertices, atol=1e-8)
    np.testing.assert_allclose(r.betas, setup.fit.betas, atol=1e-12)


def test_height_changes_monotonically_and_others_are_held(reshaper):
    heights = []
    for d in (-4.0, -2.0, 2.0, 4.0):
        r = reshaper.reshape({"height": d})
        err = r.error_cm()
        assert max(abs(v) for v in err.values()) < 0.1, err
        assert r.achieved["height"] - r.before["height"] == pytest.approx(d, abs=0.1)
        heights.append(r.achieved["height"])
    assert np.all(np.diff(heights) > 0)


def test_target_mode_converges(reshaper):
    target = {"height": reshaper.before[0] + 3.0, "hip": reshaper.before[3] - 1.0}
    r = reshaper.reshape(targets=target)
    assert r.achieved["height"] == pytest.approx(target["height"], abs=0.1)
    assert r.achieved["hip"] == pytest.approx(target["hip"], abs=0.1)


def test_preview_is_the_full_solve(reshaper, setup):
    d = np.array([2.0, 0.5, -0.5, 1.0, 1.0, -1.0])
    X, joints = reshaper.preview(d)
    full = reshaper.transfer.apply(reshaper.body(setup.fit.betas + reshaper.directions @ d)[0])
    assert np.abs(X - full).max() < 1e-7
    np.testing.assert_allclose(joints, reshaper.rig.joints_for(X), atol=1e-7)
    got = reshaper.measure(X)
    for i, name in enumerate(ATTRIBUTES):
        assert got[name] - reshaper.before[i] == pytest.approx(d[i], abs=0.3)


def test_correlated_change_moves_limbs_with_height(reshaper):
    r = reshaper.reshape({"height": 3.0}, correlated=True)
    assert r.achieved["height"] - r.before["height"] == pytest.approx(3.0, abs=0.1)
    assert r.achieved["leg_length"] > r.before["leg_length"] + 0.5


def test_reshape_saves_and_loads(reshaper, tmp_path):
    r = reshaper.reshape({"arm_length": 1.0})
    back = Reshape.load(r.save(tmp_path / "reshape.npz"))
    np.testing.assert_array_equal(back.vertices, r.vertices)
    assert back.achieved == r.achieved


def test_bad_requests_are_refused_plainly(reshaper):
    with pytest.raises(BadInputError, match="valid attributes: height, weight"):
        reshaper.reshape({"wingspan": 3})
    with pytest.raises(BadInputError, match="outside what the database spans"):
        reshaper.reshape({"height": 500})
    with pytest.raises(BadInputError, match="either a change or a target"):
        reshaper.reshape({"height": 1}, {"height": 170})
    with pytest.raises(BadInputError, match="finite"):
        reshaper.reshape({"height": float("nan")})


def test_a_failed_fit_is_not_reshaped(setup):
    failed = Fit(**{**setup.fit.__dict__, "quality": {"passed": False, "reasons": ["a test says so"]}})
    with pytest.raises(ScapekitError, match="a test says so"):
        Reshaper(setup.scan, failed, setup.model, setup.regression)


def test_a_point_cloud_cannot_be_reshaped(setup):
    with pytest.raises(BadInputError, match="point cloud"):
        DeformationTransfer(setup.scan.vertices, np.zeros((0, 3), int), setup.fit.vertices, setup.model.faces)


# ---------------------------------------------------------------------------- stimuli batches
@pytest.fixture(scope="module")
def parts(reshaper, setup):
    from scapekit.export._avatar import AvatarParts

    rig = reshaper.rig
    return AvatarParts(faces=setup.scan.faces, bone_names=tuple(rig.bone_names), parents=rig.parents,
                       bone_rotations=rig.bone_rotations, weights=rig.weights, shift=np.zeros(3),
                       animate=False)


def test_grid_parsing():
    from scapekit.reshape.stimuli import grid_variants, parse_change, parse_grid

    assert parse_grid("height=-10:10:5") == ("height", [-10.0, -5.0, 0.0, 5.0, 10.0])
    assert parse_grid("hip=-2,0,3.5") == ("hip", [-2.0, 0.0, 3.5])
    assert parse_change("weight=+3") == ("weight", 3.0)
    v = grid_variants([("height", [-1.0, 1.0]), ("hip", [0.0, 2.0])])
    assert v == [{"height": -1.0, "hip": 0.0}, {"height": -1.0, "hip": 2.0},
                 {"height": 1.0, "hip": 0.0}, {"height": 1.0, "hip": 2.0}]
    for bad, message in (("height", "NAME="), ("girth=1:2:1", "valid attributes"),
                         ("height=5:1:1", "START <= STOP"), ("height=1:5:0", "positive STEP"),
                         ("height=abc", "NAME=START")):
        with pytest.raises(BadInputError, match=message):
            parse_grid(bad)
    with pytest.raises(BadInputError, match="one --grid"):
        grid_variants([("height", [1.0]), ("height", [2.0])])


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _listed(rows):
    """Every file a manifest's rows name."""
    return {r[k[:-len("_sha256")]] for r in rows for k in r if k.endswith("_sha256")}


def test_stimuli_manifest_matches_the_files_and_resumes(reshaper, parts, tmp_path):
    import csv
    import hashlib

    from scapekit.reshape.stimuli import make_stimuli

    grids = [("height", [-2.0, 2.0]), ("hip", [0.0, 1.0])]
    out = tmp_path / "stimuli"
    rows = make_stimuli(reshaper, parts, grids, out, workers=1)
    assert len(rows) == 4
    with (out / "manifest.csv").open() as handle:
        listed = list(csv.DictReader(handle))
    assert [r["variant"] for r in listed] == [r["variant"] for r in rows]
    written = {p.name for p in out.iterdir()} - {"manifest.csv", "render.json"}
    assert written == _listed(listed)
    assert {r["png_front"] for r in listed} <= written and {r["png_left"] for r in listed} <= written
    for r in listed:
        for k in ("glb", "png_front", "png_left"):
            assert hashlib.sha256((out / r[k]).read_bytes()).hexdigest() == r[f"{k}_sha256"]
        assert r["look"] == "neutral" and r["render_id"]
        assert abs(float(r["achieved_height_cm"]) - float(r["requested_height_cm"])) < 0.1
        assert abs(float(r["achieved_hip_cm"]) - float(r["requested_hip_cm"])) < 0.1
    first = _files(out)

    # a run killed half-way: one variant's files gone, a temporary left behind
    (out / listed[2]["png_left"]).unlink()
    (out / f".{listed[3]['glb']}.abc.tmp").write_bytes(b"partial")
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    make_stimuli(reshaper, parts, grids, out, workers=1)
    assert _files(out) == first  # byte-identical, temporaries gone
    after = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert after[listed[0]["glb"]] == before[listed[0]["glb"]]  # complete variants not redone


def test_stimuli_on_a_dask_cluster_match_local(reshaper, parts, tmp_path):
    from distributed import Client, LocalCluster

    from scapekit.reshape.stimuli import make_stimuli

    grids = [("arm_length", [-1.0, 1.0])]
    make_stimuli(reshaper, parts, grids, tmp_path / "local", workers=1)
    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster, Client(cluster) as client:
        make_stimuli(reshaper, parts, grids, tmp_path / "dask", scheduler=client)
    assert _files(tmp_path / "local") == _files(tmp_path / "dask")


def test_stimuli_clips_sheet_and_render_record(reshaper, parts, tmp_path):
    """A walk clip (GIF) and a turntable clip (MP4) per variant, a sheet of three views; render.json
    says how, and a rerun with other settings redoes the variants."""
    import csv
    import json

    from PIL import Image

    from scapekit.reshape.stimuli import StimulusRendering, make_stimuli

    grids = [("height", [2.0])]
    walk = StimulusRendering(views=("front", "left", "three_quarter"), resolution=(96, 128), sheet=True,
                             look="neutral", background="transparent", clip="walk", clip_resolution=64, fps=8,
                             duration=1.0, clip_format="gif")
    out = tmp_path / "walk"
    (row,) = make_stimuli(reshaper, parts, grids, out, workers=1, rendering=walk)
    sheet = Image.open(out / row["png"])
    assert sheet.size == (3 * 96 + 2 * 16, 128) and sheet.mode == "RGBA"
    gif = Image.open(out / row["clip"])
    assert gif.n_frames == 8
    frames = []
    for k in (0, 3):
        gif.seek(k)
        frames.append(np.asarray(gif.convert("RGB")))
    assert not np.array_equal(*frames)                       # the body moves
    record = json.loads((out / "render.json").read_text())
    assert record["render_id"] == row["render_id"] and record["clip"]["kind"] == "walk"
    assert [c["view"] for c in record["cameras"]] == ["front", "left", "three_quarter"]
    assert record["stills"]["lights"]["lights"][0]["name"] == "key"
    turn = StimulusRendering(views=("front",), resolution=96, clip="turntable", clip_resolution=64, fps=6,
                             duration=1.0)
    (again,) = make_stimuli(reshaper, parts, grids, out, workers=1, rendering=turn)
    assert again["render_id"] != row["render_id"] and again["clip"].endswith("_turntable.mp4")
    with (out / "manifest.csv").open() as handle:
        assert [r["clip"] for r in csv.DictReader(handle)] == [again["clip"]]


def test_stimuli_refuse_large_grids_and_bad_requests(reshaper, parts, tmp_path):
    from scapekit.reshape.stimuli import MAX_VARIANTS, make_stimuli

    big = [("height", list(np.linspace(-1, 1, MAX_VARIANTS + 1)))]
    with pytest.raises(BadInputError, match="--yes"):
        make_stimuli(reshaper, parts, big, tmp_path / "big", workers=1)
    with pytest.raises(BadInputError, match="outside what the database spans"):
        make_stimuli(reshaper, parts, [("height", [0.0, 400.0])], tmp_path / "far", workers=1)
    assert not (tmp_path / "big").exists() and not (tmp_path / "far").exists()


def test_cli_refuses_bad_requests_before_any_work(tmp_path, capsys):
    from scapekit.cli import main

    scan = tmp_path / "scan.ply"
    trimesh.creation.icosphere().export(scan)
    out = tmp_path / "out.glb"
    cases = [(["reshape", str(scan), "-o", str(out), "--set", "wingspan=3"], "valid attributes"),
             (["reshape", str(scan), "-o", str(out)], "nothing to change"),
             (["reshape", str(scan), "-o", str(out), "--set", "height=tall"], "NAME=CENTIMETRES"),
             (["reshape", str(scan), "-o", str(tmp_path / "missing" / "o.glb"), "--set", "height=1"],
              "does not exist"),
             (["stimuli", str(scan), "-o", str(tmp_path / "s"), "--grid", "height=-100:100:1"], "--yes"),
             (["stimuli", str(scan), "-o", str(tmp_path / "s")], "no variants"),
             (["stimuli", str(scan), "-o", str(tmp_path / "s"), "--grid", "height=1", "--views", "front,top"],
              "valid views: front, back, left, right, three_quarter"),
             (["stimuli", str(scan), "-o", str(tmp_path / "s"), "--grid", "height=1", "--look", "shiny"],
              "valid looks: scan, neutral"),
             (["stimuli", str(scan), "-o", str(tmp_path / "s"), "--grid", "height=1", "--resolution", "9000"],
              "limit of 8192"),
             (["stimuli", str(scan), "-o", str(tmp_path / "s"), "--grid", "height=1", "--clip", "turntable",
               "--duration", "90"], "limit of 60 s")]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, err
    assert not out.exists() and not (tmp_path / "s").exists()


def test_reshaped_avatar_keeps_topology_uvs_and_texture(reshaper, setup, tmp_path):
    """Height +3 cm on a textured scan: the GLB has the scan's faces, UVs and texture, new positions."""
    from PIL import Image

    from scapekit.export import AvatarParts, write_avatar

    rig = reshaper.rig
    n = len(setup.scan.vertices)
    uvs = np.random.default_rng(1).uniform(0, 1, (n, 2))
    texture = np.asarray(Image.new("RGB", (8, 8), (200, 120, 90)))
    parts = AvatarParts(faces=setup.scan.faces, bone_names=tuple(rig.bone_names), parents=rig.parents,
                        bone_rotations=rig.bone_rotations, weights=rig.weights, shift=np.zeros(3),
                        uvs=uvs, texture=texture, animate=False)
    r = reshaper.reshape({"height": 3.0})
    mesh = trimesh.load(write_avatar(tmp_path / "tall.glb", parts, r.vertices, r.joints), force="mesh",
                        process=False)
    np.testing.assert_array_equal(mesh.faces, setup.scan.faces)
    np.testing.assert_allclose(mesh.visual.uv, uvs, atol=1e-6)
    np.testing.assert_allclose(mesh.vertices, r.vertices, atol=1e-6)
    assert np.ptp(mesh.vertices[:, 1]) > np.ptp(setup.scan.vertices[:, 1]) + 0.02

"""Reshaping (§5.1) to measurements in real units: regression, deformation transfer onto a scan,
changes and targets checked on the written file against the scan's truth.

The scan is synthetic, with its own topology and noise (:func:`scapekit.synthetic.make_synthetic_scan`:
re-meshed, 1 mm of noise, holes); its "fit" is the model at the truth's pose and the projection
of the truth's body, so the tests exercise reshaping, not fitting.
"""

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from scapekit.errors import BadInputError, ScapekitError
from scapekit.fit import Fit
from scapekit.reshape import (ISO_MEASUREMENTS, AttributeRegression, DeformationTransfer, PosedBody, Reshape,
                              Reshaper, build_regression, measure, unit_of)


def _fit_of(model, betas, pose, passed=True, rotation=None, translation=None, scale=1.0):
    """A Fit whose M' is exactly the model at (pose, betas), placed by a known similarity."""
    base = Fit(pose=pose, betas=betas, rotation=np.eye(3) if rotation is None else rotation,
               translation=np.zeros(3) if translation is None else translation, scale=scale,
               vertices=np.zeros((1, 3)), joints=np.zeros((1, 3)), residuals=np.zeros(1),
               quality={"passed": passed, "reasons": [] if passed else ["a test says so"]})
    vertices, joints = PosedBody(model, base)(betas)
    return Fit(**{**base.__dict__, "vertices": vertices, "joints": joints})


@pytest.fixture(scope="module")
def setup(template):
    """A model with fewer components than bodies (as the shipped 137 from 1000); a synthetic
    scan of a held-out body (30K vertices of its own, 1 mm noise, two holes, standing); its fit."""
    from scapekit.database import synthesize_bodies
    from scapekit.model import build_model
    from scapekit.synthetic import make_synthetic_scan

    database = synthesize_bodies(150, seed=4, template=template)
    model = build_model(database, template=template, explained=0.95)
    assert model.n_components < len(database) // 3
    synthetic = make_synthetic_scan(1001, pose="rest", target_verts=30_000, noise_mm=1.0, holes=2,
                                    template=template)
    scan = SimpleNamespace(vertices=synthetic.to_model_frame(), faces=synthetic.faces, path=None,
                           frame=SimpleNamespace(translation=np.zeros(3)))
    betas = model.project(synthetic.body_rest[None])[0]
    placed = _fit_of(model, betas, synthetic.pose)        # the model's own placement, then the truth's
    shift = synthetic.true_vertices_model_frame.mean(axis=0) - placed.vertices.mean(axis=0)
    fit = _fit_of(model, betas, synthetic.pose, translation=shift)
    regression = build_regression(model, database)
    return SimpleNamespace(fit=fit, scan=scan, regression=regression, model=model, truth=synthetic)


@pytest.fixture(scope="module")
def reshaper(setup):
    from scapekit.rig import rig_scan

    rig = rig_scan(setup.scan, setup.fit, setup.model, method="barycentric")
    return Reshaper(setup.scan, setup.fit, setup.model, setup.regression, rig)


@pytest.fixture(scope="module")
def parts(reshaper, setup):
    from scapekit.export._avatar import AvatarParts

    rig = reshaper.rig
    return AvatarParts(faces=setup.scan.faces, bone_names=tuple(rig.bone_names), parents=rig.parents,
                       bone_rotations=rig.bone_rotations, weights=rig.weights, shift=np.zeros(3),
                       animate=False)


def _written(reshaper, parts, result, tmp_path, name="v.glb"):
    """The result written as a GLB and read back by the definitions (Reshaper.measure_file)."""
    from scapekit.export import write_avatar

    path = write_avatar(tmp_path / name, parts, result.vertices, result.joints)
    return reshaper.measure_file(path, result.betas, shift=parts.shift)


def test_posed_body_is_affine_in_betas(setup, rng):
    body = PosedBody(setup.model, setup.fit)
    b0, d = setup.fit.betas, rng.standard_normal(setup.model.n_components)
    (m0, j0), (m1, j1), (m2, j2) = body(b0), body(b0 + d), body(b0 + 2 * d)
    np.testing.assert_allclose(m2 - m1, m1 - m0, atol=1e-12)
    np.testing.assert_allclose(j2 - j1, j1 - j0, atol=1e-12)


def test_transfer_is_linear_and_keeps_the_soles(setup, rng):
    dt = DeformationTransfer(setup.scan.vertices, setup.scan.faces, setup.fit.vertices, setup.model.faces)
    assert dt.report["matched_faces"] > 0.99
    np.testing.assert_allclose(dt.apply(setup.fit.vertices), setup.scan.vertices, atol=1e-9)
    a, b = (0.01 * rng.standard_normal(setup.fit.vertices.shape) for _ in range(2))
    da, db, dab = dt.displacement(np.stack([a, b, a + b]))
    np.testing.assert_allclose(dab, da + db, atol=1e-12)
    np.testing.assert_allclose(dt.apply(setup.fit.vertices + a) - setup.scan.vertices, da, atol=1e-9)
    np.testing.assert_allclose(da[dt.soles].mean(axis=0), 0.0, atol=1e-12)


def test_regression_explains_the_measurements(setup, tmp_path):
    from scapekit.reshape.regression import GIRTHS, LENGTHS

    reg = setup.regression
    assert reg.names == ISO_MEASUREMENTS
    assert np.all(reg.r2 > 0.85), dict(zip(reg.names, reg.r2))
    # a column of A reproduces its change on V'(β), the others of the regression held
    names = list(LENGTHS + GIRTHS)
    b = reg.mean_betas
    step = reg.delta_betas({n: (2.0 if n == "waist_girth" else 0.0) for n in names})
    before, after = (measure(setup.model.body(x), faces=setup.model.faces) for x in (b, b + step))
    assert after["waist_girth"] - before["waist_girth"] == pytest.approx(2.0, abs=0.4)
    assert abs(after["stature"] - before["stature"]) < 0.3
    # the weight direction: heavier at one stature, with more belly, hips and thighs
    w = reg.weight_direction()
    heavy = measure(setup.model.body(b + 5 * w), faces=setup.model.faces)
    assert heavy["mass"] - before["mass"] == pytest.approx(5.0, abs=1.0)
    assert abs(heavy["stature"] - before["stature"]) < 0.5
    for girth in ("waist_girth", "hip_girth", "thigh_girth"):
        assert heavy[girth] > before[girth] + 1.0, girth
    back = AttributeRegression.load(reg.save(tmp_path / "regression.npz"))
    np.testing.assert_array_equal(back.table, reg.table)
    assert back.names == reg.names


def test_the_scan_measures_its_truth(reshaper, setup):
    """Stature floor to crown within 3 mm of the true body's vertical extent; girths and mass
    close to the true body's (the scan is the true body re-meshed, with noise and holes)."""
    true_vertices = setup.truth.true_vertices_model_frame
    truth = measure(true_vertices, faces=setup.model.faces)
    before = dict(zip(reshaper.names, reshaper.before))
    assert tuple(reshaper.names) == ISO_MEASUREMENTS
    assert before["stature"] == pytest.approx(100 * np.ptp(true_vertices[:, 1]), abs=0.3)
    assert before["mass"] == pytest.approx(truth["mass"], rel=0.02)
    for name in ("chest_girth", "waist_girth", "hip_girth", "inseam", "arm_length", "shoulder_breadth"):
        assert before[name] == pytest.approx(truth[name], abs=1.5), name
    assert any("closed by" in note for note in reshaper.notes)          # its holes, by the fit


def test_zero_change_is_the_identity(reshaper, setup):
    r = reshaper.reshape({})
    np.testing.assert_allclose(r.vertices, setup.scan.vertices, atol=1e-8)
    np.testing.assert_allclose(r.betas, setup.fit.betas, atol=1e-12)


def test_targets_round_trip_through_the_written_file(reshaper, parts, tmp_path):
    """--target stature=... --target bmi=...: the GLB read back measures them; the lengths held."""
    before = dict(zip(reshaper.names, reshaper.before))
    goal = {"stature": before["stature"] + 4.0, "bmi": round(before["bmi"] + 1.5, 1)}
    r = reshaper.reshape(targets=goal)
    got = _written(reshaper, parts, r, tmp_path)
    assert got["stature"] == pytest.approx(goal["stature"], abs=0.5)
    assert got["bmi"] == pytest.approx(goal["bmi"], abs=0.2)
    for held in ("inseam", "arm_length", "shoulder_breadth"):
        assert held in r.held and got[held] == pytest.approx(before[held], abs=0.5), held
    assert r.named == ("stature", "bmi")


@pytest.mark.parametrize("change", [{"stature": -3.0}, {"waist_girth": 3.0}, {"mass": -4.0}, {"bmi": "+10%"}])
def test_changes_are_met_and_the_rest_held(reshaper, parts, tmp_path, change):
    r = reshaper.reshape(change)
    got = _written(reshaper, parts, r, tmp_path)
    for name, goal in r.requested.items():
        tolerance = {"kg": 0.15, "kg/m²": 0.05}.get(unit_of(name), 0.15)     # the solve's 0.1, and float32
        assert got[name] == pytest.approx(goal, abs=tolerance), name
        assert r.achieved[name] == pytest.approx(got[name], abs=0.02), name  # achieved is the file's reading
    if "mass" in change or "bmi" in change:          # weight goes on as the database puts it on
        assert "waist_girth" not in r.held
    else:
        assert "waist_girth" in r.held or "waist_girth" in r.named


def test_a_mass_change_is_not_a_uniform_inflation(reshaper):
    """+6 kg at one stature: the waist grows more, relative to its size, than the neck."""
    r = reshaper.reshape({"mass": 6.0})
    grow = {k: r.achieved[k] / r.before[k] - 1 for k in ("waist_girth", "hip_girth", "neck_girth")}
    assert grow["waist_girth"] > 1.3 * grow["neck_girth"] > 0
    assert abs(r.achieved["stature"] - r.before["stature"]) < 0.1


def test_preview_is_the_full_solve(reshaper, setup):
    delta = {"stature": 2.0, "waist_girth": 1.0, "inseam": -1.0}
    X, joints = reshaper.preview(delta)
    u = np.array([delta.get(k, 0.0) for k in reshaper.controls]) @ reshaper._sliders
    full = reshaper.transfer.apply(reshaper.body(setup.fit.betas + reshaper.directions @ u)[0])
    assert np.abs(X - full).max() < 1e-7
    np.testing.assert_allclose(joints, reshaper.rig.joints_for(X), atol=1e-7)
    got = reshaper.measure(X)
    for name, d in delta.items():
        assert got[name] - reshaper.before[reshaper.names.index(name)] == pytest.approx(d, abs=0.3), name


def test_correlated_change_moves_limbs_with_stature(reshaper):
    r = reshaper.reshape({"stature": 3.0}, correlated=True)
    assert r.achieved["stature"] - r.before["stature"] == pytest.approx(3.0, abs=0.1)
    assert r.achieved["inseam"] > r.before["inseam"] + 0.5 and not r.held


def test_the_papers_attributes_stay_reachable(setup, reshaper):
    paper = Reshaper(setup.scan, setup.fit, setup.model, setup.regression, attributes="paper")
    assert paper.names == ("height", "weight", "chest", "hip", "leg_length", "arm_length")
    assert paper.before[0] == pytest.approx(reshaper.before[0], abs=1e-9)   # height is stature
    r = paper.reshape({"leg_length": 2.0, "stature": 1.0})
    assert r.achieved["leg_length"] - r.before["leg_length"] == pytest.approx(2.0, abs=0.1)
    assert r.achieved["height"] - r.before["height"] == pytest.approx(1.0, abs=0.1)


def test_reshape_saves_and_loads(reshaper, tmp_path):
    r = reshaper.reshape({"arm_length": 1.0})
    back = Reshape.load(r.save(tmp_path / "reshape.npz"))
    np.testing.assert_array_equal(back.vertices, r.vertices)
    assert back.achieved == r.achieved and back.held == r.held and "before" in back.table()


def test_bad_requests_are_refused_plainly(reshaper):
    cases = [({"wingspan": 3}, None, r"unknown measurement 'wingspan'; valid: stature \(cm\), mass \(kg\)"),
             ({"weight": 3}, None, r"give mass \(kg\) or bmi"),
             ({"stature": 500}, None, r"stature 6\d\d\.\d cm is outside what the database spans \(\d"),
             ({"bmi": "+300%"}, None, r"bmi \d+\.\d kg/m² is outside what the database spans"),
             ({"mass": "+400%"}, None, "mass .* kg is outside"),
             (None, {"bmi": "22%"}, "a target is an absolute value in kg/m²"),
             ({"stature": 1}, {"stature": 170}, "either a change or a target"),
             ({"mass": 1, "bmi": 1}, None, "mass or bmi, not both"),
             ({"stature": float("nan")}, None, "finite"),
             ({"stature": "tall"}, None, "not a number")]
    for deltas, targets, match in cases:
        with pytest.raises(BadInputError, match=match) as info:
            reshaper.reshape(deltas, targets)
        assert "\n" not in str(info.value)


def test_the_range_check_adds_the_change_to_the_scan(setup):
    """Item 6: a scan fitted at scale 1.15 is already tall; a change that the rest model could
    take takes the scan past the database, and is refused."""
    model, fit = setup.model, setup.fit
    big = _fit_of(model, fit.betas, fit.pose, scale=1.15)
    scan = SimpleNamespace(vertices=1.15 * setup.scan.vertices, faces=setup.scan.faces, path=None,
                           frame=SimpleNamespace(translation=np.zeros(3)))
    r = Reshaper(scan, big, model, setup.regression)
    high = setup.regression.span("stature")[1] + 0.1 * np.ptp(setup.regression.column("stature"))
    change = high - r.before[0] + 2.0
    assert 100 * np.ptp(model.body(fit.betas)[:, 1]) + change < high      # what the old check added it to
    with pytest.raises(BadInputError, match="outside what the database spans"):
        r.reshape({"stature": change})


def test_a_scan_far_from_human_size_is_noted(setup, reshaper):
    """A scan at 0.6 of its size (a 1 m "man", as a mesh in the wrong units reads): its own
    measurements are far outside the database's, and the set-up says so, naming them."""
    model, fit = setup.model, setup.fit
    small = _fit_of(model, fit.betas, fit.pose, scale=0.6)
    scan = SimpleNamespace(vertices=0.6 * setup.scan.vertices, faces=setup.scan.faces, path=None,
                           frame=SimpleNamespace(translation=np.zeros(3)))
    r = Reshaper(scan, small, model, setup.regression)
    [note] = [n for n in r.notes if "far outside" in n]
    assert "stature" in note and "--height" in note
    with pytest.raises(BadInputError, match="outside what the database spans"):    # and its goals refused
        r.reshape({"waist_girth": 1.0})
    assert not any("far outside" in n for n in reshaper.notes)                # the scan at its size


def test_mass_on_an_open_scan_without_a_passing_fit_is_refused(setup):
    failed = Fit(**{**setup.fit.__dict__, "quality": {"passed": False, "reasons": ["a test says so"]}})
    r = Reshaper(setup.scan, failed, setup.model, setup.regression, throw=False)
    assert "mass" not in r.names and any("fit failed" in n for n in r.notes)
    with pytest.raises(BadInputError, match="mass cannot be measured on this scan.*fit failed its quality check"):
        r.reshape({"mass": 2.0})
    assert r.reshape({"stature": 1.0}).achieved["stature"] == pytest.approx(r.before[0] + 1.0, abs=0.1)


def test_a_failed_fit_is_not_reshaped(setup):
    failed = Fit(**{**setup.fit.__dict__, "quality": {"passed": False, "reasons": ["a test says so"]}})
    with pytest.raises(ScapekitError, match="a test says so"):
        Reshaper(setup.scan, failed, setup.model, setup.regression)


def test_a_point_cloud_cannot_be_reshaped(setup):
    with pytest.raises(BadInputError, match="point cloud"):
        DeformationTransfer(setup.scan.vertices, np.zeros((0, 3), int), setup.fit.vertices, setup.model.faces)


# ---------------------------------------------------------------------------- stimuli batches
def test_grid_parsing():
    from scapekit.reshape.stimuli import Grid, grid_variants, parse_change, parse_grid, parse_target

    assert parse_grid("height=-10:10:5") == Grid("stature", [-10.0, -5.0, 0.0, 5.0, 10.0], "change")
    assert parse_grid("hip_girth=-2,0,3.5") == Grid("hip_girth", [-2.0, 0.0, 3.5], "change")
    assert parse_grid("bmi=-20%:+20%:10%") == Grid("bmi", ["-20%", "-10%", "+0%", "+10%", "+20%"], "change")
    assert parse_grid("bmi=18.5,22,25,30") == Grid("bmi", [18.5, 22.0, 25.0, 30.0], "target")
    assert parse_change("mass=+5") == ("mass", 5.0) and parse_change("bmi=+10%") == ("bmi", "+10%")
    assert parse_target("stature=180") == ("stature", 180.0)
    v = grid_variants([("stature", [-1.0, 1.0]), ("hip_girth", [0.0, 2.0])])
    assert v == [{"stature": -1.0, "hip_girth": 0.0}, {"stature": -1.0, "hip_girth": 2.0},
                 {"stature": 1.0, "hip_girth": 0.0}, {"stature": 1.0, "hip_girth": 2.0}]
    for bad, message in (("height", "NAME="), ("girth=1:2:1", r"valid: stature \(cm\)"),
                         ("height=5:1:1", "START <= STOP"), ("height=1:5:0", "positive STEP"),
                         ("height=abc", "NAME=START"), ("bmi=-5%,2", "every value as a percentage or none"),
                         ("bmi=0,22", "unsigned values are absolute targets")):
        with pytest.raises(BadInputError, match=message):
            parse_grid(bad)
    with pytest.raises(BadInputError, match="a percentage is a change"):
        parse_target("bmi=+10%")
    with pytest.raises(BadInputError, match="one --grid"):
        grid_variants([("stature", [1.0]), ("height", [2.0])])


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _listed(rows):
    """Every file a manifest's rows name."""
    return {r[k[:-len("_sha256")]] for r in rows for k in r if k.endswith("_sha256")}


def test_stimuli_manifest_matches_the_files_and_resumes(reshaper, parts, tmp_path):
    import csv
    import hashlib

    from scapekit.reshape.stimuli import make_stimuli

    grids = [("stature", [-2.0, 2.0]), ("bmi", ["+0%", "+5%"])]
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
        # achieved: the written GLB read back and measured; requested on the scan's own values
        assert abs(float(r["achieved_stature_cm"]) - float(r["requested_stature_cm"])) < 0.5
        assert abs(float(r["achieved_bmi_kg_m2"]) - float(r["requested_bmi_kg_m2"])) < 0.2
        assert r["fit"] == "fit.npz" and len(r["betas"].split()) == reshaper.model.n_components
    # every β: the variant rebuilds from the manifest and the fit beside it
    last = listed[-1]
    fit = Fit.load(out / last["fit"])
    betas = np.array([float(b) for b in last["betas"].split()])
    rebuilt = reshaper.transfer.apply(PosedBody(reshaper.model, fit)(betas)[0])
    glb = trimesh.load(out / last["glb"], force="mesh", process=False)
    assert np.abs(rebuilt - glb.vertices).max() < 1e-5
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

    grids = [("stature", [2.0])]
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

    big = [("stature", list(np.linspace(-1, 1, MAX_VARIANTS + 1)))]
    with pytest.raises(BadInputError, match="--yes"):
        make_stimuli(reshaper, parts, big, tmp_path / "big", workers=1)
    with pytest.raises(BadInputError, match="outside what the database spans"):
        make_stimuli(reshaper, parts, [("stature", [0.0, 400.0])], tmp_path / "far", workers=1)
    with pytest.raises(BadInputError, match="bmi 6\\d\\.\\d kg/m² is outside"):
        make_stimuli(reshaper, parts, [("bmi", [18.0, 60.0], "target")], tmp_path / "far", workers=1)
    assert not (tmp_path / "big").exists() and not (tmp_path / "far").exists()


def test_cli_refuses_bad_requests_before_any_work(tmp_path, capsys):
    from scapekit.cli import main

    scan = tmp_path / "scan.ply"
    trimesh.creation.icosphere().export(scan)
    out = tmp_path / "out.glb"
    cases = [(["reshape", str(scan), "-o", str(out), "--set", "wingspan=3"], "valid: stature (cm), mass (kg)"),
             (["reshape", str(scan), "-o", str(out)], "nothing to change"),
             (["reshape", str(scan), "-o", str(out), "--set", "height=tall"], "NAME=VALUE in cm, kg or kg/m²"),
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
    r = reshaper.reshape({"height": 3.0})          # height means stature
    mesh = trimesh.load(write_avatar(tmp_path / "tall.glb", parts, r.vertices, r.joints), force="mesh",
                        process=False)
    np.testing.assert_array_equal(mesh.faces, setup.scan.faces)
    np.testing.assert_allclose(mesh.visual.uv, uvs, atol=1e-6)
    np.testing.assert_allclose(mesh.vertices, r.vertices, atol=1e-6)
    assert np.ptp(mesh.vertices[:, 1]) > np.ptp(setup.scan.vertices[:, 1]) + 0.02

import dataclasses

import numpy as np
import pytest
import trimesh

from _stages import assert_same_stage
from scapekit.database import (BodyDatabase, load_registered_meshes, macro_target_weights,
                               sample_parameters, synthesize_bodies, age_value, age_years)
from scapekit.errors import BadInputError


def test_synthesis_is_deterministic_by_seed(template):
    a = synthesize_bodies(3, seed=11, template=template)
    b = synthesize_bodies(3, seed=11, template=template)
    c = synthesize_bodies(3, seed=12, template=template)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.joints, b.joints)
    assert not np.allclose(a.vertices, c.vertices)


def test_bodies_are_adults_of_human_height(database):
    heights = np.ptp(database.vertices[:, :, 1], axis=1)
    assert np.all((1.2 < heights) & (heights < 2.3))
    ages = age_years(database.parameters[:, database.parameter_names.index("age")])
    assert np.all((ages >= 18 - 1e-9) & (ages <= 80 + 1e-9))


def test_joints_follow_the_shape(database, template):
    rig = template.skeleton(database.skeleton)
    head, foot = rig.index("head"), rig.index("foot_l")
    stature = database.joints[:, head, 1] - database.joints[:, foot, 1]
    heights = np.ptp(database.vertices[:, :, 1], axis=1)
    assert np.corrcoef(stature, heights)[0, 1] > 0.98


def test_macro_weights_are_products_of_partitions_of_unity(rng):
    for _ in range(20):
        race = rng.dirichlet(np.ones(3))
        params = dict(gender=rng.random(), age=rng.uniform(0.2, 1.0), muscle=rng.random(),
                      weight=rng.random(), height=rng.random(), proportions=rng.random(),
                      african=race[0], asian=race[1], caucasian=race[2])
        w = macro_target_weights(params)
        universal = sum(v for k, v in w.items() if "/universal-" in k)
        ethnic = sum(v for k, v in w.items() if k.count("/") == 1 and "universal" not in k)
        assert universal == pytest.approx(1.0) and ethnic == pytest.approx(1.0)
        height = sum(v for k, v in w.items() if "/height/" in k)
        assert height == pytest.approx(abs(params["height"] - 0.5) / 0.5)


def test_age_mapping_round_trips():
    years = np.array([18.0, 25.0, 40.0, 80.0])
    np.testing.assert_allclose(age_years(age_value(years)), years)
    assert age_value(25.0) == 0.5 and age_value(11.0) == 0.1875


def test_parameters_are_bounded(template):
    params, names = sample_parameters(200, seed=0, template=template)
    macro = params[:, :9]
    assert macro.min() >= 0 and macro.max() <= 1
    np.testing.assert_allclose(macro[:, 6:9].sum(axis=1), 1.0)
    assert np.abs(params[:, 9:]).max() <= 0.5
    assert len(names) == params.shape[1]


def test_database_save_load_round_trip(database, tmp_path):
    path = database.save(tmp_path / "db.npz")
    back = BodyDatabase.load(path)
    assert_same_stage(database, back)  # every field, by value and type
    registered = dataclasses.replace(database.subset(slice(0, 2)), joints=None, tails=None, seed=None)
    assert_same_stage(registered, BodyDatabase.load(registered.save(tmp_path / "registered.npz")))


def _write(path, vertices, faces):
    trimesh.Trimesh(vertices, faces, process=False).export(path)


def test_load_registered_meshes_detects_units_and_keeps_order(database, template, tmp_path):
    for i in range(3):
        _write(tmp_path / f"body{i}.obj", database.vertices[i] * 100.0, template.faces)  # cm
    loaded = load_registered_meshes(tmp_path, template=template)
    assert loaded.names == ("body0.obj", "body1.obj", "body2.obj")
    np.testing.assert_allclose(loaded.vertices, database.vertices[:3], atol=1e-7)
    assert loaded.joints is None


def test_registered_mesh_with_wrong_vertex_count_names_the_file(database, template, tmp_path):
    _write(tmp_path / "a_good.obj", database.vertices[0], template.faces)
    _write(tmp_path / "b_bad.ply", database.vertices[0][:100], template.faces[template.faces.max(1) < 100])
    with pytest.raises(BadInputError, match=r"b_bad\.ply.*100 vertices"):
        load_registered_meshes(tmp_path, template=template)


def test_registered_mesh_with_nan_names_the_file(database, template, tmp_path):
    v = database.vertices[0].copy()
    v[5] = np.nan
    _write(tmp_path / "nan.obj", v, template.faces)
    with pytest.raises(BadInputError, match=r"nan\.obj.*NaN"):
        load_registered_meshes(tmp_path, template=template, units="m")


def test_unreadable_registered_mesh_names_the_file(template, tmp_path):
    (tmp_path / "broken.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 13380\n")
    with pytest.raises(BadInputError, match=r"broken\.ply"):
        load_registered_meshes(tmp_path, template=template)


def test_empty_or_missing_folder(tmp_path):
    with pytest.raises(BadInputError, match="no meshes"):
        load_registered_meshes(tmp_path)
    with pytest.raises(BadInputError, match="not a folder"):
        load_registered_meshes(tmp_path / "missing")

"""Landmarks and the paper's six attributes (§5.1) on template landmarks; the ISO measurement
set is tests/test_measurements.py's."""

import doctest
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from scapekit.errors import BadInputError
from scapekit.reshape import (ISO_MEASUREMENTS, PAPER_ATTRIBUTES, Landmarks, attribute_jacobian,
                              landmarks_on_scan, measure, measure_attributes, template_landmarks)

ATTRIBUTES = PAPER_ATTRIBUTES

# Plausible ranges for an adult of the template's height (1.666 m), in cm.
HUMAN_RANGES = {
    "weight": (14, 35),  # abdominal depth at the navel
    "chest": (16, 32),  # chest depth at the nipples
    "hip": (28, 45),  # bitrochanteric breadth
    "leg_length": (75, 100),  # hip joint to sole, ~0.52 of height
    "arm_length": (45, 70),  # acromion to palm
}


@pytest.fixture(scope="module")
def landmarks(template):
    return template_landmarks(template)


@pytest.fixture(scope="module")
def template_measures(template, landmarks):
    return dict(zip(ATTRIBUTES, measure_attributes(template.vertices, landmarks)[0]))


@pytest.fixture(scope="module")
def template_iso(template, landmarks):
    return measure(template.vertices, landmarks, template.faces)


@pytest.mark.parametrize("name", ["landmarks", "attributes", "girths", "measurements"])
def test_doctests(name):
    module = sys.modules[f"scapekit.reshape.{name}"]
    assert doctest.testmod(module, raise_on_error=True).attempted >= 1


def test_landmarks_are_cached_affine_combinations(template, landmarks):
    assert template_landmarks() is template_landmarks()
    assert landmarks.matrix.shape == (landmarks.n_landmarks, template.n_verts)
    np.testing.assert_allclose(np.asarray(landmarks.matrix.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    # Each landmark is local: one vertex or a ring of at most a hundred.
    assert np.diff(landmarks.matrix.indptr).max() <= 100


def test_landmarks_are_mirror_symmetric(template, landmarks):
    """The template is left-right symmetric, so are the rules that found the landmarks."""
    P = landmarks.positions(template.vertices)
    mirror = np.array([-1.0, 1.0, 1.0])
    for name in landmarks.names:
        if name.endswith("_l"):
            other = P[landmarks.index(name[:-2] + "_r")]
            np.testing.assert_allclose(P[landmarks.index(name)] * mirror, other, atol=1e-9)
        elif not name.endswith("_r"):
            assert abs(P[landmarks.index(name), 0]) < 1e-9, name


def test_joint_landmarks_reproduce_rig_joints(template, landmarks, database):
    """Exactly on the template; within a few cm on bodies 1.3-2.1 m tall."""
    rig = template.skeleton("game_engine")
    heads = rig.heads(template.points)
    pairs = {"hip_joint": "thigh", "knee": "calf", "ankle": "foot", "elbow": "lowerarm",
             "wrist": "hand"}
    P = np.stack([landmarks.positions(v) for v in database.vertices])
    for side in "lr":
        for name, bone in pairs.items():
            k, j = landmarks.index(f"{name}_{side}"), rig.index(f"{bone}_{side}")
            np.testing.assert_allclose(landmarks.positions(template.vertices)[k], heads[j],
                                       atol=1e-12)
            error = np.linalg.norm(P[:, k] - database.joints[:, j], axis=1)
            assert error.max() < 0.04, (name, error.max())


def test_template_measures_plausibly(template_measures):
    m = template_measures
    assert abs(m["height"] - 166.6) < 0.5
    for name, (low, high) in HUMAN_RANGES.items():
        assert low < m[name] < high, (name, m[name])
    assert 0.45 < m["leg_length"] / m["height"] < 0.6


def test_scaling_and_translation(template, landmarks, template_measures):
    s, shift = 1.17, np.array([0.3, -2.0, 5.0])
    scaled = measure_attributes(s * template.vertices + shift, landmarks)[0]
    np.testing.assert_allclose(scaled, s * np.array([template_measures[a] for a in ATTRIBUTES]), rtol=1e-9)


def test_up_axis(template, landmarks, template_measures, template_iso):
    """A body lying with its head along +Z measures the same with up=2 (up=(0, 0, 1))."""
    rotate = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # y -> z
    lying = template.vertices @ rotate.T
    np.testing.assert_allclose(measure_attributes(lying, landmarks, up=2)[0],
                               [template_measures[a] for a in ATTRIBUTES], rtol=1e-9)
    m = measure(lying, landmarks, template.faces, up=(0.0, 0.0, 1.0))
    for name in ISO_MEASUREMENTS:
        assert m[name] == pytest.approx(template_iso[name], rel=1e-6, abs=1e-6), name


def test_batch_matches_single(template, landmarks, database):
    batch = measure_attributes(database.vertices[:5], landmarks)
    assert batch.shape == (5, len(ATTRIBUTES))
    for row, v in zip(batch, database.vertices[:5]):
        np.testing.assert_allclose(row, measure_attributes(v[None], landmarks)[0], rtol=1e-12)
    assert measure_attributes(template.vertices, landmarks).shape == (1, len(ATTRIBUTES))


def test_jacobian_matches_finite_differences(database, landmarks, rng):
    V = database.vertices[7]
    J = attribute_jacobian(V, landmarks)
    assert J.shape == (len(ATTRIBUTES), V.size)
    eps = 1e-6
    for _ in range(3):
        direction = rng.standard_normal(V.shape)
        plus = measure_attributes(V + eps * direction, landmarks)[0]
        minus = measure_attributes(V - eps * direction, landmarks)[0]
        np.testing.assert_allclose(J @ direction.ravel(), (plus - minus) / (2 * eps),
                                   rtol=1e-6, atol=1e-6)
    # Height moves only with the up-coordinates: one unit per metre of head top, 100 cm.
    top = landmarks.matrix[landmarks.index("head_top")].indices[0]
    assert J[0, 3 * top + 1] == pytest.approx(100.0)
    assert np.all(J[0].reshape(-1, 3)[:, [0, 2]] == 0.0)
    # Lifting the whole body changes nothing.
    lift = np.tile([0.0, 1.0, 0.0], len(V))
    np.testing.assert_allclose(J @ lift, 0.0, atol=1e-9)


def test_database_measures_correlate(database, landmarks, template):
    A = measure_attributes(database.vertices, landmarks)
    true_height = 100 * np.ptp(database.vertices[:, :, 1], axis=1)
    assert np.abs(A[:, 0] - true_height).max() < 1.0
    assert np.corrcoef(A[:, 0], true_height)[0, 1] > 0.999
    # Leg length against the same polyline through the rig's ground-truth joints.
    rig = template.skeleton("game_engine")
    J = database.joints
    sole = np.stack([landmarks.positions(v) for v in database.vertices])
    truth = 0.0
    for s in "lr":
        hip, knee, ankle = (J[:, rig.index(f"{b}_{s}")] for b in ("thigh", "calf", "foot"))
        foot = sole[:, landmarks.index(f"sole_{s}")]
        truth = truth + 50 * sum(np.linalg.norm(a - b, axis=1)
                                 for a, b in ((hip, knee), (knee, ankle), (ankle, foot)))
    assert np.corrcoef(A[:, 4], truth)[0, 1] > 0.99
    assert np.corrcoef(A[:, 4], A[:, 0])[0, 1] > 0.9
    assert np.corrcoef(A[:, 5], A[:, 0])[0, 1] > 0.8
    # The tape girths go with the matching depths and widths, mass with stature × waist².
    iso = [measure(v, landmarks, template.faces) for v in database.vertices]
    col = {k: np.array([x[k] for x in iso]) for k in ISO_MEASUREMENTS}
    assert np.abs(col["stature"] - true_height).max() < 0.3
    assert np.corrcoef(A[:, 1], col["waist_girth"])[0, 1] > 0.7      # the navel sits below the waist
    assert np.corrcoef(A[:, 2], col["chest_girth"])[0, 1] > 0.8
    assert np.corrcoef(A[:, 3], col["hip_girth"])[0, 1] > 0.8
    assert np.corrcoef(col["mass"], col["stature"] * col["waist_girth"] ** 2)[0, 1] > 0.9


def test_landmarks_on_scan_of_template_itself(template, landmarks, template_iso):
    on_scan = landmarks_on_scan(landmarks, template.vertices, template.vertices, template.faces)
    assert on_scan.names == landmarks.names
    m = measure(template.vertices, on_scan, template.faces)
    for name in ISO_MEASUREMENTS:
        assert m[name] == pytest.approx(template_iso[name], abs=1e-6), name


def test_landmarks_on_shuffled_scan(template, landmarks, template_iso, rng):
    """A scan is any vertex order: a permuted template (landmarks and parts carried) measures the same."""
    from scapekit.reshape import template_face_parts

    perm = rng.permutation(template.n_verts)
    V, F = template.vertices[perm], np.argsort(perm)[template.faces]
    m = measure(V, landmarks_on_scan(landmarks, template.vertices, V, F), F, parts=template_face_parts())
    for name in ISO_MEASUREMENTS:
        assert m[name] == pytest.approx(template_iso[name], abs=1e-6), name


@pytest.mark.parametrize("scheme", ["midpoint", "loop"])
def test_landmarks_on_subdivided_scan(template, landmarks, template_measures, template_iso, scheme):
    import trimesh

    from scapekit.reshape import face_parts_on_scan, template_face_parts, triangle_correspondence

    subdivide = {"midpoint": trimesh.remesh.subdivide,
                 "loop": trimesh.remesh.subdivide_loop}[scheme]
    V, F = subdivide(template.vertices, template.faces)
    assert len(V) > 3 * template.n_verts
    on_scan = landmarks_on_scan(landmarks, template.vertices, V, F)
    a = measure_attributes(V, on_scan)[0]
    for i, name in enumerate(ATTRIBUTES):
        assert a[i] == pytest.approx(template_measures[name], abs=0.3), name
    parts = face_parts_on_scan(template_face_parts(),
                               triangle_correspondence(V, F, template.vertices, template.faces))
    m = measure(V, on_scan, F, parts=parts)
    for name in ISO_MEASUREMENTS:
        tolerance = {"mass": 0.01 * template_iso["mass"], "bmi": 0.01 * template_iso["bmi"]}.get(name, 1.0)
        assert m[name] == pytest.approx(template_iso[name], abs=tolerance), name


def test_transfer_composes(template, landmarks):
    identity = sp.identity(template.n_verts, format="csr")
    moved = landmarks.transfer(identity)
    assert (moved.matrix != landmarks.matrix).nnz == 0
    with pytest.raises(BadInputError, match="rows"):
        landmarks.transfer(sp.identity(10))


@pytest.mark.parametrize("call, match", [
    (lambda V, F, lm: measure_attributes(V[:, :2], lm), "vertices_batch"),
    (lambda V, F, lm: measure_attributes(V[None, :-1], lm), "vertices_batch"),
    (lambda V, F, lm: measure_attributes(V, lm, up=3), "up should be"),
    (lambda V, F, lm: attribute_jacobian(V.T, lm), "vertices"),
    (lambda V, F, lm: attribute_jacobian(np.full_like(V, np.nan), lm), "non-finite"),
    (lambda V, F, lm: landmarks_on_scan(lm, V, V[:, :2], F), "scan_vertices"),
    (lambda V, F, lm: Landmarks(("a", "b"), sp.csr_matrix((1, 3))), "rows"),
])
def test_bad_input(template, landmarks, call, match):
    with pytest.raises(BadInputError, match=match) as info:
        call(template.vertices, template.faces, landmarks)
    assert "\n" not in str(info.value)

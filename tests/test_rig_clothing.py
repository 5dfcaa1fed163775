"""Rig transfer under clothing: harmonic weights where a garment leaves the body, and eq. 6
joints carried onto the skin (issue 14)."""

import numpy as np
import pytest
import trimesh

from scapekit.rig import barycentric_weights, harmonic_weights
from scapekit.rig.stage import clothed_joint_coordinates


def _tube(radius, height, centre=(0.0, 0.0), sections=64, rings=40, bottom=0.0, capped=False):
    """An open vertical tube (outward normals), as one mesh."""
    phi = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    y = np.linspace(bottom + height, bottom, rings)
    V = np.array([[centre[0] + radius * np.sin(p), yy, centre[1] + radius * np.cos(p)] for yy in y for p in phi])
    F = []
    for k in range(rings - 1):
        for i in range(sections):
            a, b = k * sections + i, k * sections + (i + 1) % sections
            F += [[a, a + sections, b], [b, a + sections, b + sections]]
    mesh = trimesh.Trimesh(V, np.asarray(F), process=False)
    if capped:
        mesh = trimesh.util.concatenate([mesh, trimesh.Trimesh(*_caps(V, sections, rings), process=False)])
    return mesh


def _caps(V, sections, rings):
    top, bottom = V[:sections].mean(axis=0), V[-sections:].mean(axis=0)
    W = np.vstack([V, top, bottom])
    t, b = len(V), len(V) + 1
    F = [[t, (i + 1) % sections, i] for i in range(sections)]
    last = (rings - 1) * sections
    F += [[b, last + i, last + (i + 1) % sections] for i in range(sections)]
    return W, np.asarray(F)


@pytest.fixture(scope="module")
def legs_and_skirt():
    """Two legs (M': capped tubes at x = ±0.1, radius 6 cm, weights left / right) and a scan:
    a skirt (a tube of radius 21 cm round both, from y = 0.3 to 0.8, labelled garment) and
    the legs below it (skin)."""
    left = _tube(0.06, 0.9, centre=(0.1, 0.0), sections=48, rings=60, capped=True)
    right = _tube(0.06, 0.9, centre=(-0.1, 0.0), sections=48, rings=60, capped=True)
    model = trimesh.util.concatenate([left, right])
    W = np.zeros((len(model.vertices), 2))
    W[: len(left.vertices), 0] = 1.0
    W[len(left.vertices):, 1] = 1.0
    skirt = _tube(0.21, 0.5, bottom=0.3, sections=160, rings=60)
    shins = [_tube(0.06, 0.28, centre=(x, 0.0), sections=48, rings=24) for x in (0.1, -0.1)]
    scan = trimesh.util.concatenate([skirt, *shins])
    labels = np.zeros(len(scan.vertices), np.int8)
    labels[: len(skirt.vertices)] = 1
    return np.asarray(model.vertices), np.asarray(model.faces), W, np.asarray(scan.vertices), np.asarray(scan.faces), labels


def test_a_skirt_blends_the_legs_and_is_not_pinned_to_the_wrong_one(legs_and_skirt):
    MV, MF, W, V, F, labels = legs_and_skirt
    plain = harmonic_weights(V, F, MV, MF, W, pairing="scan", max_distance=0.2).weights
    clothed = harmonic_weights(V, F, MV, MF, W, pairing="scan", scan_labels=labels)
    bary = barycentric_weights(V, MV, MF, W)
    skirt = labels == 1
    mid = skirt & (np.abs(V[:, 1] - 0.55) < 0.02)
    x = V[mid, 0] / 0.21                                   # -1 (right side) .. 1 (left side)
    front = V[mid, 2] > 0
    w = clothed.weights[mid, 0]
    order = np.argsort(x[front])
    # the left-leg weight rises smoothly and monotonically across the front, 1/2 at the centre
    assert np.all(np.diff(w[front][order]) > -0.02)
    centre = np.abs(x) < 0.05
    assert np.all(np.abs(w[centre] - 0.5) < 0.15)
    assert np.all(w[x > 0.9] > 0.95) and np.all(w[x < -0.9] < 0.05)
    # the closest leg (barycentric, or eq. 7 pinning every compatible point) jumps at the centre
    for jumping in (bary[mid, 0], plain[mid, 0]):
        assert np.all((jumping[centre] < 0.05) | (jumping[centre] > 0.95))
    assert clothed.report["n_boundary"] < int((~skirt).sum() + skirt.sum())
    skin = ~skirt
    np.testing.assert_allclose(clothed.weights[skin], plain[skin], atol=1e-9)  # skin pinned as before


def test_hair_is_pinned_to_the_head_only(legs_and_skirt):
    """Hair (label 2) lying on a non-head part stays free; on a head part it is pinned."""
    MV, MF, W, V, F, labels = legs_and_skirt
    hair = np.where(labels == 1, 2, 0).astype(np.int8)
    on_left = harmonic_weights(V, F, MV, MF, W, pairing="scan", scan_labels=hair, head_joints=[0]).weights
    skirt = labels == 1
    # only left-leg points may pin the hair: the whole skirt takes the left leg's weights
    assert np.all(on_left[skirt, 0] > 0.99)


def test_joints_under_clothing_come_from_the_body_under_it_or_the_fit():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(200, 3))
    coords = rng.random((3, 200))
    coords /= coords.sum(axis=1, keepdims=True)
    labels = np.zeros(200, np.int8)
    labels[:100] = 1
    body = V[:100] - 0.05 * rng.normal(size=(100, 3))      # the body point under each garment vertex
    coords[0, 100:] = 0.0  # joint 0 lies wholly under the garment
    coords[0] /= coords[0].sum()
    coords[1, :100] = 0.0  # joint 1 wholly on skin
    coords[1] /= coords[1].sum()
    offset = rng.normal(size=(3, 3))
    model_joints = rng.normal(size=(3, 3))
    c, o = clothed_joint_coordinates(coords, offset, labels, model_joints, V, body)
    joints = c @ V + o
    np.testing.assert_allclose(joints[0], model_joints[0])                 # from M'
    np.testing.assert_allclose(joints[1], coords[1] @ V + offset[1])       # eq. 6 as before
    under = V.copy()
    under[:100] = body                                                      # the scan with the cloth pushed back
    share = coords[2, 100:].sum()
    alpha = np.clip((share - 0.3) / 0.4, 0, 1)
    np.testing.assert_allclose(joints[2], alpha * (coords[2] @ under + offset[2]) + (1 - alpha) * model_joints[2])
    # still linear in the scan: a moved scan moves the joints by the same coordinates
    np.testing.assert_allclose(c @ (V + 1.0) + o, joints + c.sum(axis=1, keepdims=True))

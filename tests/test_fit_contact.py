"""The fit's self-contact pairs: a body part found inside another is pulled back out."""

import numpy as np
import trimesh

from scapekit.fit.contact import PART_BONES, body_parts, floor_pairs, self_contact_pairs
from scapekit.geometry import vertex_normals

LEFT_LEG, RIGHT_LEG, LEFT_ARM = 0, 1, 2


def _two_spheres(gap, parts=(LEFT_LEG, RIGHT_LEG), radius=0.1):
    """Two unit-density spheres ``gap`` apart between centres, labelled with two parts."""
    a = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    V = np.vstack([a.vertices - [gap / 2, 0, 0], a.vertices + [gap / 2, 0, 0]])
    F = np.vstack([a.faces, a.faces + len(a.vertices)])
    part = np.repeat(parts, len(a.vertices))
    return V, F, part, np.ones(len(V), bool)


def test_overlapping_parts_are_pushed_out_of_each_other_onto_the_surface():
    V, F, part, pure = _two_spheres(0.15)
    c = self_contact_pairs(V, vertex_normals(V, F), part, pure, n_pairs=512, margin=0.002)
    used = c.weight > 0
    centres = np.array([[-0.075, 0, 0], [0.075, 0, 0]])
    i = c.model_index[used]
    own = centres[part[i]]
    other = centres[1 - part[i]]
    # exactly the vertices inside the other sphere take part
    truly_inside = np.linalg.norm(V - centres[1 - part][:], axis=1) < 0.1
    assert c.n_inside == used.sum() and set(i) <= set(np.flatnonzero(truly_inside))
    assert used.sum() >= 0.8 * truly_inside.sum()
    # each target lies on the other sphere's surface (its tangent plane, 2 mm out), and the
    # normal is the other sphere's outward normal there
    assert np.all(np.abs(np.linalg.norm(c.target[used] - other, axis=1) - 0.102) < 0.01)
    assert np.all(np.einsum("ij,ij->i", c.normal[used], c.target[used] - other) > 0.9 * 0.102)
    # pulled outward from the other part: the target is farther from its centre than the vertex
    assert np.all(np.linalg.norm(c.target[used] - other, axis=1) > np.linalg.norm(V[i] - other, axis=1))
    assert np.all(np.linalg.norm(V[i] - own, axis=1) > 0.099)  # (a vertex of its own sphere)


def test_parts_that_only_touch_or_stand_apart_have_no_pairs():
    for gap in (0.21, 0.3):
        V, F, part, pure = _two_spheres(gap)
        c = self_contact_pairs(V, vertex_normals(V, F), part, pure, n_pairs=64)
        assert c.n_inside == 0 and not c.weight.any() and c.weight.shape == (64,)


def test_an_arm_comes_out_of_a_leg_and_does_not_dent_it():
    V, F, part, pure = _two_spheres(0.15, parts=(LEFT_ARM, LEFT_LEG))
    c = self_contact_pairs(V, vertex_normals(V, F), part, pure, n_pairs=512)
    assert c.n_inside > 0 and set(part[c.model_index[c.weight > 0]]) == {LEFT_ARM}
    # vertices not skinned wholly to a part never take part
    c = self_contact_pairs(V, vertex_normals(V, F), part, part != LEFT_ARM, n_pairs=512)
    assert c.n_inside == 0


def test_pairs_are_thinned_evenly_to_their_fixed_number():
    V, F, part, pure = _two_spheres(0.12)
    full = self_contact_pairs(V, vertex_normals(V, F), part, pure, n_pairs=4096)
    thin = self_contact_pairs(V, vertex_normals(V, F), part, pure, n_pairs=32)
    assert thin.n_inside == full.n_inside > 32 and (thin.weight > 0).sum() == 32
    assert len(set(thin.model_index)) == 32 and set(part[thin.model_index]) == {LEFT_LEG, RIGHT_LEG}


def test_a_body_that_does_not_cross_itself_has_no_contact(model, template):
    """The rest body, and the template's own body: not one vertex of a limb inside another part
    (the groin, the armpits and the hands are where parts meet, and are left out)."""
    part, pure = body_parts(model.weights, model.bone_names)
    assert set(np.unique(part[pure])) == set(range(len(PART_BONES) + 1))
    hands = np.asarray(model.weights)[:, [i for i, b in enumerate(model.bone_names) if b.startswith("hand")]]
    assert not pure[hands.sum(axis=1) > 0.5].any()
    for V in (np.asarray(model.mean_vertices), np.asarray(template.vertices)):
        c = self_contact_pairs(V, vertex_normals(V, model.faces), part, pure)
        assert c.n_inside == 0


def test_floor_pairs_lift_every_vertex_below_the_floor_onto_it():
    V = np.array([[0.0, 0.01, 0.0], [0.1, -0.02, 0.3], [0.2, 0.5, 0.0], [0.3, 0.0149, 0.1]])
    c = floor_pairs(V, 0.015, n_pairs=8)
    used = c.weight > 0
    assert c.n_inside == 3 and sorted(c.model_index[used]) == [0, 1, 3]
    assert np.allclose(c.target[used][:, 1], 0.015) and np.allclose(c.target[used][:, [0, 2]], V[c.model_index[used]][:, [0, 2]])
    assert np.allclose(c.normal[used], [0.0, 1.0, 0.0])
    assert not floor_pairs(V, None, n_pairs=8).weight.any()
    assert (floor_pairs(V, 1.0, n_pairs=2).weight > 0).sum() == 2


def _shod_body(model):
    """The mean body, the same in shoes (its feet's soles pushed 18 mm down, the uppers 9 mm
    out), and the faces."""
    from scapekit.fit.labels import foot_vertices

    body = np.asarray(model.body())
    faces = np.asarray(model.faces)
    feet = foot_vertices(model.weights, list(model.bone_names))
    N = vertex_normals(body, faces)
    return body, body + np.where(feet[:, None], np.where(N[:, 1:2] < -0.5, 0.018, 0.009) * N, 0.0), faces


def test_a_shod_scan_raises_the_floor_and_a_bare_one_does_not(model):
    """Feet labelled cloth (shoes: the soles pushed 18 mm down, the uppers 9 mm out) move the
    floor to the scan's lowest point plus ``shoe_sole``, and a body sunk below it gets floor
    pairs; bare feet keep the floor 2 cm below the lowest point."""
    from scapekit.fit import FitOptions
    from scapekit.fit.fit import _Fitter, initial_params

    options = FitOptions()
    body, shod, faces = _shod_body(model)
    for scan, is_shod in ((shod, True), (body, False)):
        lift = -scan[:, 1].min()
        points = scan + [0.0, lift, 0.0]
        fitter = _Fitter(model, points, vertex_normals(points, faces), options, {}, faces=faces)
        params = initial_params(fitter.jm, len(fitter.pose_bones), translation=(0.0, lift, 0.0), dtype=fitter.dtype)
        fitter.relabel(params)
        assert fitter.shod is is_shod
        assert np.isclose(fitter.floor, options.shoe_sole if is_shod else -options.floor_margin)
        sunk = initial_params(fitter.jm, len(fitter.pose_bones), translation=(0.0, lift - 0.01, 0.0), dtype=fitter.dtype)
        floor = fitter.pairs(sunk).contact.weight[-options.n_floor_pairs:]
        assert bool(floor.any()) is is_shod  # the shod body 8 mm above the scan's lowest point: below 15


def test_shoes_are_not_found_on_a_body_sunk_into_the_floor(model):
    """The shod scan of the test above, with the body 12 mm below its lowest point instead of
    18 mm above it: the scan's feet lie above the body's, as bare feet do over a sunk body."""
    from scapekit.fit import FitOptions
    from scapekit.fit.fit import SUNK_FEET, _Fitter, initial_params

    _, shod, faces = _shod_body(model)
    lift = -shod[:, 1].min()
    points = shod + [0.0, lift, 0.0]
    for drop, found in ((0.0, True), (0.018 + SUNK_FEET + 0.004, False)):
        fitter = _Fitter(model, points, vertex_normals(points, faces), FitOptions(), {}, faces=faces)
        params = initial_params(fitter.jm, len(fitter.pose_bones), translation=(0.0, lift - drop, 0.0),
                                dtype=fitter.dtype)
        fitter.relabel(params)
        assert fitter.shod is found


def test_shoes_are_found_with_hysteresis_on_a_rising_share_and_once_taken_off_stay_off():
    from scapekit.fit.fit import in_shoes
    from scapekit.fit.labels import SHOD_SHARE, UNSHOD_SHARE

    between = (SHOD_SHARE + UNSHOD_SHARE) / 2
    assert in_shoes(False, False, SHOD_SHARE + 0.01, sunk=False)
    assert not in_shoes(False, False, SHOD_SHARE + 0.01, sunk=True)       # sunk: bare feet above it
    assert not in_shoes(False, False, between, sunk=False)                # not found yet ...
    assert in_shoes(True, False, between, sunk=False)                     # ... but kept once found
    assert in_shoes(True, False, between, sunk=True)
    assert not in_shoes(True, False, UNSHOD_SHARE - 0.01, sunk=False)     # taken off
    assert not in_shoes(False, True, 0.9, sunk=False)                     # and they stay off
    # a share falling since the last labelling is a body rising out of the floor, not a shoe
    assert not in_shoes(False, False, SHOD_SHARE + 0.01, sunk=False, previous=SHOD_SHARE + 0.1)
    assert in_shoes(False, False, SHOD_SHARE + 0.01, sunk=False, previous=SHOD_SHARE - 0.1)
    assert in_shoes(True, False, between, sunk=False, previous=0.9)       # kept while it falls, once found


def test_standing_on_soles_shortens_the_body_by_the_sole_and_keeps_its_head(model):
    from scapekit.fit import FitOptions
    from scapekit.fit.fit import _Fitter, initial_params

    points = np.asarray(model.body())
    options = FitOptions()
    fitter = _Fitter(model, points, vertex_normals(points, model.faces), options, {}, faces=np.asarray(model.faces))
    params = initial_params(fitter.jm, len(fitter.pose_bones), dtype=fitter.dtype)
    before, _ = fitter.posed(params)
    after, _ = fitter.posed(fitter.stand_on_soles(params))
    assert np.isclose(np.ptp(before[:, 1]) - np.ptp(after[:, 1]), options.shoe_sole, atol=0.003)
    assert np.isclose(before[:, 1].max(), after[:, 1].max(), atol=1e-4)
    back, _ = fitter.posed(fitter.stand_on_soles(fitter.stand_on_soles(params), -1.0))  # unshod again
    assert np.allclose(back, before, atol=1e-4)

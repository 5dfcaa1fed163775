"""The fit's self-contact pairs: a body part found inside another is pulled back out."""

import numpy as np
import trimesh

from scapekit.fit.contact import PART_BONES, body_parts, self_contact_pairs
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

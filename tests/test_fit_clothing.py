"""Fitting under clothing: scan labels, the asymmetric data term, the floor, the segment-length
prior, the starting poses, the verdicts (issue 14)."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from scapekit.fit import FitOptions, compatible_pairs
from scapekit.fit.initial_pose import pose_candidates
from scapekit.fit.labels import GARMENT, HAIR, SKIN, describe_garments, label_scan, signed_offsets
from scapekit.fit.skeleton import database_ranges, ratio_index, skeleton_report
from scapekit.fit.solver import (FitWeights, initial_params, pose_bones, posed_model, segment_ratios, solve_shape,
                                 sparse_weights)
from scapekit.fit.stage import assess
from scapekit.geometry import vertex_normals


def _stats(mean=2.0, scan=1.0, body=1.0, **extra):
    return {"mean_mm": mean, "rms_mm": mean, "p95_mm": mean, "max_mm": mean,
            "scan_coverage": scan, "body_coverage": body, **extra}


def _sheet(n=40, size=1.0, z=0.0):
    x, y = np.meshgrid(np.linspace(-size / 2, size / 2, n), np.linspace(-size / 2, size / 2, n))
    return np.stack([x.ravel(), y.ravel(), np.full(n * n, z)], axis=1)


# --- labels -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dressed(template):
    """The template (as M') and a subdivided copy with a loose shirt (torso pushed out 2.5 cm)
    and hair (the top of the head pushed out 2 cm): (scan points, faces, shirt, hair masks)."""
    rig = template.skeleton("game_engine")
    W = rig.weights.toarray()
    V, F = trimesh.remesh.subdivide(template.vertices, template.faces)
    names = list(rig.bone_names)
    from scapekit.rig import interpolation_matrix

    P, _ = interpolation_matrix(V, template.vertices, template.faces)
    w = np.asarray(P @ W)
    torso = w[:, [names.index(b) for b in ("spine_01", "spine_02", "spine_03")]].sum(axis=1) > 0.6
    top = V[:, 1] > template.vertices[:, 1].max() - 0.08
    scalp = (w[:, names.index("head")] > 0.9) & top
    N = vertex_normals(V, F)
    noise = np.random.default_rng(0).normal(scale=0.0008, size=len(V))
    V = V + N * (noise + 0.025 * torso + 0.02 * scalp)[:, None]
    return V, F, torso, scalp, W, names


def test_labels_find_a_loose_shirt_and_hair_and_leave_the_skin(template, dressed):
    V, F, torso, scalp, W, names = dressed
    offsets, _, nearest = signed_offsets(V, template.vertices, vertex_normals(template.vertices, template.faces))
    labels = label_scan(V, offsets, nearest, W, names, faces=F)
    assert np.mean(labels[torso] == GARMENT) > 0.9
    assert np.mean(labels[scalp] == HAIR) > 0.8
    assert np.mean(labels[~torso & ~scalp] == SKIN) > 0.98
    where = describe_garments(labels, nearest, W, names)
    assert where[0] == "hair" and "torso" in where and "thighs" not in where


def test_feet_are_said_to_be_clothed_when_shod_not_for_a_patch_under_the_sole(template):
    """Labels made by hand on the template as M': the same cloth count under the soles alone (a
    bare sole pressed flat) and around the whole feet (shoes)."""
    from scapekit.fit.labels import UNSHOD_SHARE, feet_cloth_share, foot_vertices

    rig = template.skeleton("game_engine")
    W, names = rig.weights.toarray(), list(rig.bone_names)
    feet = foot_vertices(W, names)
    nearest = np.arange(template.n_verts)                       # the scan is M' itself
    V = np.asarray(template.vertices)
    sole = feet & (V[:, 1] < V[:, 1].min() + 0.01)
    for cloth, said in ((sole, False), (feet, True)):
        labels = np.where(cloth, GARMENT, SKIN).astype(np.int8)
        assert cloth.sum() >= 0.01 * len(V)                     # both enough to be listed by count
        assert (feet_cloth_share(labels, nearest, feet) >= UNSHOD_SHARE) is said
        assert ("feet" in describe_garments(labels, nearest, W, names)) is said


def test_a_garment_the_body_pokes_through_in_places_is_still_cloth(template, dressed):
    """A body swollen into a garment sticks out of it in places (a skirt's thighs): the rest of
    the garment is still cloth, so the asymmetric pairs can push the body back under it."""
    V, F, torso, scalp, W, names = dressed
    N = vertex_normals(V, F)
    poke = torso & (V[:, 2] > np.percentile(V[torso, 2], 85))        # the front of the torso
    V = V - N * (0.035 * poke)[:, None]                              # 1 cm inside the body there
    offsets, _, nearest = signed_offsets(V, template.vertices, vertex_normals(template.vertices, template.faces))
    assert np.mean(offsets[torso] < -0.006) > 0.05                  # beyond the old whole-part veto
    labels = label_scan(V, offsets, nearest, W, names, faces=F)
    assert np.mean(labels[torso & ~poke] == GARMENT) > 0.8


def test_a_head_the_scan_lies_on_both_sides_of_is_not_hair(template, dressed):
    """A head not yet turned to the scan's (its back outside the body, its face inside) is a
    misfit, not hair: labelled hair, it would stop pulling the head round."""
    V, F, torso, scalp, W, names = dressed
    from scapekit.rig import interpolation_matrix

    P, _ = interpolation_matrix(V, template.vertices, template.faces)
    on_head = np.asarray(P @ W)[:, names.index("head")] > 0.5
    shifted = V.copy()
    shifted[on_head] += [0.0, 0.0, -0.02]                           # the scan's head 2 cm behind M''s
    offsets, _, nearest = signed_offsets(shifted, template.vertices, vertex_normals(template.vertices, template.faces))
    labels = label_scan(shifted, offsets, nearest, W, names, faces=F)
    assert np.mean(labels[on_head] == HAIR) < 0.05
    assert np.mean(labels[torso] == GARMENT) > 0.9                  # the shirt is still found


def test_a_fit_far_from_the_scan_finds_no_cloth_where_it_is_off(template, dressed):
    """The legs off (the scan's legs in front of M''s: their fronts 2 cm outside the body, their
    backs 1.2 cm inside) under a loose shirt. With that share of the scan inside the body under
    ``unconverged_share`` the fronts are taken for trousers (the head-only misfit rule); over it
    the fit is not yet converged, the legs are no cloth, and the shirt is still found."""
    V, F, torso, scalp, W, names = dressed
    legs = ~torso & ~scalp & (V[:, 1] < 0.9)
    N = vertex_normals(V, F)
    V = V + (np.where(N[:, 2] > 0.3, 0.02, -0.012) * legs)[:, None] * N
    offsets, _, nearest = signed_offsets(V, template.vertices, vertex_normals(template.vertices, template.faces))
    inside = np.mean(offsets < -0.006)
    front = legs & (N[:, 2] > 0.3)
    lenient = label_scan(V, offsets, nearest, W, names, faces=F, unconverged_share=inside + 0.01)
    strict = label_scan(V, offsets, nearest, W, names, faces=F, unconverged_share=inside - 0.01)
    assert np.mean(lenient[front] != SKIN) > 0.5
    assert np.mean(strict[legs] != SKIN) < 0.05
    assert np.mean(strict[torso] == GARMENT) > 0.9


def test_cloth_grows_from_where_it_is_clear_into_its_tighter_parts(template, dressed):
    """Hysteresis: a shirt 7 mm out (under ``garment_mm``, over ``grow_mm``) whose lower part
    hangs 15 mm out is a garment throughout; thighs 7 mm out with nothing clearer on them stay
    skin (a fit's misfit, not trousers)."""
    V, F, torso, scalp, W, names = dressed
    N = vertex_normals(V, F)
    from scapekit.rig import interpolation_matrix

    P, _ = interpolation_matrix(V, template.vertices, template.faces)
    w = np.asarray(P @ W)
    thighs = w[:, [names.index("thigh_l"), names.index("thigh_r")]].sum(axis=1) > 0.9
    hem = torso & (V[:, 1] < np.percentile(V[torso, 1], 30))
    bare = V - N * (0.025 * torso + 0.02 * scalp)[:, None]
    V = bare + N * (0.007 * (torso | thighs) + 0.008 * hem)[:, None]
    offsets, _, nearest = signed_offsets(V, template.vertices, vertex_normals(template.vertices, template.faces))
    labels = label_scan(V, offsets, nearest, W, names, faces=F)
    assert np.mean(labels[torso & ~hem] == GARMENT) > 0.8
    assert np.mean(labels[thighs] == SKIN) > 0.95
    alone = label_scan(V, offsets, nearest, W, names, faces=F, grow_mm=None)
    assert np.mean(alone[torso & ~hem] == GARMENT) < 0.2


def test_a_bare_noisy_scan_has_no_cloth(template, dressed):
    V, F, torso, scalp, W, names = dressed
    bare = V - vertex_normals(V, F) * (0.025 * torso + 0.02 * scalp)[:, None]
    offsets, _, nearest = signed_offsets(bare, template.vertices, vertex_normals(template.vertices, template.faces))
    assert np.all(label_scan(bare, offsets, nearest, W, names, faces=F) == SKIN)


def test_cloth_pairs_pull_weakly_out_and_strongly_in():
    """A garment 2 cm outside the model pulls with a fraction of a skin pair's weight; the model
    2 cm outside the garment (the body through the cloth) keeps nearly a full weight."""
    model = _sheet()
    up = np.tile([0.0, 0.0, 1.0], (len(model), 1))
    weights = {}
    for side, z in (("out", 0.02), ("in", -0.02)):
        scan = _sheet(z=z)
        for kind, label in (("skin", SKIN), ("cloth", GARMENT)):
            pairs = compatible_pairs(model, up, scan, up, np.random.default_rng(1), n_model=256, n_scan=256,
                                     robust_scale=0.03, scan_labels=np.full(len(scan), label))
            ok = pairs.distance < 0.03
            weights[side, kind] = pairs.weight[ok].mean()
            assert np.allclose(np.sign(pairs.offset[ok]), np.sign(z))
    assert np.isclose(weights["out", "skin"], weights["in", "skin"])  # skin is symmetric
    assert weights["out", "cloth"] < 0.2 * weights["out", "skin"]
    assert weights["in", "cloth"] > weights["in", "skin"]


def test_a_body_cannot_sink_through_the_floor():
    model = _sheet(size=0.4) + [0.0, 0.1, 0.0]  # a wall from y = -0.1 to 0.3, facing +z
    normals = np.tile([0.0, 0.0, 1.0], (len(model), 1))
    scan = model[model[:, 1] > 0.0]
    pairs = compatible_pairs(model, normals, scan, np.tile([0.0, 0.0, 1.0], (len(scan), 1)),
                             np.random.default_rng(0), n_model=400, n_scan=64, fraction=0.5, floor=-0.02)
    m = pairs.model_index[:400]
    sunk = model[m, 1] < -0.02
    assert sunk.any()
    assert np.allclose(pairs.target[:400][sunk, 1], -0.02) and np.allclose(pairs.normal[:400][sunk], [0, 1, 0])
    assert np.all(pairs.weight[:400][sunk] == 1.0)


# --- the skeleton ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def jm(model):
    return model.to_jax()


def _ratio_direction(model, jm, name):
    """A β direction that changes one ratio (its gradient) and the ratios' index."""
    import jax

    index, names = ratio_index(model.bone_names)
    k = names.index(name)
    grad = jax.jacfwd(segment_ratios, argnums=1)(jm, jnp.zeros(model.n_components), jnp.asarray(index))
    return np.asarray(grad[k]), index, k


def test_database_ranges_hold_the_database(model):
    index, low, high, names = database_ranges(model)
    assert len(names) == len(low) == len(high) == len(index) == 8
    assert np.all(low < high)
    assert skeleton_report(model, model.training_betas[0])["implausible"] == []
    assert skeleton_report(model, np.zeros(model.n_components))["implausible"] == []


def test_an_impossible_skeleton_fails_the_check_even_when_the_surface_fits(model, jm):
    g, index, k = _ratio_direction(model, jm, "upper arm / forearm, left")
    _, low, high, names = database_ranges(model)
    betas = np.zeros(model.n_components)
    while np.asarray(segment_ratios(jm, jnp.asarray(betas), jnp.asarray(index)))[k] < high[k] + 0.3:
        betas = betas + 0.5 * g / np.linalg.norm(g)
    report = skeleton_report(model, betas)
    assert any(r.startswith("upper arm / forearm, left") for r in report["implausible"])
    quality = assess(_stats(), np.zeros(10), 1.0, 1.7, skeleton=report)  # a perfect surface fit
    assert not quality["passed"] and quality["verdict"] == "not a person"
    assert any("skeleton" in r and "upper arm / forearm" in r for r in quality["reasons"])


def test_a_foot_turned_round_fails_the_check_and_a_bent_one_does_not(model):
    """A draped statue's fit turned a foot ~170° about the shin under the hem; a foot on
    tiptoe (60°) or a head turned to the shoulder (70°) is a living pose."""
    from scapekit.fit.skeleton import ROTATION_LIMITS, turned_bones

    names = list(model.bone_names)
    pose = np.zeros((model.n_joints, 3))
    pose[names.index("foot_l")] = np.radians([60.0, 0.0, 0.0])
    pose[names.index("head")] = np.radians([0.0, 70.0, 0.0])
    assert turned_bones(pose, names) == []
    assert skeleton_report(model, np.zeros(model.n_components), pose=pose)["implausible"] == []
    pose[names.index("foot_r")] = np.radians([0.0, 166.0, 0.0])
    report = skeleton_report(model, np.zeros(model.n_components), pose=pose)
    assert report["turned"] == report["implausible"] == [
        f"foot (right) turned 166° from rest (a living one turns at most {ROTATION_LIMITS['foot']:.0f}°)"]
    # the fit holds a foot at its limit: one held there was pulled further by the scan
    pose[names.index("foot_r")] = np.radians([0.0, ROTATION_LIMITS["foot"] - 0.5, 0.0])
    assert turned_bones(pose, names) == [
        "foot (right) held at 74° from rest, as far as a living one turns, by a scan pulling it further"]
    pose[names.index("foot_r")] = np.radians([0.0, 166.0, 0.0])
    quality = assess(_stats(), np.zeros(10), 1.0, 1.7, skeleton=report)  # a perfect surface fit
    assert not quality["passed"] and any("skeleton" in r and "foot (right) turned 166°" in r
                                         for r in quality["reasons"])
    # the same bones under another skeleton's names (Mixamo's), and the neck by its name
    mixamo = ["mixamorig:" + b for b in ("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "LeftShoulder",
                                         "LeftArm", "LeftForeArm", "RightShoulder", "RightArm", "RightForeArm",
                                         "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot")]
    theta = np.zeros((len(mixamo), 3))
    theta[mixamo.index("mixamorig:LeftFoot")] = [0.0, 0.0, np.radians(100.0)]
    theta[mixamo.index("mixamorig:Neck")] = [np.radians(85.0), 0.0, 0.0]
    assert turned_bones(theta, mixamo) == [
        "neck turned 85° from rest (a living one turns at most 80°)",
        "foot (left) turned 100° from rest (a living one turns at most 75°)"]


def test_the_segment_prior_keeps_the_shape_step_inside_the_database(model, jm):
    """Pairs from a body whose upper arm is far too long: without the prior the exact shape
    step reproduces it, with it the ratio comes back to the database's range."""
    g, index, k = _ratio_direction(model, jm, "upper arm / forearm, left")
    _, low, high, _ = database_ranges(model)
    names = list(model.bone_names)
    bones = pose_bones(names)
    pose_index = jnp.asarray([names.index(b) for b, _ in bones])
    truth = initial_params(jm, len(bones), dtype=jnp.float64)
    betas = np.zeros(model.n_components)
    while np.asarray(segment_ratios(jm, jnp.asarray(betas), jnp.asarray(index)))[k] < high[k] + 0.25:
        betas = betas + 0.5 * g / np.linalg.norm(g)
    truth["betas"] = jnp.asarray(betas)
    v = np.asarray(posed_model(jm, pose_index, truth)[0])
    pick = np.random.default_rng(0).choice(len(v), 3000, replace=False)
    pairs = (jnp.asarray(pick), jnp.asarray(v[pick]), jnp.asarray(vertex_normals(v, model.faces)[pick]),
             jnp.ones(len(pick)))
    start = {**truth, "betas": jnp.zeros(model.n_components)}
    segments = (jnp.asarray(index), jnp.asarray(low), jnp.asarray(high))
    w = sparse_weights(model.weights)
    free = solve_shape(jm, pose_index, start, pairs, w, FitWeights(betas=1e3))
    held = start
    for _ in range(4):  # the prior is linearised about the current β: a few steps
        held = solve_shape(jm, pose_index, held, pairs, w, FitWeights(betas=1e3), 1.0, 0.0, segments)
    ratio = lambda p: float(np.asarray(segment_ratios(jm, p["betas"], jnp.asarray(index)))[k])  # noqa: E731
    assert ratio(free) > high[k] + 0.2
    assert ratio(held) < high[k] + 0.02


# --- starts and verdicts ------------------------------------------------------------------------


def test_starting_poses_raise_the_arms_and_part_the_legs(model, jm):
    names = list(model.bone_names)
    bones = pose_bones(names)
    poses = pose_candidates(model, bones, names=("rest", "a20", "a60", "a75", "hands-hips"))
    assert {"rest", "a20", "a60", "a75", "hands-hips", "a60+legs"} <= set(poses)
    pose_index = jnp.asarray([names.index(b) for b, _ in bones])
    for name, degrees in (("a20", 20.0), ("a60", 60.0), ("a75", 75.0)):
        params = initial_params(jm, len(bones), pose=poses[name], dtype=jnp.float64)
        joints = np.asarray(posed_model(jm, pose_index, params)[1])
        for side in ("l", "r"):
            arm = joints[names.index(f"lowerarm_{side}")] - joints[names.index(f"upperarm_{side}")]
            assert abs(np.degrees(np.arccos(-arm[1] / np.linalg.norm(arm))) - degrees) < 2.0
    params = initial_params(jm, len(bones), pose=poses["rest+legs"], dtype=jnp.float64)
    joints = np.asarray(posed_model(jm, pose_index, params)[1])
    for side, sign in (("l", 1), ("r", -1)):
        leg = joints[names.index(f"calf_{side}")] - joints[names.index(f"thigh_{side}")]
        rest_leg = model.joints()[names.index(f"calf_{side}")] - model.joints()[names.index(f"thigh_{side}")]
        out = np.degrees(np.arctan2(sign * leg[0], -leg[1]) - np.arctan2(sign * rest_leg[0], -rest_leg[1]))
        assert abs(out - 12.0) < 1.5


def test_statue_starts_put_one_hand_at_the_face_and_the_other_across(model, jm):
    names = list(model.bone_names)
    bones = pose_bones(names)
    poses = pose_candidates(model, bones, names=("rest", "face-l", "face-r"))
    assert {"face-l", "face-r", "rest+legs"} <= set(poses) and "face-l+legs" not in poses
    pose_index = jnp.asarray([names.index(b) for b, _ in bones])
    rest = model.joints()
    head = rest[names.index("head")]
    hands = {}
    for name in ("face-l", "face-r"):
        params = initial_params(jm, len(bones), pose=poses[name], dtype=jnp.float64)
        joints = np.asarray(posed_model(jm, pose_index, params)[1])
        hands[name] = {side: joints[names.index(f"hand_{side}")] for side in "lr"}
        up, other = ("l", "r") if name == "face-l" else ("r", "l")
        # the raised wrist under the chin, in front of the face (model +Z is forward)
        assert np.linalg.norm(hands[name][up] - (head + [0.0, -0.09, 0.09])) < 0.05
        # the other wrist across the body: past the midline, in front of the far hip, below the chest
        hip = rest[names.index(f"thigh_{up}")]
        assert np.sign(hands[name][other][0]) == np.sign(hip[0]) and abs(hands[name][other][0]) > 0.05
        assert hands[name][other][2] > hip[2] + 0.03 and hands[name][other][1] < hip[1] + 0.25
    mirror = np.array([-1.0, 1.0, 1.0])
    for side, other in (("l", "r"), ("r", "l")):
        assert np.allclose(hands["face-l"][side] * mirror, hands["face-r"][other], atol=0.01)


def test_mixed_arms_give_each_arm_the_pose_of_another_of_the_best_starts(model):
    from scapekit.fit.initial_pose import ARM_BONES, mixed_arms

    bones = pose_bones(list(model.bone_names))
    poses = pose_candidates(model, bones, names=("rest", "a25", "a60", "hands-hips", "face-l", "face-r"))
    pos = {ge: k for k, (_, ge) in enumerate(bones)}
    left, right = ([pos[b] for b in ARM_BONES[side]] for side in "lr")
    ranked = ["hands-hips+legs", "hands-hips", "face-l", "rest", "face-r", "a25", "a60"]
    mixed = mixed_arms(poses, ranked, bones)
    # pairs of the four best arm poses (hands-hips, face-l, rest, face-r) but both hands at the
    # face or both arms across; on the best start's legs
    top = ("hands-hips", "face-l", "rest", "face-r")
    expected = {f"{a}|{b}+legs" for a in top for b in top if a != b and {a, b} != {"face-l", "face-r"}}
    assert set(mixed) == expected and len(expected) == 10
    for name, pose in mixed.items():
        a, b = name.removesuffix("+legs").split("|")
        assert np.array_equal(pose[left], poses[a][left]) and np.array_equal(pose[right], poses[b][right])
        rest = np.delete(np.arange(len(bones)), left + right)
        assert np.array_equal(pose[rest], poses["hands-hips+legs"][rest])


def test_only_an_arm_the_scan_does_not_cover_is_fitted_again_and_a_failed_arm_is_not_tried_twice(model, jm):
    """A refit is for an arm posed wrong: not for a scan without legs too (partial), nor for a
    fit whose limbs are all covered; and its starts leave out every one posing a failed side's
    arm as the failed start did."""
    import scapekit.fit.fit as ff

    limbs = {f"{w} ({s})": 1.0 for w in ("upper arm", "forearm", "thigh", "shank") for s in ("left", "right")}
    assert ff._misposed_arms(limbs) == ()
    assert ff._misposed_arms({**limbs, "forearm (left)": 0.3}) == ("l",)
    assert ff._misposed_arms({**limbs, "forearm (left)": 0.3, "upper arm (right)": 0.1}) == ("l", "r")
    assert ff._misposed_arms({**limbs, "forearm (left)": 0.3, "shank (right)": 0.2}) == ()
    assert ff._arm_poses("rest|hands-hips+legs") == {"l": "rest", "r": "hands-hips"}
    assert ff._arm_poses("face-l") == {"l": "face-l", "r": "face-l"}

    body = np.asarray(model.mean_vertices)           # a scan: the mean body itself
    options = FitOptions()
    fitter = ff._Fitter(model, body, vertex_normals(body, model.faces), options, {}, faces=np.asarray(model.faces))
    yaw = 0.0
    failed = [(0.0, "hands-hips", ("l",))]
    starts = ff._ranked_starts(fitter, model, [yaw], options, [], failed)
    assert starts and all(ff._arm_poses(n)["l"] != "hands-hips" for _, n in starts)
    assert any("|" in n for _, n in starts)                       # the arms posed apart are tried
    assert ff._ranked_starts(fitter, model, [yaw], options, []) == ff._ranked_starts(fitter, model, [yaw], options, [], ())


def test_a_body_with_one_hand_on_the_hip_is_refitted_from_a_start_with_its_arms_apart(model, template, tmp_path):
    """The right hand on the hip, the left arm down. With only symmetric starts that cannot hold
    it (hands on the hips, arms 25° out: the template's own A-pose, which reaches this body from
    its left arm, is left out), the fit poses an arm wrong — from hands on the hips the left
    forearm lies where the scan has none (on the full model such a fit passed "with clothing",
    its left hand 24 cm off, before the check measured each limb's cover); the check refuses
    it, and the second fit, from a start with the arms apart, passes with both hands in place."""
    from scapekit.fit import fit_scan
    from scapekit.fit.initial_pose import HANDS_ON_HIPS
    from scapekit.scan import load_scan
    from scapekit.synthetic import make_synthetic_scan, model_to_file

    rig = template.skeleton("game_engine")
    pose = np.zeros((rig.n_joints, 3))
    for bone in ("upperarm_r", "lowerarm_r"):
        pose[rig.index(bone)] = HANDS_ON_HIPS[bone]
    syn = make_synthetic_scan(1011, pose=pose, target_verts=20_000, yaw=0.3)
    path = tmp_path / "hip.ply"
    trimesh.Trimesh(syn.vertices, syn.faces, process=False).export(path)
    scan = load_scan(path, units="m", up="y")
    options = FitOptions(hypotheses=("hands-hips", "a25"), legs_apart=False)
    fit = fit_scan(scan, model, options=options)
    failed = [h["failed"] for h in fit.history if h["stage"] == "retry"]
    assert fit.info["refits"] == len(failed) >= 1
    assert "|" not in failed[0]["arms"] and failed[0]["verdict"] != "passed"
    assert any("lies where the scan has no limb" in r for r in failed[0]["reasons"])
    assert "|" in fit.info["arms"] and fit.quality["verdict"] == "passed" and fit.stats["mean_mm"] < 1.5
    joints = scan.frame.to_model(model_to_file(np.asarray(syn.true_joints), 0.3, "y", "m"))
    names = list(model.bone_names)
    for bone in ("hand_l", "hand_r", "lowerarm_l", "lowerarm_r"):
        i = names.index(bone)
        assert np.linalg.norm(fit.joints[i] - joints[i]) < 0.02, bone
    no_retry = fit_scan(scan, model, options=dataclasses.replace(options, retry=False))
    assert not no_retry.passed and "refits" not in no_retry.info


def test_verdicts():
    assert assess(_stats(), np.zeros(10), 1.0, 1.7)["verdict"] == "passed"
    clothed = assess(_stats(skin_mean_mm=1.5, explained_coverage=0.99, covered_body=0.97), np.zeros(10), 1.0, 1.7,
                     garments=["hair", "torso"])
    assert clothed["passed"] and clothed["verdict"] == "passed with clothing" and clothed["garments"] == ["hair", "torso"]
    partial = assess(_stats(body=0.4), np.zeros(10), 1.0, 1.7)
    assert not partial["passed"] and partial["verdict"] == "partial scan"
    assert any("partial scan" in r for r in partial["reasons"])
    chair = assess(_stats(mean=30, scan=0.6), np.zeros(10), 1.0, 1.7,
                   found=["something under and around the hips and thighs (a chair, a seat?)"])
    assert chair["verdict"] == "not a person" and any("chair" in r for r in chair["reasons"])
    assert any("cannot explain" in r for r in chair["reasons"])


def test_a_limb_the_scan_does_not_cover_fails_the_check_naming_it(model):
    """A fitted limb under LIMB_COVERED of which the scan covers is a limb posed where the scan
    has none, though the rest of the body fits (measured by limb_coverage, per heaviest bone)."""
    from scapekit.fit.report import limb_coverage
    from scapekit.fit.stage import LIMB_COVERED

    names = list(model.bone_names)
    forearm = np.argmax(np.asarray(model.weights), axis=1) == names.index("lowerarm_r")
    covered = ~forearm
    covered[np.flatnonzero(forearm)[::4]] = True                 # a quarter of the right forearm
    limbs = limb_coverage(covered, model.weights, names)
    assert set(limbs) == {f"{w} ({s})" for w in ("upper arm", "forearm", "thigh", "shank") for s in ("left", "right")}
    assert abs(limbs["forearm (right)"] - 0.25) < 0.01 and all(v == 1.0 for k, v in limbs.items() if k != "forearm (right)")
    stats = _stats(limb_coverage=min(limbs.values()))
    q = assess(stats, np.zeros(10), 1.0, 1.7, limbs=limbs)
    assert not q["passed"] and q["verdict"] == "partial scan"
    assert any("the fitted forearm (right) lies where the scan has no limb (25%" in r for r in q["reasons"])
    at = {k: (LIMB_COVERED if k == "forearm (right)" else 1.0) for k in limbs}
    assert assess(stats, np.zeros(10), 1.0, 1.7, limbs=at)["passed"]


def test_the_beta_prior_relaxes_less_under_clothing():
    from scapekit.fit.fit import CLOTHED_SHARE, beta_prior_gain

    options = FitOptions(label_from=8)  # labels late enough for the gain to reach a floor first
    bare, clothed = np.zeros(1000, np.int8), np.zeros(1000, np.int8)
    clothed[: int(3 * CLOTHED_SHARE * 1000)] = 1                 # 3 % garment
    stray = np.zeros(1000, np.int8)
    stray[: int(0.5 * CLOTHED_SHARE * 1000)] = 2                 # a bare scan's few stray labels
    assert beta_prior_gain(options, 0, None) == 100.0
    assert beta_prior_gain(options, 3, None) == 12.5
    # before the first labels nobody knows yet: the clothed floor
    assert beta_prior_gain(options, options.label_from - 1, None) == options.clothed_prior_floor
    late = options.label_from + 6
    assert beta_prior_gain(options, late, None) == options.prior_floor == 1.0
    assert beta_prior_gain(options, late, bare) == beta_prior_gain(options, late, stray) == 1.0
    assert beta_prior_gain(options, late, clothed) == options.clothed_prior_floor == 3.0
    # a fit without the clothing step is a bare fit throughout
    plain = FitOptions(clothing=False, label_from=8)
    assert beta_prior_gain(plain, options.label_from - 1, None) == 1.0


def test_the_rounds_do_not_stop_until_two_rounds_after_the_cost_changed():
    from scapekit.fit.fit import may_stop

    options = FitOptions()
    stalled = dict(stalled=2, score=1.0)
    assert may_stop(options, 9, since=-10, **stalled)
    # the prior dropped to its floor (or new labels came) at round 8: rounds 9 and 10 must run
    assert not may_stop(options, 9, since=8, **stalled)
    assert may_stop(options, 10, since=8, **stalled)
    assert not may_stop(options, 5, since=-10, **stalled)                    # min_rounds
    assert not may_stop(options, 12, since=-10, stalled=1, score=1.0)       # still improving
    assert not may_stop(options, 12, since=-10, stalled=2, score=9.0)       # not converged


def test_a_bare_fit_runs_two_rounds_past_its_last_prior_change(model):
    """Every stop in a fit's history comes two rounds or more after the β prior's gain last
    changed (the gain is recorded per round)."""
    from scapekit.fit import fit_points
    from scapekit.geometry import vertex_normals

    points = np.asarray(model.body())
    options = FitOptions(max_rounds=12, min_rounds=2, label_from=3, hypotheses=("rest",), legs_apart=False)
    _, history, info = fit_points(model, points, vertex_normals(points, np.asarray(model.faces)), options=options)
    gains = [h["prior_gain"] for h in history if h["stage"] == "fit"]
    changed = max(i for i in range(len(gains)) if i == 0 or gains[i] != gains[i - 1])
    assert info["rounds"] == options.max_rounds or info["rounds"] - 1 >= changed + 2
    # and it stops only once the two-way distance on fixed samples (deterministic, unlike the
    # round's random tenth of pairs) has gained less than the tolerance for two rounds
    two_way = np.array([h["two_way_mm"] for h in history if h["stage"] == "fit"])
    best = np.minimum.accumulate(two_way)
    if info["rounds"] < options.max_rounds:
        assert best[-3] - best[-1] < 2 * options.tolerance_mm and best[-3] - two_way[-2] < options.tolerance_mm

"""The CC0 walk cycle: Blender f-curves evaluated, posed on the template, retargeted, exported.

``pytest tests/test_animation.py -s -k report`` prints the walk measured on the template
(stride, foot clearance, ground contact) for both skeletons.
"""

import json
import subprocess
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scapekit.assets import bone_frame, euler_xyz_matrix
from scapekit.errors import BadInputError
from scapekit.export import pose_clip, walk_cycle, walk_cycle_for_rig, write_glb
from scapekit.export.animation import BONE_MAPS, HIPS, sample_walk_cycle
from scapekit.export.animation.fcurves import (_auto_clamped_handles, _channels, _evaluate_curve,
                                               _periodic_curve)
from scapekit.geometry import linear_blend_skinning

SKELETONS = ("game_engine", "mixamo")
FEET = {"game_engine": (("foot_l", "ball_l"), ("foot_r", "ball_r")),
        "mixamo": (("mixamorig:LeftFoot", "mixamorig:LeftToeBase"),
                   ("mixamorig:RightFoot", "mixamorig:RightToeBase"))}
THIGHS = {"game_engine": ("thigh_l", "thigh_r"),
          "mixamo": ("mixamorig:LeftUpLeg", "mixamorig:RightUpLeg")}


def _rig(template, skeleton):
    s = template.skeleton(skeleton)
    heads = s.heads(template.points)
    return dict(rest_frames=bone_frame(heads, s.tails(template.points), s.roll), joints=heads,
                parents=s.parents, bone_names=s.bone_names)


@pytest.fixture(scope="module", params=SKELETONS)
def walked(request, template):
    """The walk on the template's own rig: the clip, FK poses, and the LBS-posed body."""
    skeleton = request.param
    rig = _rig(template, skeleton)
    clip = walk_cycle(skeleton, **rig)
    R, P = pose_clip(clip, **rig)
    weights = template.skeleton(skeleton).weights
    frames, heads = rig["rest_frames"], rig["joints"]
    bodies = []
    for k in range(len(clip["times"])):
        G = R[k] @ np.swapaxes(frames, 1, 2)  # rest-relative bone transforms
        bodies.append(linear_blend_skinning(template.vertices, weights, G,
                                            P[k] - np.einsum("jab,jb->ja", G, heads)))
    index = {b: j for j, b in enumerate(rig["bone_names"])}
    feet = []
    for bones in FEET[skeleton]:
        w = np.asarray(weights[:, [index[b] for b in bones]].sum(axis=1)).ravel()
        feet.append(np.flatnonzero(w > 0.5))
    return SimpleNamespace(skeleton=skeleton, rig=rig, clip=clip, R=R, P=P, index=index,
                           bodies=np.array(bodies), feet=feet)


def _ancestor(parents, j, a):
    while j >= 0 and j != a:
        j = parents[j]
    return j == a


# --------------------------------------------------------------------------------------------
# F-curves


def test_sampled_curves_hit_their_keyframes(template):
    """At 24 fps (the walk's own rate) every keyed frame is a sample: it returns the key."""
    times, frames, channels = sample_walk_cycle(template.walk_cycle, fps=24.0)
    assert np.array_equal(frames, np.arange(41.0)) and np.allclose(times, frames / 24.0)
    n_keys = 0
    for bone, by_frame in template.walk_cycle["animation_data"].items():
        for frame, data in by_frame.items():
            for channel, values in data.items():
                np.testing.assert_allclose(channels[bone][channel][int(frame)],
                                           values["values"], atol=1e-12, err_msg=bone)
                n_keys += 1
    assert n_keys > 250


def test_bezier_segments_are_the_keys_cubics(template):
    """Between two keys the curve is the cubic Bézier of the keys and their stored handles."""
    keys = _channels(template.walk_cycle)[("left_foot_ik", "location")][1]
    curve = _periodic_curve(keys, 40.0)
    u = np.linspace(0.0, 1.0, 17)
    for i in range(1, len(curve) - 2):  # interior segments keep their stored handles
        p = np.array([curve[i][:2], curve[i][3], curve[i + 1][2], curve[i + 1][:2]])
        bern = np.stack([(1 - u) ** 3, 3 * (1 - u) ** 2 * u, 3 * (1 - u) * u ** 2, u ** 3], 1)
        x, y = (bern @ p).T
        np.testing.assert_allclose(_evaluate_curve(curve, x), y, atol=1e-12)
        assert np.all(np.diff(x) > 0)


def test_seam_handles_follow_blenders_auto_clamped_rule(template):
    """The rule that rebuilds the seam handles, checked on the file's own interior keys.

    Handle lengths (a third of each interval) match to float32 precision and keys at a local
    extremum are flat, exactly; on monotone keys the file's slopes also went through Blender's
    continuous-acceleration pass, which the rule leaves out (slopes within ~1/3).
    """
    n_extrema, slopes = 0, []
    for comps in _channels(template.walk_cycle).values():
        for keys in comps:
            for i in range(1, len(keys) - 1):
                (x0, y0), (x, y), (x1, y1) = keys[i - 1][:2], keys[i][:2], keys[i + 1][:2]
                left, right = _auto_clamped_handles((x0, y0), (x, y), (x1, y1))
                np.testing.assert_allclose([left[0], right[0]], [keys[i][2][0], keys[i][3][0]],
                                           atol=1e-5)
                if (y0 - y) * (y1 - y) >= 0:
                    assert left[1] == right[1] == y == keys[i][2][1] == keys[i][3][1]
                    n_extrema += 1
                elif abs(y1 - y0) > 1e-3:
                    stored = (keys[i][3][1] - keys[i][2][1]) / (keys[i][3][0] - keys[i][2][0])
                    slopes.append((right[1] - left[1]) / (right[0] - left[0]) / stored - 1)
    assert n_extrema > 200 and len(slopes) > 200
    assert np.median(np.abs(slopes)) < 0.2 and np.percentile(np.abs(slopes), 90) < 0.4


def test_linear_and_constant_keys():
    """Keys Blender interpolates linearly or holds are evaluated so."""
    def key(frame, value, interpolation):
        return (frame, value, np.array([frame - 1.0, value]), np.array([frame + 1.0, value]),
                interpolation, False)

    linear = [key(0.0, 1.0, "LINEAR"), key(10.0, 3.0, "LINEAR")]
    np.testing.assert_allclose(_evaluate_curve(linear, [0, 2.5, 10]), [1.0, 1.5, 3.0])
    held = [key(0.0, 1.0, "CONSTANT"), key(10.0, 3.0, "CONSTANT")]
    np.testing.assert_allclose(_evaluate_curve(held, [0, 9.9, 10]), [1.0, 1.0, 3.0])
    np.testing.assert_allclose(_evaluate_curve([key(4.0, 2.0, "BEZIER")], [0, 7]), [2.0, 2.0])


def test_the_cycle_has_no_stop_at_its_seam():
    """The root's forward speed across the seam matches its speed around it (no ease-out)."""
    _, _, channels = sample_walk_cycle(fps=24.0)
    speed = np.diff(channels["root"]["location"][:, 1])
    seam = np.array([speed[-1], speed[0]])
    assert seam.min() > 0.4 * speed.mean()


# --------------------------------------------------------------------------------------------
# The clip on the template


def test_clip_shape_and_unit_quaternions(walked):
    clip = walked.clip
    n = len(clip["times"])
    assert n == 51 and np.allclose(np.diff(clip["times"]), 1 / 30)
    assert set(clip["rotations"]) == set(BONE_MAPS[walked.skeleton])
    for q in clip["rotations"].values():
        assert q.shape == (n, 4)
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0.9)  # one hemisphere, small steps


def test_clip_loops(walked, template):
    """Last key = first key: the same rotations, the hips one stride further forward."""
    clip = walked.clip
    for bone, q in clip["rotations"].items():
        angle = (Rotation.from_quat(q[-1]) * Rotation.from_quat(q[0]).inv()).magnitude()
        assert np.degrees(angle) < 1.0, bone
    hips = walked.index[HIPS[walked.skeleton]]
    stride = walked.P[-1, hips] - walked.P[0, hips]  # world
    assert 0.6 < stride[2] < 1.2 and np.hypot(stride[0], stride[1]) < 0.01 * stride[2]
    # Every joint the hips carry moves by the same stride: the pose itself loops.
    parents = walked.rig["parents"]
    carried = [j for j in range(len(parents)) if _ancestor(parents, j, hips)]
    assert len(carried) >= len(parents) - 1
    np.testing.assert_allclose(walked.P[-1, carried] - walked.P[0, carried],
                               np.broadcast_to(stride, (len(carried), 3)), atol=1e-3)
    still = walk_cycle(walked.skeleton, **walked.rig, in_place=True)
    position = still["translations"][HIPS[walked.skeleton]]
    np.testing.assert_allclose(position[-1], position[0], atol=1e-12)


def test_thighs_swing_in_antiphase(walked):
    """Left and right thighs swing forward and back half a cycle apart, 20+ degrees each."""
    swing = []
    for bone in THIGHS[walked.skeleton]:
        direction = walked.R[:, walked.index[bone], :, 1]  # bone Y axis, hip -> knee
        swing.append(np.degrees(np.arctan2(direction[:, 2], -direction[:, 1])))
    left, right = swing
    assert np.ptp(left) > 20 and np.ptp(right) > 20
    assert np.corrcoef(left, right)[0, 1] < -0.8
    # Half a cycle apart: the right thigh repeats the left one 25 keys (0.83 s) later.
    assert np.abs(np.roll(left[:-1], 25) - right[:-1]).max() < 0.35 * np.ptp(left)


def test_feet_stay_on_the_floor(walked):
    """LBS-posed template: the lowest point stays within 5 cm of the floor, each foot lands."""
    low = walked.bodies[:, :, 1].min(axis=1)
    assert np.all(np.abs(low) < 0.05), (low.min(), low.max())
    for foot in walked.feet:
        sole = walked.bodies[:, foot, 1].min(axis=1)
        assert sole.min() < 0.01 and sole.min() > -0.02
        assert 0.01 < sole.max() < 0.15  # and lifts off in its swing


def test_hands_swing_against_the_legs(walked):
    """Arms swing opposite the legs: the left hand is back when the left thigh is forward."""
    names = {"game_engine": ("hand_l", "thigh_l"), "mixamo": ("mixamorig:LeftHand",
                                                              "mixamorig:LeftUpLeg")}
    hand, thigh = (walked.index[b] for b in names[walked.skeleton])
    hips = walked.index[HIPS[walked.skeleton]]
    hand_forward = walked.P[:, hand, 2] - walked.P[:, hips, 2]
    thigh_forward = walked.R[:, thigh, 2, 1]
    assert np.ptp(hand_forward) > 0.1
    assert np.corrcoef(hand_forward, thigh_forward)[0, 1] < -0.5
    # The hands hang at the sides, below the hips' height plus a hand's span.
    assert np.all(walked.P[:, hand, 1] < walked.P[:, hips, 1] + 0.15)


def test_report_walk_on_the_template(walked):
    """Prints the walk's stride and foot heights on the template (run with -s)."""
    hips = walked.index[HIPS[walked.skeleton]]
    stride = walked.P[-1, hips, 2] - walked.P[0, hips, 2]
    times = walked.clip["times"]
    lines = [f"{walked.skeleton}: cycle {times[-1]:.3f} s, {len(times)} keys at 30 fps; "
             f"stride (hips travel per cycle) {stride:.3f} m, speed {stride / times[-1]:.2f} m/s"]
    for side, foot, bones in zip("LR", walked.feet, FEET[walked.skeleton]):
        sole = walked.bodies[:, foot, 1].min(axis=1)
        ankle = walked.P[:, walked.index[bones[0]], 1]
        lines.append(f"  foot {side}: max foot height (lowest sole point) "
                     f"{sole.max() * 100:.1f} cm, min {sole.min() * 100:+.1f} cm; ankle joint "
                     f"{ankle.min() * 100:.1f} .. {ankle.max() * 100:.1f} cm")
    low = walked.bodies[:, :, 1].min(axis=1)
    lines.append(f"  lowest body point over the cycle: {low.min() * 100:+.1f} .. "
                 f"{low.max() * 100:+.1f} cm")
    print("\n" + "\n".join(lines))
    assert 0.6 < stride < 1.2


# --------------------------------------------------------------------------------------------
# Retargeting onto other rigs


def test_stride_follows_leg_length(template):
    """A rig 1.2 times larger walks with 1.2 times the stride and the same rotations."""
    rig = _rig(template, "game_engine")
    base = walk_cycle(**rig)
    big = walk_cycle(**{**rig, "joints": 1.2 * rig["joints"]})
    for bone, q in base["rotations"].items():
        np.testing.assert_allclose(big["rotations"][bone], q, atol=1e-12)
    _, P0 = pose_clip(base, **rig)
    _, P1 = pose_clip(big, **{**rig, "joints": 1.2 * rig["joints"]})
    np.testing.assert_allclose(P1, 1.2 * P0, atol=1e-9)


@pytest.mark.parametrize("skeleton", SKELETONS)
def test_a_rig_facing_elsewhere_walks_its_own_way(template, skeleton):
    """Turn the rig 90 degrees about +Y: its whole walk turns with it."""
    rig = _rig(template, skeleton)
    turn = euler_xyz_matrix([0.0, np.pi / 2, 0.0])
    turned = {**rig, "rest_frames": turn @ rig["rest_frames"], "joints": rig["joints"] @ turn.T}
    R0, P0 = pose_clip(walk_cycle(skeleton, **rig), **rig)
    R1, P1 = pose_clip(walk_cycle(skeleton, **turned), **turned)
    np.testing.assert_allclose(P1, P0 @ turn.T, atol=1e-9)
    np.testing.assert_allclose(R1, turn @ R0, atol=1e-9)


def _t_posed(template, rig):
    """The game_engine rig bound in the T-pose: FK of the pose's rest-relative rotations."""
    local = Rotation.from_rotvec(template.pose_axis_angles("t-pose")).as_matrix()
    frames, heads, parents = rig["rest_frames"], rig["joints"], rig["parents"]
    G, joints = np.empty_like(frames), np.empty_like(heads)
    for j, p in enumerate(parents):
        delta = frames[j] @ local[j] @ frames[j].T
        if p < 0:
            G[j], joints[j] = delta, heads[j]
        else:
            G[j], joints[j] = G[p] @ delta, joints[p] + G[p] @ (heads[j] - heads[p])
    return {**rig, "rest_frames": G @ frames, "joints": joints}


def test_the_walk_does_not_depend_on_the_bind_pose(template):
    """A rig bound in the T-pose walks exactly as the A-posed template does."""
    rig = _rig(template, "game_engine")
    tposed = _t_posed(template, rig)
    arm = rig["bone_names"].index("upperarm_l")
    cosine = tposed["rest_frames"][arm, :, 1] @ rig["rest_frames"][arm, :, 1]
    assert np.degrees(np.arccos(cosine)) > 30  # the arms really are bound elsewhere
    R0, P0 = pose_clip(walk_cycle(**rig), **rig)
    R1, P1 = pose_clip(walk_cycle(**tposed), **tposed)
    mapped = [rig["bone_names"].index(b) for b in BONE_MAPS["game_engine"]]
    np.testing.assert_allclose(R1[:, mapped], R0[:, mapped], atol=1e-9)
    np.testing.assert_allclose(P1[:, mapped], P0[:, mapped], atol=1e-9)


def test_keep_bind_pose_puts_the_deltas_on_the_bind_frames(template):
    """keep_bind_pose: posed = Δ · R_bind, so the T-posed rig's arms stay raised."""
    rig = _rig(template, "game_engine")
    tposed = _t_posed(template, rig)
    R0, _ = pose_clip(walk_cycle(**rig), **rig)
    R1, _ = pose_clip(walk_cycle(**tposed, keep_bind_pose=True), **tposed)
    for bone in BONE_MAPS["game_engine"]:
        j = rig["bone_names"].index(bone)
        delta = R0[:, j] @ rig["rest_frames"][j].T  # the template's world delta
        np.testing.assert_allclose(R1[:, j], delta @ tposed["rest_frames"][j], atol=1e-9)


def test_the_floor_moves_the_walk(template):
    rig = _rig(template, "game_engine")
    lifted = {**rig, "joints": rig["joints"] + [0.0, 0.3, 0.0]}
    _, P0 = pose_clip(walk_cycle(**rig), **rig)
    _, P1 = pose_clip(walk_cycle(**lifted, floor=0.3), **lifted)
    np.testing.assert_allclose(P1, P0 + [0.0, 0.3, 0.0], atol=1e-12)
    _, P2 = pose_clip(walk_cycle(**lifted, floor=None), **lifted)
    np.testing.assert_allclose(P2, P1, atol=1e-9)  # the template already stands on its floor


def test_walk_cycle_for_rig(template):
    """From a Rig value: the skeleton is recognised, and ``shift`` moves the whole walk."""
    for skeleton in SKELETONS:
        rig = _rig(template, skeleton)
        value = SimpleNamespace(bone_names=rig["bone_names"], parents=rig["parents"],
                                joints=rig["joints"], bone_rotations=rig["rest_frames"])
        clip = walk_cycle_for_rig(value)
        direct = walk_cycle(skeleton, **rig)
        for bone in clip["rotations"]:
            np.testing.assert_allclose(clip["rotations"][bone], direct["rotations"][bone])
        shift = np.array([0.3, -0.1, 2.0])
        moved = walk_cycle_for_rig(value, shift=shift)
        _, P0 = pose_clip(direct, **rig)
        _, P1 = pose_clip(moved, **{**rig, "joints": rig["joints"] - shift})
        np.testing.assert_allclose(P1, P0 - shift, atol=1e-12)


def test_bad_input(template):
    rig = _rig(template, "game_engine")
    with pytest.raises(BadInputError, match="no walk-cycle bone map"):
        walk_cycle("cmu_mb", **rig)
    with pytest.raises(BadInputError, match="lacks 22 of the mixamo bones"):
        walk_cycle("mixamo", **rig)
    with pytest.raises(BadInputError, match="should be"):
        walk_cycle(**{**rig, "joints": rig["joints"][:-1]})
    with pytest.raises(BadInputError, match="fps"):
        sample_walk_cycle(fps=0)
    other = SimpleNamespace(bone_names=("a", "b"), parents=[-1, 0], joints=np.zeros((2, 3)),
                            bone_rotations=np.stack([np.eye(3)] * 2))
    with pytest.raises(BadInputError, match="neither"):
        walk_cycle_for_rig(other)


# --------------------------------------------------------------------------------------------
# Export


def test_glb_with_the_walk_passes_the_khronos_validator(template, tmp_path):
    from test_gltf import TOOLS, _ensure_validator

    from scapekit.export import read_glb_skin

    _ensure_validator()
    files = []
    for skeleton in SKELETONS:
        rig = _rig(template, skeleton)
        clip = walk_cycle(skeleton, **rig)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            path = write_glb(tmp_path / f"{skeleton}.glb", template.vertices, template.faces,
                             bone_names=rig["bone_names"], parents=rig["parents"],
                             joint_positions=rig["joints"], bone_rotations=rig["rest_frames"],
                             weights=template.skeleton(skeleton).weights, animations=[clip])
        back = read_glb_skin(path)["animations"]
        assert [a["name"] for a in back] == ["walk"]
        np.testing.assert_allclose(back[0]["times"], clip["times"], atol=1e-6)
        for bone, q in clip["rotations"].items():
            np.testing.assert_allclose(back[0]["rotations"][bone], q, atol=1e-6)
        files.append(path)
    done = subprocess.run(["node", str(TOOLS / "gltf_validate.mjs"), *map(str, files)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode in (0, 1), done.stderr
    for report in json.loads(done.stdout):
        issues = report["issues"]
        errors = [m for m in issues["messages"] if m["severity"] == 0]
        assert issues["numErrors"] == 0, errors
        assert report["info"]["animationCount"] == 1


def test_skin_clip_is_the_fixtures_skinning(walked, template):
    from scapekit.export.animation import skin_clip

    keys = [0, 7, 20]
    frames, joints = skin_clip(template.vertices, template.skeleton(walked.skeleton).weights, walked.clip,
                               keys=keys, **walked.rig)
    np.testing.assert_allclose(frames, walked.bodies[keys], atol=1e-12)
    np.testing.assert_allclose(joints, walked.P[keys], atol=1e-12)


def test_viewer_playback_steps_the_buffers(walked, template):
    from scapekit.viz import MeshViewer

    frames = walked.bodies[:3]
    viewer = MeshViewer(frames[0], template.faces)
    controls = viewer.playback(frames)
    controls.children[1].value = 2
    np.testing.assert_allclose(viewer.geometry.attributes["position"].array, frames[2].astype(np.float32))
    with pytest.raises(ValueError, match="vertices_frames"):
        viewer.playback(frames[:, :10])

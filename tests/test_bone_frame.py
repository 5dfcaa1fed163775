"""scapekit.assets.bone_frame and Skeleton.rest_frames: exact small cases, then properties."""

import numpy as np
import pytest

from scapekit.assets import bone_frame
from scapekit.errors import BadInputError


def test_a_bone_pointing_up_without_roll_has_the_identity_frame():
    np.testing.assert_allclose(bone_frame([0, 0, 0], [0, 2, 0], 0.0), [np.eye(3)], atol=1e-15)


def test_roll_turns_x_and_z_about_the_bone():
    # a quarter roll about +Y takes the bone's X onto -Z of the model and its Z onto +X
    frame = bone_frame([0, 0, 0], [0, 1, 0], np.pi / 2)[0]
    np.testing.assert_allclose(frame, [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-15)


def test_the_frame_of_a_bone_along_x():
    np.testing.assert_allclose(bone_frame([1, 1, 1], [3, 1, 1], 0.0)[0], [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
                               atol=1e-15)


@pytest.mark.parametrize("name", ["game_engine", "mixamo", "default_no_toes"])
def test_rest_frames_are_rotations_along_each_bone(template, name):
    skeleton = template.skeleton(name)
    frames = skeleton.rest_frames(template.points)
    np.testing.assert_array_equal(frames, bone_frame(skeleton.heads(template.points),
                                                     skeleton.tails(template.points), skeleton.roll))
    np.testing.assert_allclose(frames @ frames.transpose(0, 2, 1), np.broadcast_to(np.eye(3), frames.shape),
                               atol=1e-12)
    along = skeleton.tails(template.points) - skeleton.heads(template.points)
    along /= np.linalg.norm(along, axis=1, keepdims=True)
    np.testing.assert_allclose(frames[:, :, 1], along, atol=1e-12)


def test_bad_bones_are_one_line_errors():
    with pytest.raises(BadInputError, match="bone 1 has its tail at its head"):
        bone_frame([[0, 0, 0], [1, 1, 1]], [[0, 1, 0], [1, 1, 1]], [0.0, 0.0])
    with pytest.raises(BadInputError, match=r"roll should be an \(n_joints,\) float array \(n_joints = 2\)"):
        bone_frame([[0, 0, 0], [1, 1, 1]], [[0, 1, 0], [1, 2, 1]], [0.0])

"""scapekit.geometry.matrix_to_quaternion: exact small cases, then properties."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scapekit.errors import BadInputError
from scapekit.geometry import matrix_to_quaternion

RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def test_quarter_turn_about_z():
    s = np.sqrt(0.5)
    np.testing.assert_allclose(matrix_to_quaternion(RZ90[None]), [[0.0, 0.0, s, s]], atol=1e-15)


def test_identity_and_half_turn():
    q = matrix_to_quaternion(np.stack([np.eye(3), np.diag([1.0, -1.0, -1.0])]))
    np.testing.assert_allclose(np.abs(q), [[0, 0, 0, 1], [1, 0, 0, 0]], atol=1e-15)


def test_unit_scalar_non_negative_and_the_same_rotation():
    R = Rotation.random(200, random_state=4).as_matrix()
    q = matrix_to_quaternion(R)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    assert np.all(q[:, 3] >= 0)
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), R, atol=1e-12)


def test_continuous_keys_stay_in_one_hemisphere():
    # a turn about y sweeping past 180°: w changes sign, so the w >= 0 choice flips q there
    angles = np.linspace(0.0, 2 * np.pi, 25)
    R = Rotation.from_rotvec(angles[:, None] * [0.0, 1.0, 0.0]).as_matrix()
    q = matrix_to_quaternion(R, continuous=True)
    assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0)
    assert np.any(np.einsum("ij,ij->i", matrix_to_quaternion(R)[1:], matrix_to_quaternion(R)[:-1]) < 0)
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), R, atol=1e-12)


def test_one_matrix_without_the_stack_axis_is_a_one_line_error():
    with pytest.raises(BadInputError, match=r"rotations should be an \(n, 3, 3\) float array, got shape \(3, 3\)"):
        matrix_to_quaternion(RZ90)

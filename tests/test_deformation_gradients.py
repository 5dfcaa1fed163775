"""scapekit.geometry.deformation_gradients: exact small cases, then properties."""

import numpy as np
import pytest
from _meshes import RIGHT_F, RIGHT_V
from scipy.spatial.transform import Rotation

from scapekit.errors import BadInputError
from scapekit.geometry import deformation_gradients


def test_uniform_scale_is_that_scale():
    S = deformation_gradients(RIGHT_V, 2.0 * RIGHT_V, RIGHT_F)
    np.testing.assert_allclose(S[0], 2.0 * np.eye(3), atol=1e-15)


def test_shear_in_the_plane():
    # x' = x + y: the leg along y leans over, the plane (and its normal) stay
    sheared = RIGHT_V + RIGHT_V[:, 1:2] * [1.0, 0.0, 0.0]
    S = deformation_gradients(RIGHT_V, sheared, RIGHT_F)
    np.testing.assert_allclose(S[0], [[1, 1, 0], [0, 1, 0], [0, 0, 1]], atol=1e-15)


def test_a_stack_of_deformed_meshes():
    S = deformation_gradients(RIGHT_V, np.stack([RIGHT_V, 3.0 * RIGHT_V]), RIGHT_F)
    assert S.shape == (2, 1, 3, 3)
    np.testing.assert_allclose(S[:, 0], [np.eye(3), 3.0 * np.eye(3)], atol=1e-15)


def test_template_gradients_are_identities(template):
    S = deformation_gradients(template.vertices, template.vertices, template.faces)
    np.testing.assert_allclose(S, np.broadcast_to(np.eye(3), S.shape), atol=1e-12)


def test_rigid_motion_gradients_are_that_rotation(template, rng):
    R = Rotation.random(random_state=1).as_matrix()
    moved = template.vertices @ R.T + rng.normal(size=3)
    S = deformation_gradients(template.vertices, moved, template.faces)
    np.testing.assert_allclose(S, np.broadcast_to(R, S.shape), atol=1e-9)


def test_deformed_mesh_of_another_size_is_a_one_line_error():
    with pytest.raises(BadInputError, match=r"deformed should be an \(\.\.\., 3, 3\) float array, got shape \(4, 3\)"):
        deformation_gradients(RIGHT_V, np.zeros((4, 3)), RIGHT_F)

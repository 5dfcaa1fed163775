"""scapekit.geometry.triangle_frames: exact small cases, then properties."""

import numpy as np
import pytest
from _meshes import RIGHT_F, RIGHT_V, TETRA_F, TETRA_V, random_rotation

from scapekit.errors import BadInputError
from scapekit.geometry import triangle_frames


def test_unit_right_triangle_frame_is_the_identity():
    assert triangle_frames(RIGHT_V, RIGHT_F)[0].tolist() == np.eye(3).tolist()


def test_scaled_normal_grows_like_the_edges():
    # edges 2, normal of length 4 scaled by 1/sqrt(4): the frame of a triangle twice as big is 2 I
    assert triangle_frames(2.0 * RIGHT_V, RIGHT_F)[0].tolist() == (2.0 * np.eye(3)).tolist()


def test_slanted_face_of_the_tetrahedron():
    frame = triangle_frames(TETRA_V, TETRA_F)[3]  # corners (1,0,0), (0,1,0), (0,0,1)
    normal = np.ones(3) / 3 ** 0.25  # (1, 1, 1) has length sqrt(3); divided by sqrt(sqrt(3))
    np.testing.assert_allclose(frame, np.stack([[-1, 1, 0], [-1, 0, 1], normal], axis=1), atol=1e-15)


def test_a_stack_keeps_its_shape_and_float32(template):
    V, F = template.vertices, template.faces
    stack = np.stack([V, 2.0 * V]).astype(np.float32)
    frames = triangle_frames(stack, F)
    assert frames.shape == (2, len(F), 3, 3) and frames.dtype == np.float32
    np.testing.assert_allclose(frames[1], 2.0 * frames[0], rtol=1e-6, atol=1e-9)


def test_frames_rotate_with_the_mesh_and_ignore_translation(template, rng):
    V, F = template.vertices, template.faces
    R = random_rotation(rng)
    np.testing.assert_allclose(triangle_frames(V @ R.T + 5.0, F), R @ triangle_frames(V, F), atol=1e-10)
    assert np.all(np.linalg.det(triangle_frames(V, F)) > 0)


def test_stack_of_the_wrong_size_is_a_one_line_error():
    with pytest.raises(BadInputError, match=r"vertices should be an \(\.\.\., n_verts, 3\) float array"):
        triangle_frames(np.zeros((2, 3, 2)), RIGHT_F)
    with pytest.raises(BadInputError, match="outside"):
        triangle_frames(np.zeros((2, 3, 3)), [[0, 1, 3]])

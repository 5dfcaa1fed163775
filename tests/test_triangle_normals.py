"""scapekit.geometry.triangle_normals: exact small cases, then properties."""

import numpy as np
import pytest
from _meshes import REGULAR_F, REGULAR_V, RIGHT_F, RIGHT_V, TETRA_F, TETRA_V, random_rotation

from scapekit.errors import BadInputError
from scapekit.geometry import triangle_normals


def test_corner_tetrahedron_normals():
    expected = [[0, 0, -1], [0, -1, 0], [-1, 0, 0], np.full(3, 1 / np.sqrt(3))]
    np.testing.assert_allclose(triangle_normals(TETRA_V, TETRA_F), expected, atol=1e-15)


def test_right_hand_rule_on_the_vertex_order():
    assert triangle_normals(RIGHT_V, RIGHT_F).tolist() == [[0.0, 0.0, 1.0]]
    assert triangle_normals(RIGHT_V, RIGHT_F[:, ::-1]).tolist() == [[0.0, 0.0, -1.0]]


def test_regular_tetrahedron_normals_point_away_from_the_opposite_corner():
    n = triangle_normals(REGULAR_V, REGULAR_F)
    opposite = REGULAR_V[[3, 2, 1, 0]]  # the corner each face leaves out
    np.testing.assert_allclose(n, -opposite / np.sqrt(3), atol=1e-15)


def test_degenerate_triangle_has_a_zero_normal():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    assert triangle_normals(V, [[0, 1, 2]]).tolist() == [[0.0, 0.0, 0.0]]


def test_normals_are_unit_and_rotate_with_the_mesh(template, rng):
    V, F = template.vertices, template.faces
    n = triangle_normals(V, F)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    R = random_rotation(rng)
    np.testing.assert_allclose(triangle_normals(2.0 * V @ R.T + 1.0, F), n @ R.T, atol=1e-7)


def test_wrong_shapes_are_one_line_errors():
    with pytest.raises(BadInputError, match=r"vertices should be an \(n_verts, 3\) float array"):
        triangle_normals(RIGHT_V[:, :2], RIGHT_F)
    with pytest.raises(BadInputError, match=r"faces should be an \(n_faces, 3\) integer array"):
        triangle_normals(RIGHT_V, [[0, 1]])

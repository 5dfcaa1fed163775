"""scapekit.geometry.cotangent_laplacian: exact small cases, then properties."""

import numpy as np
import pytest
import scipy.sparse as sp
from _meshes import REGULAR_F, REGULAR_V, RIGHT_F, RIGHT_V

from scapekit.errors import BadInputError
from scapekit.geometry import cotangent_laplacian, gradient_operator, triangle_areas


def test_unit_right_triangle():
    # the right angle (cot 0) adds nothing to the hypotenuse; each 45° angle (cot 1) gives
    # the leg opposite it -1/2
    L = cotangent_laplacian(RIGHT_V, RIGHT_F).toarray()
    np.testing.assert_allclose(L, [[1.0, -0.5, -0.5], [-0.5, 0.5, 0.0], [-0.5, 0.0, 0.5]], atol=1e-16)


def test_equilateral_triangle():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0]])
    c = 0.5 / np.sqrt(3)  # cot(60°) / 2
    expected = np.array([[2 * c, -c, -c], [-c, 2 * c, -c], [-c, -c, 2 * c]])
    np.testing.assert_allclose(cotangent_laplacian(V, [[0, 1, 2]]).toarray(), expected, rtol=1e-12)


def test_an_edge_sums_both_opposite_angles():
    # the regular tetrahedron: each edge has two 60° angles opposite it
    L = cotangent_laplacian(REGULAR_V, REGULAR_F).toarray()
    off = -1.0 / np.sqrt(3)
    np.testing.assert_allclose(L, np.where(np.eye(4, dtype=bool), -3 * off, off), rtol=1e-12)


def test_laplacian_is_the_gradient_energy(template):
    V, F = template.vertices, template.faces
    G = gradient_operator(V, F)
    L = cotangent_laplacian(V, F)
    GtMG = G.T @ sp.diags(np.repeat(triangle_areas(V, F), 3)) @ G
    assert abs(L - GtMG).max() < 1e-10
    assert abs(L - L.T).max() < 1e-12
    np.testing.assert_allclose(L @ np.ones(len(V)), 0.0, atol=1e-10)


def test_linear_functions_are_harmonic_inside_a_flat_grid():
    x, y = np.meshgrid(np.linspace(0, 1, 6), np.linspace(0, 2, 7))
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i = np.arange(42).reshape(7, 6)[:-1, :-1].ravel()
    F = np.concatenate([np.stack([i, i + 1, i + 7], 1), np.stack([i, i + 7, i + 6], 1)])
    interior = np.flatnonzero((V[:, 0] > 0) & (V[:, 0] < 1) & (V[:, 1] > 0) & (V[:, 1] < 2))
    f = 0.3 * V[:, 0] - 1.7 * V[:, 1]
    np.testing.assert_allclose((cotangent_laplacian(V, F) @ f)[interior], 0.0, atol=1e-12)


def test_face_past_the_vertices_is_a_one_line_error():
    with pytest.raises(BadInputError, match="outside 0..2"):
        cotangent_laplacian(RIGHT_V, [[0, 1, 7]])

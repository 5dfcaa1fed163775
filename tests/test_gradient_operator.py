"""scapekit.geometry.gradient_operator: exact small cases, then properties."""

import numpy as np
import pytest
from _meshes import RIGHT_F, RIGHT_V, TETRA_F, TETRA_V

from scapekit.errors import BadInputError
from scapekit.geometry import gradient_operator, triangle_normals


def test_hat_functions_of_the_unit_right_triangle():
    # hat of the right-angle corner falls by 1 along each leg; the others rise along their leg
    G = gradient_operator(RIGHT_V, RIGHT_F).toarray()
    np.testing.assert_allclose(G, [[-1, 1, 0], [-1, 0, 1], [0, 0, 0]], atol=1e-15)


def test_gradient_of_a_linear_function_on_the_slanted_face():
    # on the plane x + y + z = 1, the gradient of f(x) = x is x's axis projected on the plane
    G = gradient_operator(TETRA_V, TETRA_F)
    grad = (G @ TETRA_V[:, 0]).reshape(-1, 3)[3]
    np.testing.assert_allclose(grad, [2 / 3, -1 / 3, -1 / 3], atol=1e-15)


def test_gradients_of_linear_functions_are_exact(template):
    V, F = template.vertices, template.faces
    a = np.array([0.3, -1.2, 2.0])
    n = triangle_normals(V, F)
    expected = a - (n @ a)[:, None] * n
    np.testing.assert_allclose((gradient_operator(V, F) @ (V @ a)).reshape(-1, 3), expected, atol=1e-8)


def test_constants_have_no_gradient(template):
    G = gradient_operator(template.vertices, template.faces)
    np.testing.assert_allclose(G @ np.ones(template.n_verts), 0.0, atol=1e-9)


def test_non_finite_vertices_are_a_one_line_error():
    V = RIGHT_V.copy()
    V[2, 0] = np.nan
    with pytest.raises(BadInputError, match=r"vertices contain non-finite coordinates \(NaN or infinity in row 2\)"):
        gradient_operator(V, RIGHT_F)

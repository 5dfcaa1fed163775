"""scapekit.geometry.spd_solver: exact small cases, then properties."""

import numpy as np
import pytest
import scipy.sparse as sp

from scapekit.errors import BadInputError
from scapekit.geometry import cotangent_laplacian, spd_solver


@pytest.mark.parametrize("which", ["auto", "splu"])
def test_two_by_two(which):
    solve, used = spd_solver(sp.csc_matrix([[4.0, 1.0], [1.0, 3.0]]), which)
    np.testing.assert_allclose(solve(np.array([1.0, 2.0])), [1 / 11, 7 / 11], rtol=1e-14)
    assert used in ("cholespy", "splu") and (which == "auto" or used == "splu")


def test_regularised_laplacian_of_the_template_for_many_right_hand_sides(template, rng):
    V, F = template.vertices, template.faces
    A = (cotangent_laplacian(V, F) + 1e-3 * sp.identity(len(V))).tocsc()
    b = rng.normal(size=(len(V), 4))
    x_auto = spd_solver(A)[0](b)
    np.testing.assert_allclose(A @ x_auto, b, atol=1e-8)
    np.testing.assert_allclose(spd_solver(A, "splu")[0](b), x_auto, atol=1e-8)


def test_bad_arguments_are_one_line_errors():
    with pytest.raises(BadInputError, match="factorization should be one of 'auto', 'cholespy', 'splu'"):
        spd_solver(sp.identity(2, format="csc"), "lu")
    with pytest.raises(BadInputError, match="A should be a square sparse matrix"):
        spd_solver(np.eye(2))

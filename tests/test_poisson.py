"""scapekit.geometry.PoissonReconstruction (eq. 1): exact small cases, then properties."""

import numpy as np
import pytest
from _meshes import REGULAR_F, REGULAR_V, TETRA_F, TETRA_V

from scapekit.errors import BadInputError
from scapekit.geometry import PoissonReconstruction, deformation_gradients


def test_identity_gradients_give_back_the_tetrahedron_about_its_centroid():
    solver = PoissonReconstruction(TETRA_V, TETRA_F)
    S = np.broadcast_to(np.eye(3), (4, 3, 3))
    rebuilt = solver.solve(S)
    np.testing.assert_allclose(rebuilt, TETRA_V - solver.centroid(TETRA_V), atol=1e-14)
    np.testing.assert_allclose(solver.solve(S, centroid=[1.0, 2.0, 3.0]) - [1.0, 2.0, 3.0], rebuilt, atol=1e-14)


def test_a_consistent_field_is_reconstructed_exactly():
    # gradients of the regular tetrahedron scaled by 2 and sheared: the solve finds that mesh
    A = np.array([[2.0, 0.5, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]])
    solver = PoissonReconstruction(REGULAR_V, REGULAR_F)
    target = REGULAR_V @ A.T
    rebuilt = solver.solve(deformation_gradients(REGULAR_V, target, REGULAR_F),
                           centroid=solver.centroid(target))
    np.testing.assert_allclose(rebuilt, target, atol=1e-13)


def test_own_gradients_return_the_body(template, database):
    solver = PoissonReconstruction(template.vertices, template.faces)
    for body in database.vertices[:3]:
        S = deformation_gradients(template.vertices, body, template.faces)
        rebuilt = solver.solve(S, centroid=solver.centroid(body))
        np.testing.assert_allclose(rebuilt, body, atol=1e-9)


def test_identity_is_the_template(template):
    solver = PoissonReconstruction(template.vertices, template.faces)
    S = np.broadcast_to(np.eye(3), (len(template.faces), 3, 3))
    rebuilt = solver.solve(S, centroid=solver.centroid(template.vertices))
    np.testing.assert_allclose(rebuilt, template.vertices, atol=1e-10)


def test_gradients_of_another_mesh_are_a_one_line_error():
    solver = PoissonReconstruction(TETRA_V, TETRA_F)
    with pytest.raises(BadInputError, match=r"gradients should be an \(4, 3, 3\) float array, got shape \(3, 3, 3\)"):
        solver.solve(np.zeros((3, 3, 3)))
    with pytest.raises(BadInputError, match="outside"):
        PoissonReconstruction(TETRA_V, TETRA_F + 1)

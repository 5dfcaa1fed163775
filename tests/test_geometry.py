import numpy as np
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from scapekit.geometry import (PoissonReconstruction, cotangent_laplacian, deformation_gradients,
                               gradient_operator, linear_blend_skinning, triangle_areas,
                               triangle_normals,
                               vertex_areas)


def test_template_gradients_are_identities(template):
    S = deformation_gradients(template.vertices, template.vertices, template.faces)
    np.testing.assert_allclose(S, np.broadcast_to(np.eye(3), S.shape), atol=1e-12)


def test_rigid_motion_gradients_are_that_rotation(template, rng):
    R = Rotation.random(random_state=1).as_matrix()
    moved = template.vertices @ R.T + rng.normal(size=3)
    S = deformation_gradients(template.vertices, moved, template.faces)
    np.testing.assert_allclose(S, np.broadcast_to(R, S.shape), atol=1e-9)


def test_cotangent_laplacian_is_gradient_energy(template):
    V, F = template.vertices, template.faces
    G = gradient_operator(V, F)
    L = cotangent_laplacian(V, F)
    GtMG = G.T @ sp.diags(np.repeat(triangle_areas(V, F), 3)) @ G
    assert abs(L - GtMG).max() < 1e-10
    assert abs(L - L.T).max() < 1e-12
    np.testing.assert_allclose(L @ np.ones(len(V)), 0.0, atol=1e-10)
    # the gradient of a linear function is exact: its direction projected onto each triangle
    a = np.array([0.3, -1.2, 2.0])
    n = triangle_normals(V, F)
    expected = a - (n @ a)[:, None] * n
    np.testing.assert_allclose((G @ (V @ a)).reshape(-1, 3), expected, atol=1e-8)


def test_vertex_areas_sum_to_surface_area(template):
    V, F = template.vertices, template.faces
    np.testing.assert_allclose(vertex_areas(V, F).sum(), triangle_areas(V, F).sum())


def test_poisson_reconstruction_of_own_gradients_returns_the_body(template, database):
    solver = PoissonReconstruction(template.vertices, template.faces)
    for body in database.vertices[:3]:
        S = deformation_gradients(template.vertices, body, template.faces)
        rebuilt = solver.solve(S, centroid=solver.centroid(body))
        np.testing.assert_allclose(rebuilt, body, atol=1e-9)


def test_poisson_of_identity_is_the_template(template):
    solver = PoissonReconstruction(template.vertices, template.faces)
    S = np.broadcast_to(np.eye(3), (len(template.faces), 3, 3))
    rebuilt = solver.solve(S, centroid=solver.centroid(template.vertices))
    np.testing.assert_allclose(rebuilt, template.vertices, atol=1e-10)


def test_lbs_with_one_rigid_transform_for_every_bone_is_that_transform(template, rng):
    rig = template.skeleton("game_engine")
    R = Rotation.random(random_state=2).as_matrix()
    t = rng.normal(size=3)
    n = rig.n_joints
    skinned = linear_blend_skinning(template.vertices, rig.weights, np.repeat(R[None], n, 0),
                                    np.repeat(t[None], n, 0))
    np.testing.assert_allclose(skinned, template.vertices @ R.T + t, atol=1e-12)


def test_lbs_identity_transforms_are_the_rest_pose(template):
    rig = template.skeleton("game_engine")
    n = rig.n_joints
    out = linear_blend_skinning(template.vertices, rig.weights, np.repeat(np.eye(3)[None], n, 0), np.zeros((n, 3)))
    np.testing.assert_allclose(out, template.vertices, atol=1e-14)

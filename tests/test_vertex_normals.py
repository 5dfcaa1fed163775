"""scapekit.geometry.vertex_normals: exact small cases, then properties."""

import numpy as np
import pytest
import trimesh
from _meshes import TETRA_F, TETRA_V

from scapekit.errors import BadInputError
from scapekit.geometry import vertex_normals


def test_corner_tetrahedron_vertex_normals():
    # corner 0 touches the -x, -y, -z faces (equal areas); corner 1 touches -y, -z and the
    # slanted face, whose doubled area vector (1, 1, 1) cancels them to +x; and so on.
    expected = [-np.ones(3) / np.sqrt(3), [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    np.testing.assert_allclose(vertex_normals(TETRA_V, TETRA_F), expected, atol=1e-15)


def test_faces_are_weighted_by_area():
    # two triangles meeting at vertex 0: one of area 2 facing +z, one of area 1/2 facing +x
    V = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0], [0, -1, 0], [0, 0, 1]])
    n = vertex_normals(V, [[0, 1, 2], [0, 4, 3]])
    expected = np.array([0.5, 0.0, 2.0]) / np.hypot(0.5, 2.0)
    np.testing.assert_allclose(n[0], expected, atol=1e-15)


def test_a_vertex_no_face_touches_gets_zero_or_the_fallback():
    V = np.vstack([TETRA_V, [[5.0, 5.0, 5.0]]])
    assert vertex_normals(V, TETRA_F)[4].tolist() == [0.0, 0.0, 0.0]
    assert vertex_normals(V, TETRA_F, fallback=(0, 2, 0))[4].tolist() == [0.0, 1.0, 0.0]
    np.testing.assert_array_equal(vertex_normals(V, TETRA_F, fallback=(0, 1, 0))[:4],
                                  vertex_normals(V, TETRA_F)[:4])
    with pytest.raises(BadInputError, match="fallback should be a non-zero direction"):
        vertex_normals(V, TETRA_F, fallback=(0, 0, 0))


def test_sphere_normals_are_the_radial_directions():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    n = vertex_normals(sphere.vertices, sphere.faces)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    radial = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", n, radial).min() > 0.999


def test_template_normals_point_outward(template):
    V, F = template.vertices, template.faces
    n = vertex_normals(V, F)
    # the divergence theorem: ∮ x · n dA = 3 · volume > 0 only if the normals point outward
    from scapekit.geometry import vertex_areas

    assert np.sum(vertex_areas(V, F) * np.einsum("ij,ij->i", V - V.mean(axis=0), n)) > 0


def test_negative_face_index_is_a_one_line_error():
    with pytest.raises(BadInputError, match=r"faces index vertices outside 0\.\.3 \(min -1, max 3\)") as info:
        vertex_normals(TETRA_V, TETRA_F - (TETRA_F == 0))
    assert "\n" not in str(info.value)

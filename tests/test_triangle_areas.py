"""scapekit.geometry.triangle_areas: exact small cases, then properties."""

import numpy as np
import pytest
import trimesh
from _meshes import RIGHT_F, RIGHT_V, TETRA_F, TETRA_V, random_rotation

from scapekit.errors import BadInputError
from scapekit.geometry import triangle_areas


def test_unit_right_triangle_has_area_one_half():
    assert triangle_areas(RIGHT_V, RIGHT_F).tolist() == [0.5]


def test_corner_tetrahedron_faces():
    # three right triangles with unit legs, and an equilateral one with sides sqrt(2)
    np.testing.assert_allclose(triangle_areas(TETRA_V, TETRA_F), [0.5, 0.5, 0.5, np.sqrt(3) / 2],
                               rtol=1e-15)


def test_three_four_five_triangle():
    V = np.array([[0.0, 0, 0], [3, 0, 0], [0, 4, 0]])
    assert triangle_areas(V, [[0, 1, 2]])[0] == 6.0


def test_degenerate_triangles_have_zero_area():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    assert triangle_areas(V, [[0, 1, 2], [0, 0, 1]]).tolist() == [0.0, 0.0]


def test_area_is_rigid_invariant_and_scales_quadratically(template, rng):
    V, F = template.vertices, template.faces
    area = triangle_areas(V, F)
    moved = 3.0 * V @ random_rotation(rng).T + rng.normal(size=3)
    np.testing.assert_allclose(triangle_areas(moved, F), 9.0 * area, rtol=1e-9, atol=1e-18)
    assert area.sum() == pytest.approx(trimesh.Trimesh(V, F, process=False).area, rel=1e-12)


def test_winding_does_not_change_area(template):
    V, F = template.vertices, template.faces
    np.testing.assert_allclose(triangle_areas(V, F[:, ::-1]), triangle_areas(V, F), rtol=1e-12, atol=1e-20)


def test_face_past_the_vertices_is_a_one_line_error():
    with pytest.raises(BadInputError, match=r"faces index vertices outside 0\.\.2 \(min 0, max 3\)"):
        triangle_areas(RIGHT_V, [[0, 1, 3]])

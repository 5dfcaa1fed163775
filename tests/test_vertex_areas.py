"""scapekit.geometry.vertex_areas: exact small cases, then properties."""

import numpy as np
import pytest
from _meshes import RIGHT_F, RIGHT_V, TETRA_F, TETRA_V

from scapekit.errors import BadInputError
from scapekit.geometry import triangle_areas, vertex_areas


def test_unit_right_triangle_gives_a_sixth_to_each_corner():
    np.testing.assert_allclose(vertex_areas(RIGHT_V, RIGHT_F), [1 / 6] * 3, rtol=1e-15)


def test_corner_tetrahedron():
    slanted = np.sqrt(3) / 2
    expected = [1.5 / 3, (1.0 + slanted) / 3, (1.0 + slanted) / 3, (1.0 + slanted) / 3]
    np.testing.assert_allclose(vertex_areas(TETRA_V, TETRA_F), expected, rtol=1e-15)


def test_unused_vertex_has_no_area():
    V = np.vstack([RIGHT_V, [[9.0, 9.0, 9.0]]])
    assert vertex_areas(V, RIGHT_F)[3] == 0.0


def test_vertex_areas_sum_to_the_surface_area(template):
    V, F = template.vertices, template.faces
    assert vertex_areas(V, F).sum() == pytest.approx(triangle_areas(V, F).sum(), rel=1e-12)
    assert np.all(vertex_areas(V, F) > 0)


def test_float_faces_must_hold_whole_numbers():
    np.testing.assert_array_equal(vertex_areas(RIGHT_V, RIGHT_F.astype(float)), vertex_areas(RIGHT_V, RIGHT_F))
    with pytest.raises(BadInputError, match=r"faces should be an \(n_faces, 3\) integer array, got dtype float64"):
        vertex_areas(RIGHT_V, RIGHT_F + 0.5)

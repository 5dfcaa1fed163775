"""scapekit.geometry.usable_faces: exact small cases, then properties."""

import numpy as np
import pytest
from _meshes import RIGHT_F, RIGHT_V

from scapekit.errors import BadInputError
from scapekit.geometry import usable_faces
from scapekit.geometry.usable_faces import DEGENERATE_QUALITY


def test_good_collinear_and_repeated_corner_triangles():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]])
    F = [[0, 1, 2], [0, 1, 3], [0, 0, 2], [1, 1, 1]]
    assert usable_faces(V, F).tolist() == [True, False, False, False]


def test_two_corners_at_one_position_is_unusable():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 0, 0]])
    assert usable_faces(V, [[0, 1, 2]]).tolist() == [False]


def test_the_quality_threshold():
    # a needle with apex height h over a unit base: 2·area / longest² = h / 1 (base longest)
    def needle(h):
        return np.array([[0.0, 0, 0], [1, 0, 0], [0.5, h, 0]])

    assert usable_faces(needle(10 * DEGENERATE_QUALITY), RIGHT_F).tolist() == [True]
    assert usable_faces(needle(0.1 * DEGENERATE_QUALITY), RIGHT_F).tolist() == [False]


def test_every_template_triangle_is_usable_and_a_scale_changes_nothing(template):
    V, F = template.vertices, template.faces
    assert usable_faces(V, F).all()
    assert usable_faces(1e-3 * V, F).all()


def test_face_past_the_vertices_is_a_one_line_error():
    with pytest.raises(BadInputError, match=r"faces index vertices outside 0\.\.2 \(min 0, max 5\)"):
        usable_faces(RIGHT_V, [[0, 1, 5]])

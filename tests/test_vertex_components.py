"""scapekit.geometry.vertex_components: the pieces of a mesh, as vertex labels."""

import numpy as np
import pytest

from scapekit.errors import BadInputError
from scapekit.geometry import vertex_components


def test_two_pieces_and_an_unused_vertex():
    n, labels = vertex_components([[0, 1, 2], [2, 3, 1], [4, 5, 6]], 8)
    assert n == 3
    assert len(set(labels[[0, 1, 2, 3]])) == 1 and len(set(labels[[4, 5, 6]])) == 1
    assert len({labels[0], labels[4], labels[7]}) == 3


def test_no_triangles_makes_every_vertex_a_piece():
    n, labels = vertex_components(np.zeros((0, 3), int), 4)
    assert n == 4 and sorted(labels) == [0, 1, 2, 3]


def test_a_face_past_the_vertices_is_one_line():
    with pytest.raises(BadInputError, match="outside 0..2"):
        vertex_components([[0, 1, 3]], 3)

"""scapekit.geometry.mesh_edges: a mesh's undirected edges, each once."""

import numpy as np
import pytest
import trimesh

from scapekit.errors import BadInputError
from scapekit.geometry import mesh_edges


def test_a_closed_mesh_has_every_edge_twice_and_the_sides_map_to_their_edges():
    box = trimesh.creation.icosphere(subdivisions=2)
    F = np.asarray(box.faces)
    edges, face_edges, counts = mesh_edges(F, len(box.vertices))
    assert len(edges) == len(F) * 3 // 2 and np.all(counts == 2)
    assert np.all(edges[:, 0] < edges[:, 1])
    assert np.all(np.diff(edges[:, 0] * len(box.vertices) + edges[:, 1]) > 0)   # sorted, each once
    for j in range(3):  # face side (F[:, j], F[:, j + 1]) is the edge face_edges[:, j]
        side = np.sort(np.stack([F[:, j], F[:, (j + 1) % 3]], axis=1), axis=1)
        assert np.array_equal(edges[face_edges[:, j]], side)
    expected = {tuple(sorted(e)) for e in box.edges}                           # trimesh's own edges
    assert {tuple(e) for e in edges.tolist()} == expected


def test_the_rim_of_a_hole_is_used_once():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    F = np.asarray(sphere.faces)[1:]                                            # one triangle out
    edges, _, counts = mesh_edges(F, len(sphere.vertices))
    rim = edges[counts == 1]
    assert {tuple(e) for e in rim.tolist()} == {tuple(sorted(e)) for e in
                                                [sphere.faces[0][[0, 1]], sphere.faces[0][[1, 2]],
                                                 sphere.faces[0][[2, 0]]]}


def test_no_triangles_has_no_edges():
    edges, face_edges, counts = mesh_edges(np.zeros((0, 3), int), 4)
    assert edges.shape == (0, 2) and face_edges.shape == (0, 3) and len(counts) == 0


def test_a_face_past_the_vertices_is_one_line():
    with pytest.raises(BadInputError, match="outside 0..2"):
        mesh_edges([[0, 1, 3]], 3)

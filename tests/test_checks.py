"""scapekit._checks, the package's one input checker, and the rule that every public geometry
kernel checks its input first (one-line BadInputError, never an IndexError from inside)."""

import numpy as np
import pytest
import scipy.sparse as sp
from _meshes import TETRA_F, TETRA_V

from scapekit import geometry
from scapekit._checks import (as_array, as_choice, as_colors, as_faces, as_mesh, as_parents,
                              as_point_batch, as_point_stack, as_points, as_positive, as_rotations,
                              as_weights)
from scapekit.errors import BadInputError


def _raises(match, call, *args, **kwargs):
    with pytest.raises(BadInputError, match=match) as info:
        call(*args, **kwargs)
    assert "\n" not in str(info.value)


def test_points_come_back_float64_contiguous_and_unchanged():
    arr = np.arange(12, dtype=np.int32).reshape(4, 3)[::-1]
    out = as_points(arr)
    assert out.dtype == np.float64 and out.flags.c_contiguous
    np.testing.assert_array_equal(out, arr)
    clean = np.zeros((2, 3))
    assert as_points(clean) is clean  # nothing copied when nothing needs fixing


def test_points_messages():
    _raises(r"points should be an \(n, 3\) float array, got shape \(3,\) and dtype float64; "
            r"for a single point pass points.reshape\(1, 3\)", as_points, np.zeros(3))
    _raises(r"scan should have 5 rows \(the model's\), got 4", as_points, np.zeros((4, 3)), "scan",
            n=5, rows="the model's")
    bad = np.zeros((5, 3))
    bad[[1, 3], 0] = np.inf
    _raises(r"points contain non-finite coordinates \(NaN or infinity in row 1; 2 rows in all\)",
            as_points, bad)
    _raises("could not make an array of it", as_points, [[0.0, 1.0, 2.0], [1.0]])


def test_point_batch_and_stack():
    assert as_point_batch(np.zeros((4, 3)), "bodies", 4).shape == (1, 4, 3)
    _raises(r"bodies should be an \(n_bodies, 4, 3\) float array, got shape \(2, 5, 3\)",
            as_point_batch, np.zeros((2, 5, 3)), "bodies", 4)
    stack = np.zeros((2, 3, 4, 3), dtype=np.float32)
    assert as_point_stack(stack) is stack
    assert as_point_stack(np.zeros((4, 3), dtype=int)).dtype == np.float64
    _raises(r"vertices should be an \(\.\.\., 5, 3\) float array", as_point_stack, stack, n=5)


def test_faces():
    np.testing.assert_array_equal(as_faces([[0.0, 1.0, 2.0]], 3), [[0, 1, 2]])
    assert as_faces(np.zeros((0, 3), int), 3, allow_empty=True).shape == (0, 3)
    _raises("faces is empty; a surface needs at least one triangle", as_faces, np.zeros((0, 3), int), 3)
    _raises(r"faces index vertices outside 0\.\.2 \(min -1, max 2\)", as_faces, [[-1, 1, 2]], 3)
    _raises(r"faces should be an \(n_faces, 3\) integer array, got dtype float64", as_faces,
            [[0, 1, 1.5]], 3)
    _raises(r"faces should be an \(n_faces, 3\) integer array, got shape \(1, 4\)", as_faces,
            [[0, 1, 2, 3]], 4)


def test_mesh_names_both_arrays():
    V, F = as_mesh(TETRA_V, TETRA_F)
    assert V.dtype == np.float64 and F.dtype == np.int64
    _raises("model_faces index vertices outside", as_mesh, TETRA_V, TETRA_F + 1,
            names=("model_vertices", "model_faces"))


def test_parents():
    np.testing.assert_array_equal(as_parents([-1, 0, 0, 2]), [-1, 0, 0, 2])
    _raises(r"parents should hold joint indices in \[-1, 2\], and no bone is its own parent; bone 1 has parent 1",
            as_parents, [-1, 1, 0])
    _raises(r"parents should list each bone's parent before it.* bone 1 \('b'\) has parent 2",
            as_parents, [-1, 2, 0], topological=True, bone_names=["a", "b", "c"])


def test_arrays_share_named_axes():
    sizes = {}
    as_array(np.zeros((5, 3)), "joints", ("n_joints", 3), sizes)
    _raises(r"frames should be an \(n_joints, 3, 3\) float array \(n_joints = 5\), got shape \(4, 3, 3\)",
            as_array, np.zeros((4, 3, 3)), "frames", ("n_joints", 3, 3), sizes)
    assert as_array([1.0, 2.0], "x", (2,), integer=True).dtype == np.int64


def test_weights_dense_sparse_and_kept_sparse():
    w = sp.random(6, 2, density=0.5, format="csr", random_state=0)
    np.testing.assert_array_equal(as_weights(w, 6), w.toarray())
    assert as_weights(w, 6, keep_sparse=True) is w
    _raises(r"weights should be an \(6, 3\) float array, got a sparse matrix of shape \(6, 2\)",
            as_weights, w, 6, n_joints=3, keep_sparse=True)
    w.data[0] = np.nan
    _raises("weights contain non-finite values", as_weights, w, 6, keep_sparse=True)


def test_colors_rotations_choice_positive():
    assert as_colors([1.0, 0.5, 0.0], 3).shape == (3, 3)
    _raises(r"colors should be in \[0, 1\].*divide by 255", as_colors, np.full((2, 3), 200.0), 2)
    R = as_rotations(np.eye(3)[None] * [1.0, 1.0, 1.0 + 1e-6])
    np.testing.assert_allclose(R[0], np.eye(3), atol=1e-15)
    _raises(r"rotations\[0\] is not a rotation matrix", as_rotations, -np.eye(3)[None])
    assert as_choice("splu", ("auto", "splu"), "factorization") == "splu"
    _raises("up should be one of 0, 1, 2, got 3", as_choice, 3, (0, 1, 2), "up")
    assert as_positive("2.5", "eps") == 2.5
    _raises("eps should be a positive number, got 0", as_positive, 0, "eps")


# Every public geometry kernel, called on the corner tetrahedron with one face index past the
# vertices: each must refuse it in one line before indexing with it.
_KERNELS = {
    "triangle_areas": lambda F: geometry.triangle_areas(TETRA_V, F),
    "triangle_normals": lambda F: geometry.triangle_normals(TETRA_V, F),
    "triangle_frames": lambda F: geometry.triangle_frames(TETRA_V, F),
    "vertex_normals": lambda F: geometry.vertex_normals(TETRA_V, F),
    "vertex_areas": lambda F: geometry.vertex_areas(TETRA_V, F),
    "cotangent_laplacian": lambda F: geometry.cotangent_laplacian(TETRA_V, F),
    "gradient_operator": lambda F: geometry.gradient_operator(TETRA_V, F),
    "deformation_gradients": lambda F: geometry.deformation_gradients(TETRA_V, TETRA_V, F),
    "usable_faces": lambda F: geometry.usable_faces(TETRA_V, F),
    "mean_value_coordinates": lambda F: geometry.mean_value_coordinates(TETRA_V, F, np.zeros((1, 3))),
    "PoissonReconstruction": lambda F: geometry.PoissonReconstruction(TETRA_V, F),
    "vertex_components": lambda F: geometry.vertex_components(F, len(TETRA_V)),
    "mesh_edges": lambda F: geometry.mesh_edges(F, len(TETRA_V)),
}


def test_every_public_kernel_is_in_the_sweep():
    import inspect

    public = {name for name, value in vars(geometry).items()
              if not name.startswith("_") and callable(value) and not inspect.ismodule(value)}
    no_faces = {"linear_blend_skinning", "matrix_to_quaternion", "spd_solver"}  # checked elsewhere
    assert public == set(_KERNELS) | no_faces


@pytest.mark.parametrize("name", sorted(_KERNELS))
def test_kernels_refuse_a_face_past_the_vertices(name):
    bad = TETRA_F.copy()
    bad[2, 1] = 4
    _raises(r"faces index vertices outside 0\.\.3 \(min 0, max 4\)", _KERNELS[name], bad)


@pytest.mark.parametrize("name", sorted(_KERNELS))
def test_kernels_refuse_faces_of_the_wrong_shape(name):
    _raises(r"faces should be an \(n_faces, 3\) integer array, got shape \(4, 2\)", _KERNELS[name],
            TETRA_F[:, :2])

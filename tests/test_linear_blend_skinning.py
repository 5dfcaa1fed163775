"""scapekit.geometry.linear_blend_skinning (eq. 2): exact small cases, then properties."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from scapekit.errors import BadInputError
from scapekit.geometry import linear_blend_skinning

RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def test_two_bones_quarter_turn():
    # bone 0 stays, bone 1 turns 90° about z and moves 1 along x; the second vertex is half on each
    v = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    w = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    R = np.stack([np.eye(3), RZ90])
    t = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(linear_blend_skinning(v, w, R, t), [[1, 0, 0], [1, 0.5, 0], [-1, 0, 0]],
                               atol=1e-15)


def test_sparse_and_dense_weights_agree(template, rng):
    rig = template.skeleton("game_engine")
    R = Rotation.random(rig.n_joints, random_state=3).as_matrix()
    t = rng.normal(size=(rig.n_joints, 3))
    sparse = linear_blend_skinning(template.vertices, rig.weights, R, t)
    dense = linear_blend_skinning(template.vertices, rig.weights.toarray(), R, t)
    np.testing.assert_allclose(sparse, dense, atol=1e-12)


def test_one_rigid_transform_for_every_bone_is_that_transform(template, rng):
    rig = template.skeleton("game_engine")
    R = Rotation.random(random_state=2).as_matrix()
    t = rng.normal(size=3)
    n = rig.n_joints
    skinned = linear_blend_skinning(template.vertices, rig.weights, np.repeat(R[None], n, 0),
                                    np.repeat(t[None], n, 0))
    np.testing.assert_allclose(skinned, template.vertices @ R.T + t, atol=1e-12)


def test_identity_transforms_are_the_rest_pose(template):
    rig = template.skeleton("game_engine")
    n = rig.n_joints
    out = linear_blend_skinning(template.vertices, rig.weights, np.repeat(np.eye(3)[None], n, 0), np.zeros((n, 3)))
    np.testing.assert_allclose(out, template.vertices, atol=1e-14)


def test_mismatched_shapes_are_one_line_errors():
    v, R, t = np.zeros((3, 3)), np.stack([np.eye(3)] * 2), np.zeros((2, 3))
    with pytest.raises(BadInputError, match=r"translations should be an \(n_joints, 3\) float array \(n_joints = 2\)"):
        linear_blend_skinning(v, np.full((3, 2), 0.5), R, np.zeros((3, 3)))
    with pytest.raises(BadInputError, match=r"weights should be an \(3, 2\) float array"):
        linear_blend_skinning(v, np.full((3, 3), 1 / 3), R, t)
    with pytest.raises(BadInputError, match="weights should be an .* sparse matrix of shape"):
        linear_blend_skinning(v, sp.csr_matrix((4, 2)), R, t)

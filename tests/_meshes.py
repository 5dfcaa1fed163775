"""Small meshes whose geometry is known exactly, for the geometry kernels' tests."""

import numpy as np

#: the unit right triangle in the xy plane (legs 1 along x and y, right angle at vertex 0)
RIGHT_V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
RIGHT_F = np.array([[0, 1, 2]])

#: the corner tetrahedron (origin and the three unit points), faces wound outward: the three
#: faces on the coordinate planes face -z, -y, -x; the slanted one faces (1, 1, 1) / sqrt(3)
TETRA_V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
TETRA_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])

#: a regular tetrahedron centred on the origin (alternate corners of a cube), wound outward
REGULAR_V = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])
REGULAR_F = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])


def random_rotation(rng):
    """A uniformly random proper rotation matrix."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q

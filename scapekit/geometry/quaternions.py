"""Rotation matrices as unit quaternions (glTF's x, y, z, w order)."""

from __future__ import annotations

import numpy as np

from .._checks import as_array

__all__ = ["matrix_to_quaternion"]


def matrix_to_quaternion(rotations, *, continuous=False):
    """Unit quaternions ``(x, y, z, w)`` of rotation matrices.

    A rotation has two quaternions, ``q`` and ``-q``. By default each is given with
    ``w >= 0`` (the rotation by at most 180°); with ``continuous=True`` the first is taken as
    SciPy gives it and each later one in the hemisphere of the one before (``q_k · q_{k-1} >= 0``),
    so that keys of an animation interpolate the short way.

    Parameters
    ----------
    rotations : (n, 3, 3) float array
        Rotation matrices. One a little off orthonormal is read as the nearest rotation
        (SciPy's ``Rotation.from_matrix``); check it first with
        :func:`scapekit._checks.as_rotations` where a wrong matrix should be refused.
    continuous : bool
        Keep consecutive quaternions in one hemisphere instead of ``w >= 0``.

    Returns
    -------
    (n, 4) float array
        Unit quaternions, scalar last (glTF, SciPy).

    Examples
    --------
    A quarter turn about z is ``(0, 0, sin 45°, cos 45°)``:

    >>> import numpy as np
    >>> Rz = np.array([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    >>> matrix_to_quaternion(Rz).round(6).tolist()
    [[0.0, 0.0, 0.707107, 0.707107]]
    """
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(as_array(rotations, "rotations", ("n", 3, 3))).as_quat()
    if continuous:
        for k in range(1, len(q)):
            if q[k] @ q[k - 1] < 0:
                q[k] = -q[k]
    else:
        q *= np.where(q[:, 3:] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)

"""The sparse symmetric positive-definite factorisation meshes share.

Harmonic skin weights, bone heat and deformation transfer all factor one Laplacian-like matrix
per scan and solve it for many right-hand sides; they share this one factorisation
(CHOLMOD through cholespy, measured fastest at 100K–200K vertices; SuperLU as the fallback),
and one rule for which triangles such a matrix can use
(:func:`scapekit.geometry.usable_faces`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._checks import as_choice
from ..errors import BadInputError

__all__ = ["spd_solver", "MASS_REGULARIZATION"]

#: multiple of the (scaled) mass matrix added to the Laplacian before it is factorised, so a
#: mesh in several pieces (or with vertices no triangle touches) is still positive definite.
MASS_REGULARIZATION = 1e-8


def spd_solver(A, which="auto"):
    """A solve function for a sparse symmetric positive-definite matrix, factorised once.

    Parameters
    ----------
    A : (n, n) sparse matrix
        Symmetric positive definite (CSC is used as given; other formats are converted).
    which : {"auto", "cholespy", "splu"}
        ``"auto"``: CHOLMOD through cholespy when it is installed and accepts the matrix,
        else SuperLU. ``"cholespy"`` raises where ``"auto"`` would fall back.

    Returns
    -------
    solve : callable
        ``solve(b)`` for ``b`` of shape ``(n,)`` or ``(n, k)``.
    used : str
        ``"cholespy"`` or ``"splu"``.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> solve, used = spd_solver(sp.diags([2.0, 4.0]).tocsc())
    >>> solve(np.array([1.0, 1.0])).round(12).tolist()
    [0.5, 0.25]
    """
    as_choice(which, ("auto", "cholespy", "splu"), "factorization")
    if not sp.issparse(A) or A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise BadInputError(f"A should be a square sparse matrix, got {type(A).__name__} of shape "
                            f"{getattr(A, 'shape', None)}")
    if A.format != "csc":
        A = A.tocsc()
    if which in ("auto", "cholespy"):
        try:
            from cholespy import CholeskySolverD, MatrixType

            coo = A.tocoo()
            solver = CholeskySolverD(A.shape[0], coo.row.astype(np.int32), coo.col.astype(np.int32),
                                     coo.data.astype(np.float64), MatrixType.COO)

            def solve(b):
                x = np.zeros_like(b)
                solver.solve(b, x)
                return x

            return solve, "cholespy"
        except Exception:  # missing wheel, or CHOLMOD refused the matrix
            if which == "cholespy":
                raise
    from scipy.sparse.linalg import splu

    lu = splu(A, permc_spec="COLAMD")
    return lu.solve, "splu"

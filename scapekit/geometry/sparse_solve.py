"""Sparse symmetric positive-definite systems on meshes: the shared factorisation and the
triangles a Laplacian can use.

Harmonic skin weights, bone heat and deformation transfer all factor one Laplacian-like matrix
per scan and solve it for many right-hand sides; they share this one factorisation
(CHOLMOD through cholespy, measured fastest at 100K–200K vertices; SuperLU as the fallback) and
this one rule for which triangles are usable.
"""

from __future__ import annotations

import numpy as np

__all__ = ["spd_solver", "usable_faces", "DEGENERATE_QUALITY", "MASS_REGULARIZATION"]

#: a triangle counts as degenerate when 2·area / (longest edge)² is below this (its smallest
#: angle is then below ~1e-10 rad, where cotangents stop meaning anything).
DEGENERATE_QUALITY = 1e-10

#: multiple of the (scaled) mass matrix added to the Laplacian; see the module docstring.
MASS_REGULARIZATION = 1e-8


def usable_faces(vertices, faces):
    """Mask of triangles with distinct corners and non-negligible area."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    double_area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    longest = np.max(np.stack([np.einsum("ij,ij->i", e, e) for e in (b - a, c - b, a - c)]), axis=0)
    distinct = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])
    return distinct & (double_area > DEGENERATE_QUALITY * longest) & (longest > 0)


def spd_solver(A, which="auto"):
    """``(solve, used)``: a solve function for the SPD matrix A (CSC), by cholespy or SuperLU."""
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

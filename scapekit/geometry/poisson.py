"""Reconstruct a mesh from per-triangle deformation gradients: the Poisson solve of eq. 1."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._checks import as_array, as_mesh
from .gradient_operator import _gradient_operator
from .triangle_areas import _triangle_areas
from .triangle_frames import _triangle_frames

__all__ = ["PoissonReconstruction"]


class PoissonReconstruction:
    """Least-squares vertices whose triangles follow given deformation gradients.

    Solves eq. 1 of Feng et al. (the shape step of SCAPE, Anguelov et al. 2005)::

        argmin_V'  Σ_k  area_k · || S_k ∇p_k − ∇p'_k ||²

    where ∇p_k are the rest triangle's edges and ∇p'_k the unknown ones. Written with the
    rest mesh's gradient operator G and area mass M, the minimiser solves the Poisson system
    ``(Gᵀ M G) V' = Gᵀ M g(S)`` with g(S)_k = S_k Π_k (Π_k projects onto triangle k's plane).
    The system matrix is the cotangent Laplacian: it depends on the rest mesh only, so it is
    factorised once here and every later solve is two triangular sweeps. The solution is
    fixed up to a translation; we pin it so the area-weighted centroid is ``centroid``.

    The map from S to V' is linear, which the morphable model uses: since S(β) is affine in
    β, so is V'(β), and it can be precomputed as a mean plus a basis.

    Parameters
    ----------
    rest_vertices : (n_verts, 3) float array
        The template (the rest mesh the gradients are measured from).
    faces : (n_faces, 3) int array
    """

    def __init__(self, rest_vertices, faces):
        self.rest_vertices, self.faces = as_mesh(rest_vertices, faces, names=("rest_vertices", "faces"))
        self.n_verts = len(self.rest_vertices)
        self.area = _triangle_areas(self.rest_vertices, self.faces)
        G = _gradient_operator(self.rest_vertices, self.faces)
        self._GtM = (G.T @ sp.diags(np.repeat(self.area, 3))).tocsr()
        L = (self._GtM @ G).tocsc()
        # Pin vertex 0 (removes the constant null space), then re-centre afterwards.
        self._solve = spla.factorized(L[1:, 1:].tocsc())
        frames = _triangle_frames(self.rest_vertices, self.faces)
        # Π_k = E_k E_k⁺ with E_k the two rest edges: the projector onto triangle k's plane.
        E = frames[:, :, :2]
        self._projector = E @ np.linalg.pinv(E)
        mass = np.bincount(self.faces.ravel(), weights=np.repeat(self.area / 3.0, 3),
                           minlength=self.n_verts)
        self._mass = mass / mass.sum()

    def centroid(self, vertices):
        """Area-weighted centroid (rest-mesh vertex areas) of a mesh in this topology."""
        return self._mass @ as_array(vertices, "vertices", (self.n_verts, 3))

    def solve(self, gradients, centroid=None):
        """Vertices from deformation gradients.

        Parameters
        ----------
        gradients : (n_faces, 3, 3) float array
            S_k for every triangle (identity everywhere gives back the rest mesh).
        centroid : (3,) float array, optional
            Where the result's area-weighted centroid goes; default the origin.

        Returns
        -------
        (n_verts, 3) float array
        """
        gradients = as_array(gradients, "gradients", (len(self.faces), 3, 3))
        if centroid is not None:
            centroid = as_array(centroid, "centroid", (3,))
        target = gradients @ self._projector          # (n_faces, 3 coords, 3 dirs)
        # g stacks, for coordinate c, the rows target[k, c, :] (face-major, xyz component).
        g = np.ascontiguousarray(target.transpose(0, 2, 1)).reshape(-1, 3)
        rhs = self._GtM @ g
        out = np.zeros((self.n_verts, 3))
        for c in range(3):
            out[1:, c] = self._solve(rhs[1:, c])
        out -= self._mass @ out
        if centroid is not None:
            out += centroid
        return out

"""The morphable model as a stage value: what model building produces and fitting consumes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._stage import Stage
from ..errors import BadInputError

#: 4: every field stored by :class:`scapekit._stage.Stage` (``bone_names`` kept a tuple)
SCHEMA_VERSION = 4

__all__ = ["ShapeModel"]


@dataclass(frozen=True)
class ShapeModel(Stage, stage="model", schema=SCHEMA_VERSION, compress=False, memory_map=True):
    """A simplified SCAPE model: shape from PCA of deformation gradients, pose from LBS.

    M(θ, β) = T(θ, V'(β)) (eq. 3): V'(β) is the Poisson reconstruction (eq. 1) of the
    deformation gradients S(β), precomputed as ``mean_vertices + β · basis``; T is linear
    blend skinning (eq. 2) with the template's weights, through a skeleton whose joints are
    mean-value coordinates of the surface (eq. 4), ``joints(β) = joint_regressor @ V'(β)``.

    Attributes
    ----------
    faces : (n_faces, 3) int array
    template_vertices : (n_verts, 3) float array
    mean_vertices : (n_verts, 3) float array
        V'(0), the Poisson reconstruction of the mean deformation gradients.
    basis : (n_components, n_verts, 3) float array
        V'(β) − V'(0) for a unit step of each β_c (one standard deviation).
    gradient_mean : (9 n_faces,) float32 array
    gradient_components : (n_components, 9 n_faces) float32 array
        The PCA in feature space (area-weighted S − I), kept to project new bodies onto the
        model and for deformation transfer.
    scales : (n_components,) float array
        Standard deviation of each kept component.
    variances : (n_ranks,) float array
        Every PCA variance (not just the kept ones), for the explained-variance curve.
    joint_regressor : (n_joints, n_verts) float array
        Mean-value coordinates of each bone head with respect to the template surface.
    joint_offset : (n_joints, 3) float array
    joint_correction : (n_components, n_joints, 3) float array
        The database-learned, linear-in-β correction of the MVC joints
        (see :func:`scapekit.model.build.joint_correction`); zeros if the database had no
        joints.
    tail_regressor, tail_offset, tail_correction :
        The same for bone tails (bone directions for export).
    weights : (n_verts, n_joints) float array
        Skin weights of the template rig, rows summing to one.
    training_betas : (n_bodies, n_components) float32 array
        β of each database body (its PCA coefficients), for the attribute regression of §5.1
        (:func:`scapekit.reshape.build_regression`).
    rest_frames : (n_joints, 3, 3) float array
        Template bone frames (columns: local X, Y along the bone, Z); pose rotations are
        expressed in them.
    parents : (n_joints,) int array
    bone_names : tuple of str
    skeleton : str
    info : dict
        How it was built (database size, seed, explained-variance threshold, timings).

    ``save(path)`` / ``ShapeModel.load(path)`` store every field (:class:`scapekit._stage.Stage`),
    uncompressed; loading memory-maps the arrays, so a fit reads the arrays it uses and not the
    131 MB of feature-space PCA (a load takes a fraction of a second).
    """

    faces: np.ndarray
    template_vertices: np.ndarray
    mean_vertices: np.ndarray
    basis: np.ndarray
    gradient_mean: np.ndarray = field(repr=False)
    gradient_components: np.ndarray = field(repr=False)
    scales: np.ndarray = field(repr=False)
    variances: np.ndarray = field(repr=False)
    joint_regressor: np.ndarray = field(repr=False)
    tail_regressor: np.ndarray = field(repr=False)
    joint_offset: np.ndarray = field(repr=False)
    joint_correction: np.ndarray = field(repr=False)
    tail_offset: np.ndarray = field(repr=False)
    tail_correction: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    rest_frames: np.ndarray = field(repr=False)
    parents: np.ndarray = field(repr=False)
    training_betas: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0), np.float32))
    bone_names: tuple[str, ...] = ()
    skeleton: str = "game_engine"
    info: dict = field(default_factory=dict)

    @property
    def n_components(self) -> int:
        return len(self.basis)

    @property
    def n_joints(self) -> int:
        return len(self.bone_names)

    @property
    def cumulative_explained_variance(self) -> np.ndarray:
        """Cumulative fraction of deformation-gradient variance explained by k components."""
        return np.cumsum(self.variances) / np.sum(self.variances)

    def _betas(self, betas):
        betas = np.zeros(self.n_components) if betas is None else np.asarray(betas, dtype=float)
        if betas.shape[-1:] != (self.n_components,):
            raise BadInputError(f"betas should have {self.n_components} entries, got shape {betas.shape}")
        return betas

    def body(self, betas=None):
        """V'(β): the body in rest pose, (n_verts, 3) metres (or a stack for stacked β)."""
        betas = self._betas(betas)
        return self.mean_vertices + np.tensordot(betas, self.basis, axes=(-1, 0))

    def joints(self, betas=None, *, corrected=True):
        """Bone heads of V'(β): mean-value coordinates (eq. 4), plus the learned correction.

        ``corrected=False`` gives the paper's eq. 4 alone.
        """
        betas = self._betas(betas)
        joints = np.einsum("jv,...vd->...jd", self.joint_regressor, self.body(betas))
        if corrected:
            joints = joints + self.joint_offset + np.tensordot(betas, self.joint_correction, axes=(-1, 0))
        return joints

    def tails(self, betas=None, *, corrected=True):
        """Bone tails of V'(β), as :meth:`joints`."""
        betas = self._betas(betas)
        tails = np.einsum("jv,...vd->...jd", self.tail_regressor, self.body(betas))
        if corrected:
            tails = tails + self.tail_offset + np.tensordot(betas, self.tail_correction, axes=(-1, 0))
        return tails

    def project(self, bodies):
        """β of the bodies' deformation gradients projected onto the model (least squares).

        Parameters
        ----------
        bodies : (n_bodies, n_verts, 3) float array, in the template's topology

        Returns
        -------
        (n_bodies, n_components) float array
        """
        from .shape_space import shape_features

        x = shape_features(self.template_vertices, self.faces, np.asarray(bodies))
        return ((x - self.gradient_mean) @ self.gradient_components.T) / self.scales

    def to_jax(self):
        """The differentiable JAX model (:class:`scapekit.model.MorphableModel`).

        Built once per model and dtype (the conversion copies ~200 MB and contracts the joint
        regressor with the basis, about a second) and then reused.
        """
        import jax.numpy as jnp

        from .jax_model import MorphableModel

        cache = self.__dict__.setdefault("_jax_cache", {})
        key = str(jnp.zeros(()).dtype)
        if key not in cache:
            cache[key] = MorphableModel.from_shape_model(self)
        return cache[key]

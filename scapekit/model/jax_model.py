"""M(θ, β) in JAX: the differentiable morphable model fitting evaluates thousands of times.

Everything here is a pure function of arrays held by an immutable :class:`MorphableModel`
(an ``equinox.Module``), so it jits, differentiates and vmaps. Pose θ is one axis-angle
rotation per bone, expressed in that bone's rest frame (the Blender convention the MakeHuman
poses use); the rest pose is θ = 0.
"""

from __future__ import annotations

from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._checks import as_array, as_parents

__all__ = ["MorphableModel", "axis_angle_to_matrix", "forward_kinematics", "pose_skeleton"]


def axis_angle_to_matrix(axis_angle: Float[Array, "... 3"]) -> Float[Array, "... 3 3"]:
    """Rodrigues' formula, safe (and exact) at zero rotation, differentiable everywhere."""
    sq = jnp.sum(axis_angle**2, axis=-1, keepdims=True)[..., None]
    small = sq < 1e-12
    safe = jnp.where(small, 1.0, sq)
    angle = jnp.sqrt(safe)
    # sin(a)/a and (1 - cos a)/a² with their Taylor series near zero.
    a = jnp.where(small, 1.0 - sq / 6.0, jnp.sin(angle) / angle)
    b = jnp.where(small, 0.5 - sq / 24.0, (1.0 - jnp.cos(angle)) / safe)
    x, y, z = axis_angle[..., 0], axis_angle[..., 1], axis_angle[..., 2]
    zero = jnp.zeros_like(x)
    K = jnp.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(axis_angle.shape[:-1] + (3, 3))
    eye = jnp.broadcast_to(jnp.eye(3, dtype=axis_angle.dtype), K.shape)
    return eye + a * K + b * (K @ K)


def forward_kinematics(local_rotations, rest_frames, heads, parents):
    """Rest-relative global bone transforms from local rotations.

    Bone l rotates by ``A_l = C_l Q_l C_lᵀ`` about its head (Q_l in the bone's rest frame
    C_l), after its parent's transform: ``R_l = R_p A_l`` and the head goes where the parent
    takes it, ``h'_l = R_p h_l + t_p``, so ``t_l = h'_l − R_l h_l``. The rest pose gives
    identities.

    Parameters
    ----------
    local_rotations : (n_joints, 3, 3) array
    rest_frames : (n_joints, 3, 3) array
    heads : (n_joints, 3) array
        Rest-pose joint positions.
    parents : sequence of int, length n_joints
        Parent of each joint (-1 for roots); parents come before children.

    Returns
    -------
    rotations : (n_joints, 3, 3) array
    translations : (n_joints, 3) array
    posed_heads : (n_joints, 3) array
    """
    delta = rest_frames @ local_rotations @ jnp.swapaxes(rest_frames, -1, -2)
    parents = np.asarray(parents)
    # Walk the tree one depth level at a time: every bone of a level at once. Each level is a
    # full-size gather + select (no scatter), which keeps the jitted graph — and its compile
    # time — small: ~10 levels instead of 53 sequential steps.
    safe_parent = np.where(parents < 0, 0, parents)
    depth = _depths(parents)
    offsets = heads - heads[safe_parent]
    rotations, posed = delta, heads
    for d in range(1, int(depth.max()) + 1):
        at_level = jnp.asarray(depth == d)
        R_p = rotations[safe_parent]
        rotations = jnp.where(at_level[:, None, None], R_p @ delta, rotations)
        moved = jnp.einsum("jab,jb->ja", R_p, offsets) + posed[safe_parent]
        posed = jnp.where(at_level[:, None], moved, posed)
    translations = posed - jnp.einsum("jab,jb->ja", rotations, heads)
    return rotations, translations, posed


@partial(jax.jit, static_argnums=3)
def _pose_skeleton(pose, rest_frames, heads, parents):
    return forward_kinematics(axis_angle_to_matrix(pose), rest_frames, heads, parents)


def pose_skeleton(pose, rest_frames, heads, parents):
    """:func:`forward_kinematics` of axis-angle θ, NumPy in and out, as one jitted program.

    For the stages that pose a skeleton once (rig, export): run op by op, the same
    computation dispatches ~40 small programs, ~0.5 s in a fresh process.

    Returns
    -------
    rotations, translations, posed_heads : float64 arrays, as :func:`forward_kinematics`
    """
    # checked here, but passed on as given: their dtypes pick the jitted program, as before
    sizes = {}
    as_array(heads, "heads", ("n_joints", 3), sizes)
    as_array(rest_frames, "rest_frames", ("n_joints", 3, 3), sizes)
    as_array(pose, "pose", ("n_joints", 3), sizes)
    parents = as_parents(parents, sizes["n_joints"], topological=True)
    out = _pose_skeleton(jnp.asarray(pose), jnp.asarray(rest_frames), jnp.asarray(heads),
                         tuple(int(p) for p in parents))
    return tuple(np.asarray(x, dtype=np.float64) for x in out)


def _depths(parents):
    depth = np.zeros(len(parents), dtype=int)
    for j, p in enumerate(parents):
        depth[j] = 0 if p < 0 else depth[p] + 1
    return depth


class MorphableModel(eqx.Module):
    """M(θ, β) = T(θ, V'(β)) (eq. 3), with the skeleton morphing with β (eq. 4).

    Build it from a :class:`~scapekit.model.ShapeModel` with ``shape_model.to_jax()``.
    It is a pytree of arrays, so jit it with equinox (``jax.jit`` cannot hash its arrays)::

        evaluate = eqx.filter_jit(model.to_jax())
        vertices, joints = evaluate(pose, betas)
    """

    mean_vertices: Float[Array, "n_verts 3"]
    basis: Float[Array, "n_components n_verts 3"]
    mean_joints: Float[Array, "n_joints 3"]
    joint_basis: Float[Array, "n_components n_joints 3"]
    weights: Float[Array, "n_verts n_joints"]
    rest_frames: Float[Array, "n_joints 3 3"]
    parents: tuple[int, ...] = eqx.field(static=True)

    @classmethod
    def from_shape_model(cls, model, dtype=None) -> "MorphableModel":
        dtype = dtype or jnp.zeros(()).dtype  # float32 unless jax_enable_x64
        R = model.joint_regressor
        # Joints are affine in β too (MVC of an affine body plus a linear correction).
        mean_joints = R @ model.mean_vertices + model.joint_offset
        # (a BLAS tensordot: the same contraction as einsum "jv,cvd->cjd", ~10x faster)
        joint_basis = np.tensordot(R, model.basis, axes=(1, 1)).transpose(1, 0, 2) + model.joint_correction
        return cls(
            mean_vertices=jnp.asarray(model.mean_vertices, dtype),
            basis=jnp.asarray(model.basis, dtype),
            mean_joints=jnp.asarray(mean_joints, dtype),
            joint_basis=jnp.asarray(joint_basis, dtype),
            weights=jnp.asarray(model.weights, dtype),
            rest_frames=jnp.asarray(model.rest_frames, dtype),
            parents=tuple(int(p) for p in model.parents),
        )

    @property
    def n_components(self) -> int:
        return self.basis.shape[0]

    @property
    def n_joints(self) -> int:
        return len(self.parents)

    def shape(self, betas: Float[Array, " n_components"]):
        """Rest-pose body V'(β) (eq. 1, precomputed linear) and its joints (eq. 4)."""
        vertices = self.mean_vertices + jnp.tensordot(betas, self.basis, axes=1)
        joints = self.mean_joints + jnp.tensordot(betas, self.joint_basis, axes=1)
        return vertices, joints

    def __call__(self, pose: Float[Array, "n_joints 3"], betas: Float[Array, " n_components"]):
        """Posed body M(θ, β) and posed joints.

        Parameters
        ----------
        pose : (n_joints, 3) array
            Axis-angle rotation of each bone in its rest frame (θ; zeros = rest pose).
        betas : (n_components,) array
            Shape coefficients in standard deviations (β).

        Returns
        -------
        vertices : (n_verts, 3) array, metres
        joints : (n_joints, 3) array, posed bone heads
        """
        vertices, joints = self.shape(betas)
        rotations, translations, posed_joints = forward_kinematics(
            axis_angle_to_matrix(pose), self.rest_frames, joints, self.parents
        )
        # LBS (eq. 2): blend the 3x4 bone transforms per vertex, then apply once.
        transforms = jnp.concatenate([rotations, translations[:, :, None]], axis=2)
        blended = jnp.tensordot(self.weights, transforms, axes=1)  # (n_verts, 3, 4)
        posed = jnp.einsum("vij,vj->vi", blended[:, :, :3], vertices) + blended[:, :, 3]
        return posed, posed_joints

"""Eq. 5 in JAX: the pose step (optimistix Levenberg–Marquardt) and the shape step.

Unknowns, one pytree (a dict of arrays):

- ``rotation`` (3,), ``translation`` (3,), ``log_scale`` (): the global similarity
  p ↦ s·R·p + t placing the model on the scan;
- ``pose`` (n_pose_bones, 3): axis-angle rotation of each posable bone in its rest frame
  (fingers and the floor-level Root stay at rest; the global rotation plays the Root's role);
- ``betas`` (n_components,): shape, in standard deviations.

The residual of a pair (a, z) with normal n and weight w is, divided by the data scale σ,
``w·[n·(p_a − z), μ·(p_a − z)]``: point-to-plane, which lets the surfaces slide and converges
in few rounds, plus a small point-to-point part μ that keeps flat regions well posed. That is
eq. 5 over the pair set C of :mod:`~scapekit.fit.correspondences`. Priors are residuals too:
θ/σ_θ, β (already in standard deviations: the PCA variances are the prior), log(s)/σ_s.

As the paper does, θ and β are solved separately, in alternation:

- :func:`solve_pose` (θ and the global transform, β fixed) is nonlinear; optimistix's
  Levenberg–Marquardt solves it (its damped steps by Cholesky of the normal equations). β fixed means the rest-pose body is fixed, so the residual
  only skins the paired vertices (each with its ≤ 6 bone weights): cheap to differentiate.
- :func:`solve_shape` (β and the translation, θ fixed) is *linear*: bone rotations do not
  depend on β, the rest body and the joints are affine in β, so every posed vertex is affine
  in β. We form that affine map exactly and solve the regularised least squares in one
  step, a Cholesky solve of its normal equations (a Gauss–Newton iteration would land on the
  same point).
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx

from .._jax import saved_program
from ..model.jax_model import MorphableModel, axis_angle_to_matrix, forward_kinematics

__all__ = ["FitWeights", "POSE_BONES", "pose_bones", "initial_params", "posed_model", "solve_pose", "solve_shape",
           "sparse_weights"]

#: Bones the fit poses (game_engine names). Fingers stay at rest: a scan rarely resolves them.
#: The pelvis is left out because it carries everything but the skinless Root, so its rotation
#: and the global rotation would be the same unknown twice. Hands and toes are left out too:
#: few pairs constrain them and, measured on model-made scans, they twisted into local minima
#: (up to 1.2 rad off) that pulled the forearms with them.
POSE_BONES = (
    "spine_01", "spine_02", "spine_03", "neck_01", "head",
    "clavicle_l", "upperarm_l", "lowerarm_l",
    "clavicle_r", "upperarm_r", "lowerarm_r",
    "thigh_l", "calf_l", "foot_l",
    "thigh_r", "calf_r", "foot_r",
)
#: The same bones in the other skeletons a model can be built with (position for position;
#: Mixamo's three spine bones sit a vertebra higher than game_engine's, which is no matter for
#: which bones are free to turn).
POSE_BONE_ALIASES = {
    "mixamo": tuple(f"mixamorig:{b}" for b in (
        "Spine", "Spine1", "Spine2", "Neck", "Head",
        "LeftShoulder", "LeftArm", "LeftForeArm", "RightShoulder", "RightArm", "RightForeArm",
        "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot")),
}


def pose_bones(bone_names) -> list[tuple[str, str]]:
    """``(bone, game_engine name)`` of each :data:`POSE_BONES` bone the skeleton has: the
    game_engine names themselves, or their :data:`POSE_BONE_ALIASES` (e.g. Mixamo's)."""
    names = set(bone_names)
    pairs = [(b, b) for b in POSE_BONES if b in names]
    for aliases in POSE_BONE_ALIASES.values():
        if not pairs:
            pairs = [(a, b) for a, b in zip(aliases, POSE_BONES) if a in names]
    return pairs


@dataclass(frozen=True)
class FitWeights:
    """Scales of the terms of eq. 5 (every residual is divided by its scale).

    data : metres — expected distance of a good pair.
    point : μ, weight of the point-to-point part of a pair residual.
    pose : radians — θ prior scale (larger = freer joints).
    extremity : radians — θ prior scale of feet, neck and head, which few pairs constrain
        and which otherwise twist into local minima.
    hinge : radians — prior scale of the two non-flexing axes of knees and elbows (their
        bones' local Y and Z; they bend about local X). A straight limb's surface barely
        shows where its joint is, and free twists there trade joint placement for surface
        detail (measured: knees 8 cm off on a T-pose scan fitting the surface to 2 mm).
    scale : log-units — global scale prior.
    betas : standard deviations — β prior scale (1 = the PCA variances).
    segment : ratio units — scale of the segment-length prior (upper arm / forearm, thigh /
        shank, left / right), a hinge that only acts outside the database's range
        (:mod:`scapekit.fit.skeleton`).
    """

    data: float = 0.004
    point: float = 0.3
    pose: float = 0.6
    extremity: float = 0.3
    hinge: float = 0.08
    scale: float = 0.05
    betas: float = 1.0
    segment: float = 0.004


def sparse_weights(weights, k=None):
    """(index, value) of each vertex's non-zero skin weights, padded to the row maximum.

    Exact (no truncation): LBS with these equals LBS with the dense matrix.
    """
    weights = np.asarray(weights)
    k = k or int((weights > 0).sum(axis=1).max())
    index = np.argsort(-weights, axis=1)[:, :k]
    value = np.take_along_axis(weights, index, axis=1)
    return index.astype(np.int32), value


def initial_params(model: MorphableModel, n_pose: int, *, yaw=0.0, translation=(0.0, 0.0, 0.0),
                   scale=1.0, pose=None, dtype=jnp.float32):
    """A starting point: rest pose, mean shape, a rotation about the vertical by ``yaw``.

    ``pose_mean`` (the centre of θ's prior, not solved for) is the rest pose, zeros;
    ``scale_sigma`` (log(s)'s prior scale, not solved for) is ``FitWeights().scale``.
    """
    return {
        "rotation": jnp.asarray([0.0, yaw, 0.0], dtype),
        "translation": jnp.asarray(translation, dtype),
        "log_scale": jnp.asarray(np.log(scale), dtype),
        "pose": jnp.zeros((n_pose, 3), dtype) if pose is None else jnp.asarray(pose, dtype),
        "betas": jnp.zeros(model.n_components, dtype),
        "pose_mean": jnp.zeros((n_pose, 3), dtype),
        "scale_sigma": jnp.asarray(FitWeights().scale, dtype),
    }


def _bones(model, pose_index, pose, joints):
    local = axis_angle_to_matrix(jnp.zeros((model.n_joints, 3), pose.dtype).at[pose_index].set(pose))
    return forward_kinematics(local, model.rest_frames, joints, model.parents), local


def _place(params, x):
    G = axis_angle_to_matrix(params["rotation"])
    return jnp.exp(params["log_scale"]) * x @ G.T + params["translation"][None]


@saved_program
@eqx.filter_jit
def posed_model(model: MorphableModel, pose_index, params):
    """All posed, globally placed model vertices and joints: M(θ, β) on the scan."""
    betas = params["betas"]
    rest = model.mean_vertices + jnp.tensordot(betas, model.basis, axes=1)
    joints = model.mean_joints + jnp.tensordot(betas, model.joint_basis, axes=1)
    (R, t, posed_joints), _ = _bones(model, pose_index, params["pose"], joints)
    transforms = jnp.concatenate([R, t[:, :, None]], axis=2)
    blended = jnp.tensordot(model.weights, transforms, axes=1)
    posed = jnp.einsum("vij,vj->vi", blended[:, :, :3], rest) + blended[:, :, 3]
    return _place(params, posed), _place(params, posed_joints)


def _pair_residuals(p, pairs, w):
    _, target, normal, weight = pairs
    d = p - target
    scale = weight / w.data
    return jnp.concatenate([scale * jnp.sum(normal * d, axis=1), ((scale * w.point)[:, None] * d).ravel()])


def _pose_residuals(y, args):
    model, pose_index, fixed, rest, joints, weights_rows, pairs, w, pose_sigma = args
    params = {**fixed, **y}
    (R, t, _), _ = _bones(model, pose_index, params["pose"], joints)
    # LBS of the paired vertices only: one (n_pairs, n_joints) @ (n_joints, 12) product, which
    # stays a BLAS matmul under forward-mode differentiation (gathers of R per vertex do not).
    transforms = jnp.concatenate([R.reshape(-1, 9), t], axis=1)
    blended = weights_rows @ transforms
    p = jnp.einsum("nab,nb->na", blended[:, :9].reshape(-1, 3, 3), rest) + blended[:, 9:]
    p = _place(params, p)
    # θ's prior is centred on ``pose_mean`` (zeros, the rest pose, but for a start's first
    # stiff rounds, which keep near the start)
    mean = params.get("pose_mean", 0.0)
    scale_sigma = params.get("scale_sigma", w.scale)  # log(s)'s prior scale, when a round sets it
    priors = [((params["pose"] - mean) / pose_sigma).ravel(), jnp.atleast_1d(params["log_scale"] / scale_sigma)]
    return jnp.concatenate([_pair_residuals(p, pairs, w)] + priors)


@saved_program
@eqx.filter_jit
def solve_pose(model: MorphableModel, pose_index, params, pairs, w_sparse, weights: FitWeights,
               max_steps: int = 5, pose_sigma=None):
    """Pose step of eq. 5: global transform and θ with β fixed (Levenberg–Marquardt).

    ``pose_sigma`` (n_pose_bones, 3) gives each bone's prior scale per local axis, radians
    (default ``weights.pose`` everywhere); it is an array, so a schedule over rounds does not
    recompile.
    Returns the updated parameters and the number of LM steps taken.
    """
    if pose_sigma is None:
        pose_sigma = jnp.full((len(pose_index), 3), weights.pose, params["pose"].dtype)
    index = pairs[0]
    betas = params["betas"]
    rest = model.mean_vertices[index] + jnp.tensordot(betas, model.basis[:, index], axes=1)
    joints = model.mean_joints + jnp.tensordot(betas, model.joint_basis, axes=1)
    keys = ("rotation", "translation", "log_scale", "pose")
    y0 = {k: params[k] for k in keys}
    fixed = {k: v for k, v in params.items() if k not in keys}
    args = (model, pose_index, fixed, rest, joints, model.weights[index], pairs, weights,
            pose_sigma.astype(params["pose"].dtype))
    # The damped step solved through its normal equations (Cholesky of the 58 x 58 JᵀJ + λI)
    # rather than optimistix's default QR of the (4·n_pairs + 58) x 58 stacked system: measured
    # 145 -> 98 ms per 4-step solve on 3072 pairs, the poses agreeing to 3e-4 rad. The priors
    # and the damping keep the normal matrix well conditioned in float32.
    solver = optx.LevenbergMarquardt(rtol=1e-5, atol=1e-7, linear_solver=lx.Normal(lx.Cholesky()))
    sol = optx.least_squares(_pose_residuals, solver, y0, args=args, max_steps=max_steps, throw=False)
    return {**params, **sol.value}, sol.stats["num_steps"]


def segment_ratios(model: MorphableModel, betas, index):
    """Ratios ``|h_a − h_b| / |h_c − h_d|`` of the rest joints h(β), one per row of ``index``."""
    joints = model.mean_joints + jnp.tensordot(betas, model.joint_basis, axes=1)
    length = lambda a, b: jnp.linalg.norm(joints[a] - joints[b], axis=-1)  # noqa: E731
    return length(index[:, 0], index[:, 1]) / length(index[:, 2], index[:, 3])


def _segment_rows(model, betas, segments, sigma):
    """Rows (A, r) of the segment-length hinge, linear in the new β about the current one."""
    index, low, high = segments
    ratio = segment_ratios(model, betas, index)
    grad = jax.jacfwd(segment_ratios, argnums=1)(model, betas, index)        # (n_ratios, K)
    target = jnp.clip(ratio, low, high)
    active = (ratio != target).astype(betas.dtype) / sigma
    # residual = active · (ratio + grad · (β_new − β) − target)
    return active[:, None] * grad, active * (ratio - grad @ betas - target)


@saved_program
@eqx.filter_jit
def solve_shape(model: MorphableModel, pose_index, params, pairs, w_sparse, weights: FitWeights,
                prior_gain=1.0, damping=0.0, segments=None):
    """Shape step of eq. 5: β and the translation with θ fixed — a linear least squares.

    For fixed θ the bone rotations R_l are fixed, V'(β) = V̄ + Bβ and the joints
    h(β) = h̄ + Hβ are affine, and so are the posed heads h'(β) and the bone translations
    t_l(β) = h'_l(β) − R_l h_l(β). A posed vertex is then p(β) = s·G·q(β) + T with
    q(β) = Σ_l w_l (R_l v(β) + t_l(β)) affine in β: we build its matrix exactly and solve the
    normal equations of the weighted residuals plus the prior (Cholesky).

    ``prior_gain`` multiplies the β prior and ``damping`` adds ``damping · ||β − β_prev||²``
    (a trust region); both are arrays, so a schedule over rounds does not recompile. Early
    rounds, whose pairs are still partly wrong, use a strong prior so β cannot run away.

    ``segments`` = ``(index, low, high)`` adds the segment-length prior: ratio k is
    ``|h_a − h_b| / |h_c − h_d|`` of the rest joints h(β) (``index[k] = (a, b, c, d)``, an
    (n_ratios, 4) int array), and where it lies outside ``[low_k, high_k]`` (the database's
    range) a residual ``(r_k(β) − bound) / weights.segment``, linearised at the current β,
    pulls it back. Inside the range it costs nothing, so bodies the database explains are
    fitted as before.
    """
    index = pairs[0]
    betas = params["betas"]
    # The paired vertices' sparse skin weights (their few largest, as ``sparse_weights``
    # keeps them) scattered into dense (N, J) rows: (N, J) @ (J, ...) products are BLAS
    # matmuls, measured ~20x faster here than gathering each vertex's bones.
    w_index, w_value = w_sparse[0][index], w_sparse[1][index]
    rows = jnp.broadcast_to(jnp.arange(len(index))[:, None], w_index.shape)
    W = jnp.zeros((len(index), model.n_joints), w_value.dtype).at[rows, w_index].add(w_value)
    joints = model.mean_joints + jnp.tensordot(betas, model.joint_basis, axes=1)
    (R, _, _), local = _bones(model, pose_index, params["pose"], joints)
    G = axis_angle_to_matrix(params["rotation"])
    s = jnp.exp(params["log_scale"])

    # Per paired vertex, the blend of its bones' rotations: q(β) = M v(β) + Σ_l w_l t_l(β).
    M = (W @ R.reshape(-1, 9)).reshape(-1, 3, 3)                             # (N, 3, 3)
    v0 = model.mean_vertices[index]

    def bone_t(h):  # bone translations for joints h, rotations fixed: affine in h
        return forward_kinematics(local, model.rest_frames, h, model.parents)[1]

    t0 = bone_t(model.mean_joints)
    dt = jax.vmap(bone_t)(model.mean_joints[None] + model.joint_basis) - t0[None]   # (K, J, 3)
    q0 = jnp.einsum("nab,nb->na", M, v0) + W @ t0
    B = model.basis[:, index]                                                # (K, N, 3)
    # M_n B_cn written as three broadcast products (an einsum with n as a batch axis is slow)
    Q = (M[None, :, :, 0] * B[:, :, 0, None] + M[None, :, :, 1] * B[:, :, 1, None]
         + M[None, :, :, 2] * B[:, :, 2, None]
         + jnp.einsum("nj,cja->cna", W, dt))                                 # (K, N, 3)
    P0 = s * q0 @ G.T                                  # placed, before translation
    PB = s * (Q.reshape(-1, 3) @ G.T).reshape(Q.shape)  # (K, N, 3)

    _, target, normal, weight = pairs
    scale = weight / weights.data
    # unknowns x = [β (K), T (3)]: residual = A x + r0
    n_comp = len(betas)
    eye3 = jnp.eye(3, dtype=betas.dtype)
    plane_A = jnp.concatenate([jnp.einsum("cna,na->nc", PB, normal), normal], axis=1) * scale[:, None]
    plane_r = scale * jnp.sum(normal * (P0 - target), axis=1)
    ws = scale * weights.point
    point_A = jnp.concatenate([jnp.transpose(PB, (1, 2, 0)),
                               jnp.broadcast_to(eye3, (len(index), 3, 3))], axis=2) * ws[:, None, None]
    point_r = ws[:, None] * (P0 - target)
    A = jnp.concatenate([plane_A, point_A.reshape(-1, n_comp + 3)], axis=0)
    r0 = jnp.concatenate([plane_r, point_r.ravel()])
    if segments is not None:
        seg_A, seg_r = _segment_rows(model, betas, segments, weights.segment)
        A = jnp.concatenate([A, jnp.concatenate([seg_A, jnp.zeros((len(seg_r), 3), A.dtype)], axis=1)], axis=0)
        r0 = jnp.concatenate([r0, seg_r])
    gain = jnp.asarray(prior_gain, betas.dtype)
    damp = jnp.asarray(damping, betas.dtype)
    prior = jnp.zeros(n_comp + 3, betas.dtype).at[:n_comp].set(gain / weights.betas**2 + damp)
    AtA = A.T @ A + jnp.diag(prior) + 1e-9 * jnp.eye(n_comp + 3, dtype=betas.dtype)
    rhs = -(A.T @ r0) + jnp.zeros(n_comp + 3, betas.dtype).at[:n_comp].set(damp * betas)
    x = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(AtA), rhs)
    return {**params, "betas": x[:n_comp], "translation": x[n_comp:]}

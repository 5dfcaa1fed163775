"""Build the morphable model from a template and a body database (§4.1–4.2)."""

from __future__ import annotations

import hashlib
import time

import numpy as np

from .._cache import cache_dir as cache_dir  # noqa: F401 — where it used to live
from .._cache import load_or_build
from .._progress import as_progress, steps
from ..assets import Template, bone_frame, load_template
from ..database import BodyDatabase, synthesize_bodies
from ..errors import BadInputError
from ..geometry import PoissonReconstruction, mean_value_coordinates
from .shape_model import SCHEMA_VERSION, ShapeModel
from .shape_space import choose_components, pca, poisson_basis, shape_features

__all__ = ["build_model", "load_or_build_model", "DEFAULT_EXPLAINED"]

DEFAULT_EXPLAINED = 0.998


def build_model(database: BodyDatabase, *, template: Template | None = None,
                skeleton: str = "game_engine", explained: float = DEFAULT_EXPLAINED,
                max_components: int | None = None, progress=None) -> ShapeModel:
    """A :class:`ShapeModel` from bodies in the template's topology.

    Steps, in the paper's order:

    1. deformation gradients S_k of every body relative to the template, area-weighted;
    2. PCA over them; the number of components is the fewest that explain ``explained`` of
       the variance (reported in ``model.info``);
    3. the body V'(β) by the Poisson solve of eq. 1, once for the mean and once per component
       (the solve is linear, so V'(β) is affine in β);
    4. the template rig's skin weights for eq. 2, and its joints as mean-value coordinates of
       the template surface (eq. 4), so the skeleton follows V'(β).

    Parameters
    ----------
    database : BodyDatabase
        At least two bodies in the template's topology.
    explained : float in (0, 1]
        Fraction of deformation-gradient variance to keep.
    max_components : int, optional
        Cap on the component count.
    progress : None, True, callable or scapekit._progress.Progress, optional
        Reports the five steps as they finish (a bar in a notebook or terminal).
    """
    template = template or load_template()
    rig = template.skeleton(skeleton)
    if rig.weights is None:
        raise BadInputError(f"skeleton {skeleton!r} has no skin weights; use game_engine or mixamo")
    if database.n_bodies < 2:
        raise BadInputError(f"a model needs at least 2 bodies, the database has {database.n_bodies}")
    if database.vertices.shape[1:] != template.vertices.shape:
        raise BadInputError(
            f"database bodies have {database.vertices.shape[1]} vertices, the template "
            f"{template.n_verts}; bodies must be registered to the template"
        )
    if not 0.0 < explained <= 1.0:
        raise BadInputError(f"explained must be in (0, 1], got {explained}")
    clock = {}
    V, F = template.vertices, template.faces
    with steps(progress, total=5, desc="building the model", unit="step") as step:
        return _build(database, template, rig, skeleton, explained, max_components, clock, step)


def _build(database, template, rig, skeleton, explained, max_components, clock, step):
    V, F = template.vertices, template.faces
    tic = time.perf_counter()
    features = shape_features(V, F, database.vertices)
    clock["gradients_s"] = time.perf_counter() - tic
    step(f"deformation gradients of {database.n_bodies} bodies")

    tic = time.perf_counter()
    mean, components, variances = pca(features)
    n = choose_components(variances, explained, max_components)
    components, scales = components[:n], np.sqrt(variances[:n])
    betas = ((features - mean.astype(np.float32)) @ components.T) / scales
    del features
    clock["pca_s"] = time.perf_counter() - tic
    step(f"PCA: {n} components")

    tic = time.perf_counter()
    solver = PoissonReconstruction(V, F)
    centroids = np.array([solver.centroid(b) for b in database.vertices])
    centroid = centroids.mean(axis=0)
    mean_vertices, basis = poisson_basis(V, F, mean, components, scales, centroid, solver)
    clock["poisson_s"] = time.perf_counter() - tic
    step(f"Poisson basis (eq. 1), {n} solves")

    tic = time.perf_counter()
    heads, tails = rig.heads(template.points), rig.tails(template.points)
    coords = mean_value_coordinates(V, F, np.vstack([heads, tails]))
    clock["mvc_s"] = time.perf_counter() - tic
    step("mean-value coordinates of the joints (eq. 4)")

    correction = offset = None
    if database.joints is not None:
        tic = time.perf_counter()
        offset, correction = joint_correction(
            coords, mean_vertices, basis, betas,
            # V'(β) always has the database's mean centroid: compare joints in that frame.
            np.concatenate([database.joints, database.tails], axis=1)
            - (centroids - centroid)[:, None],
        )
        clock["joint_correction_s"] = time.perf_counter() - tic
    else:
        offset = np.zeros((len(coords), 3))
        correction = np.zeros((n, len(coords), 3))
    step("joint correction")

    info = {
        "n_bodies": database.n_bodies,
        "database_seed": database.seed,
        "explained_threshold": explained,
        "explained": float(np.sum(variances[:n]) / np.sum(variances)),
        "n_components": n,
        "timings": clock,
    }
    # The template's T-pose as θ for this skeleton (the fit's arms-spread hypothesis), kept
    # here so fitting does not have to load the whole template for it.
    if skeleton in [p["skeleton"] for p in template.poses.values()]:
        info["t_pose"] = np.round(template.pose_axis_angles("t-pose", skeleton), 8).tolist()
    return ShapeModel(
        faces=F.astype(np.int64),
        template_vertices=V,
        mean_vertices=mean_vertices,
        basis=basis,
        gradient_mean=mean.astype(np.float32),
        gradient_components=components,
        scales=scales,
        variances=variances,
        joint_regressor=coords[: rig.n_joints],
        tail_regressor=coords[rig.n_joints:],
        joint_offset=offset[: rig.n_joints],
        joint_correction=correction[:, : rig.n_joints],
        tail_offset=offset[rig.n_joints:],
        tail_correction=correction[:, rig.n_joints:],
        weights=rig.weights.toarray(),
        rest_frames=bone_frame(heads, tails, rig.roll),
        parents=rig.parents.copy(),
        training_betas=np.asarray(betas, dtype=np.float32),
        bone_names=rig.bone_names,
        skeleton=skeleton,
        info=info,
    )


def joint_correction(coords, mean_vertices, basis, betas, truth, ridge=1e-3):
    """A linear-in-β correction of MVC joints, learned from the database's true joints.

    Mean-value coordinates (eq. 4) place a joint as a smooth average of the *whole* surface,
    so a bigger belly pulls the spine forward and long arms pull the clavicles, while the
    artists' joints (MakeHuman's joint cubes) barely move. We keep eq. 4 and add what it
    misses, as a function of shape only: joints(β) = MVC · V'(β) + offset + Σ_c β_c D_c, with
    (offset, D) the ridge least-squares fit of ``truth − MVC · V'(β_b)`` over the database's
    bodies b. Because the correction depends on β and not on vertices, scan noise does not
    reach it (a learned vertex regressor does: it amplified 1 mm of vertex noise into joint
    shifts of up to 6 cm when we tried it), and in JAX it folds into the joint basis for free.

    Returns
    -------
    offset : (n_points, 3) float array
    correction : (n_components, n_points, 3) float array
    """
    model_joints = np.einsum("jv,vd->jd", coords, mean_vertices)[None] + np.einsum(
        "bc,jv,cvd->bjd", betas, coords, basis, optimize=True
    )
    residual = (truth - model_joints).reshape(len(betas), -1)
    design = np.hstack([np.ones((len(betas), 1)), betas])
    gram = design.T @ design + ridge * len(betas) * np.diag([0.0] + [1.0] * betas.shape[1])
    solution = np.linalg.solve(gram, design.T @ residual)
    n_points = coords.shape[0]
    return solution[0].reshape(n_points, 3), solution[1:].reshape(-1, n_points, 3)


def load_or_build_model(n_bodies: int = 1000, seed: int = 0, *, skeleton: str = "game_engine",
                        explained: float = DEFAULT_EXPLAINED, cache: bool = True,
                        progress=None) -> ShapeModel:
    """The model built from ``n_bodies`` synthetic bodies, from the cache when it is there.

    The cache key covers every build input (and the package's data file), so a changed
    setting or asset never returns a stale model. A cached model that is damaged (truncated,
    zeroed, a foreign file) is rebuilt with a warning; processes racing on an empty cache
    build it once (:func:`scapekit._cache.load_or_build`).
    """
    from importlib import resources

    progress = as_progress(progress)
    data = resources.files("scapekit") / "data" / "mpfb2.npz"
    asset_id = hashlib.sha256(data.read_bytes()).hexdigest()[:16]
    key = {"n": n_bodies, "seed": seed, "skeleton": skeleton, "explained": explained,
           "assets": asset_id, "schema": SCHEMA_VERSION}

    def build() -> ShapeModel:
        if progress:
            progress(f"synthesizing {n_bodies} bodies (seed {seed})")
        tic = time.perf_counter()
        database = synthesize_bodies(n_bodies, seed, skeleton=skeleton, progress=progress)
        synth = time.perf_counter() - tic
        if progress:
            progress("building the model (deformation gradients, PCA, Poisson basis, MVC joints)")
        model = build_model(database, skeleton=skeleton, explained=explained, progress=progress)
        model.info["timings"]["synthesize_s"] = synth
        return model

    return load_or_build("model", key, build, load=ShapeModel.load, dump=ShapeModel.to_bytes,
                         cache=cache, progress=progress)

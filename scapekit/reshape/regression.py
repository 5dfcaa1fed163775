"""Semantic attributes to shape coefficients: f(γ) = β by linear regression (Allen et al. 2003).

Feng, Casas & Shapiro §5.1: over the database, the measured attributes γ (height, weight,
chest, hip, leg length, arm length; centimetres) of each body and its shape coefficients β
(its deformation gradients projected on the PCA, eq. 1) give a linear map

    β ≈ f(γ) = A (γ − γ̄) + β̄,          A = B̃ᵀ Γ̃ (Γ̃ᵀ Γ̃)⁻¹

(Γ̃, B̃ the centred attribute and coefficient matrices). A reshape is β* = β' + A Δγ. β is in
standard deviations, so when γ is linear in β the regression is exactly the minimum-norm
solution of "change γ by Δγ": A = Hᵀ(HHᵀ)⁻¹ for γ = Hβ + h.

How well six numbers pin a body's attributes down is reported both ways: ``r2`` is, per
attribute, the share of its database variance a linear function of β explains (k-fold
cross-validated, so it is honest when n_components is close to n_bodies), and
``r2_betas`` the share of each leading β component's variance that f explains.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from .._stage import Stage
from ..errors import BadInputError
from .measure import ATTRIBUTES

#: 2: every field stored by :class:`scapekit._stage.Stage` (``names`` kept a tuple)
SCHEMA_VERSION = 2

__all__ = ["AttributeRegression", "build_regression", "load_or_build_regression"]


@dataclass(frozen=True)
class AttributeRegression(Stage, stage="regression", schema=SCHEMA_VERSION):
    """f(γ) = β over a database, with the database's attribute ranges.

    Attributes
    ----------
    names : tuple of str
        The attributes, in the order of γ (:data:`scapekit.reshape.ATTRIBUTES`).
    coef : (n_components, n_attributes) float array
        A: β change per centimetre of each attribute.
    mean_attributes : (n_attributes,) float array
        γ̄, centimetres.
    mean_betas : (n_components,) float array
        β̄.
    attributes : (n_bodies, n_attributes) float array
        The database's measurements (centimetres), for ranges and correlations.
    r2 : (n_attributes,) float array
        Cross-validated R² of each attribute as a linear function of β.
    r2_betas : (n_components,) float array
        In-sample R² of each β component predicted by f.
    info : dict
    """

    names: tuple
    coef: np.ndarray
    mean_attributes: np.ndarray
    mean_betas: np.ndarray
    attributes: np.ndarray = field(repr=False)
    r2: np.ndarray = field(repr=False)
    r2_betas: np.ndarray = field(repr=False)
    info: dict = field(default_factory=dict, repr=False)

    def __call__(self, attributes):
        """f(γ): β for attributes γ, (n_attributes,) or (n, n_attributes) centimetres."""
        g = np.asarray(attributes, dtype=np.float64)
        return self.mean_betas + (g - self.mean_attributes) @ self.coef.T

    def delta_betas(self, delta_attributes):
        """A Δγ: the β change for attribute changes (centimetres)."""
        return np.asarray(delta_attributes, dtype=np.float64) @ self.coef.T

    @property
    def low(self) -> np.ndarray:
        return self.attributes.min(axis=0)

    @property
    def high(self) -> np.ndarray:
        return self.attributes.max(axis=0)

    def index(self, name: str) -> int:
        if name not in self.names:
            raise BadInputError(f"unknown attribute {name!r}; valid attributes: {', '.join(self.names)}")
        return self.names.index(name)

    def conditional_change(self, delta: dict) -> np.ndarray:
        """Δγ for all attributes when only some are given, the others following the database.

        The unnamed attributes take their conditional mean given the named ones (Gaussian
        over the database: Δγ_o = Σ_on Σ_nn⁻¹ Δγ_n), so "taller" also lengthens legs and arms
        the way taller bodies in the database have longer limbs.
        """
        named = [self.index(k) for k in delta]
        other = [i for i in range(len(self.names)) if i not in named]
        cov = np.cov(self.attributes, rowvar=False)
        d = np.zeros(len(self.names))
        d[named] = [delta[k] for k in delta]
        if other and named:
            d[other] = cov[np.ix_(other, named)] @ np.linalg.solve(cov[np.ix_(named, named)], d[named])
        return d

    def summary(self) -> str:
        lines = [f"{'attribute':<12} {'R²':>6} {'mean cm':>8} {'range cm':>14}"]
        for i, n in enumerate(self.names):
            lines.append(f"{n:<12} {self.r2[i]:6.3f} {self.mean_attributes[i]:8.1f} "
                         f"{self.low[i]:6.1f}–{self.high[i]:.1f}")
        return "\n".join(lines)


def _cv_r2(betas, attributes, folds=5, ridges=(1e-6, 1e-3, 1e-2, 1e-1), seed=0):
    """k-fold cross-validated R² of each attribute as an affine function of β.

    Ridge-regularised (β is whitened, so one scalar suits every component); per attribute the
    best of ``ridges`` is reported, which matters only when n_components approaches n_bodies.
    """
    return np.max([_cv_r2_at(betas, attributes, folds, r, seed) for r in ridges], axis=0)


def _cv_r2_at(betas, attributes, folds, ridge, seed):
    n = len(betas)
    order = np.random.default_rng(seed).permutation(n)
    pred = np.empty_like(attributes)
    X = np.hstack([betas, np.ones((n, 1))])
    for k in range(folds):
        test = order[k::folds]
        train = np.setdiff1d(order, test)
        Xt = X[train]
        reg = ridge * len(train) * np.eye(X.shape[1])
        reg[-1, -1] = 0.0
        w = np.linalg.solve(Xt.T @ Xt + reg, Xt.T @ attributes[train])
        pred[test] = X[test] @ w
    ss = ((attributes - attributes.mean(axis=0)) ** 2).sum(axis=0)
    return 1.0 - ((attributes - pred) ** 2).sum(axis=0) / ss


def build_regression(model, bodies=None, *, landmarks=None) -> AttributeRegression:
    """Fit f(γ) = β over database bodies.

    Parameters
    ----------
    model : scapekit.model.ShapeModel
    bodies : (n_bodies, n_verts, 3) float array or BodyDatabase, optional
        Rest-pose bodies in the template topology (metres); their β is their projection on
        the model. Default: the model's own database (``model.training_betas``). Either way
        the attributes are measured on the model's reconstruction V'(β), the bodies a
        reshape actually produces.
    landmarks : scapekit.reshape.Landmarks, optional
        Default: the template's.
    """
    from .measure import measure_attributes, template_landmarks

    if bodies is None:
        betas = np.asarray(model.training_betas, dtype=np.float64)
        if betas.shape[1:] != (model.n_components,) or not len(betas):
            raise BadInputError("this model carries no database coefficients (built by an older "
                                "scapekit); pass the database bodies, or rebuild the model")
    else:
        vertices = np.asarray(getattr(bodies, "vertices", bodies), dtype=np.float64)
        if vertices.ndim != 3 or vertices.shape[1:] != model.template_vertices.shape:
            raise BadInputError(f"bodies should be (n_bodies, {len(model.template_vertices)}, 3), "
                                f"got {vertices.shape}")
        betas = np.concatenate([model.project(vertices[i:i + 100]) for i in range(0, len(vertices), 100)])
    if len(betas) < len(ATTRIBUTES) + 2:
        raise BadInputError(f"a regression over {len(betas)} bodies is underdetermined; "
                            f"give at least {len(ATTRIBUTES) + 2}")
    landmarks = landmarks or template_landmarks()
    attributes = np.concatenate([measure_attributes(model.body(betas[i:i + 100]), landmarks)
                                 for i in range(0, len(betas), 100)])
    g_mean, b_mean = attributes.mean(axis=0), betas.mean(axis=0)
    G, B = attributes - g_mean, betas - b_mean
    coef = np.linalg.solve(G.T @ G, G.T @ B).T                      # (n_components, n_attributes)
    resid = B - G @ coef.T
    r2_betas = 1.0 - (resid**2).sum(axis=0) / np.maximum((B**2).sum(axis=0), 1e-300)
    return AttributeRegression(
        names=tuple(ATTRIBUTES), coef=coef, mean_attributes=g_mean, mean_betas=b_mean,
        attributes=attributes, r2=_cv_r2(betas, attributes), r2_betas=r2_betas,
        info={"n_bodies": len(betas), "n_components": int(model.n_components)})


def load_or_build_regression(model, *, cache: bool = True, progress=None) -> AttributeRegression:
    """The regression over the database the model was built from, cached beside the model
    (:func:`scapekit._cache.load_or_build`: checked when opened, rebuilt when damaged)."""
    from .._cache import load_or_build
    from .._progress import as_progress

    progress = as_progress(progress)
    n, seed = int(model.info.get("n_bodies", 1000)), int(model.info.get("database_seed", 0) or 0)
    model_id = hashlib.sha256(np.ascontiguousarray(model.mean_vertices).tobytes()).hexdigest()
    key = {"n": n, "seed": seed, "model": model_id, "k": int(model.n_components), "schema": SCHEMA_VERSION}

    def build() -> AttributeRegression:
        if progress:
            progress(f"regressing attributes on β over {n} database bodies (once; cached)")
        return build_regression(model)

    return load_or_build("regression", key, build, load=AttributeRegression.load,
                         dump=AttributeRegression.to_bytes, cache=cache, progress=progress)

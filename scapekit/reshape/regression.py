"""Measurements to shape coefficients: f(γ) = β by linear regression over the database
(Allen et al. 2003), for any set of measurements held or changed.

Feng, Casas & Shapiro §5.1: over the database, the measured attributes γ of each body and its
shape coefficients β (its deformation gradients projected on the PCA, eq. 1) give a linear map

    β ≈ f(γ) = A (γ − γ̄) + β̄,          A = B̃ᵀ Γ̃ (Γ̃ᵀ Γ̃)⁻¹

(Γ̃, B̃ the centred measurement and coefficient matrices). A reshape is β* = β' + A Δγ; column
``a`` of A is how the database's bodies differ per unit of measurement ``a`` when the other
measurements of the regression are the same. Which others those are is the choice of what is
held, so the regression keeps the database's whole table (every body's ISO measurements and
the paper's six, and its β) and solves for A on demand (:meth:`AttributeRegression.directions`).

**Weight.** A body-mass change is the regression of β on mass, stature and the limb lengths
only (:meth:`AttributeRegression.weight_direction`): how bodies of the same stature and build
but different mass differ — more belly, hips, thighs, upper arms and face, as the database's
bodies put it on, not a uniform inflation.

How well the measurements pin a body down is reported both ways: ``r2`` is, per measurement,
the share of its database variance a linear function of β explains (k-fold cross-validated),
and ``r2_betas`` the share of each β component's variance the ISO lengths and girths explain.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from .._stage import Stage
from ..errors import BadInputError
from .measurements import ISO_MEASUREMENTS, PAPER_MEASUREMENTS, unit_of

#: 3: the database's whole measurement table (ISO set and the paper's six) and its β, from which
#: any regression is solved (2: every field stored by :class:`scapekit._stage.Stage`)
SCHEMA_VERSION = 3

__all__ = ["AttributeRegression", "build_regression", "load_or_build_regression", "LENGTHS", "GIRTHS",
           "WEIGHT_HOLDS"]

#: The ISO measurements that are lengths (held unless named, whatever else is asked).
LENGTHS = ("stature", "inseam", "arm_length", "shoulder_breadth")
#: The ISO girths (held unless named, or unless mass / BMI is named: they then follow it).
GIRTHS = ("chest_girth", "waist_girth", "hip_girth", "thigh_girth", "upper_arm_girth", "neck_girth")
#: What the weight direction holds: a mass change at the same stature and limb lengths.
WEIGHT_HOLDS = LENGTHS


@dataclass(frozen=True)
class AttributeRegression(Stage, stage="regression", schema=SCHEMA_VERSION):
    """The database's measurements and shape coefficients, and regressions between them.

    Attributes
    ----------
    names : tuple of str
        Columns of ``table``: :data:`~scapekit.reshape.ISO_MEASUREMENTS`.
    table : (n_bodies, n_names) float array
        Every database body's ISO measurements (cm, kg, kg/m²), measured on the model's
        reconstruction V'(β) — the bodies a reshape actually produces.
    paper_table : (n_bodies, 6) float array
        The paper's six (:data:`~scapekit.reshape.PAPER_MEASUREMENTS`, cm) of the same bodies.
    betas : (n_bodies, n_components) float array
        Their β.
    r2 : (n_names,) float array
        Cross-validated R² of each ISO measurement as a linear function of β.
    r2_betas : (n_components,) float array
        In-sample R² of each β component predicted by the ISO lengths and girths.
    info : dict
        ``n_bodies``, ``n_components``, ``density`` (kg/m³ of the mass column).
    """

    names: tuple
    table: np.ndarray = field(repr=False)
    paper_table: np.ndarray = field(repr=False)
    betas: np.ndarray = field(repr=False)
    r2: np.ndarray = field(repr=False)
    r2_betas: np.ndarray = field(repr=False)
    info: dict = field(default_factory=dict, repr=False)

    # ------------------------------------------------------------------ tables
    def columns(self, attributes: str = "iso") -> tuple[tuple, np.ndarray]:
        """(names, (n_bodies, n) values) of the ISO set or the paper's six."""
        if attributes == "paper":
            return PAPER_MEASUREMENTS, self.paper_table
        return tuple(self.names), self.table

    def column(self, name: str, attributes: str = "iso") -> np.ndarray:
        names, values = self.columns(attributes)
        if name not in names:
            raise BadInputError(f"unknown measurement {name!r}; valid: {', '.join(names)}")
        return values[:, names.index(name)]

    def span(self, name: str, attributes: str = "iso") -> tuple[float, float]:
        """The database's (lowest, highest) value of a measurement."""
        c = self.column(name, attributes)
        return float(c.min()), float(c.max())

    @property
    def mean_betas(self) -> np.ndarray:
        return self.betas.mean(axis=0)

    # ------------------------------------------------------------------ regressions
    def directions(self, names, attributes: str = "iso") -> np.ndarray:
        """A for the measurements ``names`` (the others unconstrained): (n_components, len(names)).

        Column ``a`` is the β change per unit of ``names[a]`` (cm, kg) with the other named
        measurements the same, over the database (least squares on centred data).
        """
        cols = [self.column(n, attributes) for n in names]
        G = np.stack(cols, axis=1)
        G = G - G.mean(axis=0)
        B = self.betas - self.betas.mean(axis=0)
        return np.linalg.solve(G.T @ G, G.T @ B).T

    def weight_direction(self) -> np.ndarray:
        """β change per kilogram at the same stature and limb lengths (:data:`WEIGHT_HOLDS`):
        (n_components,)."""
        return self.directions(("mass",) + WEIGHT_HOLDS)[:, 0]

    def delta_betas(self, delta: dict, attributes: str = "iso") -> np.ndarray:
        """A Δγ for changes of some measurements, the others of ``delta`` held: (n_components,)."""
        names = list(delta)
        return self.directions(names, attributes) @ np.array([float(delta[n]) for n in names])

    def conditional_change(self, delta: dict, names, attributes: str = "iso") -> dict:
        """Changes of all of ``names`` when only those in ``delta`` are given, the others
        following the database: their conditional mean given the named ones (Gaussian over the
        database: Δγ_o = Σ_on Σ_nn⁻¹ Δγ_n), so "taller" also lengthens legs and arms the way
        taller bodies in the database have longer limbs."""
        names = list(names)
        G = np.stack([self.column(n, attributes) for n in names], axis=1)
        cov = np.cov(G, rowvar=False)
        named = [names.index(k) for k in delta]
        other = [i for i in range(len(names)) if i not in named]
        d = np.zeros(len(names))
        d[named] = [float(delta[k]) for k in delta]
        if other and named:
            d[other] = cov[np.ix_(other, named)] @ np.linalg.solve(cov[np.ix_(named, named)], d[named])
        return dict(zip(names, map(float, d)))

    def summary(self) -> str:
        lines = [f"{'measurement':<17} {'R²':>6} {'mean':>8} {'database range':>18}"]
        for i, n in enumerate(self.names):
            c = self.table[:, i]
            lines.append(f"{n:<17} {self.r2[i]:6.3f} {c.mean():8.1f} {c.min():8.1f}–{c.max():.1f} {unit_of(n)}")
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


def measure_database(model, betas, *, density=None, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """The ISO measurements and the paper's six of the model's bodies V'(β), rest pose.

    One :class:`~scapekit.reshape.BodyMeasurer` is set up on the mean body and reads every
    body (template topology: the template's landmarks and parts; closed, so each has a mass).

    Returns
    -------
    iso : (n_bodies, len(ISO_MEASUREMENTS)) float array
    paper : (n_bodies, 6) float array
    """
    from .attributes import measure_attributes
    from .measurements import DEFAULT_DENSITY
    from .measurer import BodyMeasurer

    density = DEFAULT_DENSITY if density is None else density
    measurer = BodyMeasurer(model.mean_vertices, model.faces, density=density)
    iso, paper = [], []
    for i in range(0, len(betas), 100):
        bodies = model.body(betas[i:i + 100])
        for V in bodies:
            m = measurer.measure(V)
            iso.append([m[k] for k in ISO_MEASUREMENTS])
        a = measure_attributes(bodies)
        a[:, 0] = [row[0] for row in iso[i:i + len(bodies)]]          # height means stature
        paper.append(a)
        if progress:
            progress(f"measured {min(i + 100, len(betas))}/{len(betas)} database bodies")
    return np.asarray(iso), np.concatenate(paper)


def build_regression(model, bodies=None, *, density=None, progress=None) -> AttributeRegression:
    """Measure the database and keep its table for the regressions.

    Parameters
    ----------
    model : scapekit.model.ShapeModel
    bodies : (n_bodies, n_verts, 3) float array or BodyDatabase, optional
        Rest-pose bodies in the template topology (metres); their β is their projection on
        the model. Default: the model's own database (``model.training_betas``). Either way
        the measurements are taken on the model's reconstruction V'(β).
    density : float, optional
        kg/m³ of the mass column (default :data:`~scapekit.reshape.DEFAULT_DENSITY`).
    """
    from .measurements import DEFAULT_DENSITY

    if bodies is None:
        betas = np.asarray(model.training_betas, dtype=np.float64)
        if betas.ndim != 2 or betas.shape[1:] != (model.n_components,) or not len(betas):
            raise BadInputError("this model carries no database coefficients (built by an older "
                                "scapekit); pass the database bodies, or rebuild the model")
    else:
        vertices = np.asarray(getattr(bodies, "vertices", bodies), dtype=np.float64)
        if vertices.ndim != 3 or vertices.shape[1:] != model.template_vertices.shape:
            raise BadInputError(f"bodies should be (n_bodies, {len(model.template_vertices)}, 3), "
                                f"got {vertices.shape}")
        betas = np.concatenate([model.project(vertices[i:i + 100]) for i in range(0, len(vertices), 100)])
    if len(betas) < len(ISO_MEASUREMENTS) + 2:
        raise BadInputError(f"a regression over {len(betas)} bodies is underdetermined; "
                            f"give at least {len(ISO_MEASUREMENTS) + 2}")
    density = DEFAULT_DENSITY if density is None else float(density)
    iso, paper = measure_database(model, betas, density=density, progress=progress)
    controls = [ISO_MEASUREMENTS.index(n) for n in LENGTHS + GIRTHS]
    G = iso[:, controls] - iso[:, controls].mean(axis=0)
    B = betas - betas.mean(axis=0)
    resid = B - G @ np.linalg.lstsq(G, B, rcond=None)[0]
    r2_betas = 1.0 - (resid**2).sum(axis=0) / np.maximum((B**2).sum(axis=0), 1e-300)
    return AttributeRegression(
        names=tuple(ISO_MEASUREMENTS), table=iso, paper_table=paper, betas=betas,
        r2=_cv_r2(betas, iso), r2_betas=r2_betas,
        info={"n_bodies": len(betas), "n_components": int(model.n_components), "density": density})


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
            progress(f"measuring the {n} database bodies (ISO set; once, then cached)")
        return build_regression(model)

    return load_or_build("regression", key, build, load=AttributeRegression.load,
                         dump=AttributeRegression.to_bytes, cache=cache, progress=progress)

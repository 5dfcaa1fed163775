"""The body database: bodies in the template's topology, the input of model building (§4.1).

Two sources:

- :func:`synthesize_bodies` samples MakeHuman macro parameters (gender, age over adults,
  muscle, weight, height, proportions, ethnic mix) and local modifiers (torso, hip, stomach,
  legs, arms, measure-*), deterministically from a seed, and blends the CC0 morph targets the
  way MakeHuman does. Each body comes with its ground-truth joints (bone heads placed by the
  rig's joint cubes, which the targets move along with the skin) and its parameters.
- :func:`load_registered_meshes` reads a folder of meshes already registered to the template
  (same vertex count and order), the paper's database input, for users with their own scans.

Both return a :class:`BodyDatabase`, a stage value that saves and loads.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._stage import Stage
from ._units import UNIT_SCALES
from ._progress import steps
from .assets import Template, load_template
from .errors import BadInputError

#: 2: every field stored by :class:`scapekit._stage.Stage` (names kept tuples, no joints as None)
SCHEMA_VERSION = 2

MACRO_PARAMETERS = ("gender", "age", "muscle", "weight", "height", "proportions",
                    "african", "asian", "caucasian")
RACES = ("african", "asian", "caucasian")


@dataclass(frozen=True)
class BodyDatabase(Stage, stage="database", schema=SCHEMA_VERSION):
    """Bodies in the template's topology.

    Attributes
    ----------
    vertices : (n_bodies, n_verts, 3) float array
        Body vertices in metres, model frame (Y up, facing +Z).
    joints : (n_bodies, n_joints, 3) float array or None
        Ground-truth bone heads of ``skeleton`` (synthetic bodies only).
    tails : (n_bodies, n_joints, 3) float array or None
        Ground-truth bone tails.
    skeleton : str
        The rig the joints belong to.
    parameters : (n_bodies, n_parameters) float array
        Macro parameters in MakeHuman's [0, 1] ranges (``parameter_names``), then the local
        modifier values in [-1, 1]; empty for registered meshes.
    parameter_names : tuple of str
    names : tuple of str
        One name per body (``synthetic-<seed>-<i>`` or the file name).
    seed : int or None

    ``save(path)`` / ``BodyDatabase.load(path)`` store every field (:class:`scapekit._stage.Stage`).
    """

    vertices: np.ndarray
    joints: np.ndarray | None
    tails: np.ndarray | None
    skeleton: str
    parameters: np.ndarray
    parameter_names: tuple[str, ...]
    names: tuple[str, ...]
    seed: int | None = None

    @property
    def n_bodies(self) -> int:
        return len(self.vertices)

    def __len__(self) -> int:
        return self.n_bodies

    def subset(self, index) -> "BodyDatabase":
        """The bodies at ``index`` (an int array, slice or boolean mask)."""
        index = np.arange(self.n_bodies)[index]
        return BodyDatabase(
            vertices=self.vertices[index],
            joints=None if self.joints is None else self.joints[index],
            tails=None if self.tails is None else self.tails[index],
            skeleton=self.skeleton,
            parameters=self.parameters[index],
            parameter_names=self.parameter_names,
            names=tuple(self.names[i] for i in index),
            seed=self.seed,
        )


# --------------------------------------------------------------------------------------
# MakeHuman's macro modifiers


def _two_sided(value: float, low: str, mid: str, high: str) -> dict[str, float]:
    """0.5 is ``mid``; below it ``low`` blends in, above it ``high`` (MakeHuman's rule)."""
    if value < 0.5:
        return {low: 1.0 - value / 0.5, mid: value / 0.5}
    return {mid: 1.0 - (value - 0.5) / 0.5, high: (value - 0.5) / 0.5}


def age_value(years: np.ndarray | float) -> np.ndarray:
    """MakeHuman's age slider for an age in years: 1 y -> 0, 11 -> 0.1875, 25 -> 0.5, 90 -> 1."""
    return np.interp(years, [1.0, 11.0, 25.0, 90.0], [0.0, 0.1875, 0.5, 1.0])


def age_years(value: np.ndarray | float) -> np.ndarray:
    """Inverse of :func:`age_value`."""
    return np.interp(value, [0.0, 0.1875, 0.5, 1.0], [1.0, 11.0, 25.0, 90.0])


def macro_target_weights(params: dict[str, float]) -> dict[str, float]:
    """Weights of the macro targets for one set of macro parameters.

    Follows MakeHuman's ``macrodetails``: gender blends female and male linearly; age is
    piecewise linear over baby, child, young and old; muscle and weight blend min / average /
    max around 0.5; height and proportions add their min / max (uncommon / ideal) targets away
    from 0.5; a combined target's weight is the product of its factors' weights; the ethnic
    targets carry the gender-age shape, weighted by the race mix (which sums to one).

    Parameters
    ----------
    params : dict
        ``gender``, ``age``, ``muscle``, ``weight``, ``height``, ``proportions`` in [0, 1]
        and ``african``, ``asian``, ``caucasian`` summing to one.

    Returns
    -------
    dict of str -> float
        Target name (below ``targets/``) -> weight; only non-zero weights.
    """
    gender = {"female": 1.0 - params["gender"], "male": params["gender"]}
    a = params["age"]
    if a < 0.1875:
        age = {"baby": 1.0 - a / 0.1875, "child": a / 0.1875}
    elif a < 0.5:
        t = (a - 0.1875) / (0.5 - 0.1875)
        age = {"child": 1.0 - t, "young": t}
    else:
        age = {"young": 1.0 - (a - 0.5) / 0.5, "old": (a - 0.5) / 0.5}
    muscle = _two_sided(params["muscle"], "minmuscle", "averagemuscle", "maxmuscle")
    weight = _two_sided(params["weight"], "minweight", "averageweight", "maxweight")
    height = _two_sided(params["height"], "minheight", "", "maxheight")
    proportions = _two_sided(params["proportions"], "uncommonproportions", "", "idealproportions")

    out: dict[str, float] = {}

    def add(name: str, w: float) -> None:
        if w > 0:
            out[name] = out.get(name, 0.0) + w

    for g, wg in gender.items():
        for ag, wa in age.items():
            for race in RACES:
                add(f"macrodetails/{race}-{g}-{ag}", params[race] * wg * wa)
            for m, wm in muscle.items():
                for wt, ww in weight.items():
                    base = f"{g}-{ag}-{m}-{wt}"
                    add(f"macrodetails/universal-{base}", wg * wa * wm * ww)
                    for h, wh in height.items():
                        if h:
                            add(f"macrodetails/height/{base}-{h}", wg * wa * wm * ww * wh)
                    for p, wp in proportions.items():
                        if p:
                            add(f"macrodetails/proportions/{base}-{p}", wg * wa * wm * ww * wp)
    return out


def sample_parameters(n_bodies: int, seed: int, template: Template | None = None,
                      local_scale: float = 0.5) -> tuple[np.ndarray, tuple[str, ...]]:
    """Random adult MakeHuman parameters, deterministic by ``seed``.

    Macro parameters: gender uniform in [0, 1]; age uniform over 18–80 years; muscle, weight
    and proportions from Beta(2, 2) on [0, 1] (most bodies near average, extremes reachable);
    height from Beta(2, 2) on [0.2, 0.8], which keeps 98% of bodies between about 1.36 and
    2.11 m (the slider's ends make 1.2 m and 2.4 m adults); race mix from a flat Dirichlet. Each local modifier is active with probability
    1/2 with a value uniform in ±``local_scale``; left and right share one value.

    Returns
    -------
    parameters : (n_bodies, n_parameters) float array
    names : tuple of str
        ``MACRO_PARAMETERS`` followed by the local modifier names.
    """
    template = template or load_template()
    rng = np.random.default_rng(seed)
    modifiers = [m["name"] for m in template.targets.modifiers]
    macro = np.empty((n_bodies, len(MACRO_PARAMETERS)))
    macro[:, 0] = rng.uniform(0.0, 1.0, n_bodies)
    macro[:, 1] = age_value(rng.uniform(18.0, 80.0, n_bodies))
    macro[:, 2:6] = rng.beta(2.0, 2.0, (n_bodies, 4))
    macro[:, 4] = 0.2 + 0.6 * macro[:, 4]  # MakeHuman's full height range reaches 2.4 m
    macro[:, 6:9] = rng.dirichlet(np.ones(3), n_bodies)
    active = rng.random((n_bodies, len(modifiers))) < 0.5
    local = rng.uniform(-local_scale, local_scale, (n_bodies, len(modifiers))) * active
    return np.hstack([macro, local]), tuple(MACRO_PARAMETERS) + tuple(modifiers)


def target_weight_matrix(parameters: np.ndarray, names: tuple[str, ...],
                         template: Template | None = None) -> np.ndarray:
    """(n_bodies, n_targets) target weights for parameter rows from :func:`sample_parameters`."""
    template = template or load_template()
    index = template.targets.index()
    modifiers = {m["name"]: m for m in template.targets.modifiers}
    n_macro = len(MACRO_PARAMETERS)
    if tuple(names[:n_macro]) != MACRO_PARAMETERS:
        raise BadInputError("parameters must start with " + ", ".join(MACRO_PARAMETERS))
    weights = np.zeros((len(parameters), len(index)))
    for b, row in enumerate(parameters):
        params = dict(zip(MACRO_PARAMETERS, row[:n_macro]))
        for target, w in macro_target_weights(params).items():
            if target in index:  # the six average-average targets are empty files
                weights[b, index[target]] += w
        for name, value in zip(names[n_macro:], row[n_macro:]):
            if value == 0:
                continue
            side = modifiers[name]["positive" if value > 0 else "negative"]
            for target in side:
                weights[b, index[target]] += abs(value)
    return weights


def synthesize_bodies(n_bodies: int, seed: int = 0, *, skeleton: str = "game_engine",
                      template: Template | None = None, batch: int = 256,
                      progress=None) -> BodyDatabase:
    """Sample ``n_bodies`` MakeHuman bodies with their ground-truth joints.

    Deterministic: the same ``n_bodies`` and ``seed`` give the same bodies. Bodies are
    returned in the model frame with the template's offset, so they stand where MakeHuman
    puts them (their soles move with the height targets). ``progress`` (``True``, a callable
    or a :class:`scapekit._progress.Progress`) reports the bodies as they are made.

    Examples
    --------
    >>> from scapekit.database import synthesize_bodies
    >>> db = synthesize_bodies(3, seed=1)
    >>> db.vertices.shape, db.joints.shape
    ((3, 13380, 3), (3, 53, 3))
    """
    if n_bodies < 1:
        raise BadInputError(f"n_bodies must be at least 1, got {n_bodies}")
    template = template or load_template()
    rig = template.skeleton(skeleton)
    parameters, names = sample_parameters(n_bodies, seed, template)
    weights = target_weight_matrix(parameters, names, template)
    n_verts = template.n_verts
    vertices = np.empty((n_bodies, n_verts, 3))
    heads = np.empty((n_bodies, rig.n_joints, 3))
    tails = np.empty((n_bodies, rig.n_joints, 3))
    with steps(progress, total=n_bodies, desc="synthesizing bodies", unit="bodies") as step:
        for start in range(0, n_bodies, batch):
            points = template.targets.apply(template.points, weights[start:start + batch])
            vertices[start:start + batch] = points[:, :n_verts]
            for k, p in enumerate(points):
                heads[start + k] = rig.heads(p)
                tails[start + k] = rig.tails(p)
            step(n=len(points))
    return BodyDatabase(
        vertices=vertices, joints=heads, tails=tails, skeleton=skeleton,
        parameters=parameters, parameter_names=names,
        names=tuple(f"synthetic-{seed}-{i}" for i in range(n_bodies)), seed=seed,
    )


# --------------------------------------------------------------------------------------
# Registered meshes from disk

MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf")
#: the units a database folder may be in (the scan loader's table), in the order tried
_UNIT_SCALES = {u: UNIT_SCALES[u] for u in ("m", "dm", "cm", "mm")}


def _detect_scale(height: float, path: Path) -> float:
    """Metres per file unit, from the body's height (people are 1.2–2.2 m tall)."""
    for unit, scale in _UNIT_SCALES.items():
        if 1.2 <= height * scale <= 2.2:
            return scale
    raise BadInputError(
        f"{path}: body is {height:g} units tall, which is no human height in m, dm, cm or mm; "
        "pass units= explicitly"
    )


def load_registered_meshes(folder: str | os.PathLike, *, units: str | None = None,
                           template: Template | None = None) -> BodyDatabase:
    """Read every mesh in ``folder`` registered to the template (same vertices, same order).

    A mesh may hold the body alone (13,380 vertices) or the whole MakeHuman base mesh (19,158;
    the body is its first 13,380). Files are read with trimesh without any processing so the
    vertex order is kept. Units are detected from the body's height unless ``units`` is given
    (``"m"``, ``"dm"``, ``"cm"``, ``"mm"``). Every file is checked before any is used: a file
    that cannot be read, has the wrong vertex count, or holds NaN / inf coordinates raises
    :class:`~scapekit.errors.BadInputError` naming the file.

    Returns
    -------
    BodyDatabase
        With ``joints`` None (registered scans carry no ground-truth skeleton).
    """
    import trimesh

    template = template or load_template()
    folder = Path(folder)
    if not folder.is_dir():
        raise BadInputError(f"{folder}: not a folder of registered meshes")
    if units is not None and units not in _UNIT_SCALES:
        raise BadInputError(f"units must be one of {', '.join(_UNIT_SCALES)}, got {units!r}")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise BadInputError(
            f"{folder}: no meshes ({', '.join(MESH_SUFFIXES)}) found; put registered bodies there"
        )
    n_verts = template.n_verts
    bodies = []
    for path in files:
        try:
            mesh = trimesh.load(path, force="mesh", process=False, maintain_order=True)
            vertices = np.asarray(mesh.vertices, dtype=np.float64)
        except Exception as exc:  # trimesh raises many types for unreadable files
            raise BadInputError(f"{path}: cannot be read as a mesh ({type(exc).__name__}: {exc})") from None
        if len(vertices) not in (n_verts, 19158):
            raise BadInputError(
                f"{path}: has {len(vertices)} vertices; a body registered to the template has "
                f"{n_verts} (or 19158 with MakeHuman's helper geometry)"
            )
        vertices = vertices[:n_verts]
        if not np.all(np.isfinite(vertices)):
            bad = int(np.sum(~np.all(np.isfinite(vertices), axis=1)))
            raise BadInputError(f"{path}: {bad} vertices have NaN or infinite coordinates")
        height = float(np.ptp(vertices[:, 1]))
        scale = _UNIT_SCALES[units] if units else _detect_scale(height, path)
        bodies.append(vertices * scale)
    return BodyDatabase(
        vertices=np.stack(bodies), joints=None, tails=None, skeleton="game_engine",
        parameters=np.zeros((len(bodies), 0)), parameter_names=(),
        names=tuple(p.name for p in files), seed=None,
    )

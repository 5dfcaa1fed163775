"""A synthetic scan and the ground truth it was made from; its frames; the one-shot maker.

Frames
------
``true_vertices_model_frame`` and ``true_joints`` are in the model frame (metres, Y up, facing
+Z, as :mod:`scapekit.assets`). The scan file's frame is reached by turning by ``yaw`` about
the vertical (model Y) axis, then, for ``up="z"``, mapping model (x, y, z) to file
(x, -z, y) (Blender's convention: Z up, facing -Y: ``scapekit._units.UP_ROTATIONS["z"].T``),
then scaling to ``units``. :meth:`SyntheticScan.to_model_frame` undoes it.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import as_choice
from .._io import atomic_write_bytes, load_npz
from .._stage import Stage
from .._units import UNIT_SCALES, UP_ROTATIONS
from ..assets import Template, load_template
from ..errors import BadInputError
from .degradation import degrade
from .poses import pose_body, resolve_pose
from .retopology import retopologise

__all__ = ["SyntheticScan", "SyntheticTruth", "make_synthetic_scan", "load_truth", "model_to_file",
           "file_to_model"]

#: 2: the truth is a :class:`SyntheticTruth` stage (every field; ``parameter_names`` a tuple);
#: :func:`load_truth` still reads the schema-1 files written before.
SCHEMA_VERSION = 2
#: The units a synthetic scan can be written in (metres per unit, from scapekit._units).
UNITS = {u: UNIT_SCALES[u] for u in ("m", "dm", "cm", "mm")}
_STREAMS = ("pose", "yaw", "retopo", "degrade")


@dataclass(frozen=True)
class _TruthFields:
    """The ground truth of a synthetic scan, declared once: the fields :class:`SyntheticTruth`
    saves and :class:`SyntheticScan` holds beside its mesh (documented there)."""

    true_vertices_model_frame: np.ndarray
    true_joints: np.ndarray
    pose: np.ndarray
    body_rest: np.ndarray
    rest_joints: np.ndarray
    parameters: np.ndarray
    parameter_names: tuple[str, ...]
    seed: int
    units: str
    up: str
    yaw: float
    description: str = ""
    skeleton: str = "game_engine"


@dataclass(frozen=True)
class SyntheticTruth(_TruthFields, Stage, stage="synthetic_truth", schema=SCHEMA_VERSION):
    """What a synthetic scan was made from, without the scan mesh: the truth fields of
    :class:`SyntheticScan` (see there), saved by ``save`` / loaded by ``load``
    (:class:`scapekit._stage.Stage`: every field)."""


@dataclass(frozen=True, kw_only=True)
class SyntheticScan(_TruthFields):
    """A synthetic raw scan and the ground truth it was made from (construct it by keyword).

    Attributes
    ----------
    vertices : (n_scan_verts, 3) float array
        Scan vertices in the file's frame and ``units`` (see the module docstring).
    faces : (n_scan_faces, 3) int array
        Scan triangles, outward winding.
    true_vertices_model_frame : (n_verts, 3) float array
        The posed body in the template's topology, metres, model frame, before any yaw,
        re-topologising, noise or cropping.
    true_joints : (n_joints, 3) float array
        Posed bone heads (``game_engine`` rig), metres, model frame.
    pose : (n_joints, 3) float array
        θ: axis-angle rotation of each bone in its rest frame.
    body_rest : (n_verts, 3) float array
        The body in its rest pose, metres, model frame.
    rest_joints : (n_joints, 3) float array
        Rest-pose bone heads.
    parameters : (n_parameters,) float array
        The body's MakeHuman parameters (``parameter_names``).
    parameter_names : tuple of str
    seed : int
        The body is ``synthesize_bodies(1, seed)``; every random choice derives from it.
    units : str
        ``"m"``, ``"dm"``, ``"cm"`` or ``"mm"``.
    up : str
        ``"y"`` or ``"z"``.
    yaw : float
        Turn about the vertical, radians.
    description : str
    skeleton : str
    """

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def n_scan_verts(self) -> int:
        return len(self.vertices)

    def model_to_file(self, points: np.ndarray) -> np.ndarray:
        """Model-frame points (metres, Y up) -> this scan's file frame, ``(n, 3)`` -> ``(n, 3)``."""
        return model_to_file(points, self.yaw, self.up, self.units)

    def to_model_frame(self, points: np.ndarray | None = None) -> np.ndarray:
        """File-frame points (the scan's vertices by default) -> model frame, metres, Y up."""
        points = self.vertices if points is None else points
        return file_to_model(points, self.yaw, self.up, self.units)

    def write(self, path: str | os.PathLike) -> Path:
        """Write the scan mesh as PLY (binary) or OBJ, chosen by the suffix; atomic."""
        import trimesh

        path = Path(path)
        kind = path.suffix.lower().lstrip(".")
        if kind not in ("ply", "obj"):
            raise BadInputError(f"{path}: write a scan as .ply or .obj, not {path.suffix!r}")
        mesh = trimesh.Trimesh(self.vertices, self.faces, process=False)
        data = mesh.export(file_type=kind)
        return atomic_write_bytes(path, data.encode() if isinstance(data, str) else data)

    @property
    def truth(self) -> "SyntheticTruth":
        """The ground truth without the scan mesh (every :class:`SyntheticTruth` field)."""
        return SyntheticTruth(**{f.name: getattr(self, f.name) for f in dataclasses.fields(SyntheticTruth)})

    def save_truth(self, path: str | os.PathLike) -> Path:
        """Save the ground truth (not the scan mesh) as a scapekit ``.npz`` stage file
        (:class:`SyntheticTruth`; read it with :func:`load_truth` or ``SyntheticTruth.load``)."""
        return self.truth.save(path)


def load_truth(path: str | os.PathLike) -> dict:
    """Read a file written by :meth:`SyntheticScan.save_truth` into a dict of its fields (the
    fields of :class:`SyntheticTruth`); files of the schema before (1) are read too."""
    try:
        truth = SyntheticTruth.load(path)
    except BadInputError:
        legacy = _truth_schema_1(path)
        if legacy is None:
            raise
        return legacy
    return {f.name: getattr(truth, f.name) for f in dataclasses.fields(truth)}


def _truth_schema_1(path) -> dict | None:
    """A truth file of schema 1 (the same fields; names a list, yaw and seed also members)."""
    try:
        header, arrays = load_npz(path, "synthetic_truth", 1)
    except BadInputError:
        return None
    arrays.pop("yaw", None), arrays.pop("seed", None)
    header.pop("stage"), header.pop("schema_version")
    return {**header, **arrays, "parameter_names": tuple(header["parameter_names"])}


def model_to_file(points, yaw: float, up: str, units: str) -> np.ndarray:
    """Model frame -> a file frame: turn by ``yaw`` about Y, then ``up``, then ``units``.

    Parameters
    ----------
    points : (n, 3) float array
        Metres, Y up.
    yaw : float
        Radians, counter-clockwise seen from above.
    up : {"y", "z"}
    units : {"m", "dm", "cm", "mm"}

    Returns
    -------
    (n, 3) float array
    """
    return np.asarray(points, dtype=float) @ _file_matrix(yaw, up, units).T


def file_to_model(points, yaw: float, up: str, units: str) -> np.ndarray:
    """Inverse of :func:`model_to_file`."""
    return np.asarray(points, dtype=float) @ np.linalg.inv(_file_matrix(yaw, up, units)).T


def _file_matrix(yaw: float, up: str, units: str) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return UP_ROTATIONS[up].T @ turn / UNITS[units]


def _streams(seed: int) -> dict[str, np.random.Generator]:
    """One independent generator per random step, so options do not shift each other's draws."""
    children = np.random.SeedSequence(seed).spawn(len(_STREAMS))
    return {name: np.random.default_rng(child) for name, child in zip(_STREAMS, children)}



def make_synthetic_scan(seed: int, *, pose="rest", target_verts: int = 100_000,
                        noise_mm: float = 0.0, holes: int = 0, crop_soles_mm: float = 0.0,
                        yaw: float | None = None, units: str = "m", up: str = "y",
                        template: Template | None = None) -> SyntheticScan:
    """A raw-looking scan of a known body, in a pose, with its ground truth.

    Steps: body ``synthesize_bodies(1, seed)`` -> pose by LBS on its own skeleton ->
    refine to ``target_verts`` -> jitter and snap to the true surface -> Delaunay flips
    (see the module docstring) -> Gaussian noise along the normals -> holes -> cropped
    soles -> turn by ``yaw`` -> ``up`` axis -> ``units``. Deterministic by ``seed``.

    Parameters
    ----------
    seed : int
        Body and every random choice. Use seeds ≥ 1000 for bodies held out of the model's
        database (seed 0).
    pose : {"rest", "t-pose", "mild"} or (n_joints, 3) float array
        ``"mild"`` draws :func:`random_mild_pose`; an array is θ (axis-angle per bone).
    target_verts : int
        Vertex count before holes and cropping remove some (at least the template's 13,380).
    noise_mm : float
        Standard deviation of the Gaussian noise along the vertex normals, millimetres.
    holes : int
        Number of holes, patches 2–5 cm in radius, none on the head.
    crop_soles_mm : float
        Faces with a vertex lower than this above the floor (the lowest true vertex) go.
    yaw : float or None
        Turn about the vertical, radians; random in [-π, π) when None.
    units : {"m", "dm", "cm", "mm"}
    up : {"y", "z"}
    template : Template, optional

    Returns
    -------
    SyntheticScan

    Examples
    --------
    >>> from scapekit.synthetic import make_synthetic_scan
    >>> scan = make_synthetic_scan(1000, target_verts=20_000, units="mm", up="z")
    >>> scan.vertices.shape
    (20000, 3)
    >>> bool(1200 < np.ptp(scan.vertices[:, 2]) < 2200)  # Z up, millimetres
    True
    """
    from ..database import synthesize_bodies

    template = template or load_template()
    as_choice(units, UNITS, "units")
    as_choice(up, ("y", "z"), "up")
    if target_verts < template.n_verts:
        raise BadInputError(f"target_verts should be at least {template.n_verts}, got {target_verts}")
    if noise_mm < 0 or crop_soles_mm < 0 or holes < 0:
        raise BadInputError("noise_mm, crop_soles_mm and holes should not be negative")
    rng = _streams(seed)

    db = synthesize_bodies(1, seed=seed, template=template)
    rig = template.skeleton(db.skeleton)
    theta, pose_name = resolve_pose(pose, template, rng["pose"])
    body, rest_joints = db.vertices[0], db.joints[0]
    true_vertices, true_joints = pose_body(body, rest_joints, db.tails[0], theta, template,
                                           db.skeleton)
    yaw = float(rng["yaw"].uniform(-np.pi, np.pi)) if yaw is None else float(yaw)

    vertices, faces = retopologise(true_vertices, template.faces, target_verts, rng["retopo"])
    vertices, faces = degrade(vertices, faces, rng["degrade"], noise_mm=noise_mm, holes=holes,
                              crop_soles_mm=crop_soles_mm, floor=true_vertices[:, 1].min(),
                              head=true_joints[rig.index("head")])

    description = (f"seed {seed}, {pose_name}, {len(vertices)} verts, noise {noise_mm:g} mm, "
                   f"{holes} holes, soles cropped {crop_soles_mm:g} mm, "
                   f"yaw {np.degrees(yaw):.1f}°, {units}, {up.upper()} up")
    return SyntheticScan(
        vertices=model_to_file(vertices, yaw, up, units), faces=faces.astype(np.int64),
        true_vertices_model_frame=true_vertices, true_joints=true_joints, pose=theta,
        body_rest=body, rest_joints=rest_joints,
        parameters=db.parameters[0], parameter_names=db.parameter_names, seed=int(seed),
        units=units, up=up, yaw=yaw, description=description, skeleton=db.skeleton,
    )


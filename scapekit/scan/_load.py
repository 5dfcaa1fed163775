"""Loading a 3D scan of a person and bringing it into the model frame.

The fitting stage (§4.3 of Feng et al., the scan Y = {Z, F}) wants the scan where the model
lives: metres, Y up, soles on y = 0, centred over the origin. Scan files come in any unit and
with Y or Z up, so :func:`load_scan` reads the file through trimesh *without processing it*,
detects the unit and the up axis from the geometry (or takes them from the caller), and
records the one similarity transform it applies as a :class:`ScanFrame`. The file's own mesh,
texture and vertex colours are kept untouched for the export stage.

How the up axis is found
------------------------
1. The long axis. A standing person is taller than wide or deep, so the up axis is Y or Z,
   whichever has the larger extent. X is not compared with them: in a T-pose the arm span
   along X is about the body's height (often a few per cent more), and every common scanner
   convention (Y up or Z up) puts the arms along X. X is taken only when its extent is over
   1.3 times both others (a body lying along X).
2. The sign: the head end is the compact end. The slab of the last 10 % of the long axis at
   the head end holds one blob, the top of the head (about 8 cm RMS about its centre); the
   slab at the feet end holds two feet, apart and each a foot long. The ratio of the two
   slabs' horizontal spreads (area-weighted RMS distance from the slab's centre; points
   weigh alike in a point cloud) says which end is the head. Measured feet-end / head-end
   ratios: template 3.1, 30 synthetic bodies 2.5-3.0, template with 1 cm noise 3.4, as a
   30 % point subsample 3.5, with a 10x denser head 3.5, T-posed 2.0, feet pulled together
   1.4, cropped above the ankles 2.7, the knees 2.0, mid-thigh 1.9, below the head 1.7,
   below the neck 1.5; the same with Y up, Z up and either upside down.
   Limits: arms raised so the hands are level with the head fool it (1 / 1.4: the top slab
   holds hands and head; arms straight up pass again at 1.7); a floor patch wider than the
   body is tall makes a horizontal axis the longest; sitting or kneeling people and stray
   points far from the body are untested. Within 10 % of a tie :func:`load_scan` refuses to
   guess. Pass ``up=`` in all these cases.

How the unit is found
---------------------
The body's extent along the up axis must be a human height, 1.0–2.3 m (a cropped or kneeling
scan can be 1.0 m). The first of m, cm, mm, dm, in (inches) and km (a warning: an exporter's
scale gone wrong) that makes it one is taken;
the ranges do not overlap, so at most one fits. Children under 1.0 m need ``units=``.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._units import UNIT_SCALES, UP_ROTATIONS
from ..errors import BadInputError
from ..geometry.triangle_normals import _cross_products
from ..geometry.usable_faces import _usable_faces
from ..geometry.vertex_normals import _vertex_normals

__all__ = ["Scan", "ScanFrame", "load_scan", "SUPPORTED_SUFFIXES", "UNIT_SCALES"]

SUPPORTED_SUFFIXES = {".obj": "obj", ".ply": "ply", ".stl": "stl", ".off": "off",
                      ".glb": "glb", ".gltf": "gltf"}
HUMAN_HEIGHT_M = (1.0, 2.3)
MIN_FACES = 100  # below this a mesh cannot be a body scan (the template has 26,756)
MIN_POINTS = 100

_END_SLAB = 0.10  # fraction of the long axis in each end slab of the head/feet cue
_TIE = 1.10  # spread ratios closer to 1 than this are refused as a guess
_X_DOMINANCE = 1.3  # X is the long axis only when this much longer than Y and Z
_DUST_SHARE = 0.01  # a loose piece with less than this share of the surface is scanner dust
_FIGURE_SHARE = 0.2  # pieces with more than this share, apart and as long as the scan, are figures
_FLIPPED = -0.2  # normalised outwardness below this: the mesh is wound inside out

@dataclass(frozen=True, eq=False)
class ScanFrame:
    """A similarity transform from a scan file's frame into the model frame.

    ``to_model(p) = scale * p @ rotation.T + translation``, with ``to_scan`` its inverse.

    Attributes
    ----------
    scale : float
        Metres per file unit (0.01 for a scan in centimetres).
    rotation : (3, 3) float array
        Proper rotation taking the file's up axis onto +Y; a signed permutation (yaw about
        the up axis is left for fitting to find).
    translation : (3,) float array
        Metres, applied after scaling and rotating: puts the scan's lowest point on y = 0 and
        its surface centroid over x = z = 0.
    """

    scale: float
    rotation: np.ndarray
    translation: np.ndarray

    @property
    def matrix(self) -> np.ndarray:
        """The (4, 4) homogeneous matrix of ``to_model``."""
        out = np.eye(4)
        out[:3, :3] = self.scale * self.rotation
        out[:3, 3] = self.translation
        return out

    def to_model(self, points) -> np.ndarray:
        """File coordinates ``(..., 3)`` to model-frame metres ``(..., 3)``."""
        points = np.asarray(points, dtype=np.float64)
        return self.scale * (points @ self.rotation.T) + self.translation

    def to_scan(self, points) -> np.ndarray:
        """Model-frame metres ``(..., 3)`` back to file coordinates ``(..., 3)``."""
        points = np.asarray(points, dtype=np.float64)
        return ((points - self.translation) @ self.rotation) / self.scale


@dataclass(frozen=True, eq=False)
class Scan:
    """A body scan in the model frame (metres, Y up, soles on y = 0), with its file's mesh.

    Attributes
    ----------
    path : Path
        The file read.
    vertices : (n_scan_verts, 3) float array
        Metres, model frame: ``frame.to_model(mesh.vertices)``. Same count and order as
        ``mesh.vertices``.
    faces : (n_scan_faces, 3) int array
        Triangles as in the file (quads and polygons split by trimesh); (0, 3) for a point
        cloud.
    normals : (n_scan_verts, 3) float array
        Unit vertex normals in the model frame, area-weighted from the faces; vertices at
        identical positions (UV seams, STL's one-vertex-per-corner) share one normal. A
        triangle repeated (in either winding) counts once, zero-area triangles not at all,
        and a mesh wound inside out gets its normals turned outward (see ``warnings``). Zero
        where no face touches a vertex, so all zero for a point cloud.
    frame : ScanFrame
        The one transform from the file's frame into the model frame.
    units : str
        The file's unit: ``"m"``, ``"cm"``, ``"mm"``, ``"dm"``, ``"in"`` or ``"km"``.
    up : str
        The file's axis that points up: ``"y"``, ``"-y"``, ``"z"``, ``"-z"``, ``"x"``, ``"-x"``.
    detected : dict
        How ``units`` and ``up`` were chosen: ``"units"`` and ``"up"`` are ``"detected"`` or
        ``"given"``; ``"extents"`` the (x, y, z) extents in file units; ``"end_spread_ratio"``
        the head/feet cue (feet-end over head-end spread, > 1.1 when the sign of ``up`` was
        detected, None when ``up`` was given).
    mesh : trimesh.Trimesh or trimesh.PointCloud
        The geometry as trimesh read it, in the file's own frame and units (a scene's node
        transforms applied), with its visual, for export. Never modified.
    uvs : (n_scan_verts, 2) float array or None
        Texture coordinates of a textured scan.
    vertex_colors : (n_scan_verts, 4) uint8 array or None
        RGBA colours of a scan coloured per vertex.
    texture : PIL.Image.Image or None
        The base-colour texture image of a textured scan.
    is_point_cloud : bool
        True when the file holds points and no faces.
    warnings : tuple of str
        One line per defect the loader found and worked around (the command line prints
        them): scanner dust (loose pieces), duplicate vertices or triangles, zero-area
        triangles, non-manifold edges, inside-out winding, a unit as unusual as kilometres,
        a texture or material file the OBJ names but that is missing, a skeleton already in
        the file (ignored), a point cloud (no faces). Empty for a clean mesh.
    """

    path: Path
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    frame: ScanFrame
    units: str
    up: str
    detected: dict = field(repr=False)
    mesh: Any = field(repr=False)
    uvs: np.ndarray | None = field(repr=False, default=None)
    vertex_colors: np.ndarray | None = field(repr=False, default=None)
    texture: Any = field(repr=False, default=None)
    is_point_cloud: bool = False
    warnings: tuple[str, ...] = ()

    @property
    def n_scan_verts(self) -> int:
        return len(self.vertices)

    @property
    def n_scan_faces(self) -> int:
        return len(self.faces)

    @property
    def height(self) -> float:
        """Extent along Y in metres (the body's height when standing)."""
        return float(np.ptp(self.vertices[:, 1]))


def load_scan(path: str | os.PathLike, *, units: str | None = None, up: str | None = None,
              max_faces: int = 3_000_000) -> Scan:
    """Read a scan (OBJ, PLY, STL, OFF, GLB or glTF) and bring it into the model frame.

    The file is opened read-only and parsed by trimesh with ``process=False``: no vertex is
    merged, moved or dropped by processing. What trimesh's readers themselves do is kept:
    STL has one vertex per triangle corner; an OBJ vertex with several UVs (or normals) is
    split into one vertex per UV along texture seams, as a per-vertex UV mesh must, and OBJ
    vertices no face uses are dropped. A file with several meshes (a glTF scene, an OBJ with
    several materials) becomes one mesh with the scene's node transforms applied; trimesh
    packs their textures into one atlas, keeping UVs and texture. Point clouds beside meshes
    in one scene are left out.

    What can be worked around is, and said in ``Scan.warnings``: loose specks around the
    body (scanner dust; the fit's robust pairing down-weights them), duplicate vertices and
    triangles, zero-area triangles, non-manifold edges, a mesh wound inside out (its normals
    are turned outward; the file's faces are not touched), a scan in kilometres, an OBJ
    whose material or texture file is missing (loaded untextured), a skeleton already in a
    glTF (ignored: scapekit rigs the mesh anew).

    Parameters
    ----------
    path : str or path-like
        The scan file. Names with spaces or non-ASCII characters are fine.
    units : {"m", "cm", "mm", "dm", "in", "km"}, optional
        The file's unit. Detected from the body's height (1.0–2.3 m) when omitted.
    up : {"y", "-y", "z", "-z", "x", "-x"}, optional
        The file axis pointing from the feet to the head. Detected when omitted: the longer
        of Y and Z, its sign from which end is compact (the head); see the module docstring.
    max_faces : int
        Refuse meshes with more triangles than this (decimate them first). A PLY, OFF or
        binary STL header, or an OBJ's face lines, that declare more are refused before the
        file is parsed.

    Returns
    -------
    Scan
        ``vertices`` in metres, Y up, lowest point on y = 0, surface centroid over
        x = z = 0; ``mesh`` untouched in the file's frame.

    Raises
    ------
    BadInputError
        One line naming the file: missing or empty file, unsupported type, content of
        another format than the name says (rename it), unreadable or truncated data, NaN /
        infinite coordinates, faces past the vertex array, fewer than 100 faces (or points),
        more than ``max_faces`` faces, several body-sized pieces side by side (two people),
        a height that is human in none of the units (pass ``units=``), or no clear head end
        (pass ``up=``).

    Examples
    --------
    >>> import tempfile, trimesh
    >>> from pathlib import Path
    >>> from scapekit.assets import load_template
    >>> t = load_template()
    >>> file = Path(tempfile.mkdtemp()) / "body.ply"
    >>> _ = trimesh.Trimesh(t.vertices * 100, t.faces, process=False).export(file)  # cm
    >>> scan = load_scan(file)
    >>> scan.units, scan.up, round(scan.height, 3)
    ('cm', 'y', 1.666)
    >>> bool(np.allclose(scan.frame.to_scan(scan.vertices), t.vertices * 100))
    True
    """
    path = Path(path)
    units = _check_choice(units, UNIT_SCALES, "units")
    up = _check_choice(None if up is None else str(up).lower().lstrip("+"), UP_ROTATIONS, "up")
    if isinstance(max_faces, bool) or not isinstance(max_faces, (int, np.integer)) or max_faces < 1:
        raise BadInputError(f"max_faces must be a positive whole number, got {max_faces!r}")

    file_type = _check_file(path)
    _check_declared_faces(path, file_type, max_faces)
    with _parser_failures(path, file_type):  # trimesh's readers, and the arrays they compute lazily
        mesh = _read(path, file_type)
        is_point_cloud = not hasattr(mesh, "faces")
        points = np.asarray(mesh.vertices, dtype=np.float64)
        faces = (np.zeros((0, 3), dtype=np.int64) if is_point_cloud
                 else np.array(mesh.faces, dtype=np.int64))  # a copy: mesh stays as read
        uvs, colors, texture = _visual_arrays(mesh, len(points))
    _check_geometry(path, points, faces, is_point_cloud, max_faces)
    uvs, texture, texture_warnings = _usable_texture(path, uvs, texture)
    welded = _weld(points)
    # STL has one vertex per corner, a textured mesh one per UV at seams: duplicates by design
    surface, cross, warnings = _surface(path, points, faces, welded,
                                        warn_duplicates=file_type != "stl" and uvs is None)
    warnings.extend(texture_warnings)
    if not is_point_cloud and len(surface) < MIN_FACES:
        raise BadInputError(
            f"{path}: only {len(surface)} of its {len(faces)} triangles have an area (the others "
            "are flat or repeats); that is no body surface: the file is corrupt, export the scan again"
        )
    if is_point_cloud:
        warnings.append(f"{path}: holds points and no faces: it can be fitted (without normals) "
                        "but not rigged or reshaped")
    weights = _vertex_areas(points, surface, cross)
    extents = np.ptp(points, axis=0)
    detected: dict[str, Any] = {
        "units": "given" if units else "detected",
        "up": "given" if up else "detected",
        "extents": tuple(float(e) for e in extents),
        "end_spread_ratio": None,
    }
    if up is None:
        up, detected["end_spread_ratio"] = _detect_up(path, points, weights)
    axis = "xyz".index(up[-1])
    if units is None:
        units = _detect_units(path, float(extents[axis]), up)
        if units == "km":
            warnings.append(f"{path}: the scan is in kilometres ({extents[axis]:.4g} km tall), an "
                            "unusual unit; scaled to metres (pass units= if that is wrong)")

    scale, rotation = UNIT_SCALES[units], UP_ROTATIONS[up]
    rotated = scale * (points @ rotation.T)
    centre = weights @ rotated / weights.sum()
    translation = np.array([-centre[0], -rotated[:, 1].min(), -centre[2]])
    frame = ScanFrame(scale=float(scale), rotation=rotation.copy(), translation=translation)
    vertices = rotated + translation
    # a proper rotation and a positive scale turn file-frame face normals into model-frame ones
    normals = (np.zeros_like(vertices) if is_point_cloud
               else _shared_normals(points, welded, surface, rotation))
    if _outwardness(points, surface, cross, weights) < _FLIPPED:
        normals = -normals
        warnings.append(f"{path}: the triangles are wound inside out (normals point into the body); "
                        "their normals were turned outward for fitting (the file is unchanged)")

    if file_type == "obj":
        missing = _missing_obj_files(path)
        if missing:
            texture = None  # trimesh stands in a placeholder image
            warnings.extend(f"{path}: {what} is missing; the scan is loaded without its texture"
                            for what in missing)
    elif file_type in ("glb", "gltf"):
        warnings.extend(_gltf_skins(path))
    for array in (vertices, faces, normals, frame.rotation, frame.translation, uvs, colors):
        if array is not None:
            array.setflags(write=False)
    return Scan(path=path, vertices=vertices, faces=faces, normals=normals, frame=frame,
                units=units, up=up, detected=detected, mesh=mesh, uvs=uvs,
                vertex_colors=colors, texture=texture, is_point_cloud=is_point_cloud,
                warnings=tuple(warnings))


def _check_choice(value, choices, name):
    if value is None:
        return None
    key = str(value).lower()
    if key not in choices:
        raise BadInputError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return key


def _check_file(path: Path) -> str:
    """The trimesh file type of ``path``, after checking it is a non-empty supported file."""
    if not path.exists():
        raise BadInputError(f"{path}: no such file; check the path")
    if not path.is_file():
        raise BadInputError(f"{path}: is not a file; pass the scan file itself")
    suffix = path.suffix.lower()
    content = _sniff(path)
    if suffix not in SUPPORTED_SUFFIXES:
        kind = f"'{path.suffix}'" if path.suffix else "no extension"
        hint = (f"; its content looks like {_KIND[content]}: rename it to {path.stem}.{content}"
                if content else "")
        raise BadInputError(
            f"{path}: unsupported file type ({kind}); scapekit reads scans as "
            f"{', '.join(SUPPORTED_SUFFIXES)}{hint}"
        )
    if path.stat().st_size == 0:
        raise BadInputError(f"{path}: file is empty (0 bytes); export the scan again")
    file_type = SUPPORTED_SUFFIXES[suffix]
    if content and content != file_type:
        raise BadInputError(
            f"{path}: the content is {_KIND[content]}, not {_KIND[file_type]} as the name says; "
            f"rename it to {path.stem}.{content}"
        )
    return file_type


_KIND = {"obj": "OBJ", "ply": "PLY", "stl": "STL", "off": "OFF", "glb": "GLB", "gltf": "glTF"}
_OBJ_KEYWORDS = (b"v ", b"vt ", b"vn ", b"f ", b"o ", b"g ", b"s ", b"mtllib ", b"usemtl ")


def _sniff(path: Path) -> str | None:
    """The format the file's first bytes clearly name, or None when they name none."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as handle:
            head = handle.read(4096)
    except OSError:
        return None
    if head.startswith(b"glTF"):
        return "glb"
    if re.match(rb"ply\r?\n", head):
        return "ply"
    if len(head) >= 84 and size == 84 + 50 * struct.unpack("<I", head[80:84])[0]:
        return "stl"  # binary STL (its 80-byte header may itself begin with "solid")
    if re.match(rb"\s*solid\b", head):
        return "stl"
    if re.match(rb"\s*[A-Z]*OFF\s", head):  # OFF, COFF, NOFF ...
        return "off"
    text = head.lstrip()
    if text.startswith(b"{") and (b'"asset"' in head or b'"accessors"' in head):
        return "gltf"
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith(b"#"):
            return "obj" if line.startswith(_OBJ_KEYWORDS) else None
    return None


def _check_declared_faces(path: Path, file_type: str, max_faces: int) -> None:
    """Refuse, before parsing, a file whose header (or OBJ face lines) says it is too big."""
    declared = None
    try:
        with open(path, "rb") as handle:
            if file_type == "ply":
                head = handle.read(1 << 16)
                end = head.find(b"end_header")
                match = re.search(rb"^element\s+face\s+(\d+)", head[: max(end, 0)], re.M)
                declared = int(match.group(1)) if match else None
            elif file_type == "off":
                words = [w for line in handle.read(1 << 16).splitlines()
                         for w in line.split(b"#")[0].split()]
                if words and words[0].endswith(b"OFF"):
                    words = words[1:]
                declared = int(words[1]) if len(words) > 1 else None
            elif file_type == "stl":
                head = handle.read(84)
                n = struct.unpack("<I", head[80:84])[0] if len(head) == 84 else -1
                declared = n if path.stat().st_size == 84 + 50 * n else None
            elif file_type == "obj":
                declared, tail = 0, b"\n"
                while chunk := handle.read(1 << 24):
                    declared += (tail + chunk).count(b"\nf ")
                    tail = chunk[-2:]
    except (OSError, ValueError, struct.error):
        return  # the parser will say what is wrong
    if declared is not None and declared > max_faces:
        raise _too_many_faces(path, declared, max_faces)


def _too_many_faces(path, n_faces, max_faces):
    return BadInputError(
        f"{path}: {n_faces:,} triangles is more than max_faces={max_faces:,}; decimate the "
        "scan (e.g. Blender's Decimate modifier or MeshLab's quadric edge collapse) or raise "
        "max_faces (--max-faces on the command line)"
    )


def _read(path: Path, file_type: str):
    """The file's geometry as one trimesh Trimesh or PointCloud (scene transforms applied)."""
    import trimesh

    try:
        handle = open(path, "rb")  # read-only; the resolver finds .mtl, textures, .bin
    except OSError as exc:
        raise BadInputError(
            f"{path}: cannot be opened ({exc.strerror}); check its permissions"
        ) from None
    with handle:
        scene = trimesh.load_scene(handle, file_type=file_type, process=False,
                                   resolver=trimesh.resolvers.FilePathResolver(str(path)))
    nodes = scene.graph.nodes_geometry
    if len(nodes) == 1:
        transform, name = scene.graph[nodes[0]]
        geometry = scene.geometry[name]
        parts = [geometry] if np.allclose(transform, np.eye(4)) else scene.dump()
    else:
        parts = scene.dump()
    meshes = [g for g in parts if isinstance(g, trimesh.Trimesh) and len(g.faces)]
    clouds = [g for g in parts if isinstance(g, trimesh.PointCloud) and len(g.vertices)]
    if len(meshes) > 1:
        return trimesh.util.concatenate(meshes)
    if meshes:
        return meshes[0]
    if len(clouds) > 1:
        colored = all(c.visual.kind == "vertex" for c in clouds)
        colors = np.vstack([c.colors for c in clouds]) if colored else None
        return trimesh.PointCloud(np.vstack([c.vertices for c in clouds]), colors=colors)
    if clouds:
        return clouds[0]
    if len(parts) == 1 and isinstance(parts[0], trimesh.Trimesh) and len(parts[0].vertices):
        only = parts[0]  # a mesh whose face list is empty: its vertices are a point cloud
        colors = only.visual.vertex_colors if only.visual.kind == "vertex" else None
        return trimesh.PointCloud(only.vertices, colors=colors)
    kind = _KIND[file_type]
    raise BadInputError(
        f"{path}: no vertices could be read; the file may be truncated, empty of geometry or "
        f"not really {kind}; export the scan again"
    )


@contextlib.contextmanager
def _parser_failures(path: Path, file_type: str):
    """Turn whatever a reader raises on bad data into one :class:`BadInputError` naming the file.

    The one place a parser's failure becomes the user's error: trimesh's readers (and the
    arrays a trimesh geometry computes on first use) raise ``ValueError``, ``IndexError``,
    ``KeyError``, ``struct.error``, NumPy casting errors ... on truncated or damaged files. What
    they return is then checked by :func:`_check_geometry`; the loader's own analysis, which
    runs on checked arrays, is not covered (a failure there is scapekit's bug, not the file's).
    """
    kind = _KIND[file_type]
    try:
        yield
    except BadInputError:
        raise
    except MemoryError:
        raise BadInputError(
            f"{path}: reading it ran out of memory (a damaged header can declare more data than the "
            f"file holds); export the scan again, or decimate it if it really is that large"
        ) from None
    except Exception as exc:  # trimesh's readers raise many types on bad data
        detail = " ".join(str(exc).split())[:160] or type(exc).__name__
        if isinstance(exc, IndexError) and "out of bounds" in detail:
            raise BadInputError(
                f"{path}: a face refers to a vertex outside the vertex list ({detail}); "
                "the file is corrupt; export the scan again"
            ) from None
        raise BadInputError(
            f"{path}: cannot be read as {kind} ({type(exc).__name__}: {detail}); the file may be "
            f"truncated or not really {kind}; export the scan again"
        ) from None


def _usable_texture(path, uvs, texture):
    """``(uvs, texture, warnings)``: texture coordinates that are not finite, and a texture
    image that cannot be decoded (PIL decodes on first use: the export would fail on it), are
    dropped with a warning; the scan loads untextured, as when its texture file is missing."""
    warnings = []
    if uvs is not None and (uvs.ndim != 2 or uvs.shape[1] != 2 or not np.isfinite(uvs).all()):
        what = (f"{int(np.count_nonzero(~np.isfinite(uvs).all(axis=1))):,} texture coordinates are "
                "NaN or infinite" if uvs.ndim == 2 and uvs.shape[1] == 2
                else f"its texture coordinates are not (u, v) pairs (shape {uvs.shape})")
        warnings.append(f"{path}: {what}; the scan is loaded without its texture (export it again "
                        "to keep the texture)")
        return None, None, warnings
    if texture is not None:
        try:
            texture.load()
        except Exception as exc:  # PIL's decoders raise OSError, SyntaxError, ValueError ... on bad data
            detail = " ".join(str(exc).split())[:120] or type(exc).__name__
            warnings.append(f"{path}: its texture image cannot be decoded ({detail}); the scan is "
                            "loaded without its texture (export it again to keep the texture)")
            texture = None
    return uvs, texture, warnings


def _check_geometry(path, points, faces, is_point_cloud, max_faces):
    if points.ndim != 2 or points.shape[1] != 3:
        raise BadInputError(
            f"{path}: its vertices are not 3D points (read as an array of shape {points.shape}); "
            "the file is corrupt or truncated; export the scan again"
        )
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise BadInputError(
            f"{path}: its faces are not triangles (read as an array of shape {faces.shape}); "
            "the file is corrupt or truncated; export the scan again"
        )
    if len(points) == 0:
        raise BadInputError(f"{path}: holds no vertices; export the scan again")
    bad = int(np.count_nonzero(~np.isfinite(points).all(axis=1)))
    if bad:
        raise BadInputError(
            f"{path}: {bad} of {len(points)} vertices have NaN or infinite coordinates; "
            "repair or export the scan again"
        )
    if len(faces) and (faces.min() < 0 or faces.max() >= len(points)):
        worst = int(faces.max()) if faces.max() >= len(points) else int(faces.min())
        raise BadInputError(
            f"{path}: a face refers to vertex {worst}, outside the vertex list (0 to "
            f"{len(points) - 1}); the file is corrupt; export the scan again"
        )
    if is_point_cloud:
        if len(points) < MIN_POINTS:
            raise BadInputError(
                f"{path}: {len(points)} points is too small to be a body scan "
                f"(at least {MIN_POINTS}); check that this is the right file"
            )
    elif len(faces) < MIN_FACES:
        raise BadInputError(
            f"{path}: {len(faces)} triangles is too small to be a body scan "
            f"(at least {MIN_FACES}); check that this is the right file"
        )
    if len(faces) > max_faces:
        raise _too_many_faces(path, len(faces), max_faces)
    if not np.ptp(points, axis=0).any():
        raise BadInputError(f"{path}: all {len(points)} vertices are at one point; not a body scan; check that this is the right file")


def _vertex_areas(points, faces, cross):
    """Surface weight of each vertex: a third of its triangles' areas (1 per point for clouds)."""
    if len(faces):
        third = np.linalg.norm(cross, axis=1) / 6.0
        weights = np.bincount(faces.ravel(), weights=np.repeat(third, 3), minlength=len(points))
        if weights.sum() > 0:
            return weights
    return np.ones(len(points))


def _end_spread(points, weights, axis, inside):
    """Area-weighted RMS distance from their centre of the slab's points, across ``axis``."""
    across = np.delete(points[inside], axis, axis=1)
    w = weights[inside]
    if w.sum() <= 0:
        return 0.0
    centre = w @ across / w.sum()
    return float(np.sqrt(w @ np.sum((across - centre) ** 2, axis=1) / w.sum()))


def _detect_up(path, points, weights):
    """The file's up axis and the feet-end / head-end spread ratio that chose its sign."""
    extents = np.ptp(points, axis=0)
    if extents[0] > _X_DOMINANCE * max(extents[1], extents[2]):
        axis = 0
    else:
        axis = 1 if extents[1] >= extents[2] else 2
    height = points[:, axis]
    low, high = height.min(), height.max()
    slab = _END_SLAB * (high - low)
    spread_low = _end_spread(points, weights, axis, height <= low + slab)
    spread_high = _end_spread(points, weights, axis, height >= high - slab)
    name = "xyz"[axis]
    small, large = sorted((spread_low, spread_high))
    if small <= 0 or large < _TIE * small:
        raise BadInputError(
            f"{path}: cannot tell the head end from the feet end along {name} (end spreads "
            f"{spread_low:.3g} and {spread_high:.3g} file units); pass up='{name}' or up='-{name}'"
        )
    ratio = spread_low / spread_high
    return (name if ratio > 1 else f"-{name}"), float(max(ratio, 1 / ratio))


def _detect_units(path, height, up):
    lo, hi = HUMAN_HEIGHT_M
    for unit, scale in UNIT_SCALES.items():
        if lo <= height * scale <= hi:
            return unit
    raise BadInputError(
        f"{path}: the body is {height:.4g} units tall along {up}, which is no human height "
        f"({lo:.1f}-{hi:.1f} m) in {', '.join(UNIT_SCALES)}; pass units= (or up= if {up} is not up)"
    )


def _weld(points):
    """``(inverse, n_unique)``: each vertex's index among the bit-identical positions."""
    bits = np.ascontiguousarray(points, dtype=np.float64).view(np.uint64).reshape(-1, 3)
    key = _mix(_mix(_mix(bits[:, 0]) ^ bits[:, 1]) ^ bits[:, 2])
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    if not np.array_equal(points[first[inverse]], points):  # a hash collision: exact path
        _, first, inverse = np.unique(points, axis=0, return_index=True, return_inverse=True)
    return inverse.ravel(), len(first)


def _shared_normals(points, welded, faces, rotation):
    """Unit area-weighted vertex normals in the model frame, one per set of vertices at
    bit-identical positions (``welded`` is :func:`_weld`'s): the normals of the welded mesh.

    The positions are only turned (``rotation`` has exact 0/±1 entries), not scaled, so the
    face cross products are the file frame's, turned: normals do not depend on the unit.
    """
    inverse, n_unique = welded
    unique = np.empty((n_unique, 3))
    unique[inverse] = points
    # the loader checked points and faces already: the unchecked kernel
    return _vertex_normals(unique @ rotation.T, inverse[faces])[inverse]


def _surface(path, points, faces, welded, warn_duplicates):
    """``(faces, cross, warnings)``: the triangles that make the surface, their edge cross
    products (``(v1 - v0) x (v2 - v0)``), and one warning per defect worked around.

    Zero-area triangles and repeats (the same three welded corners, in either winding) are
    left out of the returned faces (which normals and area weights use); duplicate
    vertices, non-manifold edges and loose specks are reported. Several body-sized pieces
    side by side (two people) are refused: no fit of one body can explain them.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    warnings = []
    inverse, n_unique = welded
    if warn_duplicates and n_unique < len(points):
        warnings.append(f"{path}: {len(points) - n_unique:,} vertices repeat others at the same "
                        "position (an unwelded mesh); each such set shares one normal")
    if not len(faces):
        return faces, np.zeros((0, 3)), warnings
    corners = inverse[faces]
    cross = _cross_products(points, faces)
    # the rig's rule (scapekit.geometry.usable_faces): no area, or two corners at one position
    # (then their edge is exactly zero, so the area test catches welded repeats too)
    flat = ~_usable_faces(points, faces, cross)
    if flat.any():
        warnings.append(f"{path}: {int(flat.sum()):,} triangles have zero area (a repeated corner or "
                        "three points in a line); they are ignored")
    good = np.flatnonzero(~flat)
    sorted_corners = np.sort(corners[good], axis=1)
    bits = sorted_corners.astype(np.uint64)
    _, first, again = np.unique(_mix(_mix(_mix(bits[:, 0]) ^ bits[:, 1]) ^ bits[:, 2]),
                                return_index=True, return_inverse=True)
    if not np.array_equal(sorted_corners[first[again.ravel()]], sorted_corners):  # a collision
        _, first = np.unique(sorted_corners, axis=0, return_index=True)
    keep = good[np.sort(first)]
    if len(keep) < len(good):
        warnings.append(f"{path}: {len(good) - len(keep):,} duplicate triangles (the same three "
                        "corners, in either winding); each is counted once")
    tri = corners[keep]
    pairs = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    _, uses = np.unique(pairs[:, 0] * n_unique + pairs[:, 1], return_counts=True)
    if (uses > 2).any():
        warnings.append(f"{path}: {int((uses > 2).sum()):,} edges are shared by more than two "
                        "triangles (non-manifold); fitting and rigging cope with them")

    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n_unique, n_unique))
    _, labels = connected_components(graph, directed=False)
    area = np.linalg.norm(cross[keep], axis=1)
    piece = labels[tri[:, 0]]
    share = np.bincount(piece, weights=area, minlength=labels.max() + 1) / max(area.sum(), 1e-300)
    pieces = np.unique(piece)
    specks = pieces[share[pieces] < _DUST_SHARE]
    if len(specks) and len(specks) < len(pieces):
        warnings.append(f"{path}: {len(specks):,} loose pieces apart from the body "
                        f"({100 * share[specks].sum():.2g}% of the surface): scanner dust? The fit "
                        "down-weights them; they stay in the mesh")
    _check_figures(path, points, faces[keep], piece, pieces[share[pieces] > _FIGURE_SHARE])
    return faces[keep], cross[keep], warnings


def _check_figures(path, points, faces, piece, big):
    """Refuse two or more pieces that are each as long as the whole scan and stand apart.

    Apart: their surface centroids are more than 0.3 of the scan's length from each other
    (two people side by side), which clothing layered on a body, or a scan made of a front
    and a back shell, is not; the halves of a body cut in two by a hole are each shorter.
    """
    if len(big) < 2:
        return
    whole = np.ptp(points[faces.ravel()], axis=0).max()
    centres = []
    for label in big:
        corners = points[faces[piece == label].ravel()]
        if np.ptp(corners, axis=0).max() >= 0.7 * whole:
            centres.append(corners.mean(axis=0))
    if len(centres) < 2:
        return
    centres = np.asarray(centres)
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    np.fill_diagonal(gaps, np.inf)
    apart = int(np.count_nonzero(gaps.min(axis=1) > 0.3 * whole))
    if apart >= 2:
        raise BadInputError(
            f"{path}: holds {apart} separate pieces side by side, each as long as the whole "
            "scan (two people, or a person beside a big object?); crop the scan to one person"
        )


def _outwardness(points, faces, cross, weights):
    """How much the face normals point away from the surface's centre: +1 a sphere wound
    outward, -1 inside out (area-weighted cosine of normal and centre-to-face direction)."""
    if not len(faces):
        return 1.0
    away = (points[faces[:, 0]] + points[faces[:, 1]] + points[faces[:, 2]]) / 3.0
    away -= weights @ points / weights.sum()
    scale = np.sum(np.linalg.norm(cross, axis=1) * np.linalg.norm(away, axis=1))
    return float(np.einsum("ij,ij->", cross, away) / scale) if scale > 0 else 1.0


def _missing_obj_files(path):
    """Material libraries an OBJ names, and textures (``map_Kd``) they name, that are not there."""
    missing = []
    try:
        libraries = re.findall(rb"^[ \t]*mtllib[ \t]+(.+?)[ \t]*\r?$", path.read_bytes(), re.M)
    except OSError:
        return missing
    for raw in libraries:
        name = raw.decode("utf-8", "replace")
        library = path.parent / name
        if not library.is_file():
            missing.append(f"material file '{name}' (its mtllib)")
            continue
        try:
            lines = library.read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError:
            continue
        for line in lines:
            words = line.split()
            if len(words) > 1 and words[0] == "map_Kd" and not (library.parent / words[-1]).is_file():
                missing.append(f"texture '{words[-1]}' (map_Kd in {library.name})")
    return missing


def _gltf_skins(path):
    """A warning when a glTF already holds a skeleton (skins), which scapekit ignores."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(20)
            if head[:4] == b"glTF":
                if head[16:20] != b"JSON":
                    return []
                document = json.loads(handle.read(struct.unpack("<I", head[12:16])[0]))
            else:
                document = json.loads(head + handle.read())
    except (OSError, ValueError, struct.error):
        return []
    skins = document.get("skins") or [] if isinstance(document, dict) else []
    if not skins:
        return []
    joints = max(len(skin.get("joints", [])) for skin in skins)
    return [f"{path}: the file already has a skeleton ({len(skins)} skin, {joints} joints); it is "
            "ignored: the mesh is fitted and rigged anew"]


def _mix(z):
    """splitmix64's finalizer: a well-spread 64-bit hash of each uint64 (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def _visual_arrays(mesh, n_points):
    """``(uvs, vertex_colors, texture)`` of a trimesh geometry, each None when absent."""
    visual = getattr(mesh, "visual", None)
    kind = getattr(visual, "kind", None)
    uvs = colors = texture = None
    if kind == "texture":
        uv = getattr(visual, "uv", None)
        if uv is not None and len(uv) == n_points:
            uvs = np.array(uv, dtype=np.float64)
        material = getattr(visual, "material", None)
        texture = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    elif kind == "vertex":
        vc = np.asarray(visual.vertex_colors)
        if vc.shape == (n_points, 4):
            colors = np.array(vc, dtype=np.uint8)
    return uvs, colors, texture

"""Scan file formats: which files are read, what each really holds, one reader per format.

OBJ, PLY, STL and OFF are read by trimesh without processing; GLB/glTF by :mod:`._gltf` (the
scene graph and skins as viewers draw them); COLLADA by :mod:`._collada` (pycollada). Formats
scapekit cannot read (FBX, Blender files, USD ...) are refused in one line naming what converts
them. The first bytes of a file are checked against its name, and a header declaring more
triangles than allowed is refused before parsing.
"""

from __future__ import annotations

import contextlib
import logging
import re
import struct
from pathlib import Path

import numpy as np

from ..errors import BadInputError
from ._types import RawMesh

SUPPORTED_SUFFIXES = {".obj": "obj", ".ply": "ply", ".stl": "stl", ".off": "off",
                      ".glb": "glb", ".gltf": "gltf", ".dae": "dae"}

_TO_GLB = "Blender: import it, then File > Export > glTF 2.0 (.glb)"
#: Formats scapekit does not read, and what converts each to one it reads.
CONVERTERS = {
    "fbx": ("FBX", "convert it to GLB with FBX2glTF (`FBX2glTF --binary FILE.fbx`, npm fbx2gltf) "
                   "or in " + _TO_GLB),
    "blend": ("a Blender file", "export it from Blender as GLB (File > Export > glTF 2.0, or "
                                "headless `blender -b FILE.blend --python-expr \"import bpy; "
                                "bpy.ops.export_scene.gltf(filepath='FILE.glb')\"`)"),
    "usd": ("USD", "convert it to GLB in " + _TO_GLB),
    "abc": ("Alembic", "convert it to GLB in " + _TO_GLB),
    "3ds": ("3DS", "convert it to GLB in " + _TO_GLB),
    "x3d": ("X3D", "convert it to GLB in " + _TO_GLB),
    "wrl": ("VRML", "convert it to GLB in " + _TO_GLB),
    "max": ("a 3ds Max scene", "export it from 3ds Max as FBX, then to GLB with FBX2glTF"),
    "ma": ("a Maya scene", "export it from Maya as FBX, then to GLB with FBX2glTF"),
    "mb": ("a Maya scene", "export it from Maya as FBX, then to GLB with FBX2glTF"),
    "c4d": ("a Cinema 4D scene", "export it from Cinema 4D as glTF or FBX"),
}
_CONVERTER_SUFFIXES = {".fbx": "fbx", ".blend": "blend", ".usd": "usd", ".usda": "usd",
                       ".usdc": "usd", ".usdz": "usd", ".abc": "abc", ".3ds": "3ds", ".x3d": "x3d",
                       ".wrl": "wrl", ".vrml": "wrl", ".max": "max", ".ma": "ma", ".mb": "mb",
                       ".c4d": "c4d"}


def _refuse_unreadable(path: Path, kind: str):
    what, how = CONVERTERS[kind]
    raise BadInputError(f"{path}: unsupported file type ({what}, which scapekit does not read); "
                        f"{how}; then load the .glb")


def _check_file(path: Path) -> str:
    """The trimesh file type of ``path``, after checking it is a non-empty supported file."""
    if not path.exists():
        raise BadInputError(f"{path}: no such file; check the path")
    if not path.is_file():
        raise BadInputError(f"{path}: is not a file; pass the scan file itself")
    suffix = path.suffix.lower()
    content = _sniff(path)
    if content in CONVERTERS:
        _refuse_unreadable(path, content)
    if suffix in _CONVERTER_SUFFIXES and content is None:
        _refuse_unreadable(path, _CONVERTER_SUFFIXES[suffix])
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


_KIND = {"obj": "OBJ", "ply": "PLY", "stl": "STL", "off": "OFF", "glb": "GLB", "gltf": "glTF",
         "dae": "COLLADA"}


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
    if head.startswith(b"Kaydara FBX Binary") or re.match(rb"\s*; FBX \d", head):
        return "fbx"
    if head.startswith(b"BLENDER") or head.startswith(b"\x28\xb5\x2f\xfd"):  # zstd: Blender 3+
        return "blend" if head.startswith(b"BLENDER") or path.suffix.lower() == ".blend" else None
    if head.startswith(b"PXR-USDC") or head.startswith(b"#usda"):
        return "usd"
    if re.match(rb"\s*(<\?xml[^>]*>\s*)?(<!--.*?-->\s*)*<COLLADA\b", head, re.S):
        return "dae"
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


def read(path: Path, file_type: str) -> RawMesh:
    """The file's geometry, by its format's reader, as a viewer places it (see the readers).

    Whatever a reader raises on bad data becomes one :class:`BadInputError` naming the file
    (:func:`_parser_failures`).
    """
    try:
        with open(path, "rb"):
            pass
    except OSError as exc:
        raise BadInputError(
            f"{path}: cannot be opened ({exc.strerror}); check its permissions"
        ) from None
    with _parser_failures(path, file_type):  # the readers, and the arrays trimesh computes lazily
        if file_type in ("glb", "gltf"):
            from ._gltf import read_gltf

            return read_gltf(path, file_type)
        if file_type == "dae":
            from ._collada import read_collada

            return read_collada(path)
        return _read_trimesh(path, file_type)


def _read_trimesh(path: Path, file_type: str) -> RawMesh:
    """OBJ, PLY, STL or OFF through trimesh (``process=False``), several parts merged."""
    import trimesh

    with open(path, "rb") as handle:  # read-only; the resolver finds .mtl and textures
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
        return _merged(path, meshes)
    if meshes:
        return _raw(meshes[0])
    if len(clouds) > 1:
        colored = all(c.visual.kind == "vertex" for c in clouds)
        colors = np.vstack([c.colors for c in clouds]) if colored else None
        return _raw(trimesh.PointCloud(np.vstack([c.vertices for c in clouds]), colors=colors))
    if clouds:
        return _raw(clouds[0])
    if len(parts) == 1 and isinstance(parts[0], trimesh.Trimesh) and len(parts[0].vertices):
        only = parts[0]  # a mesh whose face list is empty: its vertices are a point cloud
        colors = only.visual.vertex_colors if only.visual.kind == "vertex" else None
        return _raw(trimesh.PointCloud(only.vertices, colors=colors))
    kind = _KIND[file_type]
    raise BadInputError(
        f"{path}: no vertices could be read; the file may be truncated, empty of geometry or "
        f"not really {kind}; export the scan again"
    )


def _raw(mesh) -> RawMesh:
    """A trimesh geometry's arrays (the geometry itself kept as ``mesh``)."""
    is_point_cloud = not hasattr(mesh, "faces")
    points = np.asarray(mesh.vertices, dtype=np.float64)
    faces = (np.zeros((0, 3), dtype=np.int64) if is_point_cloud
             else np.array(mesh.faces, dtype=np.int64))  # a copy: mesh stays as read
    uvs, colors, texture = _visual_arrays(mesh, len(points))
    return RawMesh(points=points, faces=faces, uvs=uvs, colors=colors, texture=texture,
                   is_point_cloud=is_point_cloud, mesh=mesh)


def _merged(path: Path, meshes) -> RawMesh:
    """Several trimesh parts (an OBJ's materials) as one mesh, their textures packed by
    :func:`._textures.merge_looks` (trimesh's own packing garbles them)."""
    from ._textures import Look, merge_looks

    parts, offset, faces = [], 0, []
    for mesh in meshes:
        uvs, colors, texture = _visual_arrays(mesh, len(mesh.vertices))
        material = getattr(mesh.visual, "material", None)
        diffuse = getattr(material, "diffuse", None)
        factor = ((1.0, 1.0, 1.0, 1.0) if texture is not None or diffuse is None
                  else tuple(float(c) / 255.0 for c in np.asarray(diffuse).ravel()[:4]))
        parts.append((Look(image=texture, factor=factor), uvs, colors, len(mesh.vertices)))
        faces.append(np.asarray(mesh.faces, dtype=np.int64) + offset)
        offset += len(mesh.vertices)
    uvs, colors, texture, warnings = merge_looks(path, parts)
    return RawMesh(points=np.vstack([np.asarray(m.vertices, dtype=np.float64) for m in meshes]),
                   faces=np.vstack(faces), uvs=uvs, colors=colors, texture=texture,
                   warnings=warnings)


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
    trimesh_log = logging.getLogger("trimesh")
    if not trimesh_log.handlers:
        # trimesh logs what its readers recover from ("unable to convert colors!", tracebacks);
        # with no handler anywhere, Python's last-resort handler would print those on stderr
        # beside the one line the user is owed. An application that configures logging still
        # gets them.
        trimesh_log.addHandler(logging.NullHandler())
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

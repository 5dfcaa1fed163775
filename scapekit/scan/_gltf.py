"""glTF 2.0 (``.glb``, ``.gltf``) read as a viewer draws it.

A glTF file is a scene graph: nodes with a TRS or a matrix, meshes of several primitives, each
with its material. A viewer (three.js, Blender, the Khronos sample viewer) draws

- a plain mesh at its node's world matrix (the product of the node transforms from the scene
  root down),
- a skinned mesh at ``Σ_k w_k · (world(joint_k) · IBM_k) · v`` (glTF 2.0 §3.7.3 "Skins"): the
  joints' world matrices times their inverse bind matrices, weighted by ``WEIGHTS_n``; the mesh
  node's own transform is ignored,
- morph targets at the mesh's (or the node's) default ``weights``.

:func:`read_gltf` does the same for the default scene (``scene``, else scene 0, else every root
node), merges every triangle primitive into one mesh, and keeps texture coordinates, vertex
colours and base-colour textures (several textures, and a ``baseColorFactor`` that is not white,
are baked into one image by :mod:`._textures`). The file is parsed here (its JSON and binary
chunk, accessors with strides, normalisation and sparse substitution), so every defect of the
file is checked and refused in one line naming it.
"""

from __future__ import annotations

import base64
import json
import struct
import urllib.parse
from pathlib import Path

import numpy as np

from ..errors import BadInputError
from ._textures import Look, merge_looks
from ._types import RawMesh

__all__ = ["read_gltf", "GEOMETRY_COMPRESSION"]

#: Extensions that compress geometry, which scapekit does not decode: what converts each.
GEOMETRY_COMPRESSION = {
    "KHR_draco_mesh_compression": "Draco-compressed",
    "EXT_meshopt_compression": "meshopt-compressed",
    "KHR_meshopt_compression": "meshopt-compressed",
}
_CONVERT = ("decompress it first: `gltf-transform` (npm @gltf-transform/cli) or Blender's glTF "
            "importer and exporter write it without compression")

_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
               5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_TRIANGLES, _STRIP, _FAN, _POINTS = 4, 5, 6, 0


def read_gltf(path: Path, file_type: str) -> RawMesh:
    """The default scene of a ``.glb`` or ``.gltf`` file, merged into one mesh as viewers draw it.

    Parameters
    ----------
    path : Path
        The file; a ``.gltf``'s external buffers and images are read beside it.
    file_type : {"glb", "gltf"}

    Returns
    -------
    RawMesh
        ``points`` in the file's world frame (glTF: metres, Y up, unless the file says
        otherwise by its numbers), ``faces`` into them; UVs (v up), RGBA colours and one
        texture when the file has them; ``warnings`` (skin taken in its drawn pose, lines or
        unknown extensions skipped ...); ``info`` with ``"skinned"`` (vertices skinned) and
        ``"nodes"`` (mesh instances drawn).

    Raises
    ------
    BadInputError
        One line: a truncated or malformed container, a buffer shorter than its views, an
        accessor past its view, an index past its array, a skin naming nodes the file does
        not have, a node cycle, compressed geometry (names the converter).
    """
    document, blob = _container(path, file_type)
    doc = _Document(path, document, blob)
    doc.check_extensions()
    world = doc.world_matrices()
    parts, warnings, skinned = [], [], 0
    for node in world:
        spec = doc.node(node)
        if "mesh" not in spec:
            continue
        mesh = doc.item("meshes", spec["mesh"], f"node {node}")
        weights = spec.get("weights", mesh.get("weights"))
        skin = doc.skin_matrices(spec["skin"], world) if "skin" in spec else None
        for p, primitive in enumerate(mesh.get("primitives") or []):
            part = doc.primitive(primitive, f"mesh {spec['mesh']} primitive {p}", weights)
            if part is None:
                continue
            if skin is not None and "JOINTS_0" in primitive.get("attributes", {}):
                part["points"] = doc.skinned(part, primitive, skin, f"mesh {spec['mesh']} primitive {p}")
                skinned += len(part["points"])
            else:
                part["points"] = part["points"] @ world[node][:3, :3].T + world[node][:3, 3]
            parts.append(part)
    warnings.extend(doc.warnings)
    if skinned:
        n_joints = max(len(s.get("joints") or []) for s in document.get("skins") or [{}])
        warnings.append(f"{path}: the file already has a skeleton ({len(document['skins'])} skin, "
                        f"{n_joints} joints); its mesh is taken in the pose viewers draw (joints x "
                        "inverse bind matrices), the skeleton itself is ignored: the mesh is rigged anew")
    return _merge(path, parts, warnings, skinned)


def _container(path: Path, file_type: str):
    """``(document, blob)``: the JSON document and the GLB binary chunk (None for .gltf)."""
    data = path.read_bytes()
    if file_type == "gltf":
        try:
            document = json.loads(data.decode("utf-8-sig"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise BadInputError(f"{path}: its JSON cannot be parsed ({_short(exc)}); the file is "
                                "truncated or not glTF; export the scan again") from None
        blob = None
    else:
        if len(data) < 20 or data[:4] != b"glTF":
            raise BadInputError(f"{path}: not a GLB (no 'glTF' header); export the scan again")
        version, length = struct.unpack("<II", data[4:12])
        if version != 2:
            raise BadInputError(f"{path}: a glTF {version}.0 file; scapekit reads glTF 2.0 "
                                "(convert it, e.g. with Blender's glTF importer and exporter)")
        if length > len(data):
            raise BadInputError(f"{path}: truncated: its header says {length:,} bytes, the file has "
                                f"{len(data):,}; copy or export the scan again")
        chunks, offset = {}, 12
        while offset + 8 <= length:
            size, kind = struct.unpack("<II", data[offset:offset + 8])
            if offset + 8 + size > length:
                raise BadInputError(f"{path}: truncated: a {size:,}-byte chunk runs past the end "
                                    "of the file; copy or export the scan again")
            chunks.setdefault(kind, data[offset + 8:offset + 8 + size])
            offset += 8 + ((size + 3) & ~3)
        if 0x4E4F534A not in chunks:
            raise BadInputError(f"{path}: a GLB without its JSON chunk; export the scan again")
        try:
            document = json.loads(chunks[0x4E4F534A].decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise BadInputError(f"{path}: its JSON chunk cannot be parsed ({_short(exc)}); "
                                "export the scan again") from None
        blob = chunks.get(0x004E4942)
    if not isinstance(document, dict):
        raise BadInputError(f"{path}: its JSON is not a glTF document; export the scan again")
    return document, blob


def _short(exc) -> str:
    return " ".join(str(exc).split())[:120] or type(exc).__name__


class _Document:
    """Checked access to a glTF document's arrays: every index and byte range is validated."""

    def __init__(self, path: Path, document: dict, blob: bytes | None):
        self.path, self.doc, self.blob = path, document, blob
        self.warnings: list[str] = []
        self._buffers: dict[int, bytes] = {}
        self._accessors: dict[int, np.ndarray] = {}
        self._images: dict[int, object] = {}

    # --- structure ---------------------------------------------------------------------------
    def fail(self, what: str):
        raise BadInputError(f"{self.path}: {what}; the file is damaged or incomplete, export it again")

    def item(self, kind: str, index, where: str) -> dict:
        items = self.doc.get(kind) or []
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
            self.fail(f"{where} refers to {kind[:-1]} {index!r}, which the file does not have "
                      f"(it has {len(items)})")
        value = items[index]
        if not isinstance(value, dict):
            self.fail(f"{kind[:-1]} {index} is not a JSON object")
        return value

    def node(self, index: int) -> dict:
        return self.item("nodes", index, "the scene")

    def check_extensions(self) -> None:
        required = self.doc.get("extensionsRequired") or []
        used = set(self.doc.get("extensionsUsed") or []) | set(required)
        for name, what in GEOMETRY_COMPRESSION.items():
            if name in used:
                raise BadInputError(f"{self.path}: its geometry is {what} ({name}), which scapekit "
                                    f"does not decode; {_CONVERT}")
        unknown = sorted(set(required) - {"KHR_mesh_quantization", "KHR_texture_transform",
                                          "KHR_materials_unlit"})
        if unknown:
            self.warnings.append(f"{self.path}: requires {', '.join(unknown)}, which scapekit does "
                                 "not know; the geometry is read without it")

    def world_matrices(self) -> dict[int, np.ndarray]:
        """Each node of the default scene (in depth-first order) and its world matrix."""
        nodes = self.doc.get("nodes") or []
        scenes = self.doc.get("scenes") or []
        if scenes:
            scene = self.doc.get("scene", 0)
            roots = self.item("scenes", scene, "the document's default scene").get("nodes") or []
        else:  # no scene: every node that is nobody's child is a root
            children = {c for n in nodes if isinstance(n, dict) for c in n.get("children") or []}
            roots = [i for i in range(len(nodes)) if i not in children]
        world: dict[int, np.ndarray] = {}
        stack = [(r, np.eye(4)) for r in reversed(list(roots))]
        while stack:
            index, parent = stack.pop()
            spec = self.item("nodes", index, "the scene graph")
            if index in world:
                self.fail(f"node {index} is reached twice in the scene graph (a cycle, or two parents)")
            world[index] = parent @ self._local(spec, index)
            stack.extend((c, world[index]) for c in reversed(spec.get("children") or []))
        return world

    def _local(self, spec: dict, index: int) -> np.ndarray:
        try:
            if "matrix" in spec:
                matrix = np.array(spec["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
            else:
                t = np.array(spec.get("translation", [0, 0, 0]), dtype=np.float64).reshape(3)
                q = np.array(spec.get("rotation", [0, 0, 0, 1]), dtype=np.float64).reshape(4)
                s = np.array(spec.get("scale", [1, 1, 1]), dtype=np.float64).reshape(3)
                matrix = np.eye(4)
                matrix[:3, :3] = _quaternion_matrix(q) * s
                matrix[:3, 3] = t
        except (TypeError, ValueError):
            self.fail(f"node {index} has a malformed transform")
        if not np.isfinite(matrix).all():
            self.fail(f"node {index} has a transform with NaN or infinite numbers")
        return matrix

    # --- binary data -------------------------------------------------------------------------
    def buffer(self, index: int) -> bytes:
        if index in self._buffers:
            return self._buffers[index]
        spec = self.item("buffers", index, "a buffer view")
        uri = spec.get("uri")
        if uri is None:
            if index != 0 or self.blob is None:
                self.fail(f"buffer {index} has no data (no uri, and no GLB binary chunk)")
            data = self.blob
        elif isinstance(uri, str) and uri.startswith("data:"):
            try:
                data = base64.b64decode(uri.split(",", 1)[1], validate=False)
            except (ValueError, IndexError):
                self.fail(f"buffer {index}'s embedded data is not base64")
        else:
            file = self.path.parent / urllib.parse.unquote(str(uri))
            try:
                data = file.read_bytes()
            except OSError:
                raise BadInputError(f"{self.path}: its buffer file '{uri}' is missing or unreadable; "
                                    "copy it beside the .gltf (or export a .glb)") from None
        declared = spec.get("byteLength", len(data))
        if not isinstance(declared, int) or declared > len(data):
            self.fail(f"buffer {index} is truncated: {len(data):,} bytes where {declared!r} are declared")
        self._buffers[index] = data
        return data

    def accessor(self, index, where: str) -> np.ndarray:
        """The accessor's elements as float64 (normalised integers scaled) or int64, (count, width)."""
        if index in self._accessors:
            return self._accessors[index]
        spec = self.item("accessors", index, where)
        try:
            dtype = np.dtype(_COMPONENTS[spec["componentType"]]).newbyteorder("<")
            width, count = _WIDTH[spec["type"]], int(spec["count"])
        except (KeyError, TypeError, ValueError):
            self.fail(f"accessor {index} has a malformed componentType, type or count")
        if count < 0:
            self.fail(f"accessor {index} has a negative count")
        if "bufferView" in spec:
            values = self._strided(spec, index, dtype, width, count)
        else:
            values = np.zeros((count, width), dtype=dtype)
        if "sparse" in spec:
            values = self._sparse(spec["sparse"], index, values, dtype, width)
        out = values.astype(np.float64 if dtype.kind == "f" or spec.get("normalized") else np.int64)
        if spec.get("normalized") and dtype.kind in "iu":
            top = float(np.iinfo(dtype).max)
            out = np.maximum(out / top, -1.0)
        self._accessors[index] = out
        return out

    def _view(self, view_index, where: str) -> tuple[bytes, int, int, int | None]:
        view = self.item("bufferViews", view_index, where)
        data = self.buffer(view.get("buffer"))
        start, length = view.get("byteOffset", 0), view.get("byteLength")
        if not isinstance(start, int) or not isinstance(length, int) or start < 0 or length < 0:
            self.fail(f"buffer view {view_index} has a malformed byteOffset or byteLength")
        if start + length > len(data):
            self.fail(f"buffer view {view_index} runs past its buffer ({start + length:,} > "
                      f"{len(data):,} bytes): the buffer is truncated")
        return data, start, length, view.get("byteStride")

    def _strided(self, spec, index, dtype, width, count) -> np.ndarray:
        data, start, length, stride = self._view(spec["bufferView"], f"accessor {index}")
        element = dtype.itemsize * width
        stride = stride or element
        offset = spec.get("byteOffset", 0)
        if not isinstance(offset, int) or offset < 0 or not isinstance(stride, int) or stride < element:
            self.fail(f"accessor {index} has a malformed byteOffset or byteStride")
        if count and offset + stride * (count - 1) + element > length:
            self.fail(f"accessor {index} runs past its buffer view ({count:,} elements of "
                      f"{element} bytes): the data is truncated")
        if not count:
            return np.zeros((0, width), dtype=dtype)
        raw = np.frombuffer(data, dtype=np.uint8, count=stride * (count - 1) + element,
                            offset=start + offset)
        rows = np.lib.stride_tricks.as_strided(raw, shape=(count, element), strides=(stride, 1))
        return np.ascontiguousarray(rows).view(dtype).reshape(count, width)

    def _sparse(self, sparse, index, values, dtype, width) -> np.ndarray:
        try:
            n = int(sparse["count"])
            ispec, vspec = sparse["indices"], sparse["values"]
            itype = np.dtype(_COMPONENTS[ispec["componentType"]]).newbyteorder("<")
        except (KeyError, TypeError, ValueError):
            self.fail(f"accessor {index} has a malformed sparse block")
        picks = []
        for spec, kind, w in ((ispec, itype, 1), (vspec, dtype, width)):
            data, start, length, _ = self._view(spec.get("bufferView"), f"accessor {index}'s sparse block")
            offset = spec.get("byteOffset", 0)
            if offset + n * kind.itemsize * w > length:
                self.fail(f"accessor {index}'s sparse block runs past its buffer view")
            picks.append(np.frombuffer(data, dtype=kind, count=n * w, offset=start + offset).reshape(n, w))
        rows = picks[0][:, 0].astype(np.int64)
        if n and (rows.min() < 0 or rows.max() >= len(values)):
            self.fail(f"accessor {index}'s sparse block replaces element {int(rows.max())} of "
                      f"{len(values)}")
        values = values.copy()
        values[rows] = picks[1]
        return values

    # --- meshes ------------------------------------------------------------------------------
    def primitive(self, primitive: dict, where: str, morph_weights) -> dict | None:
        """One primitive's arrays in its mesh's frame (morph targets applied), or None to skip."""
        if not isinstance(primitive, dict):
            self.fail(f"{where} is not a JSON object")
        attributes = primitive.get("attributes") or {}
        mode = primitive.get("mode", _TRIANGLES)
        if "POSITION" not in attributes:
            self.warnings.append(f"{self.path}: {where} has no positions; skipped")
            return None
        if mode not in (_TRIANGLES, _STRIP, _FAN, _POINTS):
            self.warnings.append(f"{self.path}: {where} draws lines, not a surface; skipped")
            return None
        points = self._vectors(attributes["POSITION"], where, "POSITION", 3)
        n = len(points)
        for t, target in enumerate(primitive.get("targets") or []):
            w = (morph_weights or [])[t] if t < len(morph_weights or []) else 0.0
            if w and "POSITION" in (target or {}):
                delta = self._vectors(target["POSITION"], where, f"morph target {t}", 3)
                if len(delta) != n:
                    self.fail(f"{where}'s morph target {t} has {len(delta)} positions for {n} vertices")
                points = points + float(w) * delta
        indices = (np.arange(n, dtype=np.int64) if primitive.get("indices") is None
                   else self.accessor(primitive["indices"], where)[:, 0].astype(np.int64))
        if len(indices) and (indices.min() < 0 or indices.max() >= n):
            self.fail(f"{where}'s indices refer to vertex {int(indices.max())} of its {n}")
        faces = _triangles(indices, mode)
        material = (self.item("materials", primitive["material"], where)
                    if primitive.get("material") is not None else {})
        look, uvs = self._look(material, attributes, where, n)
        colors = None
        if "COLOR_0" in attributes:
            colors = self._colors(attributes["COLOR_0"], where, n)
        return {"points": points, "faces": faces, "uvs": uvs, "colors": colors, "look": look,
                "point_cloud": mode == _POINTS}

    def _vectors(self, index, where, name, width) -> np.ndarray:
        values = self.accessor(index, f"{where}'s {name}")
        if values.shape[1] != width:
            self.fail(f"{where}'s {name} is not VEC{width}")
        return values.astype(np.float64)

    def _colors(self, index, where, n) -> np.ndarray:
        values = self.accessor(index, f"{where}'s COLOR_0")
        if len(values) != n or values.shape[1] not in (3, 4):
            self.fail(f"{where}'s COLOR_0 has {len(values)} rows of {values.shape[1]} for {n} vertices")
        if values.dtype.kind == "i":  # unnormalised integers: not valid glTF colours, read as bytes
            values = values / 255.0
        rgba = np.ones((n, 4))
        rgba[:, :values.shape[1]] = np.clip(values, 0.0, 1.0)
        return np.round(rgba * 255).astype(np.uint8)

    def _look(self, material: dict, attributes: dict, where: str, n: int):
        """``(Look, uvs)``: the primitive's base colour (texture and factor) and its UVs (v up)."""
        pbr = material.get("pbrMetallicRoughness") or {}
        factor = np.array(pbr.get("baseColorFactor", [1, 1, 1, 1]), dtype=np.float64).reshape(-1)[:4]
        info = pbr.get("baseColorTexture")
        image = None
        uvs = None
        if isinstance(info, dict):
            image = self._image(info.get("index"), where)
            name = f"TEXCOORD_{int(info.get('texCoord', 0))}"
            if image is not None and name in attributes:
                uvs = self._vectors(attributes[name], where, name, 2)
                if len(uvs) != n:
                    self.fail(f"{where}'s {name} has {len(uvs)} rows for {n} vertices")
                uvs = _texture_transform(uvs, (info.get("extensions") or {}).get("KHR_texture_transform"))
                uvs = np.column_stack([uvs[:, 0], 1.0 - uvs[:, 1]])  # glTF's v down -> v up
            else:
                image = None
        if uvs is None and "TEXCOORD_0" in attributes:  # kept: the avatar keeps the file's UVs
            uvs = self._vectors(attributes["TEXCOORD_0"], where, "TEXCOORD_0", 2)
            uvs = np.column_stack([uvs[:, 0], 1.0 - uvs[:, 1]]) if len(uvs) == n else None
        return Look(image=image, factor=tuple(float(f) for f in factor)), uvs

    def _image(self, texture_index, where: str):
        """The PIL image a texture index names, or None (with a warning) when it cannot be had."""
        from PIL import Image

        texture = self.item("textures", texture_index, where)
        source = texture.get("source")
        if source is None:
            return None
        if source in self._images:
            return self._images[source]
        spec = self.item("images", source, f"texture {texture_index}")
        self._images[source] = None
        try:
            if "bufferView" in spec:
                data, start, length, _ = self._view(spec["bufferView"], f"image {source}")
                raw = data[start:start + length]
            elif str(spec.get("uri", "")).startswith("data:"):
                raw = base64.b64decode(spec["uri"].split(",", 1)[1])
            else:
                raw = (self.path.parent / urllib.parse.unquote(str(spec.get("uri")))).read_bytes()
            import io

            image = Image.open(io.BytesIO(raw))
            image.load()
            self._images[source] = image
            return image
        except BadInputError:
            raise
        except Exception as exc:  # PIL and the file system raise many types on a bad image
            self.warnings.append(f"{self.path}: image {source} cannot be read ({_short(exc)}); that "
                                 "part is loaded without its texture")
            return None

    # --- skins -------------------------------------------------------------------------------
    def skin_matrices(self, skin_index, world) -> np.ndarray:
        """``(n_joints, 4, 4)``: world(joint) · inverse bind matrix, per joint of the skin."""
        skin = self.item("skins", skin_index, "a node")
        joints = skin.get("joints") or []
        nodes = self.doc.get("nodes") or []
        for j in joints:
            if isinstance(j, bool) or not isinstance(j, int) or not 0 <= j < len(nodes):
                raise BadInputError(
                    f"{self.path}: skin {skin_index} names joint node {j!r}, which the file does not "
                    f"have ({len(nodes)} nodes); the skeleton is broken: export the character again")
            if j not in world:
                raise BadInputError(
                    f"{self.path}: skin {skin_index}'s joint node {j} is not in the scene drawn; the "
                    "skeleton is broken: export the character again")
        if skin.get("inverseBindMatrices") is None:
            inverse = np.tile(np.eye(4), (len(joints), 1, 1))
        else:
            flat = self.accessor(skin["inverseBindMatrices"], f"skin {skin_index}")
            if flat.shape != (len(joints), 16):
                self.fail(f"skin {skin_index} has {len(flat)} inverse bind matrices for "
                          f"{len(joints)} joints")
            inverse = flat.reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
        return np.array([world[j] for j in joints]).reshape(-1, 4, 4) @ inverse

    def skinned(self, part: dict, primitive: dict, matrices: np.ndarray, where: str) -> np.ndarray:
        """Σ_k w_k (world(joint_k) · IBM_k) v for every vertex (all JOINTS_n / WEIGHTS_n sets)."""
        attributes = primitive["attributes"]
        points = part["points"]
        blend = np.zeros((len(points), 4, 4))
        for s in range(8):
            if f"JOINTS_{s}" not in attributes:
                break
            joints = self.accessor(attributes[f"JOINTS_{s}"], where).astype(np.int64)
            weights = self.accessor(attributes.get(f"WEIGHTS_{s}"), where)
            if joints.shape != (len(points), 4) or weights.shape != (len(points), 4):
                self.fail(f"{where}'s JOINTS_{s}/WEIGHTS_{s} are not one VEC4 per vertex")
            if joints.min(initial=0) < 0 or joints.max(initial=0) >= len(matrices):
                self.fail(f"{where}'s JOINTS_{s} names joint {int(joints.max())} of a skin with "
                          f"{len(matrices)}")
            blend += np.einsum("nk,nkij->nij", weights, matrices[joints])
        homogeneous = np.einsum("nij,nj->ni", blend, np.c_[points, np.ones(len(points))])
        return homogeneous[:, :3]


def _quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = q / (np.linalg.norm(q) or 1.0)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _triangles(indices: np.ndarray, mode: int) -> np.ndarray:
    if mode == _POINTS:
        return np.zeros((0, 3), dtype=np.int64)
    if mode == _TRIANGLES:
        return indices[: len(indices) // 3 * 3].reshape(-1, 3)
    k = np.arange(max(len(indices) - 2, 0))
    if mode == _STRIP:  # every other triangle reversed to keep the winding
        even = (k % 2) == 0
        return np.column_stack([indices[k], np.where(even, indices[k + 1], indices[k + 2]),
                                np.where(even, indices[k + 2], indices[k + 1])])
    return np.column_stack([np.full(len(k), indices[0] if len(indices) else 0), indices[k + 1],
                            indices[k + 2]])


def _texture_transform(uvs: np.ndarray, transform) -> np.ndarray:
    """KHR_texture_transform on glTF UVs (v down): scale, then rotate, then offset."""
    if not isinstance(transform, dict):
        return uvs
    scale = np.array(transform.get("scale", [1, 1]), dtype=np.float64)
    angle = float(transform.get("rotation", 0.0))
    offset = np.array(transform.get("offset", [0, 0]), dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, s], [-s, c]])
    return (uvs * scale) @ rotation.T + offset


def _merge(path: Path, parts: list[dict], warnings: list[str], skinned: int) -> RawMesh:
    """One mesh from the drawn primitives (triangles first; points only when there are none)."""
    surfaces = [p for p in parts if not p["point_cloud"] and len(p["faces"])]
    point_cloud = not surfaces
    chosen = surfaces or [p for p in parts if p["point_cloud"]]
    if not chosen:
        raise BadInputError(f"{path}: its scene draws no triangles or points; export the scan again")
    if surfaces and len(surfaces) < len(parts):
        dropped = [p for p in parts if p not in surfaces and p["point_cloud"]]
        if dropped:
            warnings.append(f"{path}: {len(dropped)} point primitives beside the meshes are left out")
    offsets = np.cumsum([0] + [len(p["points"]) for p in chosen])
    points = np.vstack([p["points"] for p in chosen])
    faces = (np.vstack([p["faces"] + o for p, o in zip(chosen, offsets)]) if surfaces
             else np.zeros((0, 3), dtype=np.int64))
    uvs, colors, texture, texture_warnings = merge_looks(
        path, [(p["look"], p["uvs"], p["colors"], len(p["points"])) for p in chosen])
    warnings.extend(texture_warnings)
    return RawMesh(points=points, faces=faces, uvs=uvs, colors=colors, texture=texture,
                   is_point_cloud=point_cloud, warnings=warnings,
                   info={"skinned": skinned, "primitives": len(chosen)})

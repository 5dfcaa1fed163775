"""Fuzzed scan and stage files (issue 18): seeded byte mutations of small valid files.

Every case starts from a small valid body file (the template clustered on a 5 cm grid: 778
vertices, 1,583 triangles, 1.67 m tall, Y up) in one of the formats :func:`scapekit.scan.load_scan`
reads — PLY binary and ASCII (with vertex colours), OBJ (with UVs, a material and a texture),
STL binary and ASCII, OFF, GLB (textured) and glTF with its ``.bin`` buffers — or one of the
stage files (fit, rig, reshape, regression, model; see :data:`STAGES`) or the cache entries of
the regression and the model (the file and its record, :data:`CACHED`), and damages it by one
seeded mutation: bit flips, a truncation, a splice of bytes from elsewhere, a zeroed run, a
header edit (a declared count, a property type, a JSON accessor field, a face index, a
coordinate) or a duplicated chunk. :func:`run_case` loads the result and sorts the outcome:

* ``"loaded"`` — it loads, and what loaded is sane: finite vertices and normals, faces
  inside the vertex list, and the first step of fitting (the scan-frame cues: shoulder line,
  facing, arm span, surface centre, the k-d tree) runs on it without an exception; a loaded
  stage's arrays are finite where they are real numbers; a damaged cache entry is rebuilt
  (the cache's open check hashes all of a regression entry: it must come back intact) or,
  where the damage is past what the open checks see (a flip inside the model's memory-mapped
  arrays), loaded;
* ``"refused"`` — a :class:`~scapekit.errors.ScapekitError` whose message is one line, names
  the file and says what to do;
* ``"other"`` — anything else: an exception of another type, a refusal that breaks the
  message contract, or a loaded value that is not sane. The contract is that there are none.

``tests/test_fuzz.py`` runs a few hundred cases in CI; ``bench/bench_fuzz.py`` runs thousands
and prints the table. Nothing here is committed as data: the bodies are made on first use.
"""

from __future__ import annotations

import io
import json
import re
import struct
import traceback
import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

#: scan formats, each a name, the main file's suffix and the loader's ``file_type``.
FORMATS = ("ply-binary", "ply-ascii", "obj", "stl-binary", "stl-ascii", "off", "glb", "gltf")
#: stage files, each saved by the stage's own ``save`` and read back by its public ``load``.
STAGES = ("fit", "rig", "reshape", "regression", "model")
#: cache entries (the file and its record), opened by :func:`scapekit._cache.load_or_build`: a
#: damaged one must be rebuilt (or, where the damage is past what the open checks, loaded).
CACHED = ("cached-regression", "cached-model")
_CACHE_KEY = {"fuzz": 1}
MUTATIONS = ("flip", "truncate", "splice", "zero", "header", "duplicate")
SUFFIX = {"ply-binary": ".ply", "ply-ascii": ".ply", "obj": ".obj", "stl-binary": ".stl",
          "stl-ascii": ".stl", "off": ".off", "glb": ".glb", "gltf": ".gltf"}

#: words a refusal's message uses to say what to do (every BadInputError ends with one).
ACTIONS = ("export", "pass ", "rename", "check", "repair", "crop", "decimate", "mesh it", "choose",
           "rebuild", "save", "give", "create", "delete", "remove", "use ", "raise", "run ")


@dataclass(frozen=True)
class Case:
    """One fuzz case: a valid file of ``kind`` (a format or a stage) damaged by ``mutation``."""

    kind: str
    mutation: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.kind}-{self.mutation}-{self.seed}"


def cases(count: int, kinds=FORMATS, seed: int = 0) -> list[Case]:
    """``count`` cases spread evenly over ``kinds`` and :data:`MUTATIONS`, deterministic."""
    out = []
    for i in range(count):
        kind = kinds[i % len(kinds)]
        mutation = MUTATIONS[(i // len(kinds)) % len(MUTATIONS)]
        out.append(Case(kind, mutation, seed * 1_000_003 + i))
    return out


# --------------------------------------------------------------------------------------
# The valid files


def small_body():
    """``(vertices (778, 3) metres, faces (1583, 3))``: the template clustered on 5 cm cells.

    Loads as a clean body (m, Y up, a clear head end) and has over the 500 points fitting
    needs; non-manifold where clustering pinched thin parts (a warning, not a refusal).
    """
    from scapekit.assets import load_template

    template = load_template()
    v, f = np.asarray(template.vertices), np.asarray(template.faces)
    key = np.floor(v / 0.05).astype(np.int64)
    _, inverse = np.unique(key, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    count = np.bincount(inverse)
    vertices = np.stack([np.bincount(inverse, weights=v[:, k]) / count for k in range(3)], axis=1)
    faces = inverse[f]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])]
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    return vertices, faces[np.sort(first)]


class Originals:
    """The valid files every case damages, made once: ``files(kind) -> {name: bytes}``.

    The first name is the file a loader is given; the others sit beside it (an OBJ's material
    and texture, a glTF's buffers). The stage files are saved from values made with ``model``
    (a morphable model; default: one built here from 16 bodies, which takes a while).
    """

    def __init__(self, model=None):
        self._model = model

    @cached_property
    def body(self):
        return small_body()

    def _mesh(self, visual=None):
        import trimesh

        v, f = self.body
        mesh = trimesh.Trimesh(v, f, process=False)
        if visual == "colors":
            rng = np.random.default_rng(1)
            colors = np.concatenate([rng.integers(0, 256, (len(v), 3)), np.full((len(v), 1), 255)], axis=1)
            mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=colors.astype(np.uint8))
        elif visual == "texture":
            from PIL import Image

            image = Image.fromarray(np.arange(16 * 16 * 3, dtype=np.uint8).reshape(16, 16, 3))
            uv = np.stack([0.5 + 0.5 * np.arctan2(v[:, 0], v[:, 2]) / np.pi, v[:, 1] / v[:, 1].max()], axis=1)
            mesh.visual = trimesh.visual.TextureVisuals(uv=uv, image=image)
        return mesh

    @cached_property
    def _files(self) -> dict[str, dict[str, bytes]]:
        import trimesh

        plain, colored, textured = self._mesh(), self._mesh("colors"), self._mesh("texture")
        obj, extra = trimesh.exchange.obj.export_obj(textured, include_texture=True, return_texture=True)
        gltf = trimesh.exchange.gltf.export_gltf(trimesh.Scene(textured))
        main = "model.gltf"
        return {
            "ply-binary": {"body.ply": trimesh.exchange.ply.export_ply(colored, encoding="binary")},
            "ply-ascii": {"body.ply": trimesh.exchange.ply.export_ply(colored, encoding="ascii")},
            "obj": {"body.obj": obj.encode(), **extra},
            "stl-binary": {"body.stl": trimesh.exchange.stl.export_stl(plain)},
            "stl-ascii": {"body.stl": trimesh.exchange.stl.export_stl_ascii(plain).encode()},
            "off": {"body.off": trimesh.exchange.off.export_off(plain).encode()},
            "glb": {"body.glb": trimesh.exchange.gltf.export_glb(trimesh.Scene(textured))},
            "gltf": {"body.gltf": gltf[main], **{k: v for k, v in gltf.items() if k != main}},
        }

    @cached_property
    def _stages(self) -> dict[str, dict[str, bytes]]:
        import tempfile

        out = {}
        with tempfile.TemporaryDirectory() as folder:
            for kind, value in self.values.items():
                path = Path(folder) / f"{kind}.npz"
                value.save(path)
                out[kind] = {path.name: path.read_bytes()}
        return out

    @cached_property
    def values(self) -> dict:
        """The stage values the stage files and cache entries hold."""
        return _stage_values(self.body, self._model)

    @cached_property
    def _cached(self) -> dict[str, dict[str, bytes]]:
        import tempfile

        from scapekit._cache import write_entry

        out = {}
        with tempfile.TemporaryDirectory() as folder:
            for kind in CACHED:
                stage = kind.removeprefix("cached-")
                path = Path(folder) / f"{stage}-0123456789abcdef.npz"
                write_entry(path, self.values[stage].to_bytes(), kind=stage, key=_CACHE_KEY)
                out[kind] = {path.name: path.read_bytes(), f"{path.name}.json": Path(f"{path}.json").read_bytes()}
        return out

    def files(self, kind: str) -> dict[str, bytes]:
        if kind in CACHED:
            return self._cached[kind]
        return self._stages[kind] if kind in STAGES else self._files[kind]

    def loaders(self) -> dict:
        """``{kind: load(path)}`` for every stage and cache kind."""
        loaders = stage_loaders()
        for kind in CACHED:
            loaders[kind] = self._cache_loader(kind)
        return loaders

    def _cache_loader(self, kind):
        from scapekit._cache import load_or_build
        from scapekit._stage import stage_classes

        stage = kind.removeprefix("cached-")
        original = self.values[stage]
        cls = type(original)

        def load(path):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the one-line CacheWarning of a rebuild
                value = load_or_build(stage, _CACHE_KEY, lambda: original, load=cls.load, dump=cls.to_bytes,
                                      path=path)
            if stage == "regression" and not _same_arrays(value, original):
                # a regression entry is small enough that the open check hashes all of it
                raise AssertionError("the cache gave back a damaged regression without rebuilding it")
            return value

        assert stage_classes()[stage] is cls
        return load


def _stage_values(body, model=None):
    """One small valid value of each stage in :data:`STAGES`, made without fitting."""
    from scapekit.database import synthesize_bodies
    from scapekit.fit import Fit
    from scapekit.model import build_model
    from scapekit.reshape import Reshape, build_regression
    from scapekit.rig import Rig

    if model is None:
        model = build_model(synthesize_bodies(16, seed=3), explained=0.8)
    rng = np.random.default_rng(2)
    v, _ = body
    n_joints, k = model.n_joints, model.n_components
    fit = Fit(pose=0.01 * rng.standard_normal((n_joints, 3)), betas=rng.standard_normal(k), rotation=np.eye(3),
              translation=np.zeros(3), scale=1.0, vertices=np.asarray(model.mean_vertices),
              joints=np.asarray(model.joints(np.zeros(k))), residuals=np.abs(rng.standard_normal(50)),
              quality={"passed": True, "reasons": []})
    weights = rng.random((len(v), n_joints))
    weights /= weights.sum(axis=1, keepdims=True)
    coordinates = rng.random((n_joints, len(v))).astype(np.float32)
    rig = Rig(joints=np.asarray(model.joints(np.zeros(k))), weights=weights.astype(np.float32),
              bone_names=tuple(model.bone_names), parents=np.asarray(model.parents),
              bone_rotations=np.tile(np.eye(3), (n_joints, 1, 1)),
              coordinates=coordinates / coordinates.sum(axis=1, keepdims=True),
              joint_offset=np.zeros((n_joints, 3)), method="barycentric", report={})
    attrs = {"height": 170.0, "weight": 25.0, "chest": 24.0, "hip": 36.0, "leg_length": 80.0, "arm_length": 60.0}
    reshape = Reshape(vertices=v + 0.01, joints=np.asarray(rig.joints), betas=rng.standard_normal(k),
                      before=attrs, requested=attrs, achieved=attrs, report={})
    return {"fit": fit, "rig": rig, "reshape": reshape, "regression": build_regression(model), "model": model}


def _same_arrays(a, b) -> bool:
    import dataclasses

    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=True)
               for f in dataclasses.fields(a) if isinstance(getattr(b, f.name), np.ndarray))


def stage_loaders():
    """``{kind: load(path)}``: each stage's public loader."""
    from scapekit.fit import Fit
    from scapekit.model import ShapeModel
    from scapekit.reshape import AttributeRegression, Reshape
    from scapekit.rig import Rig

    return {"fit": Fit.load, "rig": Rig.load, "reshape": Reshape.load,
            "regression": AttributeRegression.load, "model": ShapeModel.load}


# --------------------------------------------------------------------------------------
# Mutations

_COUNTS = (0, 1, 2, 3, -1, 99, 255, 256, 65535, 2**31 - 1, 2**31, 2**32 - 1, 2**40, 10**12)
_VALUES = (b"nan", b"-nan", b"inf", b"-inf", b"1e308", b"-1e308", b"1e-320", b"0", b"1e39", b"x", b"",
           b"0x10", b"1,5", b"--1")


def mutate(files: dict[str, bytes], case: Case) -> dict[str, bytes]:
    """``files`` with one of them damaged by ``case.mutation`` (seeded by ``case.seed``)."""
    rng = np.random.default_rng(case.seed)
    names = list(files)
    # mostly the main file; sometimes what sits beside it (a glTF's buffer, an OBJ's texture)
    target = names[0] if len(names) == 1 or rng.random() < 0.7 else names[int(rng.integers(1, len(names)))]
    data = files[target]
    if case.mutation == "header":
        data = _header_edit(data, target, case.kind, rng)
    else:
        data = _byte_edit(data, case.mutation, rng)
    return {**files, target: data}


def _span(n, rng, longest=64):
    start = int(rng.integers(0, max(n, 1)))
    return start, min(n, start + int(rng.integers(1, longest + 1)))


def _near_start(n, rng):
    """A position, half the time in the first 512 bytes (where headers are)."""
    return int(rng.integers(0, min(n, 512))) if rng.random() < 0.5 else int(rng.integers(0, max(n, 1)))


def _byte_edit(data: bytes, mutation: str, rng) -> bytes:
    b = bytearray(data)
    n = len(b)
    if mutation == "flip":
        for _ in range(int(rng.integers(1, 9))):
            b[_near_start(n, rng)] ^= 1 << int(rng.integers(0, 8))
    elif mutation == "truncate":
        b = b[: int(rng.integers(0, n))]
    elif mutation == "splice":  # bytes from elsewhere in the file put over a run
        src, end = _span(n, rng, 256)
        dst = _near_start(n, rng)
        chunk = b[src:end]
        if rng.random() < 0.5:
            b[dst:dst + len(chunk)] = chunk          # overwrite
        else:
            b[dst:dst] = chunk                       # insert
    elif mutation == "zero":
        start, end = _span(n, rng, int(rng.choice([4, 64, 4096])))
        b[start:end] = bytes(end - start)
    elif mutation == "duplicate":
        start, end = _span(n, rng, int(rng.choice([16, 256, 4096])))
        b[end:end] = b[start:end]
    else:
        raise ValueError(mutation)
    return bytes(b)


def _header_edit(data: bytes, name: str, kind: str, rng) -> bytes:
    """A structural edit: what a header or a line declares, made wrong."""
    if name.endswith((".png", ".bin", ".mtl")):
        return _byte_edit(data, "flip", rng)
    if kind.startswith("ply"):
        return _ply_header(data, rng)
    if kind == "glb":
        return _glb_edit(data, rng)
    if kind == "gltf":
        return json.dumps(_gltf_edit(json.loads(data), rng)).encode()
    if kind == "stl-binary":
        b = bytearray(data)
        if rng.random() < 0.5:
            b[80:84] = struct.pack("<I", int(rng.choice(_COUNTS)) % 2**32)
        else:
            b[:80] = b"solid body".ljust(80, b" ")    # a binary STL whose header says ASCII
        return bytes(b)
    if kind in STAGES or kind in CACHED:
        if name.endswith(".json"):
            return _byte_edit(data, "flip", rng)
        return _npz_edit(data, rng)
    return _line_edit(data, kind, rng)


def _number_swap(text: bytes, rng, pattern=rb"-?\d+") -> bytes:
    found = list(re.finditer(pattern, text))
    if not found:
        return text
    m = found[int(rng.integers(len(found)))]
    value = int(rng.choice(_COUNTS))
    if rng.random() < 0.3:  # a near miss: one more or one less than declared
        value = int(m.group()) + int(rng.choice([-1, 1]))
    return text[: m.start()] + str(value).encode() + text[m.end():]


def _ply_header(data: bytes, rng) -> bytes:
    end = data.find(b"end_header")
    if end < 0:
        return _byte_edit(data, "flip", rng)
    head, body = data[:end], data[end:]
    choice = rng.integers(5)
    if choice == 0:
        head = _number_swap(head, rng)                       # a declared count
    elif choice == 1:                                        # a property's type
        types = [b"char", b"uchar", b"short", b"ushort", b"int", b"uint", b"float", b"double", b"int64", b"list"]
        found = list(re.finditer(rb"property (\w+)", head))
        m = found[int(rng.integers(len(found)))]
        head = head[: m.start(1)] + types[int(rng.integers(len(types)))] + head[m.end(1):]
    elif choice == 2:                                        # a line dropped
        lines = head.split(b"\n")
        del lines[int(rng.integers(1, len(lines)))]
        head = b"\n".join(lines)
    elif choice == 3:                                        # the encoding swapped
        formats = [b"ascii", b"binary_little_endian", b"binary_big_endian", b"binary"]
        head = re.sub(rb"format \S+", b"format " + formats[int(rng.integers(len(formats)))], head)
    else:                                                    # an element swapped / renamed
        head = head.replace(b"element face", b"element tmp").replace(b"element vertex", b"element face", 1) \
            .replace(b"element tmp", b"element vertex") if rng.random() < 0.5 else \
            head.replace(b"vertex_indices", b"vertex_index" if b"vertex_index " not in head else b"indices")
    return head + body


def _line_edit(data: bytes, kind: str, rng) -> bytes:
    """OBJ, OFF, ASCII STL: a face index, a coordinate or a declared count made wrong."""
    lines = data.split(b"\n")
    if kind == "off" and rng.random() < 0.5:
        lines[1] = _number_swap(lines[1], rng)               # the "n_verts n_faces 0" line
        return b"\n".join(lines)
    i = int(rng.integers(len(lines)))
    words = lines[i].split()
    if not words:
        return data
    choice = rng.integers(4)
    if choice == 0 and len(words) > 1:                       # a number: huge, negative, NaN, junk
        j = int(rng.integers(1, len(words)))
        words[j] = (str(int(rng.choice(_COUNTS))).encode() if rng.random() < 0.5
                    else _VALUES[int(rng.integers(len(_VALUES)))])
    elif choice == 1 and len(words) > 1:                     # a word dropped
        del words[int(rng.integers(1, len(words)))]
    elif choice == 2:                                        # the line's keyword changed
        words[0] = [b"f", b"v", b"vt", b"vn", b"facet", b"vertex", b"endloop", b"endsolid", b"#"][
            int(rng.integers(9))]
    else:                                                    # a line repeated many times
        lines[i:i] = [lines[i]] * int(rng.integers(2, 2000))
        return b"\n".join(lines)
    lines[i] = b" ".join(words)
    return b"\n".join(lines)


def _gltf_edit(document: dict, rng) -> dict:
    """A JSON edit of a glTF document: an accessor, buffer view, buffer, mesh, node or image."""
    targets = []
    for section in ("accessors", "bufferViews", "buffers", "meshes", "nodes", "images", "materials",
                    "textures", "scenes"):
        for index, item in enumerate(document.get(section, [])):
            targets.append((section, index))
    if not targets:
        return document
    section, index = targets[int(rng.integers(len(targets)))]
    item = document[section][index]
    keys = list(item)
    choice = rng.integers(4)
    if section == "meshes":
        primitive = item["primitives"][0]
        attributes = primitive["attributes"]
        key = list(attributes)[int(rng.integers(len(attributes)))]
        move = rng.integers(4)
        if move == 0:
            attributes[key] = int(rng.choice([0, 1, 2, 7, -1, 99]))   # another or no accessor
        elif move == 1:
            primitive["indices"] = int(rng.choice([0, 1, 2, 99, -1]))
        elif move == 2:
            primitive["mode"] = int(rng.choice([0, 1, 3, 5, 6, 9]))
        else:
            del attributes[key]
    elif section == "nodes" and choice < 2:
        item["matrix"] = [float(x) for x in rng.choice([0.0, np.nan, np.inf, 1e300, -1.0, 1.0], 16)]
    elif choice == 0 and keys:                               # a field dropped
        del item[keys[int(rng.integers(len(keys)))]]
    elif choice == 1 and section == "accessors":             # a degenerate accessor
        field, values = [("count", [0, 1, 2, -1, 10**9, 2**32]), ("componentType", [5120, 5121, 5123, 5125, 5126, 1]),
                         ("type", ["SCALAR", "VEC2", "VEC4", "MAT4", "BOGUS"]), ("byteOffset", [-4, 1, 3, 10**9]),
                         ("normalized", [True]), ("sparse", [{"count": 3}])][int(rng.integers(6))]
        item[field] = values[int(rng.integers(len(values)))]
    elif choice == 2 and section in ("bufferViews", "buffers"):
        field = ["byteLength", "byteOffset", "byteStride", "buffer"][int(rng.integers(4))]
        item[field] = int(rng.choice([0, 1, 3, -1, 255, 2**31, 10**12]))
    else:                                                    # a number field changed
        numeric = [k for k in keys if isinstance(item[k], (int, float)) and not isinstance(item[k], bool)]
        if numeric:
            item[numeric[int(rng.integers(len(numeric)))]] = int(rng.choice(_COUNTS))
        elif keys:
            item[keys[int(rng.integers(len(keys)))]] = None
    return document


def _glb_edit(data: bytes, rng) -> bytes:
    """A GLB with its JSON chunk edited (lengths kept right) or its chunk headers made wrong."""
    if len(data) < 20 or rng.random() < 0.3:
        b = bytearray(data)
        field = int(rng.choice([4, 8, 12, 16]))             # version, total length, JSON length, type
        b[field:field + 4] = struct.pack("<I", int(rng.choice(_COUNTS)) % 2**32)
        return bytes(b)
    json_length = struct.unpack("<I", data[12:16])[0]
    document = json.loads(data[20:20 + json_length])
    rest = data[20 + json_length:]
    text = json.dumps(_gltf_edit(document, rng)).encode()
    text += b" " * (-len(text) % 4)
    total = 12 + 8 + len(text) + len(rest)
    return b"glTF" + struct.pack("<II", 2, total) + struct.pack("<I", len(text)) + b"JSON" + text + rest


def _npz_edit(data: bytes, rng) -> bytes:
    """A stage file with one member's ``.npy`` header or the JSON header edited (zip kept valid)."""
    import zipfile

    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        members = {info.filename: (zf.read(info), info.compress_type) for info in zf.infolist()}
    name = list(members)[int(rng.integers(len(members)))]
    raw, method = members[name]
    array = np.lib.format.read_array(io.BytesIO(raw), allow_pickle=False)
    choice = rng.integers(5)
    if name == "header.npy" or choice == 0:
        name = "header.npy"
        header = json.loads(bytes(members[name][0][128:]).decode(errors="replace") or "{}") \
            if False else json.loads(bytes(np.lib.format.read_array(io.BytesIO(members[name][0]))).decode())
        keys = list(header)
        key = keys[int(rng.integers(len(keys)))]
        header[key] = [None, -1, 10**12, "x", [], {}, float("nan")][int(rng.integers(7))]
        array = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    elif choice == 1:
        array = array.reshape(-1)[: max(0, array.size // 2)]  # a shape the stage does not expect
    elif choice == 2 and array.dtype.kind == "f":
        array = array.copy()
        array.reshape(-1)[: max(1, array.size // 10)] = rng.choice([np.nan, np.inf, 1e308])
    elif choice == 3:
        array = array.astype(rng.choice([np.int8, np.float32, np.complex64, np.bool_]))
    else:
        del members[name]
        name = None
    if name is not None:
        member = io.BytesIO()
        np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)
        members[name] = (member.getvalue(), method)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        for key, (raw, method) in members.items():
            zf.writestr(zipfile.ZipInfo(key, date_time=(1980, 1, 1, 0, 0, 0)), raw, compress_type=method)
    return out.getvalue()


# --------------------------------------------------------------------------------------
# Running a case


@dataclass
class Outcome:
    case: Case
    kind: str            # "loaded", "refused" or "other"
    detail: str = ""     # the refusal's message, or what went wrong


def write(folder: Path, files: dict[str, bytes]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for stale in folder.iterdir():
        stale.unlink()
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return folder / next(iter(files))


def run_case(case: Case, folder: Path, originals: Originals, loaders=None) -> Outcome:
    """Write ``case``'s files into ``folder``, load the main one, and sort the outcome."""
    path = write(folder, mutate(originals.files(case.kind), case))
    if loaders is None and case.kind in CACHED:
        loaders = originals.loaders()
    return check_load(case, path, loaders)


def check_load(case: Case, path: Path, loaders=None) -> Outcome:
    """Load ``path`` as ``case.kind`` and sort the outcome (see the module docstring)."""
    from scapekit.errors import ScapekitError

    try:
        if case.kind in STAGES or case.kind in CACHED:
            value = (loaders or stage_loaders())[case.kind](path)
            problem = _insane_stage(value)
        else:
            from scapekit.scan import load_scan

            problem = _insane_scan(load_scan(path))
    except ScapekitError as exc:
        message = str(exc)
        problem = refusal_problem(message, path)
        return Outcome(case, "other" if problem else "refused", f"{problem}: {message}" if problem else message)
    except Exception as exc:  # noqa: BLE001 - what the contract forbids
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return Outcome(case, "other", f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]} "
                                      f"(at {Path(where.filename).name}:{where.lineno})")
    return Outcome(case, "other", problem) if problem else Outcome(case, "loaded")


def refusal_problem(message: str, path: Path) -> str:
    """What a refusal's message lacks (empty when it keeps the contract)."""
    if "\n" in message.strip():
        return "more than one line"
    if str(path) not in message:
        return "does not name the file"
    if not any(word in message.lower() for word in ACTIONS):
        return "does not say what to do"
    return ""


def _insane_scan(scan) -> str:
    """Why a loaded scan would trip the next stage (empty when it is sane)."""
    from scipy.spatial import cKDTree

    from scapekit.fit.initial_pose import arm_hypotheses, facing_yaws, surface_centre

    v, f, n = np.asarray(scan.vertices), np.asarray(scan.faces), np.asarray(scan.normals)
    if v.ndim != 2 or v.shape[1] != 3 or not np.isfinite(v).all():
        return "loaded vertices are not finite (n, 3)"
    if f.ndim != 2 or f.shape[1] != 3 or (len(f) and (f.min() < 0 or f.max() >= len(v))):
        return "loaded faces are not (m, 3) inside the vertex list"
    if n.shape != v.shape or not np.isfinite(n).all():
        return "loaded normals are not finite (n, 3)"
    if scan.uvs is not None and (scan.uvs.shape != (len(v), 2) or not np.isfinite(scan.uvs).all()):
        return "loaded UVs are not finite (n, 2)"
    if scan.texture is not None:
        np.asarray(scan.texture.convert("RGBA"))  # a texture that only fails when decoded later
    yaws = facing_yaws(v)
    arm_hypotheses(v, yaws[0], ("rest", "t-pose"))
    if not np.isfinite(surface_centre(v)).all() or not np.isfinite(yaws).all():
        return "the first step of fitting gives non-finite cues"
    cKDTree(v).query(v[:5])
    return ""


def _insane_stage(value) -> str:
    """Why a loaded stage value is unusable (empty when its real-valued arrays are finite).

    Arrays on a memory map (the model's: only the pages a caller touches are read) are not
    read through here: the loader does not either, by design (the cache records a digest of
    the file it wrote instead).
    """
    import dataclasses
    import mmap

    fields = dataclasses.fields(value) if dataclasses.is_dataclass(value) else []
    for field in fields:
        array = getattr(value, field.name)
        if not isinstance(array, np.ndarray) or array.dtype.kind != "f":
            continue
        base = array
        while isinstance(base, np.ndarray) and base.base is not None:
            base = base.base
        if isinstance(base, (mmap.mmap, memoryview)):
            continue
        if not np.isfinite(array).all():
            return f"loaded {field.name} holds NaN or infinite values"
    return ""

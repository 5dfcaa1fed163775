"""glTF 2.0 binary (GLB) export of a skinned avatar, and a reader to check what was written.

The exported file holds one mesh (positions, area-weighted normals, optional texture
coordinates and colours), one skin (the bone hierarchy as nodes, inverse bind matrices,
four influences per vertex) and optional animations, as the glTF 2.0 specification
(Khronos, 2017) lays them out. glTF's own frame is the model frame: metres, +Y up, +Z front,
so positions are written unchanged.

Layout of the file:

- nodes ``0 .. n_joints - 1`` are the bones, named after them, in the order given (parents
  first); node ``n_joints`` holds the mesh and the skin and sits at the scene root with an
  identity transform (glTF ignores a skinned mesh node's own transform); a skeleton with
  several roots gets one more, untransformed node above them (a skin needs a common root);
- joint ``j`` of the skin is node ``j``; its inverse bind matrix inverts the bone's world rest
  matrix ``[R_j | p_j]`` (rotation ``R_j``, head position ``p_j``);
- animation channels sample each bone node's local rotation / translation (LINEAR).
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .._io import atomic_write_bytes
from ..errors import BadInputError

__all__ = ["write_glb", "read_glb_skin"]

_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_COMPONENT = {np.dtype(np.float32): _FLOAT, np.dtype(np.uint8): _UBYTE,
              np.dtype(np.uint16): _USHORT, np.dtype(np.uint32): _UINT}
_DTYPE = {v: k for k, v in _COMPONENT.items()}
_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
_WIDTH = {v: k for k, v in _TYPE.items()}
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_LINEAR, _LINEAR_MIPMAP_LINEAR = 9729, 9987
# A light skin tone, sRGB (224, 172, 145) in glTF's linear base colour.
_SKIN_COLOUR = [0.745, 0.413, 0.283, 1.0]
_ANIMATION_KEYS = {"name", "times", "rotations", "translations"}


def _pygltflib():
    try:
        import pygltflib
    except ImportError:  # optional dependency: fail only when glTF is used
        raise BadInputError("glTF export needs pygltflib: pip install pygltflib") from None
    return pygltflib


# --------------------------------------------------------------------------------------------
# Input checks


def _array(name, value, axes, sizes, *, integer=False):
    """``value`` as an array whose shape matches ``axes`` (ints or axis names in ``sizes``)."""
    try:
        a = np.asarray(value) if integer else np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise BadInputError(f"{name} should be a numeric array") from None
    expected = "(" + ", ".join(str(ax) for ax in axes) + ("," if len(axes) == 1 else "") + ")"
    if a.ndim != len(axes):
        raise BadInputError(f"{name} should be an {expected} array, got shape {a.shape}")
    for ax, n in zip(axes, a.shape):
        if isinstance(ax, int) and n != ax or isinstance(ax, str) and sizes.get(ax, n) != n:
            known = ", ".join(f"{k} = {v}" for k, v in sizes.items() if k in axes)
            raise BadInputError(f"{name} should be an {expected} array ({known}), "
                                f"got shape {a.shape}")
        if isinstance(ax, str):
            sizes[ax] = n
    if integer:
        if a.size and not np.issubdtype(a.dtype, np.integer):
            raise BadInputError(f"{name} should be an integer array, got dtype {a.dtype}")
        return a.astype(np.int64)
    if not np.isfinite(a).all():
        raise BadInputError(f"{name} contains NaN or infinite values")
    return a


def _check_rotations(rotations):
    gram = np.einsum("nij,nik->njk", rotations, rotations)
    bad = np.flatnonzero((np.abs(gram - np.eye(3)).max(axis=(1, 2)) > 1e-4)
                         | (np.linalg.det(rotations) <= 0))
    if bad.size:
        raise BadInputError(f"bone_rotations[{bad[0]}] is not a rotation matrix "
                            f"(orthonormal, determinant +1); {bad.size} bone(s) affected")
    u, _, vt = np.linalg.svd(rotations)  # nearest rotations, so quaternions come out unit
    return u @ vt


def _check_skeleton(bone_names, parents, sizes):
    names = tuple(bone_names) if not isinstance(bone_names, str) else None
    if names is None or not all(isinstance(b, str) and b for b in names):
        raise BadInputError("bone_names should be a sequence of non-empty strings")
    sizes["n_joints"] = len(names)
    if not names:
        raise BadInputError("the skeleton has no bones (bone_names is empty)")
    if len(set(names)) != len(names):
        dup = next(b for b in names if names.count(b) > 1)
        raise BadInputError(f"bone_names should be unique; {dup!r} appears twice or more")
    if len(names) > 65535:
        raise BadInputError(f"glTF skins index at most 65535 joints, got {len(names)}")
    parents = _array("parents", parents, ("n_joints",), sizes, integer=True)
    bad = np.flatnonzero((parents < -1) | (parents >= np.arange(len(parents))))
    if bad.size:
        j = bad[0]
        raise BadInputError(f"parents should list each bone's parent before it (-1 for a root); "
                            f"bone {j} ({names[j]!r}) has parent {parents[j]}")
    return names, parents


def _check_folder(path):
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise BadInputError(f"cannot write {path}: folder {folder} does not exist; create it first")
    if path.is_dir():
        raise BadInputError(f"cannot write {path}: it is a folder")


# --------------------------------------------------------------------------------------------
# Geometry


def _vertex_normals(vertices, faces):
    """Area-weighted unit vertex normals; +Y for vertices no triangle with area touches."""
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    doubled = np.cross(v1 - v0, v2 - v0)  # 2 * area * unit normal
    corners = faces.ravel()
    normals = np.stack([np.bincount(corners, weights=np.repeat(doubled[:, c], 3),
                                    minlength=len(vertices)) for c in range(3)], axis=1)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    flat = length[:, 0] <= 1e-300
    normals[flat], length[flat] = (0.0, 1.0, 0.0), 1.0
    return normals / length


def _quaternions(rotations):
    """(n, 3, 3) rotation matrices -> (n, 4) unit quaternions x, y, z, w with w >= 0."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(rotations).as_quat()
    q *= np.where(q[:, 3:] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _influences(weights, sizes, max_influences):
    """The ``max_influences`` largest weights of each vertex, renormalized, as 4 glTF slots.

    Returns joints (n_verts, 4) int, weights (n_verts, 4) float32 summing to 1, and the
    number of vertices that had no weight (put wholly on joint 0, the root).
    """
    n_verts, n_joints = sizes["n_verts"], sizes["n_joints"]
    expected = f"({n_verts}, {n_joints})"
    if sp.issparse(weights):
        if weights.shape != (n_verts, n_joints):
            raise BadInputError(f"weights should be an (n_verts, n_joints) = {expected} matrix, "
                                f"got shape {weights.shape}")
        w = sp.csr_matrix(weights, dtype=float, copy=True)
        w.sum_duplicates()
        if not np.isfinite(w.data).all():
            raise BadInputError("weights contain NaN or infinite values")
        counts = np.diff(w.indptr)
        width = max(int(counts.max(initial=0)), max_influences)
        rows = np.repeat(np.arange(n_verts), counts)
        slot = np.arange(w.nnz) - np.repeat(w.indptr[:-1], counts)
        values = np.zeros((n_verts, width))
        columns = np.zeros((n_verts, width), dtype=np.int64)
        values[rows, slot], columns[rows, slot] = w.data, w.indices
    else:
        values = _array("weights", weights, ("n_verts", "n_joints"), sizes)
        columns = np.broadcast_to(np.arange(n_joints), values.shape)
    if (values < 0).any():
        raise BadInputError(f"weights should be non-negative; {int((values < 0).any(1).sum())} "
                            f"vertices have negative weights")
    keep = min(max_influences, values.shape[1])
    order = np.argsort(-values, axis=1, kind="stable")[:, :keep]
    top = np.take_along_axis(values, order, axis=1)
    joints = np.where(top > 0, np.take_along_axis(columns, order, axis=1), 0)
    total = top.sum(axis=1)
    empty = total <= 0
    top[empty, 0], total[empty] = 1.0, 1.0
    top /= total[:, None]
    pad = 4 - keep
    joints = np.pad(joints, ((0, 0), (0, pad)))
    top32 = np.pad(top, ((0, 0), (0, pad))).astype(np.float32)
    # Put the float32 rounding residue on the largest slot, so each row sums to 1 in float32.
    top32[:, 0] += (1.0 - top32.sum(axis=1, dtype=np.float64)).astype(np.float32)
    return joints, top32, int(empty.sum())


# --------------------------------------------------------------------------------------------
# Materials and animations


def _png(texture):
    try:
        from PIL import Image
    except ImportError:
        raise BadInputError("a texture needs Pillow: pip install Pillow") from None
    if isinstance(texture, np.ndarray):
        if texture.dtype != np.uint8 or texture.ndim != 3 or texture.shape[2] not in (3, 4):
            raise BadInputError(f"texture should be a PIL image or an (height, width, 3|4) uint8 "
                                f"array, got {texture.dtype} {texture.shape}")
        texture = Image.fromarray(texture)
    if not isinstance(texture, Image.Image):
        raise BadInputError(f"texture should be a PIL image, got {type(texture).__name__}")
    alpha = texture.mode in ("RGBA", "LA", "PA") or "transparency" in texture.info
    image = texture.convert("RGBA" if alpha else "RGB")
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")  # PIL writes no timestamp: same image, same bytes
    return buffer.getvalue()


def _colours(vertex_colors, sizes):
    a = np.asarray(vertex_colors)
    if a.ndim != 2 or a.shape[0] != sizes["n_verts"] or a.shape[1] not in (3, 4):
        raise BadInputError(f"vertex_colors should be an (n_verts, 3|4) array with n_verts = "
                            f"{sizes['n_verts']}, got shape {a.shape}")
    if a.dtype == np.uint8:
        return a, True
    a = _array("vertex_colors", a, ("n_verts", a.shape[1]), sizes)
    if (a < 0).any() or (a > 1).any():
        raise BadInputError("float vertex_colors should lie in [0, 1] (or pass uint8 0..255)")
    return a.astype(np.float32), False


def _check_animation(i, animation, bone_index):
    if not isinstance(animation, dict):
        raise BadInputError(f"animations[{i}] should be a dict with name, times, rotations, "
                            f"translations")
    unknown = sorted(set(animation) - _ANIMATION_KEYS)
    if unknown:
        raise BadInputError(f"animations[{i}] has unknown keys {unknown}; "
                            f"use {sorted(_ANIMATION_KEYS)}")
    name = animation.get("name", f"animation {i}")
    if not isinstance(name, str):
        raise BadInputError(f"animations[{i}]['name'] should be a string")
    if "times" not in animation:
        raise BadInputError(f"animations[{i}] ({name!r}) has no 'times'")
    sizes = {}
    times = _array(f"animation {name!r} times", animation["times"], ("n_keys",), sizes)
    t32 = times.astype(np.float32)
    if len(t32) == 0 or (t32 < 0).any() or (np.diff(t32) <= 0).any():
        raise BadInputError(f"animation {name!r} times should be non-negative seconds, strictly "
                            f"increasing (also in float32), with at least one key")
    channels = []
    for path, width in (("rotation", 4), ("translation", 3)):
        tracks = animation.get(path + "s", {}) or {}
        if not isinstance(tracks, dict):
            raise BadInputError(f"animation {name!r} {path}s should be a dict bone name -> keys")
        for bone, keys in tracks.items():
            if bone not in bone_index:
                raise BadInputError(f"animation {name!r} animates {bone!r}, which is not a bone "
                                    f"of this skeleton")
            keys = _array(f"animation {name!r} {path}s[{bone!r}]", keys, ("n_keys", width), sizes)
            if path == "rotation":
                norm = np.linalg.norm(keys, axis=1, keepdims=True)
                if (norm < 1e-12).any():
                    raise BadInputError(f"animation {name!r} rotations[{bone!r}] has a zero "
                                        f"quaternion; give unit quaternions x, y, z, w")
                keys = keys / norm
            channels.append((bone_index[bone], path, keys.astype(np.float32)))
    if not channels:
        raise BadInputError(f"animation {name!r} has no rotations or translations")
    return name, t32, channels


# --------------------------------------------------------------------------------------------
# The binary buffer


class _Buffer:
    """Accumulates 4-byte-aligned buffer views and their accessors for one GLB buffer."""

    def __init__(self, g):
        self.g, self.gltf, self.chunks, self.length = g, g.GLTF2(), [], 0

    def view(self, data, target=None, stride=None):
        pad = -self.length % 4
        self.chunks.append(b"\0" * pad)
        self.length += pad
        self.gltf.bufferViews.append(self.g.BufferView(
            buffer=0, byteOffset=self.length, byteLength=len(data), target=target,
            byteStride=stride))
        self.chunks.append(data)
        self.length += len(data)
        return len(self.gltf.bufferViews) - 1

    def accessor(self, array, kind=None, *, target=None, normalized=False, bounds=False):
        array = np.ascontiguousarray(array)
        flat = array.reshape(len(array), -1)
        width = flat.shape[1]
        element = flat.dtype.itemsize * width
        stride = None
        if target == _ARRAY_BUFFER and element % 4:  # vertex elements must be 4-byte aligned
            stride = element + (-element % 4)
            padded = np.zeros((len(flat), stride), dtype=np.uint8)
            padded[:, :element] = flat.view(np.uint8).reshape(len(flat), element)
            data = padded.tobytes()
        else:
            data = flat.tobytes()
        extra = {}
        if bounds:
            extra = dict(min=flat.min(axis=0).astype(float).tolist(),
                         max=flat.max(axis=0).astype(float).tolist())
        self.gltf.accessors.append(self.g.Accessor(
            bufferView=self.view(data, target, stride), componentType=_COMPONENT[flat.dtype],
            normalized=normalized or None, count=len(flat), type=kind or _TYPE[width], **extra))
        return len(self.gltf.accessors) - 1

    def blob(self):
        self.chunks.append(b"\0" * (-self.length % 4))
        return b"".join(self.chunks)


# --------------------------------------------------------------------------------------------
# Public API


def write_glb(path, vertices, faces, *, bone_names, parents, joint_positions, weights,
              bone_rotations=None, uvs=None, texture=None, vertex_colors=None,
              animations=None, max_influences=4, name="scapekit avatar"):
    """Write a skinned avatar as one binary glTF 2.0 file (``.glb``).

    Parameters
    ----------
    path : str or path-like
        Destination file; its folder must exist. Written atomically (temporary file in the
        same folder, then a rename) with the umask's permissions.
    vertices : (n_verts, 3) float array
        Rest-pose positions, metres, +Y up, +Z front (glTF's frame; written unchanged).
    faces : (n_faces, 3) int array
        Triangles, counter-clockwise seen from outside.
    bone_names : sequence of str, length n_joints
        Unique bone names; the bone nodes carry them.
    parents : (n_joints,) int array
        Parent of each bone, -1 for a root; parents come before their children.
    joint_positions : (n_joints, 3) float array
        World rest position of each bone's head (its joint), metres.
    weights : (n_verts, n_joints) float array or scipy.sparse matrix
        Non-negative skin weights. Each vertex keeps its ``max_influences`` largest weights,
        renormalized to sum to one; a vertex with no weight goes wholly to joint 0 (the root),
        with a warning that counts them.
    bone_rotations : (n_joints, 3, 3) float array, optional
        World rest orientation of each bone (columns: the bone's local axes). Each node then
        gets local rotation ``R_parent^T R`` and translation ``R_parent^T (p - p_parent)``.
        Without it, rotations are identity and translations are offsets from the parent.
    uvs : (n_verts, 2) float array, optional
        Per-vertex texture coordinates, origin bottom-left; written as glTF's top-left
        ``(u, 1 - v)``.
    texture : PIL.Image.Image or (height, width, 3|4) uint8 array, optional
        Base colour image, embedded as PNG; needs ``uvs``.
    vertex_colors : (n_verts, 3|4) uint8 or float array in [0, 1], optional
        Written as ``COLOR_0`` (uint8 as normalized unsigned bytes).
    animations : list of dict, optional
        Each ``{"name": str, "times": (n_keys,) seconds, "rotations": {bone: (n_keys, 4)},
        "translations": {bone: (n_keys, 3)}}``. Rotations are quaternions x, y, z, w
        (normalized here) giving the bone node's full *local* rotation, which replaces its
        rest rotation (compose with ``R_parent^T R`` to pose relative to rest); translations
        are local too. Times must increase strictly. Sampled LINEAR.
    max_influences : int, 1 to 4
        Joints kept per vertex.
    name : str
        Name of the mesh and its node.

    Returns
    -------
    pathlib.Path
        The file written. Same inputs give the same bytes (no timestamps; generator
        ``"scapekit"``).

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    >>> out = os.path.join(tempfile.mkdtemp(), "tri.glb")
    >>> _ = write_glb(out, v, [[0, 1, 2]], bone_names=["root"], parents=[-1],
    ...               joint_positions=[[0, 0, 0]], weights=np.ones((3, 1)))
    >>> read_glb_skin(out)["bone_names"]
    ('root',)
    """
    path = Path(path)
    _check_folder(path)  # before any work
    g = _pygltflib()
    sizes = {}
    vertices = _array("vertices", vertices, ("n_verts", 3), sizes)
    faces = _array("faces", faces, ("n_faces", 3), sizes, integer=True)
    if not len(vertices) or not len(faces):
        raise BadInputError("the mesh needs at least one vertex and one triangle")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise BadInputError(f"faces should index vertices 0..{len(vertices) - 1}, "
                            f"found {faces.min()}..{faces.max()}")
    names, parents = _check_skeleton(bone_names, parents, sizes)
    heads = _array("joint_positions", joint_positions, ("n_joints", 3), sizes)
    if not (isinstance(max_influences, (int, np.integer)) and 1 <= max_influences <= 4):
        raise BadInputError(f"max_influences should be an integer from 1 to 4, "
                            f"got {max_influences!r}")
    if bone_rotations is not None:
        world = _check_rotations(
            _array("bone_rotations", bone_rotations, ("n_joints", 3, 3), sizes))
    else:
        world = np.broadcast_to(np.eye(3), (len(names), 3, 3))
    if uvs is not None:
        uvs = _array("uvs", uvs, ("n_verts", 2), sizes)
    if texture is not None and uvs is None:
        raise BadInputError("a texture needs per-vertex uvs")
    colours = _colours(vertex_colors, sizes) if vertex_colors is not None else None
    bone_index = {b: j for j, b in enumerate(names)}
    clips = [_check_animation(i, a, bone_index) for i, a in enumerate(animations or [])]
    joints, skin_weights, n_empty = _influences(weights, sizes, int(max_influences))
    if n_empty:
        warnings.warn(f"{n_empty} vertices have no skin weight; they follow the root bone "
                      f"{names[0]!r}", stacklevel=2)

    buf = _Buffer(g)
    gltf = buf.gltf
    gltf.asset = g.Asset(generator="scapekit", version="2.0")

    # Mesh.
    positions = vertices.astype(np.float32)
    attributes = g.Attributes(
        POSITION=buf.accessor(positions, target=_ARRAY_BUFFER, bounds=True),
        NORMAL=buf.accessor(_vertex_normals(vertices, faces).astype(np.float32),
                            target=_ARRAY_BUFFER))
    if uvs is not None:
        flipped = np.column_stack([uvs[:, 0], 1.0 - uvs[:, 1]]).astype(np.float32)
        attributes.TEXCOORD_0 = buf.accessor(flipped, target=_ARRAY_BUFFER)
    if colours is not None:
        attributes.COLOR_0 = buf.accessor(colours[0], target=_ARRAY_BUFFER, normalized=colours[1])
    joint_type = np.uint8 if len(names) < 256 else np.uint16
    attributes.JOINTS_0 = buf.accessor(joints.astype(joint_type), target=_ARRAY_BUFFER)
    attributes.WEIGHTS_0 = buf.accessor(skin_weights, target=_ARRAY_BUFFER)
    index_type = np.uint16 if len(vertices) < 65535 else np.uint32
    indices = buf.accessor(faces.ravel().astype(index_type), target=_ELEMENT_ARRAY_BUFFER)

    # Material: texture, else vertex colours on white, else a plain skin colour.
    pbr = g.PbrMetallicRoughness(metallicFactor=0.0, roughnessFactor=0.7,
                                 baseColorFactor=[1.0, 1.0, 1.0, 1.0])
    if texture is not None:
        gltf.images.append(g.Image(bufferView=buf.view(_png(texture)), mimeType="image/png",
                                   name=f"{name} texture"))
        gltf.samplers.append(g.Sampler(magFilter=_LINEAR, minFilter=_LINEAR_MIPMAP_LINEAR))
        gltf.textures.append(g.Texture(sampler=0, source=0))
        pbr.baseColorTexture = g.TextureInfo(index=0)
    elif colours is None:
        pbr.baseColorFactor = list(_SKIN_COLOUR)
    gltf.materials.append(g.Material(name="skin", pbrMetallicRoughness=pbr))
    gltf.meshes.append(g.Mesh(name=name, primitives=[
        g.Primitive(attributes=attributes, indices=indices, material=0)]))

    # Skeleton: node j is bone j; local rest transforms from the world rest frames.
    parent_rot = np.array([world[p] if p >= 0 else np.eye(3) for p in parents])
    parent_pos = np.array([heads[p] if p >= 0 else np.zeros(3) for p in parents])
    local_t = np.einsum("nji,nj->ni", parent_rot, heads - parent_pos)
    local_q = (_quaternions(np.einsum("nji,njk->nik", parent_rot, world))
               if bone_rotations is not None else None)
    for j, bone in enumerate(names):
        gltf.nodes.append(g.Node(
            name=bone, translation=local_t[j].tolist(),
            rotation=local_q[j].tolist() if local_q is not None else None,
            children=np.flatnonzero(parents == j).tolist()))
    inverse_bind = np.zeros((len(names), 4, 4))
    inverse_bind[:, :3, :3] = np.transpose(world, (0, 2, 1))
    inverse_bind[:, :3, 3] = 0.0 - np.einsum("nji,nj->ni", world, heads)
    inverse_bind[:, 3, 3] = 1.0
    column_major = np.transpose(inverse_bind, (0, 2, 1)).reshape(-1, 16).astype(np.float32)
    roots = np.flatnonzero(parents < 0).tolist()
    gltf.nodes.append(g.Node(name=name, mesh=0, skin=0))
    if len(roots) > 1:  # a skin's joints need one common root: an untransformed armature node
        gltf.nodes.append(g.Node(name=f"{name} armature", children=roots))
        roots = [len(gltf.nodes) - 1]
    gltf.skins.append(g.Skin(name="skeleton", joints=list(range(len(names))),
                             inverseBindMatrices=buf.accessor(column_major, "MAT4"),
                             skeleton=roots[0]))
    gltf.scenes.append(g.Scene(name=name, nodes=roots + [len(names)]))
    gltf.scene = 0

    # Animations.
    for clip_name, times, channels in clips:
        clip = g.Animation(name=clip_name)
        t_accessor = buf.accessor(times, bounds=True)
        for node, target, keys in channels:
            clip.samplers.append(g.AnimationSampler(
                input=t_accessor, output=buf.accessor(keys), interpolation="LINEAR"))
            clip.channels.append(g.AnimationChannel(
                sampler=len(clip.samplers) - 1,
                target=g.AnimationChannelTarget(node=node, path=target)))
        gltf.animations.append(clip)

    gltf.buffers.append(g.Buffer(byteLength=buf.length))
    gltf.set_binary_blob(buf.blob())
    return atomic_write_bytes(path, b"".join(gltf.save_to_bytes()))


def _read_accessor(gltf, blob, index):
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    dtype = _DTYPE[acc.componentType]
    width = _WIDTH[acc.type]
    stride = view.byteStride or dtype.itemsize * width
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    data = np.ndarray((acc.count, width), dtype=dtype, buffer=blob, offset=start,
                      strides=(stride, dtype.itemsize)).copy()
    return data if width > 1 else data[:, 0]


def _local_matrix(node):
    if node.matrix:
        return np.array(node.matrix, dtype=float).reshape(4, 4).T
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(node.rotation or [0, 0, 0, 1]).as_matrix()
    m[:3, :3] *= np.asarray(node.scale or [1, 1, 1], dtype=float)
    m[:3, 3] = node.translation or [0, 0, 0]
    return m


def read_glb_skin(path):
    """Read back the skinned mesh of a GLB file (the first mesh with a skin) with pygltflib.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    dict
        ``positions`` (n_verts, 3) float32; ``faces`` (n_faces, 3) int64; ``normals``,
        ``uvs`` (origin bottom-left, as :func:`write_glb` takes them) and ``colors`` when
        present, else None; ``bone_names`` tuple; ``parents`` (n_joints,) int, -1 for roots;
        ``joint_positions`` (n_joints, 3) and ``joint_rotations`` (n_joints, 3, 3): world rest
        transforms composed from the node hierarchy; ``inverse_bind_matrices``
        (n_joints, 4, 4), row-major math convention; ``joints`` (n_verts, 4) int and
        ``weights`` (n_verts, 4) float32; ``has_texture`` bool; ``animations``: list of
        dicts in :func:`write_glb`'s format; ``n_animation_channels`` int.
    """
    g = _pygltflib()
    path = Path(path)
    if not path.is_file():
        raise BadInputError(f"{path}: no such file")
    try:
        gltf = g.GLTF2.load_binary(path)
    except Exception as exc:  # pygltflib raises assorted errors on foreign files
        raise BadInputError(f"{path}: not a GLB file ({exc})") from None
    blob = gltf.binary_blob() if gltf is not None else None
    nodes = gltf.nodes if blob else []
    mesh_nodes = [n for n in nodes if n.mesh is not None and n.skin is not None]
    if not mesh_nodes:
        raise BadInputError(f"{path}: no skinned mesh in this GLB file")
    primitive = gltf.meshes[mesh_nodes[0].mesh].primitives[0]
    skin = gltf.skins[mesh_nodes[0].skin]
    attr = primitive.attributes

    def read(index):
        return None if index is None else _read_accessor(gltf, blob, index)

    parent_of = {c: i for i, n in enumerate(gltf.nodes) for c in (n.children or [])}
    world = {}

    def world_matrix(i):
        if i not in world:
            local = _local_matrix(gltf.nodes[i])
            world[i] = world_matrix(parent_of[i]) @ local if i in parent_of else local
        return world[i]

    joint_nodes = list(skin.joints)
    matrices = np.array([world_matrix(i) for i in joint_nodes])
    parents = np.array([joint_nodes.index(parent_of[i]) if parent_of.get(i) in joint_nodes else -1
                        for i in joint_nodes], dtype=np.int64)
    uvs = read(attr.TEXCOORD_0)
    if uvs is not None:
        uvs = np.column_stack([uvs[:, 0], 1.0 - uvs[:, 1]])
    animations, n_channels = [], 0
    for clip in gltf.animations:
        out = {"name": clip.name, "times": None, "rotations": {}, "translations": {}}
        for channel in clip.channels:
            sampler = clip.samplers[channel.sampler]
            out["times"] = read(sampler.input) if out["times"] is None else out["times"]
            if channel.target.path in ("rotation", "translation"):
                out[channel.target.path + "s"][gltf.nodes[channel.target.node].name] = read(
                    sampler.output)
            n_channels += 1
        animations.append(out)
    material = gltf.materials[primitive.material] if primitive.material is not None else None
    return {
        "positions": read(attr.POSITION),
        "faces": read(primitive.indices).astype(np.int64).reshape(-1, 3),
        "normals": read(attr.NORMAL),
        "uvs": uvs,
        "colors": read(attr.COLOR_0),
        "bone_names": tuple(gltf.nodes[i].name for i in joint_nodes),
        "parents": parents,
        "joint_positions": matrices[:, :3, 3],
        "joint_rotations": matrices[:, :3, :3],
        "inverse_bind_matrices": np.transpose(
            read(skin.inverseBindMatrices).reshape(-1, 4, 4), (0, 2, 1)).astype(float),
        "joints": read(attr.JOINTS_0).astype(np.int64),
        "weights": read(attr.WEIGHTS_0),
        "has_texture": bool(material and material.pbrMetallicRoughness
                            and material.pbrMetallicRoughness.baseColorTexture),
        "animations": animations,
        "n_animation_channels": n_channels,
    }


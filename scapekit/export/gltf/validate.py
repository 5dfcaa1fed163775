"""Everything :func:`~scapekit.export.write_glb` takes, checked before any work.

Arrays go through the package's one checker (:mod:`scapekit._checks`); what is particular to
glTF — bone names as node names, at most 65535 joints, four influences per vertex, uint8 or
[0, 1] colours, the animation dicts — is checked here. Every failure is a one-line
:class:`~scapekit.errors.BadInputError`.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from ..._checks import as_array, as_faces, as_parents, as_rotations
from ...errors import BadInputError

ANIMATION_KEYS = {"name", "times", "rotations", "translations"}


class GlbInputs(NamedTuple):
    """What :func:`check_inputs` returns: the avatar, checked and in the writer's dtypes.

    ``world`` is (n_joints, 3, 3), identity when no bone rotations were given
    (``has_rotations`` False); ``colours`` is ``(array, normalized)`` or None; ``png`` the
    texture encoded as PNG or None; ``clips`` one ``(name, times, channels)`` per animation
    (:func:`check_animation`); ``joints`` / ``skin_weights`` the four glTF influence slots
    and ``n_empty`` the vertices that had no weight (:func:`influences`).
    """

    vertices: np.ndarray
    faces: np.ndarray
    names: tuple
    parents: np.ndarray
    heads: np.ndarray
    world: np.ndarray
    has_rotations: bool
    uvs: np.ndarray | None
    colours: tuple | None
    png: bytes | None
    clips: list
    joints: np.ndarray
    skin_weights: np.ndarray
    n_empty: int


def check_folder(path: Path) -> None:
    """Refuse a destination whose folder is missing, or that is itself a folder."""
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise BadInputError(f"cannot write {path}: folder {folder} does not exist; create it first")
    if path.is_dir():
        raise BadInputError(f"cannot write {path}: it is a folder")


def check_skeleton(bone_names, parents, sizes: dict) -> tuple[tuple, np.ndarray]:
    """Unique, non-empty bone names (at most 65535, glTF's joint index limit) and parents
    listed before their children; records ``sizes["n_joints"]``."""
    names = tuple(bone_names) if not isinstance(bone_names, str) and bone_names is not None else None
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
    return names, as_parents(parents, len(names), topological=True, bone_names=names)


def check_colours(vertex_colors, sizes: dict) -> tuple[np.ndarray, bool]:
    """``(colours, normalized)``: uint8 colours as they are (normalized bytes in the file),
    float colours in [0, 1] as float32; 3 or 4 channels."""
    a = np.asarray(vertex_colors)
    if a.ndim != 2 or a.shape[0] != sizes["n_verts"] or a.shape[1] not in (3, 4):
        raise BadInputError(f"vertex_colors should be an (n_verts, 3|4) array with n_verts = "
                            f"{sizes['n_verts']}, got shape {a.shape}")
    if a.dtype == np.uint8:
        return a, True
    a = as_array(a, "vertex_colors", ("n_verts", a.shape[1]), sizes)
    if (a < 0).any() or (a > 1).any():
        raise BadInputError("float vertex_colors should lie in [0, 1] (or pass uint8 0..255)")
    return a.astype(np.float32), False


def check_animation(i: int, animation, bone_index: dict) -> tuple[str, np.ndarray, list]:
    """One animation dict as ``(name, times (n_keys,) float32, channels)``.

    ``channels`` is a list of ``(node, "rotation" | "translation", keys float32)``; rotation
    keys are normalized to unit quaternions.
    """
    if not isinstance(animation, dict):
        raise BadInputError(f"animations[{i}] should be a dict with name, times, rotations, "
                            f"translations")
    unknown = sorted(set(animation) - ANIMATION_KEYS)
    if unknown:
        raise BadInputError(f"animations[{i}] has unknown keys {unknown}; "
                            f"use {sorted(ANIMATION_KEYS)}")
    name = animation.get("name", f"animation {i}")
    if not isinstance(name, str):
        raise BadInputError(f"animations[{i}]['name'] should be a string")
    if "times" not in animation:
        raise BadInputError(f"animations[{i}] ({name!r}) has no 'times'")
    sizes = {}
    t32 = as_array(animation["times"], f"animation {name!r} times", ("n_keys",), sizes).astype(np.float32)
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
            keys = as_array(keys, f"animation {name!r} {path}s[{bone!r}]", ("n_keys", width), sizes)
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


def _sparse_rows(weights, n_verts: int, n_joints: int, max_influences: int):
    """A sparse weight matrix's rows as dense ``(values, columns)``, (n_verts, width) each."""
    if weights.shape != (n_verts, n_joints):
        raise BadInputError(f"weights should be an (n_verts, n_joints) = ({n_verts}, {n_joints}) "
                            f"matrix, got shape {weights.shape}")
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
    return values, columns


def influences(weights, sizes: dict, max_influences: int) -> tuple[np.ndarray, np.ndarray, int]:
    """The ``max_influences`` largest weights of each vertex, renormalized, as 4 glTF slots.

    Returns joints (n_verts, 4) int, weights (n_verts, 4) float32 summing to 1, and the
    number of vertices that had no weight (put wholly on joint 0, the root).
    """
    if sp.issparse(weights):
        values, columns = _sparse_rows(weights, sizes["n_verts"], sizes["n_joints"], max_influences)
    else:
        values = as_array(weights, "weights", ("n_verts", "n_joints"), sizes)
        columns = np.broadcast_to(np.arange(sizes["n_joints"]), values.shape)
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


def texture_png(texture) -> bytes:
    """A PIL image or (height, width, 3|4) uint8 array as PNG bytes (RGB, or RGBA with alpha)."""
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


def check_inputs(vertices, faces, *, bone_names, parents, joint_positions, weights,
                 bone_rotations, uvs, texture, vertex_colors, animations,
                 max_influences) -> GlbInputs:
    """All of :func:`~scapekit.export.write_glb`'s arguments but the path and name, checked
    against each other (one ``n_verts``, one ``n_joints``)."""
    sizes = {}
    vertices = as_array(vertices, "vertices", ("n_verts", 3), sizes)
    faces = as_faces(faces, len(vertices), allow_empty=True)
    if not len(vertices) or not len(faces):
        raise BadInputError("the mesh needs at least one vertex and one triangle")
    names, parents = check_skeleton(bone_names, parents, sizes)
    heads = as_array(joint_positions, "joint_positions", ("n_joints", 3), sizes)
    if not (isinstance(max_influences, (int, np.integer)) and 1 <= max_influences <= 4):
        raise BadInputError(f"max_influences should be an integer from 1 to 4, "
                            f"got {max_influences!r}")
    if bone_rotations is not None:  # snapped to the nearest rotations: unit quaternions
        world = as_rotations(bone_rotations, "bone_rotations", n=len(names))
    else:
        world = np.broadcast_to(np.eye(3), (len(names), 3, 3))
    if uvs is not None:
        uvs = as_array(uvs, "uvs", ("n_verts", 2), sizes)
    if texture is not None and uvs is None:
        raise BadInputError("a texture needs per-vertex uvs")
    colours = check_colours(vertex_colors, sizes) if vertex_colors is not None else None
    bone_index = {b: j for j, b in enumerate(names)}
    clips = [check_animation(i, a, bone_index) for i, a in enumerate(animations or [])]
    joints, skin_weights, n_empty = influences(weights, sizes, int(max_influences))
    png = texture_png(texture) if texture is not None else None
    return GlbInputs(vertices, faces, names, parents, heads, world, bone_rotations is not None,
                     uvs, colours, png, clips, joints, skin_weights, n_empty)

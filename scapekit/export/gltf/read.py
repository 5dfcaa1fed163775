"""Reading back the skinned mesh of a GLB file, to check what :func:`write_glb` wrote."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import BadInputError
from .buffer import pygltflib, read_accessor

__all__ = ["read_glb_skin"]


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
    gltf, blob, mesh_node = _load(Path(path))
    primitive = gltf.meshes[mesh_node.mesh].primitives[0]
    skin = gltf.skins[mesh_node.skin]
    attr = primitive.attributes

    def read(index):
        return None if index is None else read_accessor(gltf, blob, index)

    names, parents, matrices = _skeleton(gltf, skin)
    uvs = read(attr.TEXCOORD_0)
    if uvs is not None:
        uvs = np.column_stack([uvs[:, 0], 1.0 - uvs[:, 1]])
    animations, n_channels = _animations(gltf, read)
    material = gltf.materials[primitive.material] if primitive.material is not None else None
    return {
        "positions": read(attr.POSITION),
        "faces": read(primitive.indices).astype(np.int64).reshape(-1, 3),
        "normals": read(attr.NORMAL),
        "uvs": uvs,
        "colors": read(attr.COLOR_0),
        "bone_names": names,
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


def _load(path: Path):
    """``(gltf, binary blob, first node with a mesh and a skin)``, or a one-line error."""
    g = pygltflib()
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
    return gltf, blob, mesh_nodes[0]


def _local_matrix(node):
    """A node's local transform as a 4 x 4 matrix (its matrix, else T R S)."""
    if node.matrix:
        return np.array(node.matrix, dtype=float).reshape(4, 4).T
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(node.rotation or [0, 0, 0, 1]).as_matrix()
    m[:3, :3] *= np.asarray(node.scale or [1, 1, 1], dtype=float)
    m[:3, 3] = node.translation or [0, 0, 0]
    return m


def _skeleton(gltf, skin):
    """The skin's joints: names, parents (-1 where the parent is not a joint) and world rest
    matrices (n_joints, 4, 4) composed down the node hierarchy."""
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
    return tuple(gltf.nodes[i].name for i in joint_nodes), parents, matrices


def _animations(gltf, read):
    """Every animation as a dict in :func:`write_glb`'s format, and the channel count."""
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
    return animations, n_channels

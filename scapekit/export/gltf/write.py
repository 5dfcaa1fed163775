"""Writing a skinned avatar as one GLB: mesh, material, skeleton and skin, animations."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..._io import atomic_write_bytes
from ...geometry import matrix_to_quaternion, vertex_normals
from .buffer import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, LINEAR, LINEAR_MIPMAP_LINEAR, Buffer, pygltflib
from .validate import GlbInputs, check_folder, check_inputs

__all__ = ["write_glb"]

# A light skin tone, sRGB (224, 172, 145) in glTF's linear base colour.
SKIN_COLOUR = [0.745, 0.413, 0.283, 1.0]


def write_glb(path, vertices, faces, *, bone_names, parents, joint_positions, weights,
              bone_rotations=None, uvs=None, texture=None, vertex_colors=None,
              animations=None, max_influences=4, name="scapekit avatar", static=None):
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
    static : dict, optional
        An unskinned part drawn beside the avatar (what a scan stood on: a floor, a plinth):
        ``{"vertices": (k, 3) metres, "faces": (f, 3), "uvs": (k, 2) or None,
        "vertex_colors": (k, 3|4) or None, "name": str}``, in the avatar's material (its
        texture when ``uvs`` are given). It does not move with the skeleton.

    Returns
    -------
    pathlib.Path
        The file written. Same inputs give the same bytes (no timestamps; generator
        ``"scapekit"``).

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> from scapekit.export import read_glb_skin
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    >>> out = os.path.join(tempfile.mkdtemp(), "tri.glb")
    >>> _ = write_glb(out, v, [[0, 1, 2]], bone_names=["root"], parents=[-1],
    ...               joint_positions=[[0, 0, 0]], weights=np.ones((3, 1)))
    >>> read_glb_skin(out)["bone_names"]
    ('root',)
    """
    path = Path(path)
    check_folder(path)  # before any work
    g = pygltflib()
    glb = check_inputs(vertices, faces, bone_names=bone_names, parents=parents,
                       joint_positions=joint_positions, weights=weights,
                       bone_rotations=bone_rotations, uvs=uvs, texture=texture,
                       vertex_colors=vertex_colors, animations=animations,
                       max_influences=max_influences)
    if glb.n_empty:
        warnings.warn(f"{glb.n_empty} vertices have no skin weight; they follow the root bone "
                      f"{glb.names[0]!r}", stacklevel=2)
    buf = Buffer(g)
    buf.gltf.asset = g.Asset(generator="scapekit", version="2.0")
    _add_mesh(buf, glb, name)
    _add_skeleton(buf, glb, name)
    if static is not None:
        _add_static(buf, glb, static)
    _add_animations(buf, glb.clips)
    buf.gltf.buffers.append(g.Buffer(byteLength=buf.length))
    buf.gltf.set_binary_blob(buf.blob())
    return atomic_write_bytes(path, b"".join(buf.gltf.save_to_bytes()))


def _add_mesh(buf: Buffer, glb: GlbInputs, name: str) -> None:
    """The vertex attributes, the triangle indices, the material and the mesh."""
    g = buf.g
    attributes = g.Attributes(
        POSITION=buf.accessor(glb.vertices.astype(np.float32), target=ARRAY_BUFFER, bounds=True),
        NORMAL=buf.accessor(vertex_normals(glb.vertices, glb.faces, fallback=(0.0, 1.0, 0.0))
                            .astype(np.float32), target=ARRAY_BUFFER))
    if glb.uvs is not None:
        flipped = np.column_stack([glb.uvs[:, 0], 1.0 - glb.uvs[:, 1]]).astype(np.float32)
        attributes.TEXCOORD_0 = buf.accessor(flipped, target=ARRAY_BUFFER)
    if glb.colours is not None:
        colours, normalized = glb.colours
        attributes.COLOR_0 = buf.accessor(colours, target=ARRAY_BUFFER, normalized=normalized)
    joint_type = np.uint8 if len(glb.names) < 256 else np.uint16
    attributes.JOINTS_0 = buf.accessor(glb.joints.astype(joint_type), target=ARRAY_BUFFER)
    attributes.WEIGHTS_0 = buf.accessor(glb.skin_weights, target=ARRAY_BUFFER)
    index_type = np.uint16 if len(glb.vertices) < 65535 else np.uint32
    indices = buf.accessor(glb.faces.ravel().astype(index_type), target=ELEMENT_ARRAY_BUFFER)
    buf.gltf.materials.append(_material(buf, glb, name))
    buf.gltf.meshes.append(g.Mesh(name=name, primitives=[
        g.Primitive(attributes=attributes, indices=indices, material=0)]))


def _material(buf: Buffer, glb: GlbInputs, name: str):
    """The texture, else vertex colours on white, else a plain skin colour."""
    g = buf.g
    pbr = g.PbrMetallicRoughness(metallicFactor=0.0, roughnessFactor=0.7,
                                 baseColorFactor=[1.0, 1.0, 1.0, 1.0])
    if glb.png is not None:
        buf.gltf.images.append(g.Image(bufferView=buf.view(glb.png), mimeType="image/png",
                                       name=f"{name} texture"))
        buf.gltf.samplers.append(g.Sampler(magFilter=LINEAR, minFilter=LINEAR_MIPMAP_LINEAR))
        buf.gltf.textures.append(g.Texture(sampler=0, source=0))
        pbr.baseColorTexture = g.TextureInfo(index=0)
    elif glb.colours is None:
        pbr.baseColorFactor = list(SKIN_COLOUR)
    return g.Material(name="skin", pbrMetallicRoughness=pbr)


def _add_skeleton(buf: Buffer, glb: GlbInputs, name: str) -> None:
    """Node j is bone j, with its local rest transform; then the mesh node, the skin with its
    inverse bind matrices, and the scene (an armature node above several roots)."""
    g, gltf = buf.g, buf.gltf
    world, heads, parents, names = glb.world, glb.heads, glb.parents, glb.names
    parent_rot = np.array([world[p] if p >= 0 else np.eye(3) for p in parents])
    parent_pos = np.array([heads[p] if p >= 0 else np.zeros(3) for p in parents])
    local_t = np.einsum("nji,nj->ni", parent_rot, heads - parent_pos)
    local_q = (matrix_to_quaternion(np.einsum("nji,njk->nik", parent_rot, world))
               if glb.has_rotations else None)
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


def _add_static(buf: Buffer, glb: GlbInputs, static: dict) -> None:
    """An unskinned mesh (node, mesh, one primitive in material 0) added to the scene."""
    from ..._checks import as_array, as_faces, as_points

    g = buf.g
    vertices = as_points(static["vertices"], "static vertices")
    faces = as_faces(static["faces"], len(vertices), "static faces")
    attributes = g.Attributes(
        POSITION=buf.accessor(vertices.astype(np.float32), target=ARRAY_BUFFER, bounds=True),
        NORMAL=buf.accessor(vertex_normals(vertices, faces, fallback=(0.0, 1.0, 0.0))
                            .astype(np.float32), target=ARRAY_BUFFER))
    if static.get("uvs") is not None and glb.uvs is not None:
        uvs = as_array(static["uvs"], "static uvs", (len(vertices), 2))
        attributes.TEXCOORD_0 = buf.accessor(np.column_stack([uvs[:, 0], 1.0 - uvs[:, 1]])
                                             .astype(np.float32), target=ARRAY_BUFFER)
    colours = static.get("vertex_colors")
    if colours is not None and glb.colours is not None:
        attributes.COLOR_0 = buf.accessor(np.asarray(colours, dtype=np.uint8), target=ARRAY_BUFFER,
                                          normalized=True)
    index_type = np.uint16 if len(vertices) < 65535 else np.uint32
    indices = buf.accessor(faces.ravel().astype(index_type), target=ELEMENT_ARRAY_BUFFER)
    buf.gltf.meshes.append(g.Mesh(name=static.get("name", "static"), primitives=[
        g.Primitive(attributes=attributes, indices=indices, material=0)]))
    buf.gltf.nodes.append(g.Node(name=static.get("name", "static"), mesh=len(buf.gltf.meshes) - 1))
    buf.gltf.scenes[0].nodes.append(len(buf.gltf.nodes) - 1)


def _add_animations(buf: Buffer, clips: list) -> None:
    """One glTF animation per clip: a LINEAR sampler and a channel per animated track."""
    g = buf.g
    for clip_name, times, channels in clips:
        clip = g.Animation(name=clip_name)
        t_accessor = buf.accessor(times, bounds=True)
        for node, target, keys in channels:
            clip.samplers.append(g.AnimationSampler(
                input=t_accessor, output=buf.accessor(keys), interpolation="LINEAR"))
            clip.channels.append(g.AnimationChannel(
                sampler=len(clip.samplers) - 1,
                target=g.AnimationChannelTarget(node=node, path=target)))
        buf.gltf.animations.append(clip)

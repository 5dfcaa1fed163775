"""The real-mesh bench's built cases: files as other tools write them, with their truth.

    python bench/real_cases.py [--out bench/data/built]

Writes, from MakeHuman bodies (CC0; seeds 2000+, held out of the model's database) and
scapekit's synthetic scans:

- ``skinned-mixamo.glb`` — a character as exported from Mixamo through Blender: an
  ``Armature`` node scaled 0.01 and turned 90° about X above the ``mixamorig:*`` joints (their
  local transforms in centimetres), the skinned mesh node a child of the armature (its own
  transform must be ignored, glTF 2.0 "Skins"), positions in metres, inverse bind matrices
  (with the armature's scale in them), four influences per vertex from MakeHuman's mixamo
  weights, a texture. trimesh's scene loader, which applies node transforms and ignores
  skins, reads it 0.0167 units tall and turned onto its back.
- ``skinned-posed.glb`` — the same skeleton, the mesh node at the root with positions in
  the armature's centimetre frame (a bind-shape transform inside the inverse bind matrices),
  and the file's node pose not its bind pose (arms lowered 35°): what a viewer draws is the
  skinned, posed body.
- ``makehuman.dae`` (+ ``makehuman.png``) — COLLADA as MakeHuman writes it: decimetres
  declared (``<unit meter="0.1">``), Z up, one mesh textured by an image beside it.
- ``floor.ply``, ``turntable.ply``, ``plinth.ply`` — a synthetic scan (30K vertices, 1 mm
  noise, vertex colours) standing on a floor grid (2 x 2 m), a turntable disc (r 0.45 m, 3 cm)
  and a box plinth (0.6 x 0.25 x 0.6 m), the support a separate grey part; and
  ``plinth-fused.ply``, the same body whose soles are welded into the plinth's top (one
  piece, as photogrammetry of a statue gives).

``truth.json`` says, per case, how many of the file's vertices are the body (the first
``n_body`` of them) and, for the glTF cases, nothing else: the drawn positions are what
:func:`viewer_positions` (bench/bench_real.py) computes from the file itself.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

DEFAULT_OUT = Path(__file__).parent / "data" / "built"
SEED = 2000
ARMATURE_SCALE = 0.01
ARMATURE_ROTATION = np.array([np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4)])  # +90° about X


def _quat_matrix(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _matrix_quat(r):
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_quat()  # x, y, z, w


def _trs(matrix):
    """(translation, rotation quaternion, uniform scale) of a similarity 4 x 4."""
    scale = float(np.cbrt(np.linalg.det(matrix[:3, :3])))
    return matrix[:3, 3].copy(), _matrix_quat(matrix[:3, :3] / scale), scale


def _body(skeleton="mixamo"):
    """A held-out MakeHuman body: vertices (13380, 3) metres, heads, rest frames, weights, UVs."""
    from scapekit.assets import bone_frame, load_template
    from scapekit.database import synthesize_bodies

    template = load_template()
    rig = template.skeleton(skeleton)
    db = synthesize_bodies(1, SEED, skeleton=skeleton)
    heads, tails = db.joints[0], db.tails[0]
    uvs = np.zeros((template.n_verts, 2))
    uvs[template.faces.ravel()] = template.uvs[template.face_uvs.ravel()]
    return {"vertices": db.vertices[0], "faces": template.faces, "heads": heads,
            "frames": bone_frame(heads, tails, rig.roll), "weights": rig.weights,
            "names": rig.bone_names, "parents": rig.parents, "uvs": uvs}


def _texture():
    y, x = np.mgrid[0:256, 0:256]
    checker = ((x // 32 + y // 32) % 2).astype(np.uint8)
    rgb = np.stack([120 + 100 * checker, 90 + x // 4, 70 + y // 4], axis=-1).astype(np.uint8)
    return rgb


def _top4(weights):
    dense = np.asarray(weights.todense()) if hasattr(weights, "todense") else np.asarray(weights)
    joints = np.argsort(-dense, axis=1)[:, :4]
    w = np.take_along_axis(dense, joints, axis=1)
    w = w / w.sum(axis=1, keepdims=True)
    return joints.astype(np.uint16), w.astype(np.float32)


def write_skinned_glb(path, body, *, posed: bool):
    """The Mixamo-like GLB (see the module docstring); returns nothing: the file is the truth."""
    import io

    import pygltflib as g
    from PIL import Image

    armature = np.eye(4)
    armature[:3, :3] = ARMATURE_SCALE * _quat_matrix(ARMATURE_ROTATION)
    inverse_armature = np.linalg.inv(armature)
    names, parents = body["names"], np.asarray(body["parents"])
    n = len(names)
    bind = np.tile(np.eye(4), (n, 1, 1))  # world bind matrices: scale 0.01 (the armature's) x frame
    bind[:, :3, :3] = ARMATURE_SCALE * body["frames"]
    bind[:, :3, 3] = body["heads"]
    local_bind = inverse_armature @ bind  # in the armature: rigid, centimetres
    pose = local_bind.copy()
    if posed:  # lower both upper arms 35° about their bone's local Z
        for name, sign in (("mixamorig:LeftArm", 1.0), ("mixamorig:RightArm", -1.0)):
            j = names.index(name)
            c, s = np.cos(np.radians(35.0) * sign), np.sin(np.radians(35.0) * sign)
            turn = np.eye(4)
            turn[:2, :2] = [[c, -s], [s, c]]
            pose[j] = pose[j] @ turn
    # node-local matrices: roots relative to the armature node, others to their parent
    local = np.array([pose[j] if parents[j] < 0 else np.linalg.inv(pose[parents[j]]) @ pose[j]
                      for j in range(n)])
    if posed:
        positions = (body["vertices"] @ inverse_armature[:3, :3].T + inverse_armature[:3, 3])
        inverse_bind = np.linalg.inv(bind) @ armature  # mesh space (armature cm) -> joint space
    else:
        positions = body["vertices"]
        inverse_bind = np.linalg.inv(bind)
    joints, weights = _top4(body["weights"])

    gltf = g.GLTF2(asset=g.Asset(generator="scapekit bench/real_cases.py", version="2.0"))
    blob = bytearray()

    def view(data: bytes, target=None):
        while len(blob) % 4:
            blob.append(0)
        gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data),
                                             target=target))
        blob.extend(data)
        return len(gltf.bufferViews) - 1

    def accessor(array, kind, component, target=None, bounds=False):
        array = np.ascontiguousarray(array)
        extra = ({"min": array.min(axis=0).tolist(), "max": array.max(axis=0).tolist()}
                 if bounds else {})
        gltf.accessors.append(g.Accessor(bufferView=view(array.tobytes(), target),
                                         componentType=component, count=len(array), type=kind,
                                         **extra))
        return len(gltf.accessors) - 1

    uv = np.column_stack([body["uvs"][:, 0], 1.0 - body["uvs"][:, 1]]).astype(np.float32)
    attributes = g.Attributes(
        POSITION=accessor(positions.astype(np.float32), "VEC3", g.FLOAT, g.ARRAY_BUFFER, True),
        TEXCOORD_0=accessor(uv, "VEC2", g.FLOAT, g.ARRAY_BUFFER),
        JOINTS_0=accessor(joints, "VEC4", g.UNSIGNED_SHORT, g.ARRAY_BUFFER),
        WEIGHTS_0=accessor(weights, "VEC4", g.FLOAT, g.ARRAY_BUFFER))
    indices = accessor(np.asarray(body["faces"], dtype=np.uint32).ravel(), "SCALAR",
                       g.UNSIGNED_INT, g.ELEMENT_ARRAY_BUFFER)
    png = io.BytesIO()
    Image.fromarray(_texture()).save(png, format="PNG")
    gltf.images.append(g.Image(bufferView=view(png.getvalue()), mimeType="image/png"))
    gltf.samplers.append(g.Sampler())
    gltf.textures.append(g.Texture(sampler=0, source=0))
    gltf.materials.append(g.Material(name="Body", pbrMetallicRoughness=g.PbrMetallicRoughness(
        baseColorTexture=g.TextureInfo(index=0), baseColorFactor=[1, 1, 1, 1], metallicFactor=0.0)))
    gltf.meshes.append(g.Mesh(name="Body", primitives=[g.Primitive(
        attributes=attributes, indices=indices, material=0)]))
    # nodes: 0 Armature, 1..n joints, n+1 the skinned mesh
    t, q, s = _trs(armature)
    mesh_node = n + 1
    roots = [1 + int(j) for j in range(n) if parents[j] < 0]
    gltf.nodes.append(g.Node(name="Armature", translation=t.tolist(), rotation=q.tolist(),
                             scale=[s, s, s], children=roots + ([] if posed else [mesh_node])))
    for j in range(n):
        t, q, _ = _trs(local[j])
        gltf.nodes.append(g.Node(name=names[j], translation=t.tolist(), rotation=q.tolist(),
                                 children=[1 + int(c) for c in np.flatnonzero(parents == j)]))
    # the mesh node's own transform (a child of the armature here) must be ignored by viewers
    gltf.nodes.append(g.Node(name="Body", mesh=0, skin=0))
    ibm = np.transpose(inverse_bind, (0, 2, 1)).reshape(-1, 16).astype(np.float32)
    gltf.skins.append(g.Skin(name="Armature", joints=[1 + j for j in range(n)],
                             inverseBindMatrices=accessor(ibm, "MAT4", g.FLOAT), skeleton=roots[0]))
    gltf.scenes.append(g.Scene(nodes=[0] + ([mesh_node] if posed else [])))
    gltf.scene = 0
    gltf.buffers.append(g.Buffer(byteLength=len(blob)))
    gltf.set_binary_blob(bytes(blob))
    Path(path).write_bytes(b"".join(gltf.save_to_bytes()))


def write_collada(path, body):
    """MakeHuman-style COLLADA: decimetres declared, Z up, one textured mesh (trimesh's writer,
    then the asset's unit and up axis set as MakeHuman writes them)."""
    import trimesh
    from PIL import Image

    z_up = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # model (x, y, z) -> file (x, -z, y)
    vertices = 10.0 * body["vertices"] @ z_up.T
    material = trimesh.visual.material.SimpleMaterial(image=Image.fromarray(_texture()))
    mesh = trimesh.Trimesh(vertices, body["faces"], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=body["uvs"], material=material))
    text = trimesh.exchange.dae.export_collada(mesh).decode("utf-8")
    text = text.replace("<up_axis>Y_UP</up_axis>",
                        '<unit meter="0.1" name="decimeter"/>\n    <up_axis>Z_UP</up_axis>')
    # trimesh writes no texture into COLLADA: the image beside the file, the effect sampling it
    image = Path(path).with_suffix(".png")
    Image.fromarray(_texture()).save(image)
    text = text.replace("</asset>", f'</asset>\n  <library_images><image id="skin"><init_from>'
                                    f'{image.name}</init_from></image></library_images>', 1)
    text = text.replace("<profile_COMMON>", '<profile_COMMON><newparam sid="skin-surface"><surface '
                        'type="2D"><init_from>skin</init_from></surface></newparam><newparam '
                        'sid="skin-sampler"><sampler2D><source>skin-surface</source></sampler2D>'
                        '</newparam>', 1)
    text = re.sub(r"<diffuse>\s*<color>[^<]*</color>\s*</diffuse>",
                  '<diffuse><texture texture="skin-sampler" texcoord="UVSET0"/></diffuse>', text, count=1)
    Path(path).write_text(text, encoding="utf-8")


def _grid(size, n, y):
    """A flat square (size x size, n x n quads) at height y, facing up."""
    u = np.linspace(-size / 2, size / 2, n + 1)
    xx, zz = np.meshgrid(u, u)
    vertices = np.column_stack([xx.ravel(), np.full(xx.size, y), zz.ravel()])
    i = np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]
    a, b, c, d = i.ravel(), i.ravel() + 1, i.ravel() + n + 1, i.ravel() + n + 2
    faces = np.concatenate([np.column_stack([a, c, b]), np.column_stack([b, c, d])])
    return vertices, faces


def _support(kind, top):
    import trimesh

    if kind == "floor":
        return _grid(2.0, 40, top - 0.0005)
    if kind == "turntable":
        disc = trimesh.creation.cylinder(radius=0.45, height=0.03, sections=96)
        return disc.vertices @ np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]).T + [0, top - 0.015, 0], disc.faces
    box = trimesh.creation.box(extents=(0.6, 0.25, 0.6))
    box = box.subdivide().subdivide()
    return np.asarray(box.vertices) + [0, top - 0.125, 0], np.asarray(box.faces)


def write_support_cases(out: Path):
    """The synthetic scan on each support; returns {file: n_body} (body vertices first)."""
    import trimesh

    from scapekit.synthetic import make_synthetic_scan

    scan = make_synthetic_scan(SEED + 1, pose="rest", target_verts=30_000, noise_mm=1.0, yaw=0.4)
    body, faces = scan.vertices, scan.faces  # metres, Y up (the default units and axis)
    top = float(body[:, 1].min())
    truth = {}
    for kind in ("floor", "turntable", "plinth"):
        sv, sf = _support(kind, top)
        vertices = np.vstack([body, sv])
        colors = np.vstack([np.tile([200, 150, 120, 255], (len(body), 1)),
                            np.tile([128, 128, 128, 255], (len(sv), 1))]).astype(np.uint8)
        mesh = trimesh.Trimesh(vertices, np.vstack([faces, sf + len(body)]), vertex_colors=colors,
                               process=False)
        mesh.export(out / f"{kind}.ply")
        truth[f"{kind}.ply"] = {"n_body": int(len(body)), "n_support": int(len(sv)), "kind": kind}
    # fused: the soles' lowest ring joined into the plinth's top as one piece is approximated
    # by welding the body's lowest vertices onto the top plane and sharing them with it
    sv, sf = _support("plinth", top)
    vertices = np.vstack([body, sv])
    faces_all = np.vstack([faces, sf + len(body)])
    lowest = np.flatnonzero(body[:, 1] < top + 0.002)
    top_vertices = np.flatnonzero(np.isclose(sv[:, 1], top)) + len(body)
    tree = __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(vertices[top_vertices][:, [0, 2]])
    _, nearest = tree.query(vertices[lowest][:, [0, 2]])
    # bridge triangles from each low body vertex to its nearest plinth-top vertex and the next
    bridges = np.column_stack([lowest, top_vertices[nearest], top_vertices[(nearest + 1) % len(top_vertices)]])
    mesh = trimesh.Trimesh(vertices, np.vstack([faces_all, bridges]), process=False)
    mesh.export(out / "plinth-fused.ply")
    truth["plinth-fused.ply"] = {"n_body": int(len(body)), "n_support": int(len(sv)), "kind": "plinth"}
    return truth


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    body = _body("mixamo")
    write_skinned_glb(args.out / "skinned-mixamo.glb", body, posed=False)
    write_skinned_glb(args.out / "skinned-posed.glb", body, posed=True)
    write_collada(args.out / "makehuman.dae", body)
    truth = write_support_cases(args.out)
    truth.update({name: {"n_body": int(len(body["vertices"]))}
                  for name in ("skinned-mixamo.glb", "skinned-posed.glb", "makehuman.dae")})
    (args.out / "truth.json").write_text(json.dumps(truth, indent=1), encoding="utf-8")
    for name in sorted(truth):
        print(f"{args.out / name}: {truth[name]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

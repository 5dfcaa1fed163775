"""Vertices of a glTF file as Blender draws it: run with a Python that has ``bpy`` (PyPI bpy==5.0.1).

    /path/to/bpy-python bench/blender_positions.py in.glb out.npy

Imports the file with Blender's glTF importer into an empty scene, takes the mesh with the most
vertices (the importer adds a small bone-shape mesh beside a skinned one), evaluates it with
its modifiers (the Armature modifier: the skin) at the current frame (a file with an animation,
as the avatar is, at its rest pose: the action removed, the bones reset), and saves its world-space
vertices turned back into glTF's frame (Blender is Z up: glTF (x, y, z) is Blender (x, -z, y)).
bench/bench_real.py ``--blender PYTHON`` calls it for the input and for the avatar.
"""

import sys

import bpy
import numpy as np


def main(source: str, target: str) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=source)
    for obj in bpy.context.scene.objects:  # an animated file (the avatar walks): its rest pose,
        if obj.type == "ARMATURE" and obj.animation_data and obj.animation_data.action:
            obj.animation_data.action = None  # as three.js draws it without playing the clip
            for bone in obj.pose.bones:
                bone.matrix_basis.identity()
    bpy.context.view_layer.update()
    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    obj = max(meshes, key=lambda o: len(o.data.vertices))
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    world = np.array(evaluated.matrix_world)
    local = np.array([v.co[:] for v in mesh.vertices], dtype=float)
    points = local @ world[:3, :3].T + world[:3, 3]
    evaluated.to_mesh_clear()
    gltf = np.column_stack([points[:, 0], points[:, 2], -points[:, 1]])
    np.save(target, gltf)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])

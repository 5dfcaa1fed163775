"""A rigged scan — or a reshaped variant of it — written as an animated GLB.

:class:`AvatarParts` holds what every variant of one scan shares (faces, UVs, texture, colours,
skeleton, weights): plain arrays, so a batch can send it once to each worker process or Dask
worker and then only ship the new vertex and joint positions per variant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AvatarParts", "write_avatar", "write_fit"]


@dataclass(frozen=True)
class AvatarParts:
    """The shared, picklable parts of a rigged scan's GLB.

    Positions given to :func:`write_avatar` are in the model frame (metres, Y up); ``shift``
    (the loader's translation) is subtracted so the avatar keeps the scan's own placement.
    """

    faces: np.ndarray
    bone_names: tuple
    parents: np.ndarray
    bone_rotations: np.ndarray
    weights: np.ndarray
    shift: np.ndarray
    uvs: np.ndarray | None = None
    texture: np.ndarray | None = None
    vertex_colors: np.ndarray | None = None
    animate: bool = True
    support: dict | None = None

    @classmethod
    def from_rig(cls, scan, rig, *, animate=True, keep_support=False) -> "AvatarParts":
        """The parts of ``scan`` rigged by ``rig``; ``keep_support`` adds what the scan stood on
        (``scan.support``, removed by the loader) as an unskinned part, where it stood."""
        texture = None if scan.texture is None else np.asarray(scan.texture)
        shift = np.asarray(scan.frame.translation, dtype=np.float64)
        support = getattr(scan, "support", None) if keep_support else None
        if support is not None:
            support = {"vertices": np.asarray(support.vertices) - shift, "faces": support.faces,
                       "uvs": support.uvs, "vertex_colors": support.vertex_colors,
                       "name": f"scan {support.kind}"}
        return cls(faces=np.asarray(scan.faces), bone_names=tuple(rig.bone_names),
                   parents=np.asarray(rig.parents), bone_rotations=np.asarray(rig.bone_rotations),
                   weights=np.asarray(rig.weights), shift=shift,
                   uvs=scan.uvs, texture=texture, vertex_colors=scan.vertex_colors, animate=animate,
                   support=support)


def _animations(parts: AvatarParts, joints):
    """The CC0 walk cycle retargeted to these joints (model frame): stride follows leg length."""
    from types import SimpleNamespace

    from .animation import walk_cycle_for_rig

    if not parts.animate:
        return None
    rig = SimpleNamespace(bone_names=parts.bone_names, joints=joints, bone_rotations=parts.bone_rotations,
                          parents=parts.parents)
    return [walk_cycle_for_rig(rig, shift=parts.shift)]


def write_avatar(path, parts: AvatarParts, vertices, joints, *, name="scapekit avatar"):
    """Write one avatar GLB: the scan's topology, UVs and texture at ``vertices``, its skeleton
    at ``joints`` (model frame, metres), skinned with the rig's weights, walking."""
    from .gltf import write_glb

    animations = _animations(parts, np.asarray(joints, dtype=np.float64))
    vertices = np.asarray(vertices, dtype=np.float64) - parts.shift
    joints = np.asarray(joints, dtype=np.float64) - parts.shift
    return write_glb(path, vertices, parts.faces, bone_names=list(parts.bone_names), parents=parts.parents,
                     joint_positions=joints, bone_rotations=parts.bone_rotations, weights=parts.weights,
                     uvs=parts.uvs, texture=parts.texture, vertex_colors=parts.vertex_colors,
                     animations=animations, name=name, static=parts.support)


def write_fit(path, fit, model):
    """Write the fitted model M' as a skinned GLB: metres, Y up, in the scan's own placement."""
    from .gltf import write_glb

    _, _, bone_world = fit.posed_bones(model)
    shift = np.asarray(fit.scan_frame["translation"])  # undo only the loader's translation
    return write_glb(path, fit.vertices - shift, model.faces, bone_names=list(model.bone_names),
                     parents=model.parents, joint_positions=fit.joints - shift,
                     bone_rotations=bone_world, weights=model.weights, name="scapekit fit")

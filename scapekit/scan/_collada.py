"""COLLADA (``.dae``) read through pycollada: every mesh of the default scene, as placed.

trimesh's COLLADA loader leaves out skinned meshes (``<instance_controller>``, what MakeHuman
and most character tools export) and splits every triangle corner into its own vertex, so the
scene is walked here with pycollada directly: plain meshes at their nodes' matrices, skinned
meshes at node matrix × bind-shape matrix (their bind pose), corners that share a position and
a texture coordinate made one vertex, each material's diffuse texture or colour kept
(several merged by :mod:`._textures`). The unit and up axis the file declares
(``<unit meter=…>``, ``<up_axis>``) are returned as hints for the loader.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import BadInputError
from ._textures import Look, merge_looks
from ._types import RawMesh

__all__ = ["read_collada"]

_UP = {"X_UP": "x", "Y_UP": "y", "Z_UP": "z"}


def read_collada(path: Path) -> RawMesh:
    """The triangles of a COLLADA file's default scene, in the file's units and axes.

    Returns
    -------
    RawMesh
        ``info["unit_m"]`` (metres per unit, as declared; absent when not declared) and
        ``info["up"]`` (``"x"``, ``"y"`` or ``"z"``), ``info["skinned"]`` (vertices from
        skinned meshes).

    Raises
    ------
    BadInputError
        pycollada is not installed (how to install it), the XML cannot be parsed, or the
        scene draws no triangles.
    """
    try:
        import collada
    except ImportError:
        raise BadInputError(f"{path}: reading COLLADA needs pycollada: pip install pycollada "
                            "(or export the scan as GLB)") from None
    ignore = [collada.common.DaeUnsupportedError, collada.common.DaeBrokenRefError]
    document = collada.Collada(str(path), ignore=ignore)
    scene = document.scene or (document.scenes[0] if len(document.scenes) else None)
    if scene is None:
        raise BadInputError(f"{path}: the COLLADA file has no scene to draw; export it again")
    parts, skinned, warnings, images = [], 0, [], {}
    bound = [(g, False) for g in scene.objects("geometry")]
    bound += [(c.geometry, True) for c in scene.objects("controller") if hasattr(c, "geometry")]
    for geometry, is_skin in bound:
        for primitive in geometry.primitives():
            if isinstance(primitive, collada.polylist.BoundPolylist) or \
                    isinstance(primitive, collada.polygons.BoundPolygons):
                primitive = primitive.triangleset()
            if not isinstance(primitive, collada.triangleset.BoundTriangleSet):
                continue  # lines: no surface
            part = _part(primitive, images, path, warnings)
            if part is not None:
                parts.append(part)
                skinned += len(part["points"]) if is_skin else 0
    if not parts:
        raise BadInputError(f"{path}: its scene draws no triangles; export the scan again")
    offsets = np.cumsum([0] + [len(p["points"]) for p in parts])
    uvs, colors, texture, more = merge_looks(
        path, [(p["look"], p["uvs"], None, len(p["points"])) for p in parts])
    warnings.extend(more)
    info = {"skinned": skinned, "primitives": len(parts)}
    unit = document.assetInfo.unitmeter
    if unit is not None and np.isfinite(unit) and unit > 0:
        info["unit_m"] = float(unit)
    info["up"] = _UP.get(str(document.assetInfo.upaxis), "y")
    if skinned:
        warnings.append(f"{path}: the file already has a skeleton (a skin controller); its mesh is "
                        "taken in its bind pose, the skeleton itself is ignored: the mesh is rigged anew")
    return RawMesh(points=np.vstack([p["points"] for p in parts]),
                   faces=np.vstack([p["faces"] + o for p, o in zip(parts, offsets)]),
                   uvs=uvs, colors=colors, texture=texture, warnings=warnings, info=info)


def _part(primitive, images, path, warnings):
    """One bound triangle set: positions, faces and UVs with (position, UV) corners welded."""
    positions = np.asarray(primitive.vertex, dtype=np.float64).reshape(-1, 3)
    corners = np.asarray(primitive.vertex_index, dtype=np.int64).reshape(-1, 3)
    if not len(corners):
        return None
    if corners.min() < 0 or corners.max() >= len(positions):
        raise BadInputError(f"{path}: a triangle refers to vertex {int(corners.max())} of "
                            f"{len(positions)}; the file is corrupt; export it again")
    look = _look(primitive.material, images, path, warnings)
    uv_sets = list(getattr(primitive, "texcoordset", ()) or ())
    uv_index = list(getattr(primitive, "texcoord_indexset", ()) or ())
    if uv_sets and uv_index:
        uv = np.asarray(uv_sets[0], dtype=np.float64).reshape(-1, 2)
        uv_corners = np.asarray(uv_index[0], dtype=np.int64).reshape(-1, 3)
        if uv_corners.shape != corners.shape or uv_corners.min() < 0 or uv_corners.max() >= len(uv):
            raise BadInputError(f"{path}: its texture coordinates do not match its triangles; "
                                "the file is corrupt; export it again")
        pairs = np.stack([corners.ravel(), uv_corners.ravel()], axis=1)
        unique, inverse = np.unique(pairs, axis=0, return_inverse=True)
        return {"points": positions[unique[:, 0]], "faces": inverse.reshape(-1, 3),
                "uvs": uv[unique[:, 1]], "look": look}
    used, inverse = np.unique(corners.ravel(), return_inverse=True)
    return {"points": positions[used], "faces": inverse.reshape(-1, 3), "uvs": None,
            "look": Look(image=None, factor=look.factor)}


def _look(material, images, path, warnings) -> Look:
    """The material's diffuse: a texture (factor white) or a colour."""
    import collada

    effect = getattr(material, "effect", None)
    diffuse = getattr(effect, "diffuse", None)
    if isinstance(diffuse, collada.material.Map):
        try:
            cimage = diffuse.sampler.surface.image
            key = id(cimage)
            if key not in images:
                images[key] = cimage.pilimage
            if images[key] is not None:
                images[key].load()
                return Look(image=images[key], factor=(1.0, 1.0, 1.0, 1.0))
        except Exception as exc:  # a missing or undecodable image file
            warnings.append(f"{path}: a texture cannot be read ({' '.join(str(exc).split())[:100]}); "
                            "that part is loaded without it")
        return Look(image=None, factor=(1.0, 1.0, 1.0, 1.0))
    if isinstance(diffuse, (tuple, list)) and len(diffuse) >= 3:
        rgba = [float(c) for c in diffuse[:4]] + [1.0] * (4 - len(diffuse[:4]))
        return Look(image=None, factor=tuple(rgba))
    return Look(image=None, factor=(1.0, 1.0, 1.0, 1.0))

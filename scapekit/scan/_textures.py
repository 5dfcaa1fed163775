"""Base colours of a scene's parts made one: a texture atlas, or vertex colours.

A scene of several parts (a glTF with several primitives, a COLLADA with several materials)
shows each part with its own base colour: a texture times a factor, or a plain colour. A scan
has one texture (or vertex colours), so :func:`merge_looks` packs the parts' textures into one
atlas (each image baked with its factor, as a viewer shows it: ``texel × factor`` in linear
light) and remaps each part's UVs into its tile. trimesh's own packing is not used: trimesh
5.2.4 multiplies each texture by its 8-bit factor (0-255, not 0-1) and wraps, which leaves a
garbage atlas.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Look", "merge_looks"]

_PAD = 2  # texels of edge colour around each tile, so filtering never reads a neighbour
_SOLID = 4  # side of the tile a plain colour gets


@dataclass(frozen=True, eq=False)
class Look:
    """A part's base colour: ``image`` (PIL, sRGB) times ``factor`` (linear RGBA), or the factor."""

    image: Any
    factor: tuple

    @property
    def white(self) -> bool:
        return bool(np.allclose(self.factor, 1.0))

    def key(self):
        return (id(self.image) if self.image is not None else None,
                tuple(round(f, 6) for f in self.factor))


def _to_linear(srgb):
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def _to_srgb(linear):
    linear = np.clip(linear, 0.0, 1.0)
    return np.where(linear <= 0.0031308, linear * 12.92, 1.055 * linear ** (1 / 2.4) - 0.055)


def baked(look: Look) -> np.ndarray:
    """The look as an (h, w, 4) uint8 sRGB image: the texture times the factor, or a solid tile."""
    factor = np.asarray(look.factor, dtype=np.float64)
    if look.image is None:
        texel = np.r_[_to_srgb(factor[:3]), factor[3]]
        return np.tile(np.round(texel * 255).astype(np.uint8), (_SOLID, _SOLID, 1))
    rgba = np.asarray(look.image.convert("RGBA"))
    if look.white:
        return rgba
    linear = _to_linear(rgba[..., :3] / 255.0) * factor[:3]
    out = np.empty_like(rgba)
    out[..., :3] = np.round(_to_srgb(linear) * 255)
    out[..., 3] = np.round(np.clip(rgba[..., 3] / 255.0 * factor[3], 0, 1) * 255)
    return out


def _shelves(sizes):
    """Top-left corner of each (h, w) tile in a shelf packing, and the atlas (height, width)."""
    order = sorted(range(len(sizes)), key=lambda i: -sizes[i][0])
    width = max(max(w for _, w in sizes), int(np.ceil(np.sqrt(sum(h * w for h, w in sizes)))))
    corners, x, y, shelf = [None] * len(sizes), 0, 0, 0
    for i in order:
        h, w = sizes[i]
        if x + w > width:
            x, y, shelf = 0, y + shelf, 0
        corners[i] = (y, x)
        x, shelf = x + w, max(shelf, h)
    return corners, (y + shelf, width)


def merge_looks(path: Path, parts):
    """``(uvs, colors, texture, warnings)`` for parts ``[(look, uvs | None, colors | None, n)]``.

    - No part textured: UVs kept when every part has them; vertex colours (RGBA uint8, times
      each part's factor) when a part has ``COLOR_0``, or when the parts' plain colours differ
      (each part's factor, so the parts stay told apart); else none (the avatar's skin colour).
    - One texture and one factor for all: that image (baked with a factor that is not white),
      UVs unchanged.
    - Otherwise one atlas: each look a tile (plain colours a small solid tile), UVs remapped;
      vertex colours beside a texture are dropped, with a warning.
    """
    from PIL import Image

    warnings = []
    looks = [look for look, *_ in parts]
    textured = [look.image is not None and uvs is not None for look, uvs, _, _ in parts]
    has_colors = any(colors is not None for _, _, colors, _ in parts)
    if not any(textured):
        uvs = (np.vstack([u for _, u, _, _ in parts]) if all(u is not None for _, u, _, _ in parts)
               else None)
        differ = len({look.key()[1] for look in looks}) > 1
        if not has_colors and not differ:
            return uvs, None, None, warnings
        rows = []
        for look, _, colors, n in parts:
            base = (np.full((n, 4), 255, dtype=np.float64) if colors is None
                    else colors.astype(np.float64))
            rows.append(np.round(base * np.asarray(look.factor)).astype(np.uint8))
        return uvs, np.vstack(rows), None, warnings
    if has_colors:
        warnings.append(f"{path}: vertex colours beside a texture are ignored (the texture is kept)")
    keys = {}
    for look, tex in zip(looks, textured):
        keys.setdefault(look.key() if tex else (None, look.key()[1]), look if tex else Look(None, look.factor))
    if len(keys) == 1 and all(textured):
        (look,) = keys.values()
        image = look.image if look.white else Image.fromarray(baked(look))
        return np.vstack([u for _, u, _, _ in parts]), None, image, warnings
    tiles = {key: np.pad(baked(look), ((_PAD, _PAD), (_PAD, _PAD), (0, 0)), mode="edge")
             for key, look in keys.items()}
    names = list(tiles)
    corners, (height, width) = _shelves([tiles[k].shape[:2] for k in names])
    atlas = np.zeros((height, width, 4), dtype=np.uint8)
    for key, (y, x) in zip(names, corners):
        h, w = tiles[key].shape[:2]
        atlas[y:y + h, x:x + w] = tiles[key]
    place = dict(zip(names, corners))
    out, repeated = [], 0
    for (look, uvs, _, n), tex in zip(parts, textured):
        key = look.key() if tex else (None, look.key()[1])
        y, x = place[key]
        h, w = (s - 2 * _PAD for s in tiles[key].shape[:2])
        if not tex:
            local = np.full((n, 2), 0.5)
        else:
            local = uvs - np.floor(uvs.min(axis=0)) if len(uvs) else uvs  # one repeat cell
            outside = (local < -1e-6) | (local > 1 + 1e-6)
            repeated += int(outside.any(axis=1).sum())
            local = np.clip(local, 0.0, 1.0)
        u = (x + _PAD + local[:, 0] * w) / width
        v = 1.0 - (y + _PAD + (1.0 - local[:, 1]) * h) / height  # v up; rows from the top
        out.append(np.column_stack([u, v]))
    if repeated:
        warnings.append(f"{path}: {repeated:,} texture coordinates repeat the texture (outside 0-1); "
                        "they are clamped into its tile of the merged texture")
    opaque = bool((atlas[..., 3] == 255).all())
    image = Image.fromarray(atlas[..., :3] if opaque else atlas, "RGB" if opaque else "RGBA")
    return np.vstack(out), None, image, warnings

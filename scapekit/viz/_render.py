"""Offline front/side renders of a mesh as PNG: a small NumPy z-buffer rasteriser.

Stimulus sets need a picture of every variant, made in a batch job with no display, no GPU
and no browser, byte-identical from run to run. Nothing in the design card's stack does that
(pythreejs renders in a browser; matplotlib's painter's algorithm takes seconds per 200K
triangles and cannot resolve depth), so this rasteriser is written by hand: orthographic
projection, per-pixel coverage by edge functions, nearest depth wins, Lambert shading of the
face normal under a head-on light, the face colour from the scan's texture (sampled at the
triangle's UV centroid) or vertex colours, or a neutral clay.

Triangles are rasterised in groups by pixel footprint, each group vectorised over a window
of its size, so a 200K-triangle scan renders at 512 px in well under a second.
"""

from __future__ import annotations

import io

import numpy as np

__all__ = ["render_views", "render_png"]

CLAY = np.array([0.78, 0.74, 0.70])
BACKGROUND = 255

#: the view directions: where the camera looks *from*, in the model frame (Y up, front +Z).
VIEWS = {"front": np.array([0.0, 0.0, 1.0]), "side": np.array([1.0, 0.0, 0.0]),
         "back": np.array([0.0, 0.0, -1.0]), "left": np.array([-1.0, 0.0, 0.0])}


def _face_colors(vertices, faces, uvs=None, texture=None, vertex_colors=None):
    if texture is not None and uvs is not None:
        img = np.asarray(texture.convert("RGB") if hasattr(texture, "convert") else texture)[..., :3]
        h, w = img.shape[:2]
        uv = uvs[faces].mean(axis=1)
        x = np.clip((uv[:, 0] % 1.0) * (w - 1), 0, w - 1).round().astype(int)
        y = np.clip((1.0 - uv[:, 1] % 1.0) * (h - 1), 0, h - 1).round().astype(int)
        return img[y, x].astype(np.float64) / 255.0
    if vertex_colors is not None:
        c = np.asarray(vertex_colors, dtype=np.float64)[:, :3]
        c = c / 255.0 if c.max() > 1.0 else c
        return c[faces].mean(axis=1)
    return np.broadcast_to(CLAY, (len(faces), 3))


def _rasterise(P, depth, faces, shade, size):
    """Pixels (row-major index), colour and depth of the nearest triangle per pixel."""
    H, W = size
    tri = P[faces]                                                    # (m, 3, 2) pixel coords
    lo = np.floor(tri.min(axis=1)).astype(np.int64)
    extent = np.ceil(tri.max(axis=1)).astype(np.int64) - lo + 1
    span = extent.max(axis=1)
    keep_pix, keep_z, keep_c = [], [], []
    window = 2
    remaining = np.ones(len(faces), bool)
    while remaining.any():
        group = np.flatnonzero(remaining & (span <= window))
        remaining[group] = False
        if len(group):
            for start in range(0, len(group), max(1, 2_000_000 // (window * window))):
                g = group[start:start + max(1, 2_000_000 // (window * window))]
                dx, dy = np.meshgrid(np.arange(window), np.arange(window))
                px = lo[g, 0, None] + dx.ravel()[None]                  # (k, w²)
                py = lo[g, 1, None] + dy.ravel()[None]
                cx, cy = px + 0.5, py + 0.5
                a, b, c = tri[g, 0], tri[g, 1], tri[g, 2]
                area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
                ok_area = np.abs(area) > 1e-12
                area = np.where(ok_area, area, 1.0)

                def edge(p, q):
                    return ((q[:, 0, None] - p[:, 0, None]) * (cy - p[:, 1, None])
                            - (q[:, 1, None] - p[:, 1, None]) * (cx - p[:, 0, None])) / area[:, None]

                w0, w1, w2 = edge(b, c), edge(c, a), edge(a, b)
                inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & ok_area[:, None]
                inside &= (px >= 0) & (px < W) & (py >= 0) & (py < H)
                z = (w0 * depth[faces[g, 0], None] + w1 * depth[faces[g, 1], None]
                     + w2 * depth[faces[g, 2], None])
                k, j = np.nonzero(inside)
                keep_pix.append(py[k, j] * W + px[k, j])
                keep_z.append(z[k, j])
                keep_c.append(shade[g[k]])
        window *= 2
    pix = np.concatenate(keep_pix) if keep_pix else np.zeros(0, np.int64)
    z = np.concatenate(keep_z) if keep_z else np.zeros(0)
    col = np.concatenate(keep_c) if keep_c else np.zeros((0, 3))
    order = np.lexsort((z, pix))                                      # by pixel, then nearest
    pix, z, col = pix[order], z[order], col[order]
    first = np.ones(len(pix), bool)
    first[1:] = pix[1:] != pix[:-1]
    return pix[first], col[first]


def render_views(vertices, faces, *, views=("front", "side"), height=512, uvs=None, texture=None,
                 vertex_colors=None, margin=0.04, extent=None, floor=None):
    """Orthographic renders of a mesh side by side, one per view, at one common scale.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Metres, model frame (Y up, the body facing +Z).
    faces : (n_faces, 3) int array
    views : sequence of {"front", "side", "back", "left"}
    height : int
        Pixel height of each view.
    extent, floor : float, optional
        Metres the image height spans, and the height of the floor (bottom of the picture
        plus the margin). Give both the same for every variant of a stimulus set so the
        bodies compare at their true sizes, standing on one line; by default each image is
        fitted to its own body.
    uvs, texture, vertex_colors :
        Colour sources, as :func:`scapekit.export.write_glb` takes them.

    Returns
    -------
    (height, width, 3) uint8 array
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    base = _face_colors(V, F, uvs, texture, vertex_colors)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    lo, hi = V.min(axis=0), V.max(axis=0)
    if extent is None:
        extent = float(hi[1] - lo[1]) * (1 + 2 * margin)
        floor = lo[1]
    elif floor is None:
        floor = lo[1]
    top = floor - margin * extent + extent
    scale = height / max(extent, 1e-9)
    images = []
    for name in views:
        d = VIEWS[name]
        right = np.cross([0.0, 1.0, 0.0], d)
        horizontal = V @ right
        h_lo, h_hi = horizontal.min(), horizontal.max()
        width = int(np.ceil((h_hi - h_lo) * scale + 2 * margin * extent * scale)) + 1
        P = np.stack([(horizontal - h_lo) * scale + margin * extent * scale,
                      (top - V[:, 1]) * scale], axis=1)
        depth = -(V @ d)                                              # smaller is nearer
        lambert = np.abs(n @ d)
        shade = base * (0.25 + 0.75 * lambert)[:, None]
        pix, col = _rasterise(P, depth, F, shade, (height, width))
        img = np.full((height * width, 3), BACKGROUND, np.uint8)
        img[pix] = np.clip(np.round(col * 255), 0, 255).astype(np.uint8)
        images.append(img.reshape(height, width, 3))
    gap = np.full((height, 8, 3), BACKGROUND, np.uint8)
    out = [images[0]]
    for im in images[1:]:
        out += [gap, im]
    return np.concatenate(out, axis=1)


def render_png(path_or_none, vertices, faces, **kwargs) -> bytes:
    """:func:`render_views` encoded as PNG bytes (deterministic); written when a path is given."""
    from PIL import Image

    from .._io import atomic_write_bytes

    buffer = io.BytesIO()
    Image.fromarray(render_views(vertices, faces, **kwargs)).save(buffer, format="PNG", optimize=False)
    data = buffer.getvalue()
    if path_or_none is not None:
        atomic_write_bytes(path_or_none, data)
    return data

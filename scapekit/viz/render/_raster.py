"""The compiled kernel: a supersampled z-buffer rasteriser with deferred smooth shading.

One call renders one frame, band by band (as many output rows as fit in ``BAND_BYTES``, so
memory stays bounded at any resolution):

1. **visibility** — every triangle overlapping the band is scanned over the sample centres of
   its bounding box; a sample is inside when its three barycentric coordinates are ≥ 0
   (edge functions, float64) and it keeps the nearest depth, ties to the lower triangle index
   (strict ``<`` in triangle order), so the result is a pure function of the inputs;
2. **shading** — per sample, the winning triangle's barycentrics are recomputed, the vertex
   normals (camera space) interpolated and normalised, flipped when the triangle is seen from
   behind (two-sided: open scans show their inside through holes), and lit by the rig:
   ``ambient + Σ intensity_k · max(n · l_k, 0)``; the base colour is interpolated from vertex
   colours or sampled bilinearly from the texture through the interpolated UVs, in linear
   light;
3. **resolve** — the ``ss × ss`` samples of a pixel are averaged (box filter) in linear light
   with the background, and encoded to sRGB through a lookup table.

No threads, no fast-math: the same inputs give the same bytes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: bytes of sample buffers (depth float64 + triangle int32) one band may take: a band is as many
#: output rows as fit (all of a 512² frame, ~140 rows of a 1024² one at 3 × 3).
BAND_BYTES = 16_000_000


@njit(cache=True, nogil=True)
def _visibility(xy, depth, faces, tri_lo, tri_hi, y0, zbuf, ibuf):
    SH, SW = zbuf.shape
    y1 = y0 + SH - 1
    for t in range(faces.shape[0]):
        if tri_hi[t] < y0 or tri_lo[t] > y1:
            continue
        i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
        x0, yy0 = xy[i0, 0], xy[i0, 1]
        x1, yy1 = xy[i1, 0], xy[i1, 1]
        x2, yy2 = xy[i2, 0], xy[i2, 1]
        area = (x1 - x0) * (yy2 - yy0) - (yy1 - yy0) * (x2 - x0)
        if area == 0.0:
            continue
        inv = 1.0 / area
        xmin = max(int(math.ceil(min(x0, x1, x2) - 0.5)), 0)
        xmax = min(int(math.floor(max(x0, x1, x2) - 0.5)), SW - 1)
        ymin = max(tri_lo[t], y0)
        ymax = min(tri_hi[t], y1)
        z0, z1, z2 = depth[i0], depth[i1], depth[i2]
        # w0 = ((x2-x1)(cy-y1) - (y2-y1)(cx-x1)) / area, linear in cx: w0 = a0 + b0*cx
        for py in range(ymin, ymax + 1):
            cy = py + 0.5
            a0 = ((x2 - x1) * (cy - yy1) + (yy2 - yy1) * x1) * inv
            b0 = -(yy2 - yy1) * inv
            a1 = ((x0 - x2) * (cy - yy2) + (yy0 - yy2) * x2) * inv
            b1 = -(yy0 - yy2) * inv
            row = py - y0
            for px in range(xmin, xmax + 1):
                cx = px + 0.5
                w0 = a0 + b0 * cx
                if w0 < 0.0:
                    continue
                w1 = a1 + b1 * cx
                if w1 < 0.0:
                    continue
                w2 = 1.0 - w0 - w1
                if w2 < 0.0:
                    continue
                d = w0 * z0 + w1 * z1 + w2 * z2
                if d < zbuf[row, px]:
                    zbuf[row, px] = d
                    ibuf[row, px] = t


@njit(cache=True, nogil=True)
def _bilinear(texture, u, v, out):
    th, tw = texture.shape[0], texture.shape[1]
    u = u - math.floor(u)
    v = v - math.floor(v)
    x = u * tw - 0.5
    y = (1.0 - v) * th - 0.5
    xf = math.floor(x)
    yf = math.floor(y)
    fx = x - xf
    fy = y - yf
    xa = min(max(int(xf), 0), tw - 1)
    xb = min(max(int(xf) + 1, 0), tw - 1)
    ya = min(max(int(yf), 0), th - 1)
    yb = min(max(int(yf) + 1, 0), th - 1)
    for c in range(3):
        top = texture[ya, xa, c] * (1.0 - fx) + texture[ya, xb, c] * fx
        bottom = texture[yb, xa, c] * (1.0 - fx) + texture[yb, xb, c] * fx
        out[c] = top * (1.0 - fy) + bottom * fy


@njit(cache=True, nogil=True)
def _shade_band(xy, faces, normals, colors, uvs, texture, mode, flat, lights, intensities, ambient,
                ss, y0, ibuf, background, transparent, lut, out, row0):
    SH, SW = ibuf.shape
    rows = SH // ss
    W = out.shape[1]
    n_lut = lut.shape[0] - 1
    base = np.empty(3)
    inv_n = 1.0 / (ss * ss)
    for r in range(rows):
        for px in range(W):
            acc0 = 0.0
            acc1 = 0.0
            acc2 = 0.0
            hits = 0
            for sy in range(ss):
                row = r * ss + sy
                cy = y0 + row + 0.5
                for sx in range(ss):
                    X = px * ss + sx
                    t = ibuf[row, X]
                    if t < 0:
                        continue
                    hits += 1
                    cx = X + 0.5
                    i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
                    x0, yy0 = xy[i0, 0], xy[i0, 1]
                    x1, yy1 = xy[i1, 0], xy[i1, 1]
                    x2, yy2 = xy[i2, 0], xy[i2, 1]
                    area = (x1 - x0) * (yy2 - yy0) - (yy1 - yy0) * (x2 - x0)
                    w0 = ((x2 - x1) * (cy - yy1) - (yy2 - yy1) * (cx - x1)) / area
                    w1 = ((x0 - x2) * (cy - yy2) - (yy0 - yy2) * (cx - x2)) / area
                    w2 = 1.0 - w0 - w1
                    nx = w0 * normals[i0, 0] + w1 * normals[i1, 0] + w2 * normals[i2, 0]
                    ny = w0 * normals[i0, 1] + w1 * normals[i1, 1] + w2 * normals[i2, 1]
                    nz = w0 * normals[i0, 2] + w1 * normals[i1, 2] + w2 * normals[i2, 2]
                    length = math.sqrt(nx * nx + ny * ny + nz * nz)
                    if length == 0.0:
                        length = 1.0
                    # screen y points down: a triangle wound counter-clockwise as seen from the
                    # camera (outward-facing) has area < 0 here.
                    if area > 0.0:
                        length = -length
                    nx /= length
                    ny /= length
                    nz /= length
                    light = ambient
                    for k in range(lights.shape[0]):
                        d = nx * lights[k, 0] + ny * lights[k, 1] + nz * lights[k, 2]
                        if d > 0.0:
                            light += intensities[k] * d
                    if mode == 0:
                        base[0] = flat[0]
                        base[1] = flat[1]
                        base[2] = flat[2]
                    elif mode == 1:
                        for c in range(3):
                            base[c] = w0 * colors[i0, c] + w1 * colors[i1, c] + w2 * colors[i2, c]
                    else:
                        u = w0 * uvs[i0, 0] + w1 * uvs[i1, 0] + w2 * uvs[i2, 0]
                        v = w0 * uvs[i0, 1] + w1 * uvs[i1, 1] + w2 * uvs[i2, 1]
                        _bilinear(texture, u, v, base)
                    acc0 += min(base[0] * light, 1.0)
                    acc1 += min(base[1] * light, 1.0)
                    acc2 += min(base[2] * light, 1.0)
            out_row = row0 + r
            if transparent:
                if hits == 0:
                    continue
                scale = 1.0 / hits
                out[out_row, px, 3] = int(hits * inv_n * 255.0 + 0.5)
            else:
                empty = ss * ss - hits
                acc0 += empty * background[0]
                acc1 += empty * background[1]
                acc2 += empty * background[2]
                scale = inv_n
            out[out_row, px, 0] = lut[int(min(max(acc0 * scale, 0.0), 1.0) * n_lut + 0.5)]
            out[out_row, px, 1] = lut[int(min(max(acc1 * scale, 0.0), 1.0) * n_lut + 0.5)]
            out[out_row, px, 2] = lut[int(min(max(acc2 * scale, 0.0), 1.0) * n_lut + 0.5)]


@njit(cache=True, nogil=True)
def vertex_normals(vertices, faces):
    """Area-weighted unit vertex normals (n, 3) (zero for unused vertices), in face order."""
    n = np.zeros((vertices.shape[0], 3))
    for t in range(faces.shape[0]):
        i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
        ax = vertices[i1, 0] - vertices[i0, 0]
        ay = vertices[i1, 1] - vertices[i0, 1]
        az = vertices[i1, 2] - vertices[i0, 2]
        bx = vertices[i2, 0] - vertices[i0, 0]
        by = vertices[i2, 1] - vertices[i0, 1]
        bz = vertices[i2, 2] - vertices[i0, 2]
        cx = ay * bz - az * by
        cy = az * bx - ax * bz
        cz = ax * by - ay * bx
        for i in (i0, i1, i2):
            n[i, 0] += cx
            n[i, 1] += cy
            n[i, 2] += cz
    for i in range(n.shape[0]):
        length = math.sqrt(n[i, 0] ** 2 + n[i, 1] ** 2 + n[i, 2] ** 2)
        if length > 0.0:
            n[i, 0] /= length
            n[i, 1] /= length
            n[i, 2] /= length
    return n


@njit(cache=True, nogil=True)
def transform(vertices, normals, R, left, top, scale):
    """Sample-space xy (n, 2) (y down), depth (n,) (smaller nearer) and camera-space normals."""
    n = vertices.shape[0]
    xy = np.empty((n, 2))
    depth = np.empty(n)
    n_cam = np.empty((n, 3))
    for i in range(n):
        x, y, z = vertices[i, 0], vertices[i, 1], vertices[i, 2]
        xy[i, 0] = (R[0, 0] * x + R[0, 1] * y + R[0, 2] * z - left) * scale
        xy[i, 1] = (top - (R[1, 0] * x + R[1, 1] * y + R[1, 2] * z)) * scale
        depth[i] = -(R[2, 0] * x + R[2, 1] * y + R[2, 2] * z)
        a, b, c = normals[i, 0], normals[i, 1], normals[i, 2]
        for k in range(3):
            n_cam[i, k] = R[k, 0] * a + R[k, 1] * b + R[k, 2] * c
    return xy, depth, n_cam


@njit(cache=True, nogil=True)
def render_frame(xy, depth, faces, normals, colors, uvs, texture, mode, flat, lights, intensities,
                 ambient, ss, background, transparent, lut, out):
    """Render one frame into ``out`` ((H, W, C) uint8, C = 3, or 4 when ``transparent``).

    ``xy`` (n, 2) are sample-space positions (pixel × ss, y down), ``depth`` (n,) smaller is
    nearer, ``normals`` (n, 3) camera space (z toward the viewer), ``colors`` (n, 3) linear,
    ``uvs`` (n, 2), ``texture`` (h, w, 3) linear, ``mode`` 0 flat / 1 vertex colours /
    2 texture, ``flat`` (3,) linear, ``lights`` (k, 3) camera-space unit vectors toward the
    lights, ``background`` (3,) linear, ``lut`` linear → sRGB uint8.
    """
    H, W = out.shape[0], out.shape[1]
    SW = W * ss
    m = faces.shape[0]
    tri_lo = np.empty(m, np.int64)
    tri_hi = np.empty(m, np.int64)
    for t in range(m):
        a, b, c = xy[faces[t, 0], 1], xy[faces[t, 1], 1], xy[faces[t, 2], 1]
        tri_lo[t] = int(math.ceil(min(a, b, c) - 0.5))
        tri_hi[t] = int(math.floor(max(a, b, c) - 0.5))
    band = max(8, min(H, BAND_BYTES // (12 * SW * ss)))
    zbuf = np.empty((band * ss, SW))
    ibuf = np.empty((band * ss, SW), np.int32)
    for row0 in range(0, H, band):
        rows = min(band, H - row0)
        zb = zbuf[:rows * ss]
        ib = ibuf[:rows * ss]
        zb[:] = np.inf
        ib[:] = -1
        y0 = row0 * ss
        _visibility(xy, depth, faces, tri_lo, tri_hi, y0, zb, ib)
        _shade_band(xy, faces, normals, colors, uvs, texture, mode, flat, lights, intensities, ambient,
                    ss, y0, ib, background, transparent, lut, out, row0)

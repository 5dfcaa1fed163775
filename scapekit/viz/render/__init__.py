"""Offline renders of bodies for stimulus sets: anti-aliased, smooth-shaded, deterministic.

A study shows participants images or short clips of each body and reports how they were made;
this package renders them in a batch job with no display, no GPU and no browser, and says
exactly how (:meth:`Renderer.describe`, written into a stimulus set's ``render.json``).

What a render is
----------------
- **Camera**: orthographic (:class:`Camera`); the image height spans a stated number of metres,
  the floor on a stated row, the same for every variant of a set; views by name
  (:data:`VIEWS`: front, back, left, right, three_quarter, ...), the one view table scapekit has.
- **Light rig** (:class:`LightRig`): key, fill and rim directional lights fixed to the camera
  plus ambient, Lambert, two-sided, in linear light; smooth shading from area-weighted vertex
  normals interpolated per sample.
- **Look**: ``scan`` — the scan's texture sampled bilinearly per sample through interpolated
  UVs, or its vertex colours interpolated; ``neutral`` — one clay material. ``scan`` on a scan
  with neither falls back to ``neutral`` with a warning.
- **Anti-aliasing**: ``samples × samples`` supersampling (default 3 × 3 for stills), box
  filter in linear light; a 7° tilted edge's position error is 0.064 px RMS at 3 × 3
  (0.29 px with one sample: today's stair-steps).
- **Background**: white (default), grey, black, ``#rrggbb`` or transparent (RGBA PNG).

The renderer, and why this one
------------------------------
Measured on the project's machine (2 cores, no GPU, no display; other jobs kept the load at
13-15, so wall times were 3-5× the CPU times) by ``python bench/compare_renderers.py``: a
100K-vertex, 200K-triangle scan, front view, 1024², smooth shading, vertex colours; CPU seconds
per frame (the least of 3 in each of two processes; the OpenGL contexts and uploads kept
between frames, as a turntable keeps them); the position error of a 7° tilted edge (RMS px;
0.29 px is no anti-aliasing); byte-identical frames in a process and across two processes;
installed size of the Python packages each needs:

=========================  ================  ============  =============  =============
candidate                  installs          CPU s/frame   edge RMS (px)  deterministic
=========================  ================  ============  =============  =============
this (Numba, SSAA 3×3)     PyPI, 186 MB      0.28-0.34     0.064          yes
moderngl, EGL, MSAA 4      PyPI 1 MB +       0.50          0.076          yes
                           system Mesa
pyrender (PyOpenGL), EGL   PyPI 21 MB +      1.05          0.076          yes
                           system Mesa
VTK 9.7 wheel, MSAA 4      PyPI 562 MB +     1.55          0.076          yes
                           system Mesa
NumPy rasteriser, SSAA 3   nothing           5.90          0.064          yes
=========================  ================  ============  =============  =============

Every OpenGL path renders through Mesa's llvmpipe and needs libEGL (or libOSMesa) from the
system — not on PyPI; this machine's image happens to have ``libegl-mesa0`` and
``libgl1-mesa-dri``; a bare one needs ``apt-get install libegl1 libegl-mesa0
libgl1-mesa-dri`` — and all were slower on these cores than the compiled rasteriser. VTK's
wheel does render without X (it falls back to EGL) but is the largest and slowest; pyrender
pins PyOpenGL 3.1.0. The NumPy rasteriser gives the same pictures as this one (same
algorithm) but is 18× slower, too slow for clips. So the kernel (``_raster.py``) is Python
compiled by Numba: one thread, no fast-math, the same bytes every run and in every process;
compiled code is cached after the first use (``NUMBA_CACHE_DIR`` moves the cache). A
stimulus batch runs one frame per worker process, so the two cores render two variants at
once.

Clips default to 512² frames at 2 × 2 supersampling (about a quarter of a 1024² still's cost),
24 fps.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass

import numpy as np

from ._clip import CLIPS, MAX_CLIP_SECONDS, check_clip, walk_vertices, write_clip
from ._scene import (BACKGROUNDS, CLAY, DEFAULT_LIGHTS, LOOKS, MAX_RESOLUTION, VIEWS, Camera, LightRig,
                     linear_to_srgb_lut, make_look, parse_background, parse_size, srgb_to_linear,
                     vertex_normals, view_basis, view_direction)

__all__ = ["Renderer", "Camera", "LightRig", "DEFAULT_LIGHTS", "VIEWS", "LOOKS", "BACKGROUNDS", "CLIPS",
           "MAX_RESOLUTION", "MAX_CLIP_SECONDS", "CLAY", "frame_cameras", "sheet", "png_bytes",
           "render_views", "render_png", "write_clip", "check_clip", "walk_vertices", "view_basis",
           "view_direction", "vertex_normals", "parse_size", "parse_background"]

_LUT = linear_to_srgb_lut()
#: supersampling per axis, stills and clips, unless asked otherwise.
SAMPLES = 3
CLIP_SAMPLES = 2


@dataclass(frozen=True)
class _Mesh:
    faces: np.ndarray
    n_verts: int


class Renderer:
    """Renders one mesh topology (a scan and its variants) with one look, light rig, background.

    Parameters
    ----------
    faces : (n_faces, 3) int array
    look : {"scan", "neutral"}
    uvs : (n_verts, 2) float array, optional
        Texture coordinates as the scan loader gives them (v = 0 at the image's bottom row,
        wrapped), with ``texture`` (PIL image or (h, w, 3) uint8 array, sRGB).
    vertex_colors : (n_verts, 3 or 4) uint8 array, optional
    background : str or (3,) ints
        See :data:`BACKGROUNDS`.
    samples : int
        Supersampling per axis (1-8): samples² per pixel.
    lights : LightRig
    warn : bool
        Warn when ``look="scan"`` falls back to neutral.
    """

    def __init__(self, faces, *, look="neutral", uvs=None, texture=None, vertex_colors=None,
                 background="white", samples=SAMPLES, lights: LightRig = DEFAULT_LIGHTS, n_verts=None,
                 warn=True):
        from ...errors import BadInputError

        F = np.ascontiguousarray(np.asarray(faces), dtype=np.int32)
        if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
            raise BadInputError(f"faces should be a non-empty (n_faces, 3) integer array, got shape {F.shape}")
        if n_verts is None:
            n_verts = next((len(a) for a in (uvs, vertex_colors) if a is not None), int(F.max()) + 1)
        if F.min() < 0 or F.max() >= n_verts:
            raise BadInputError(f"faces index vertices 0..{F.max()} but the mesh has {n_verts}")
        if not (isinstance(samples, (int, np.integer)) and 1 <= samples <= 8):
            raise BadInputError(f"samples {samples!r}: give a whole number 1-8 (samples² per pixel)")
        self.mesh = _Mesh(F, int(n_verts))
        self.look = make_look(look, n_verts, uvs=uvs, texture=texture, vertex_colors=vertex_colors, warn=warn)
        self.background = parse_background(background)
        self.samples = int(samples)
        self.lights = lights

    def image(self, vertices, camera: Camera, *, normals=None, samples=None) -> np.ndarray:
        """One render: (H, W, 3) uint8, or (H, W, 4) with a transparent background."""
        from ._raster import render_frame, transform

        V = np.ascontiguousarray(vertices, dtype=np.float64)
        if V.shape != (self.mesh.n_verts, 3):
            from ...errors import BadInputError
            raise BadInputError(f"vertices should be ({self.mesh.n_verts}, 3), got {V.shape}")
        ss = self.samples if samples is None else int(samples)
        if normals is None:
            normals = vertex_normals(V, self.mesh.faces)
        xy, depth, n_cam = transform(V, np.ascontiguousarray(normals, dtype=np.float64), camera.basis(),
                                     camera.left_edge, camera.top, camera.scale * ss)
        d, intensity = self.lights.arrays()
        transparent = self.background is None
        bg = np.zeros(3) if transparent else srgb_to_linear(np.asarray(self.background) / 255.0)
        w, h = camera.size
        out = np.zeros((h, w, 4 if transparent else 3), np.uint8)
        look = self.look
        render_frame(xy, depth, self.mesh.faces, n_cam, look.colors, look.uvs, look.texture, look.mode,
                     look.flat, d, intensity, float(self.lights.ambient), ss, bg, transparent, _LUT, out)
        return out

    def describe(self) -> dict:
        """The settings a study reports: look, light rig, background, anti-aliasing, renderer."""
        from ... import __version__

        return {"renderer": f"scapekit {__version__} scapekit.viz.render (Numba z-buffer rasteriser)",
                **self.look.describe(), "lights": self.lights.describe(),
                "background": "transparent" if self.background is None else "#%02x%02x%02x" % self.background,
                "antialiasing": f"{self.samples}x{self.samples} supersampling, box filter, linear light",
                "shading": "smooth (area-weighted vertex normals, interpolated per sample)"}


def frame_cameras(vertices, views=("front", "left"), *, size=1024, headroom=1.3, margin=0.04, centre=None):
    """Cameras for a set of bodies like ``vertices`` (model frame, standing, +Y up): the image
    height spans ``headroom`` × the body's height, the floor at the body's lowest point, the
    image centred on its bounding-box centre. Give every variant of a set the same cameras."""
    V = np.asarray(vertices, dtype=np.float64)
    lo, hi = V.min(axis=0), V.max(axis=0)
    extent = headroom * float(hi[1] - lo[1])
    centre = (lo + hi) / 2 if centre is None else np.asarray(centre, dtype=np.float64)
    return [Camera.framing(v, centre=centre, extent=extent, floor=float(lo[1]), size=size, margin=margin)
            for v in views]


def sheet(images, *, gap=16, background="white") -> np.ndarray:
    """Images of one height side by side, ``gap`` pixels apart, as one (H, W, C) uint8 array."""
    images = [np.asarray(i) for i in images]
    h = images[0].shape[0]
    c = max(i.shape[2] for i in images)
    rgb = parse_background(background)
    if rgb is None:                               # transparent gaps, or white between RGB images
        fill = np.array((0, 0, 0, 0) if c == 4 else (255, 255, 255), np.uint8)
    else:
        fill = np.array((*rgb, 255)[:c], np.uint8)
    out = []
    for k, im in enumerate(images):
        if im.shape[0] != h:
            from ...errors import BadInputError
            raise BadInputError(f"sheet images should share one height; image {k} is {im.shape[0]}, not {h}")
        if im.shape[2] < c:
            im = np.dstack([im, np.full(im.shape[:2], 255, np.uint8)])
        if k:
            out.append(np.broadcast_to(fill, (h, gap, c)))
        out.append(im)
    return np.ascontiguousarray(np.concatenate(out, axis=1))


def png_bytes(image, *, metadata: dict | None = None) -> bytes:
    """A uint8 image as PNG bytes (deterministic: fixed zlib level, no time stamp); ``metadata``
    goes into a ``scapekit`` text chunk as JSON."""
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    info = None
    if metadata:
        info = PngInfo()
        info.add_text("scapekit", json.dumps(metadata, sort_keys=True, separators=(",", ":")))
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buffer, format="PNG", compress_level=6, pnginfo=info)
    return buffer.getvalue()


def render_views(vertices, faces, *, views=("front", "side"), height=512, uvs=None, texture=None,
                 vertex_colors=None, margin=0.04, extent=None, floor=None, look=None, samples=SAMPLES,
                 background="white"):
    """Orthographic renders of a mesh side by side, one per view, each as wide as the body.

    Parameters
    ----------
    vertices : (n_verts, 3) float array
        Metres, model frame (Y up, the body facing +Z).
    faces : (n_faces, 3) int array
    views : sequence of view names (:data:`VIEWS`)
    height : int
        Pixel height of each view.
    extent, floor : float, optional
        Metres the image height spans, and the height of the floor (``margin · extent`` above
        the bottom edge). Give both the same for every variant of a set so the bodies compare
        at their true sizes, standing on one line; by default fitted to this body.
    uvs, texture, vertex_colors :
        Colour sources; ``look`` defaults to ``"scan"`` when one is given, else ``"neutral"``.

    Returns
    -------
    (height, width, 3) uint8 array (4 channels with a transparent background)
    """
    V = np.asarray(vertices, dtype=np.float64)
    if look is None:
        look = "scan" if (vertex_colors is not None or (texture is not None and uvs is not None)) else "neutral"
    renderer = Renderer(faces, look=look, uvs=uvs, texture=texture, vertex_colors=vertex_colors,
                        background=background, samples=samples, n_verts=len(V))
    lo, hi = V.min(axis=0), V.max(axis=0)
    if extent is None:
        extent = float(hi[1] - lo[1]) * (1 + 2 * margin)
        floor = lo[1]
    elif floor is None:
        floor = lo[1]
    scale = height / max(extent, 1e-9)
    normals = vertex_normals(V, renderer.mesh.faces)
    images = []
    for name in views:
        right = view_basis(name)[0]
        horizontal = V @ right
        width = int(np.ceil((horizontal.max() - horizontal.min()) * scale + 2 * margin * extent * scale)) + 1
        camera = Camera.framing(name, centre=(lo + hi) / 2, extent=extent, floor=floor, size=(width, height),
                                margin=margin, left=float(horizontal.min()) - margin * extent)
        images.append(renderer.image(V, camera, normals=normals))
    return sheet(images, gap=8, background=background)


def render_png(path_or_none, vertices, faces, **kwargs) -> bytes:
    """:func:`render_views` encoded as PNG bytes (deterministic); written when a path is given."""
    from ..._io import atomic_write_bytes

    data = png_bytes(render_views(vertices, faces, **kwargs))
    if path_or_none is not None:
        atomic_write_bytes(path_or_none, data)
    return data

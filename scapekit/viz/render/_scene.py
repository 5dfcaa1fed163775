"""What a render is made of: named views, the orthographic camera, the light rig, the look
(material), the background — each a small value that can be written into a manifest."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ...errors import BadInputError

__all__ = ["VIEWS", "LOOKS", "BACKGROUNDS", "MAX_RESOLUTION", "Camera", "LightRig", "DEFAULT_LIGHTS",
           "CLAY", "view_direction", "view_basis", "parse_size", "parse_background", "vertex_normals"]

_S = np.sqrt(0.5)

#: Named views, the one table of them in scapekit: the unit vector from the body toward the
#: camera, in the model frame (metres, +Y up, the body facing +Z, its left hand at +X).
#: "left" shows the body's left side (camera at +X), "right" its right side;
#: "three_quarter" is halfway between front and left; "side" is "left" (older name).
VIEWS: dict[str, tuple[float, float, float]] = {
    "front": (0.0, 0.0, 1.0),
    "back": (0.0, 0.0, -1.0),
    "left": (1.0, 0.0, 0.0),
    "right": (-1.0, 0.0, 0.0),
    "three_quarter": (_S, 0.0, _S),
    "three_quarter_right": (-_S, 0.0, _S),
    "side": (1.0, 0.0, 0.0),
}

#: ``scan``: the scan's texture (through its UVs) or vertex colours; ``neutral``: one clay
#: material for every body.
LOOKS = ("scan", "neutral")

#: Named backgrounds (sRGB); ``transparent`` gives RGBA images. ``#rrggbb`` is also accepted.
BACKGROUNDS = {"white": (255, 255, 255), "grey": (128, 128, 128), "gray": (128, 128, 128),
               "black": (0, 0, 0), "transparent": None}

#: The largest width or height of one image, pixels.
MAX_RESOLUTION = 8192

#: The neutral material's colour (sRGB, 0-1): a light clay.
CLAY = (0.78, 0.74, 0.70)


def view_direction(view) -> np.ndarray:
    """The unit vector toward the camera for a view name (:data:`VIEWS`) or a (3,) vector."""
    if isinstance(view, str):
        if view not in VIEWS:
            raise BadInputError(f"unknown view {view!r}; valid views: {', '.join(VIEWS)}")
        return np.array(VIEWS[view])
    d = np.asarray(view, dtype=np.float64).reshape(-1)
    if d.shape != (3,) or not np.isfinite(d).all() or abs(d[1]) > 0.999 * np.linalg.norm(d) or not d.any():
        raise BadInputError(f"a view should be a name ({', '.join(VIEWS)}) or a finite, non-vertical 3-vector")
    return d / np.linalg.norm(d)


def view_basis(view) -> np.ndarray:
    """(3, 3) rows ``(right, up, toward)`` of a view: screen right, screen up (+Y), toward the
    camera; right-handed (right × up = toward)."""
    toward = view_direction(view)
    toward = np.array([toward[0], 0.0, toward[2]]) / np.hypot(toward[0], toward[2])
    up = np.array([0.0, 1.0, 0.0])
    return np.stack([np.cross(up, toward), up, toward])


@dataclass(frozen=True)
class Camera:
    """An orthographic camera that frames standing bodies: one per view of a stimulus set.

    The image is ``size = (width, height)`` pixels; its height spans ``extent`` metres; the
    floor (height ``floor``, metres) lies ``margin · extent`` above the bottom edge; the
    vertical line through ``centre`` (x, z in metres) is the image's centre column, unless
    ``left`` (metres along the view's right axis at the left edge) is given. Orthographic:
    sizes compare across the image and across variants; no focal length or distance.
    """

    view: str
    toward: tuple
    centre: tuple
    extent: float
    floor: float
    size: tuple
    margin: float = 0.04
    left: float | None = None

    @classmethod
    def framing(cls, view, *, centre, extent, floor, size, margin=0.04, left=None):
        toward = view_direction(view)
        name = view if isinstance(view, str) else "custom"
        return cls(view=name, toward=tuple(float(x) for x in toward),
                   centre=tuple(float(x) for x in np.asarray(centre, dtype=np.float64)[:3]),
                   extent=float(extent), floor=float(floor), size=parse_size(size), margin=float(margin),
                   left=None if left is None else float(left))

    @property
    def scale(self) -> float:
        """Pixels per metre."""
        return self.size[1] / self.extent

    @property
    def top(self) -> float:
        """Height (metres) of the image's top edge."""
        return self.floor - self.margin * self.extent + self.extent

    def basis(self) -> np.ndarray:
        return view_basis(self.toward)

    def turned(self, degrees: float, name: str | None = None) -> "Camera":
        """The same camera turned about the vertical axis through ``centre`` (a turntable step:
        positive turns the camera from the front toward the body's left)."""
        a = np.radians(degrees)
        x, _, z = self.toward
        toward = (x * np.cos(a) + z * np.sin(a), 0.0, -x * np.sin(a) + z * np.cos(a))
        return Camera(view=name or f"{self.view}{degrees:+g}deg", toward=tuple(float(t) for t in toward),
                      centre=self.centre, extent=self.extent, floor=self.floor, size=self.size,
                      margin=self.margin, left=None)

    @property
    def left_edge(self) -> float:
        """Metres along the view's right axis at the image's left edge."""
        if self.left is not None:
            return self.left
        return float(np.asarray(self.centre) @ self.basis()[0]) - 0.5 * self.size[0] / self.scale

    def project(self, vertices, ss: int = 1):
        """Sample-space positions (n, 2) (x right, y down; pixel × ``ss``) and depth (n,),
        metres, smaller nearer."""
        R = self.basis()
        p = np.asarray(vertices, dtype=np.float64) @ R.T
        s = self.scale * ss
        xy = np.empty((len(p), 2))
        xy[:, 0] = (p[:, 0] - self.left_edge) * s
        xy[:, 1] = (self.top - p[:, 1]) * s
        return xy, -p[:, 2]

    def describe(self) -> dict:
        return {"projection": "orthographic", "view": self.view,
                "toward_camera": [round(t, 6) for t in self.toward],
                "centre_m": [round(c, 6) for c in self.centre], "image_height_m": round(self.extent, 6),
                "floor_m": round(self.floor, 6), "floor_row_px": round(self.size[1] * (1 - self.margin), 2),
                "pixels_per_m": round(self.scale, 4), "width_px": self.size[0], "height_px": self.size[1]}


@dataclass(frozen=True)
class LightRig:
    """Directional lights fixed to the camera, plus ambient: ``ambient + Σ intensity · max(n·l, 0)``
    (Lambert, two-sided, in linear light). Directions are toward each light in camera space:
    x screen right, y up, z toward the viewer."""

    names: tuple = ("key", "fill", "rim")
    directions: tuple = ((-0.45, 0.55, 0.70), (0.65, 0.10, 0.75), (0.10, 0.80, -0.60))
    intensities: tuple = (0.80, 0.30, 0.25)
    ambient: float = 0.18

    def arrays(self):
        d = np.asarray(self.directions, dtype=np.float64)
        return d / np.linalg.norm(d, axis=1, keepdims=True), np.asarray(self.intensities, dtype=np.float64)

    def describe(self) -> dict:
        d, i = self.arrays()
        return {"model": "Lambert, two-sided, linear light; directional lights fixed to the camera",
                "ambient": self.ambient,
                "lights": [{"name": n, "toward_light_camera_space": [round(x, 4) for x in di], "intensity": float(ii)}
                           for n, di, ii in zip(self.names, d, i)]}


DEFAULT_LIGHTS = LightRig()


def parse_size(size) -> tuple[int, int]:
    """``1024``, ``"1024"``, ``"1536x1024"`` (width × height) or ``(w, h)`` → ``(w, h)``, checked."""
    if isinstance(size, str):
        parts = size.lower().replace("×", "x").split("x")
        try:
            values = [int(p) for p in parts]
        except ValueError:
            raise BadInputError(f"resolution {size!r}: expected N or WIDTHxHEIGHT in pixels, e.g. 1024 or 1536x1024") from None
    elif np.ndim(size) == 0:
        values = [int(size)]
    else:
        values = [int(v) for v in size]
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or min(values) < 16:
        raise BadInputError(f"resolution {size!r}: expected N or WIDTHxHEIGHT, at least 16 pixels")
    if max(values) > MAX_RESOLUTION:
        raise BadInputError(f"resolution {size!r} is over the limit of {MAX_RESOLUTION} pixels a side")
    return int(values[0]), int(values[1])


def parse_background(background):
    """A name (:data:`BACKGROUNDS`), ``#rrggbb`` or an (r, g, b) in 0-255 → sRGB tuple, or None
    for transparent."""
    if isinstance(background, str):
        key = background.strip().lower()
        if key in BACKGROUNDS:
            return BACKGROUNDS[key]
        if len(key) == 7 and key[0] == "#":
            try:
                return tuple(int(key[i:i + 2], 16) for i in (1, 3, 5))
            except ValueError:
                pass
        raise BadInputError(f"unknown background {background!r}; valid: {', '.join(BACKGROUNDS)} or #rrggbb")
    if background is None:
        return None
    rgb = tuple(int(v) for v in background)
    if len(rgb) != 3 or min(rgb) < 0 or max(rgb) > 255:
        raise BadInputError(f"background {background!r}: expected three values in 0-255")
    return rgb


def srgb_to_linear(c):
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb_lut(n: int = 16384) -> np.ndarray:
    x = np.linspace(0.0, 1.0, n + 1)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.clip(np.round(s * 255.0), 0, 255).astype(np.uint8)


def vertex_normals(vertices, faces) -> np.ndarray:
    """Area-weighted vertex normals (n, 3), unit (zero for unused vertices)."""
    from ._raster import vertex_normals as kernel

    return kernel(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int32))


@dataclass(frozen=True)
class Look:
    """The material of a render, prepared once per mesh: ``mode`` 0 flat, 1 vertex colours,
    2 texture; colours and texture in linear light."""

    name: str
    requested: str
    mode: int
    flat: np.ndarray = field(repr=False)
    colors: np.ndarray = field(repr=False)
    uvs: np.ndarray = field(repr=False)
    texture: np.ndarray = field(repr=False)
    source: str = ""

    def describe(self) -> dict:
        out = {"look": self.name, "requested": self.requested, "source": self.source}
        if self.mode == 0:
            out["colour_srgb"] = list(CLAY)
        return out


def make_look(look, n_verts, *, uvs=None, texture=None, vertex_colors=None, warn=True) -> Look:
    """The :class:`Look` for ``look`` ("scan" or "neutral"); "scan" on a mesh with no texture
    and no vertex colours falls back to "neutral" with a warning."""
    if look not in LOOKS:
        raise BadInputError(f"unknown look {look!r}; valid looks: {', '.join(LOOKS)}")
    dummy2, dummy3 = np.zeros((1, 2)), np.zeros((1, 3))
    flat = srgb_to_linear(CLAY)
    if look == "scan":
        if texture is not None and uvs is not None:
            img = texture.convert("RGB") if hasattr(texture, "convert") else texture
            img = np.asarray(img)
            if img.ndim == 2:
                img = np.repeat(img[..., None], 3, axis=2)
            img = img[..., :3]
            scale = 255.0 if img.dtype == np.uint8 or img.max() > 1.0 else 1.0
            lin = np.ascontiguousarray(srgb_to_linear(img.astype(np.float64) / scale).astype(np.float32))
            uv = np.ascontiguousarray(np.asarray(uvs, dtype=np.float64)[:, :2])
            if len(uv) != n_verts:
                raise BadInputError(f"uvs have {len(uv)} rows for {n_verts} vertices; give one UV per vertex")
            return Look("scan", look, 2, flat, dummy3, uv, lin, "texture (bilinear, per sample, through the UVs)")
        if vertex_colors is not None:
            c = np.asarray(vertex_colors)[:, :3].astype(np.float64)
            if len(c) != n_verts:
                raise BadInputError(f"vertex_colors have {len(c)} rows for {n_verts} vertices; give one per vertex")
            c = c / 255.0 if (np.asarray(vertex_colors).dtype == np.uint8 or c.max() > 1.0) else c
            return Look("scan", look, 1, flat, np.ascontiguousarray(srgb_to_linear(c)), dummy2,
                        np.zeros((1, 1, 3), np.float32), "vertex colours (interpolated)")
        if warn:
            warnings.warn("look 'scan': the scan has no texture and no vertex colours; rendering it with the "
                          "neutral look",
                          stacklevel=3)
        return Look("neutral", look, 0, flat, dummy3, dummy2, np.zeros((1, 1, 3), np.float32),
                    "uniform clay (the scan has no colours)")
    return Look("neutral", look, 0, flat, dummy3, dummy2, np.zeros((1, 1, 3), np.float32), "uniform clay")

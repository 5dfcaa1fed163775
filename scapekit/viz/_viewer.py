"""Interactive 3D mesh + skeleton viewer for Jupyter, built on pythreejs.

Design: build once, then only swap buffers
------------------------------------------
:class:`MeshViewer` creates the whole three.js object graph (geometry,
materials, lights, camera, scene, renderer, orbit controls) exactly once, in
its constructor.  Every later change -- a slider moving a shape parameter, a
new pose, a different per-vertex colouring -- goes through
:meth:`MeshViewer.update` or :meth:`MeshViewer.set_scalar`, which only assign
a new NumPy array to the ``.array`` of the existing ``BufferAttribute``
objects (``position``, ``normal``, ``color``, and the bone / joint positions).

Why never rebuild:

* **Speed.**  Replacing one attribute sends a single binary buffer over the
  widget comm; the browser copies it into the existing WebGL buffer.
  Rebuilding would create new widget models (each with its own comm message
  round trip), new GPU buffers, recompiled shader programs and a new render
  loop.
* **No flicker.**  A rebuilt ``Renderer`` is a new DOM canvas: the output cell
  blanks, re-lays out and the camera the user had orbited to is lost.  A
  buffer swap redraws in place at the next animation frame, keeping the
  camera, the canvas and the page layout untouched.

Consequently the *sizes* are fixed at construction: ``update`` accepts new
values for the same number of vertices and joints, and rejects anything else
with a ``ValueError`` (create a new viewer for a different mesh).

Stack notes (pythreejs 2.4.2, bundled three.js r97, ipywidgets 8):

* Vertex normals are computed here in NumPy (:func:`vertex_normals`) and sent
  as a ``normal`` attribute, because ``computeVertexNormals`` called through
  ``exec_three_obj_method`` throws in the browser and is not saved in the
  widget state.
* ``vertexColors='VertexColors'`` is the r97 spelling of per-vertex colour.
* pythreejs / traittypes warn about dtype coercion (float32 vs float64) when
  buffers are assigned.  We always pass float32 / uint32 arrays and, in
  addition, silence those warnings locally around pythreejs calls
  (:func:`_quiet_traits`) without touching the global warnings filters.
"""

from __future__ import annotations

import contextlib
import warnings
from typing import Any, Optional

import numpy as np

__all__ = ["MeshViewer", "vertex_normals"]

#: Default mesh colour (light warm grey), RGB in [0, 1].
DEFAULT_MESH_COLOR = (0.80, 0.76, 0.72)
#: Bone / joint colour: a saturated orange-red that contrasts with the mesh.
SKELETON_COLOR = "#e4572e"


# --------------------------------------------------------------------------
# warnings
# --------------------------------------------------------------------------
@contextlib.contextmanager
def _quiet_traits():
    """Silence the harmless dtype-coercion warnings of pythreejs/traittypes.

    The filter is installed only for the duration of the ``with`` block, so
    importing or using this module never changes global warning state.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message=r"Given trait value dtype .* does not match required type"
        )
        warnings.filterwarnings(
            "ignore", message=r"64-bit data types not supported for WebGL"
        )
        yield


# --------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------
def _shape_str(shape) -> str:
    return "(" + ", ".join(str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def _check_points(name: str, value: Any, n: Optional[int] = None) -> np.ndarray:
    """Return ``value`` as a finite float64 (n, 3) array or raise ValueError."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} should be an (n, 3) float array, got an object of type "
            f"{type(value).__name__} that cannot be converted to numbers"
        ) from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(
            f"{name} should be an (n, 3) float array, got shape {_shape_str(arr.shape)}"
        )
    if n is not None and arr.shape[0] != n:
        raise ValueError(
            f"{name} should have {n} rows (the size this viewer was built with), "
            f"got {arr.shape[0]}; create a new MeshViewer for a different size"
        )
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr).all(axis=1)))
        raise ValueError(f"{name} contains {bad} row(s) with NaN or infinite values")
    return arr


def _check_faces(faces: Any, n_verts: int) -> np.ndarray:
    """Return ``faces`` as an int64 (m, 3) array of valid vertex indices."""
    arr = np.asarray(faces)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(
            f"faces should be an (m, 3) integer array, got shape {_shape_str(arr.shape)}"
        )
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not (np.issubdtype(arr.dtype, np.floating) and np.all(arr == np.round(arr))):
            raise ValueError(
                f"faces should be an (m, 3) integer array, got dtype {arr.dtype}"
            )
    arr = arr.astype(np.int64, copy=False)
    if arr.shape[0] == 0:
        raise ValueError("faces should contain at least one triangle, got shape (0, 3)")
    lo, hi = int(arr.min()), int(arr.max())
    if lo < 0 or hi >= n_verts:
        raise ValueError(
            f"faces should index vertices 0..{n_verts - 1}, got indices in "
            f"[{lo}, {hi}]"
        )
    return arr


def _check_parents(parents: Any, n_joints: int) -> np.ndarray:
    """Return ``parents`` as an int64 (n_joints,) array (-1 marks a root)."""
    arr = np.asarray(parents)
    if arr.ndim != 1 or arr.shape[0] != n_joints:
        raise ValueError(
            f"parents should be an ({n_joints},) integer array (one parent per joint, "
            f"-1 for the root), got shape {_shape_str(arr.shape)}"
        )
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"parents should be an integer array, got dtype {arr.dtype}")
    arr = arr.astype(np.int64, copy=False)
    bad = np.nonzero((arr < -1) | (arr >= n_joints))[0]
    if bad.size:
        raise ValueError(
            f"parents should hold joint indices in [-1, {n_joints - 1}], got "
            f"{int(arr[bad[0]])} for joint {int(bad[0])}"
        )
    selfp = np.nonzero(arr == np.arange(n_joints))[0]
    if selfp.size:
        raise ValueError(f"joint {int(selfp[0])} is listed as its own parent")
    return arr


def _check_colors(colors: Any, n_verts: int) -> np.ndarray:
    """Return per-vertex RGB colours as float32 (n_verts, 3) in [0, 1]."""
    arr = np.asarray(colors, dtype=np.float64)
    if arr.shape == (3,):
        arr = np.broadcast_to(arr, (n_verts, 3))
    if arr.ndim != 2 or arr.shape[1] not in (3, 4):
        raise ValueError(
            f"colors should be an (n_verts, 3) RGB float array in [0, 1] (or a single "
            f"RGB triple), got shape {_shape_str(arr.shape)}"
        )
    if arr.shape[0] != n_verts:
        raise ValueError(
            f"colors should have one row per vertex ({n_verts}), got {arr.shape[0]}"
        )
    arr = arr[:, :3]
    if not np.all(np.isfinite(arr)):
        raise ValueError("colors contains NaN or infinite values")
    if arr.min() < 0.0 or arr.max() > 1.0:
        hint = " (they look like 0-255 values: divide by 255)" if arr.max() > 1.0 else ""
        raise ValueError(
            f"colors should be in [0, 1], got values in [{arr.min():g}, {arr.max():g}]{hint}"
        )
    return np.ascontiguousarray(arr, dtype=np.float32)


# --------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------
def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (zero where no face has area): see
    :func:`scapekit.geometry.vertex_normals`, which this forwards to."""
    from ..geometry import vertex_normals as _normals

    return _normals(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))


def _bone_segments(joints: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Endpoints of one segment per non-root joint, parent first.

    Returns
    -------
    ndarray of float32, shape (2 * n_bones, 3)
        Rows ``2k`` and ``2k + 1`` are the parent and child of bone ``k``.
    """
    child = np.nonzero(parents >= 0)[0]
    seg = np.empty((2 * child.size, 3), dtype=np.float32)
    seg[0::2] = joints[parents[child]]
    seg[1::2] = joints[child]
    return seg


def _frame_camera(points: np.ndarray, fov_deg: float, aspect: float):
    """Camera position/target framing ``points`` from the front (+Z).

    Returns ``(position, target, distance, radius)``.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    radius = max(float(np.linalg.norm(half)), 1e-6)
    tan_v = np.tan(np.radians(fov_deg) / 2.0)
    tan_h = tan_v * aspect
    # Distance from the box's front face so that both extents fit, + margin.
    dist = max(half[1] / tan_v, half[0] / tan_h, 1e-6) * 1.15 + half[2]
    dist = max(dist, radius * 0.5)
    position = center + np.array([0.0, 0.0, dist])
    return position, center, dist, radius


# --------------------------------------------------------------------------
# the viewer
# --------------------------------------------------------------------------
class MeshViewer:
    """Interactive pythreejs view of a triangle mesh with an optional skeleton.

    The three.js scene is built once; :meth:`update` and :meth:`set_scalar`
    only replace buffer contents (see the module docstring).

    Parameters
    ----------
    vertices : array_like of float, shape (n_verts, 3)
        Vertex positions in metres, Y up, the body facing +Z (toward the
        camera).
    faces : array_like of int, shape (n_faces, 3)
        Triangle vertex indices, counter-clockwise seen from outside.
    joints : array_like of float, shape (n_joints, 3), optional
        Joint positions.  Requires ``parents``.
    parents : array_like of int, shape (n_joints,), optional
        Parent index of each joint, ``-1`` for the root(s).  One bone is drawn
        from each non-root joint's parent to the joint.
    colors : array_like of float, shape (n_verts, 3) or (3,), optional
        Per-vertex RGB in [0, 1] (a single RGB triple colours all vertices).
        Defaults to a light grey.
    uvs : array_like of float, shape (n_verts, 2), optional
        Texture coordinates (origin bottom-left, as :class:`scapekit.scan.Scan` keeps them).
    texture : PIL.Image.Image or uint8 array (h, w, 3|4), optional
        Base-colour image, shown with ``uvs`` (a scan's own texture); it multiplies the
        vertex colours, so :meth:`set_scalar` maps still tint it.
    width, height : int
        Canvas size in pixels.
    background : str
        CSS colour of the canvas background.

    Attributes
    ----------
    widget : pythreejs.Renderer
        The ipywidget to display (``display(viewer.widget)``; a bare
        ``viewer`` as the last line of a cell also displays it).
    geometry : pythreejs.BufferGeometry
        Mesh geometry with ``position``, ``normal``, ``color`` (float32,
        shape (n_verts, 3)) and ``index`` (uint32, shape (3 * n_faces,)).
    bones : pythreejs.LineSegments or None
        Bone lines; its geometry's ``position`` has shape (2 * n_bones, 3).
    joint_points : pythreejs.Points or None
        Joint dots; its geometry's ``position`` has shape (n_joints, 3).
    camera, scene, controls : pythreejs objects

    Examples
    --------
    >>> viewer = MeshViewer(V, F, joints=J, parents=P)   # doctest: +SKIP
    >>> viewer.widget                                     # doctest: +SKIP
    >>> viewer.update(vertices=V2, joints=J2)             # doctest: +SKIP
    >>> viewer.set_scalar(np.linalg.norm(V2 - V, axis=1), cmap="magma")  # doctest: +SKIP
    """

    def __init__(
        self,
        vertices,
        faces,
        *,
        joints=None,
        parents=None,
        colors=None,
        uvs=None,
        texture=None,
        width: int = 600,
        height: int = 600,
        background: str = "#f4f4f4",
    ):
        import pythreejs as p3

        v = _check_points("vertices", vertices)
        if v.shape[0] < 3:
            raise ValueError(
                f"vertices should contain at least 3 points, got {v.shape[0]}"
            )
        f = _check_faces(faces, v.shape[0])
        self.n_verts = int(v.shape[0])
        self.n_faces = int(f.shape[0])
        self._faces = f

        if (joints is None) != (parents is None):
            raise ValueError(
                "joints and parents should be given together (parents holds each "
                "joint's parent index, -1 for the root)"
            )
        if joints is not None:
            j = _check_points("joints", joints)
            if j.shape[0] == 0:
                raise ValueError("joints should contain at least one joint, got shape (0, 3)")
            self._parents = _check_parents(parents, j.shape[0])
            self.n_joints = int(j.shape[0])
        else:
            j = None
            self._parents = None
            self.n_joints = 0

        if colors is None:
            c = np.broadcast_to(np.asarray(DEFAULT_MESH_COLOR, np.float32), (self.n_verts, 3))
            c = np.ascontiguousarray(c)
        else:
            c = _check_colors(colors, self.n_verts)

        width, height = int(width), int(height)
        if width <= 0 or height <= 0:
            raise ValueError(f"width and height should be positive, got {width} x {height}")

        with _quiet_traits():
            # ---- mesh -------------------------------------------------------
            self._position = p3.BufferAttribute(array=v.astype(np.float32), normalized=False)
            self._normal = p3.BufferAttribute(
                array=vertex_normals(v, f).astype(np.float32), normalized=False
            )
            self._color = p3.BufferAttribute(array=c, normalized=False)
            self._index = p3.BufferAttribute(
                array=f.astype(np.uint32).ravel(), normalized=False
            )
            attributes = {"position": self._position, "normal": self._normal,
                          "color": self._color, "index": self._index}
            texture_map = None
            if texture is not None:
                if uvs is None:
                    raise ValueError("a texture needs uvs (one (u, v) per vertex)")
                uv = np.asarray(uvs, dtype=np.float32)
                if uv.shape != (self.n_verts, 2) or not np.isfinite(uv).all():
                    raise ValueError(f"uvs should be a finite ({self.n_verts}, 2) float array, "
                                     f"got shape {_shape_str(uv.shape)}")
                attributes["uv"] = p3.BufferAttribute(array=uv, normalized=False)
                img = np.asarray(texture.convert("RGBA") if hasattr(texture, "convert") else texture)
                if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
                    raise ValueError("texture should be a PIL image or an (h, w, 3|4) uint8 array")
                if img.shape[2] == 3:
                    img = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
                # three.js samples v upwards from the first row: flip the image rows
                texture_map = p3.DataTexture(data=np.ascontiguousarray(img[::-1]), format="RGBAFormat",
                                             type="UnsignedByteType", magFilter="LinearFilter",
                                             minFilter="LinearFilter")
                if colors is None:
                    self._color.array = np.ones((self.n_verts, 3), np.float32)
            self.geometry = p3.BufferGeometry(attributes=attributes)
            self.material = p3.MeshStandardMaterial(
                vertexColors="VertexColors",
                roughness=0.8,
                metalness=0.0,
                side="DoubleSide",
                **({"map": texture_map} if texture_map is not None else {}),
            )
            # frustumCulled=False: three.js caches the bounding sphere, so a
            # mesh deformed far from its first shape could be culled wrongly.
            self.mesh = p3.Mesh(
                geometry=self.geometry, material=self.material, frustumCulled=False
            )

            # ---- skeleton ---------------------------------------------------
            self.bones = None
            self.joint_points = None
            self._bone_position = None
            self._joint_position = None
            objects = [self.mesh]
            if j is not None:
                self._bone_position = p3.BufferAttribute(
                    array=_bone_segments(j, self._parents), normalized=False
                )
                self.bones = p3.LineSegments(
                    geometry=p3.BufferGeometry(attributes={"position": self._bone_position}),
                    material=p3.LineBasicMaterial(
                        color=SKELETON_COLOR, linewidth=2, depthTest=False, depthWrite=False
                    ),
                    renderOrder=1,
                    frustumCulled=False,
                )
                self._joint_position = p3.BufferAttribute(
                    array=j.astype(np.float32), normalized=False
                )
                self.joint_points = p3.Points(
                    geometry=p3.BufferGeometry(attributes={"position": self._joint_position}),
                    material=p3.PointsMaterial(
                        color=SKELETON_COLOR,
                        size=0.02,
                        sizeAttenuation=True,
                        depthTest=False,
                        depthWrite=False,
                    ),
                    renderOrder=2,
                    frustumCulled=False,
                )
                objects += [self.bones, self.joint_points]

            # ---- camera, lights, scene, controls -----------------------------
            frame_pts = v if j is None else np.vstack([v, j])
            fov = 35.0
            pos, target, dist, radius = _frame_camera(frame_pts, fov, width / height)
            # The scene is shifted so the framed centre is the origin: pythreejs' OrbitControls
            # aims the camera at the origin before its `target` reaches the browser, so a
            # target elsewhere showed the view tilted (the head out of frame) until touched.
            self.content = p3.Group(children=objects, position=[-float(x) for x in target])
            objects = [self.content]
            pos, target = pos - target, np.zeros(3)
            key = p3.DirectionalLight(
                color="white", intensity=0.6, position=[0.5 * radius, radius, 0.0]
            )
            self.camera = p3.PerspectiveCamera(
                position=[float(x) for x in pos],
                fov=fov,
                aspect=width / height,
                near=max(dist * 0.01, 1e-4),
                far=dist * 10.0 + radius * 10.0,
                children=[key],  # light moves with the camera
            )
            self.scene = p3.Scene(
                children=objects + [self.camera, p3.AmbientLight(color="white", intensity=0.5)],
                background=background,
            )
            self.controls = p3.OrbitControls(
                controlling=self.camera, target=[float(x) for x in target]
            )
            self.widget = p3.Renderer(
                camera=self.camera,
                scene=self.scene,
                controls=[self.controls],
                width=width,
                height=height,
                antialias=True,
            )

    # ------------------------------------------------------------------
    def update(self, vertices=None, joints=None, colors=None) -> None:
        """Replace buffer contents in place (no geometry or scene is rebuilt).

        Parameters
        ----------
        vertices : array_like of float, shape (n_verts, 3), optional
            New vertex positions; normals are recomputed and sent too.
        joints : array_like of float, shape (n_joints, 3), optional
            New joint positions; bones and joint dots are updated.  Only
            valid if the viewer was built with a skeleton.
        colors : array_like of float, shape (n_verts, 3) or (3,), optional
            New per-vertex RGB colours in [0, 1].

        Raises
        ------
        ValueError
            If a shape differs from the one the viewer was built with, or
            the values are not finite.  All inputs are validated before any
            buffer changes, so a failed call leaves the view untouched.
        """
        v = None if vertices is None else _check_points("vertices", vertices, self.n_verts)
        if joints is not None:
            if self._joint_position is None:
                raise ValueError(
                    "this viewer was built without a skeleton; pass joints= and "
                    "parents= to MeshViewer to show one"
                )
            j = _check_points("joints", joints, self.n_joints)
        else:
            j = None
        c = None if colors is None else _check_colors(colors, self.n_verts)

        with _quiet_traits():
            if v is not None:
                normals = vertex_normals(v, self._faces).astype(np.float32)
                with self._position.hold_sync(), self._normal.hold_sync():
                    self._position.array = v.astype(np.float32)
                    self._normal.array = normals
            if j is not None:
                self._bone_position.array = _bone_segments(j, self._parents)
                self._joint_position.array = j.astype(np.float32)
            if c is not None:
                self._color.array = c

    def set_scalar(self, values, cmap="viridis", vmin=None, vmax=None) -> np.ndarray:
        """Colour the mesh by a per-vertex scalar through a matplotlib colormap.

        Parameters
        ----------
        values : array_like of float, shape (n_verts,)
            One value per vertex.  NaN values get the colormap's "bad"
            colour (clipped to RGB).
        cmap : str or matplotlib.colors.Colormap
            Colormap name (e.g. ``"viridis"``, ``"coolwarm"``) or object.
        vmin, vmax : float, optional
            Values mapped to the first / last colormap colour; default to the
            finite min / max of ``values``.  Values outside are clipped.

        Returns
        -------
        colors : ndarray of float32, shape (n_verts, 3)
            The RGB colours in [0, 1] that were sent to the viewer.
        """
        import matplotlib
        from matplotlib.colors import Colormap

        vals = np.asarray(values, dtype=np.float64)
        if vals.ndim == 2 and vals.shape[1] == 1:
            vals = vals[:, 0]
        if vals.ndim != 1 or vals.shape[0] != self.n_verts:
            raise ValueError(
                f"values should be an ({self.n_verts},) float array (one per vertex), "
                f"got shape {_shape_str(vals.shape)}"
            )
        if isinstance(cmap, Colormap):
            cm = cmap
        else:
            try:
                cm = matplotlib.colormaps[cmap]
            except KeyError:
                raise ValueError(f"unknown matplotlib colormap {cmap!r}") from None
        finite = np.isfinite(vals)
        if vmin is None:
            vmin = float(vals[finite].min()) if finite.any() else 0.0
        if vmax is None:
            vmax = float(vals[finite].max()) if finite.any() else 1.0
        vmin, vmax = float(vmin), float(vmax)
        if vmax < vmin:
            raise ValueError(f"vmin ({vmin:g}) should not be larger than vmax ({vmax:g})")
        span = vmax - vmin
        t = np.clip((vals - vmin) / span, 0.0, 1.0) if span > 0 else np.zeros_like(vals)
        t = np.ma.masked_array(t, mask=~finite)
        rgb = np.clip(np.asarray(cm(t))[:, :3], 0.0, 1.0).astype(np.float32)
        self.update(colors=rgb)
        return rgb

    def playback(self, vertices_frames, joints_frames=None, *, fps=30):
        """Play a sequence of poses (an animation clip skinned by
        :func:`scapekit.export.animation.skin_clip`): an ipywidgets ``Play`` and frame slider
        whose every step calls :meth:`update`, so only buffers change.

        Parameters
        ----------
        vertices_frames : array_like, shape (n_frames, n_verts, 3)
        joints_frames : array_like, shape (n_frames, n_joints, 3), optional
        fps : float

        Returns
        -------
        ipywidgets.HBox
            The play button and the frame slider; display it next to ``widget``. Its
            ``.children[1]`` (an ``IntSlider``) may be linked to other viewers' sliders to
            play several avatars in step.
        """
        import ipywidgets as widgets

        frames = np.asarray(vertices_frames, dtype=np.float64)
        if frames.ndim != 3 or frames.shape[1:] != (self.n_verts, 3):
            raise ValueError(f"vertices_frames should be (n_frames, {self.n_verts}, 3), got "
                             f"{_shape_str(frames.shape)}")
        joint_frames = None if joints_frames is None else np.asarray(joints_frames, dtype=np.float64)
        if joint_frames is not None and len(joint_frames) != len(frames):
            raise ValueError(f"joints_frames has {len(joint_frames)} frames, vertices_frames {len(frames)}")
        play = widgets.Play(value=0, min=0, max=len(frames) - 1, step=1, interval=int(1000 / fps),
                            description="play")
        slider = widgets.IntSlider(value=0, min=0, max=len(frames) - 1, description="frame")
        widgets.jslink((play, "value"), (slider, "value"))

        def show(change):
            k = int(change["new"])
            self.update(vertices=frames[k], joints=None if joint_frames is None else joint_frames[k])

        slider.observe(show, names="value")
        return widgets.HBox([play, slider])

    def save_html(self, path, *, title=None):
        """Write this view as one self-contained HTML file that renders offline.

        A snapshot of the current buffers, camera and colours; see
        :func:`scapekit.viz.save_html` (which also lays out several viewers side by side).

        Parameters
        ----------
        path : str or os.PathLike
            The ``.html`` file to write (atomically; the folder must exist).
        title : str, optional
            The page title.

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        from ._html_export import save_html

        return save_html(self.widget, path, title=title)

    # ------------------------------------------------------------------
    def _repr_mimebundle_(self, **kwargs):
        """Display the renderer widget when the viewer is a cell's result."""
        return self.widget._repr_mimebundle_(**kwargs)

    def __repr__(self) -> str:
        return (
            f"MeshViewer(n_verts={self.n_verts}, n_faces={self.n_faces}, "
            f"n_joints={self.n_joints})"
        )

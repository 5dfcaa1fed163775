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
with a :class:`~scapekit.errors.BadInputError` (a ``ValueError``; create a new viewer for
a different mesh).

The pythreejs objects themselves are built in :mod:`scapekit.viz._viewer_scene`; this module
holds the viewer's inputs and behaviour (update, colour maps, playback, export).
"""

from __future__ import annotations

import numpy as np

from .._checks import as_array, as_colors, as_faces, as_parents, as_points, as_positive
from .._colormap import scalar_colors
from ..errors import BadInputError
from ._viewer_scene import (DEFAULT_MESH_COLOR, bone_segments, build_mesh, build_skeleton,
                            build_view, mesh_normals, quiet_traits)

__all__ = ["MeshViewer", "vertex_normals"]


def vertex_normals(vertices, faces):
    """:func:`scapekit.geometry.vertex_normals`, imported when first called (importing
    :mod:`scapekit.viz` stays light: no SciPy)."""
    from ..geometry import vertex_normals as normals

    return normals(vertices, faces)

_FIXED = "the size this viewer was built with; create a new MeshViewer for a different size"


def _skeleton_inputs(joints, parents):
    """``(joints (n_joints, 3), parents (n_joints,))`` checked, or ``(None, None)``."""
    if (joints is None) != (parents is None):
        raise BadInputError("joints and parents should be given together (parents holds each "
                            "joint's parent index, -1 for the root)")
    if joints is None:
        return None, None
    j = as_points(joints, "joints")
    if j.shape[0] == 0:
        raise BadInputError("joints should contain at least one joint, got shape (0, 3)")
    return j, as_parents(parents, len(j))


def _texture_inputs(uvs, texture, n_verts):
    """``(uv (n_verts, 2) float32, image (h, w, 4) uint8 RGBA)`` for a texture, or
    ``(None, None)``."""
    if texture is None:
        return None, None
    if uvs is None:
        raise BadInputError("a texture needs uvs (one (u, v) per vertex)")
    uv = as_array(uvs, "uvs", (n_verts, 2)).astype(np.float32)
    img = np.asarray(texture.convert("RGBA") if hasattr(texture, "convert") else texture)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        raise BadInputError("texture should be a PIL image or an (h, w, 3|4) uint8 array")
    if img.shape[2] == 3:
        img = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
    return uv, img


def _mesh_colors(colors, n_verts, textured):
    """Per-vertex float32 RGB: the given colours, else white under a texture (it multiplies
    them), else the default grey."""
    if colors is not None:
        return as_colors(colors, n_verts)
    fill = (1.0, 1.0, 1.0) if textured else DEFAULT_MESH_COLOR
    return np.ascontiguousarray(np.broadcast_to(np.asarray(fill, np.float32), (n_verts, 3)))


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

    def __init__(self, vertices, faces, *, joints=None, parents=None, colors=None, uvs=None,
                 texture=None, width: int = 600, height: int = 600, background: str = "#f4f4f4"):
        import pythreejs  # noqa: F401 (fail here, before any work, when it is missing)

        v = as_points(vertices, "vertices")
        if v.shape[0] < 3:
            raise BadInputError(f"vertices should contain at least 3 points, got {v.shape[0]}")
        self._faces = as_faces(faces, len(v))
        j, self._parents = _skeleton_inputs(joints, parents)
        uv, image = _texture_inputs(uvs, texture, len(v))
        colours = _mesh_colors(colors, len(v), image is not None)
        width = as_positive(width, "width", integer=True)
        height = as_positive(height, "height", integer=True)
        self.n_verts, self.n_faces = len(v), len(self._faces)
        self.n_joints = 0 if j is None else len(j)

        with quiet_traits():
            mesh = build_mesh(v, self._faces, colours, uv, image)
            self._position, self._normal, self._color, self._index = mesh[:4]
            self.geometry, self.material, self.mesh = mesh.geometry, mesh.material, mesh.mesh
            skeleton = None if j is None else build_skeleton(j, self._parents)
            self._bone_position, self.bones, self._joint_position, self.joint_points = \
                skeleton or (None, None, None, None)
            objects = [self.mesh] + ([] if skeleton is None else [self.bones, self.joint_points])
            view = build_view(objects, v if j is None else np.vstack([v, j]), width, height,
                              background)
            self.content, self.camera, self.scene, self.controls, self.widget = view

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
        BadInputError
            If a shape differs from the one the viewer was built with, or
            the values are not finite.  All inputs are validated before any
            buffer changes, so a failed call leaves the view untouched.
        """
        v = None if vertices is None else as_points(vertices, "vertices", n=self.n_verts, rows=_FIXED)
        if joints is not None and self._joint_position is None:
            raise BadInputError("this viewer was built without a skeleton; pass joints= and "
                                "parents= to MeshViewer to show one")
        j = None if joints is None else as_points(joints, "joints", n=self.n_joints, rows=_FIXED)
        c = None if colors is None else as_colors(colors, self.n_verts)

        with quiet_traits():
            if v is not None:
                with self._position.hold_sync(), self._normal.hold_sync():
                    self._position.array = v.astype(np.float32)
                    self._normal.array = mesh_normals(v, self._faces)
            if j is not None:
                self._bone_position.array = bone_segments(j, self._parents)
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
        vals = np.asarray(values)
        if vals.ndim == 2 and vals.shape[1] == 1:
            vals = vals[:, 0]
        vals = as_array(vals, "values", (self.n_verts,), finite=False)  # one per vertex
        rgb = scalar_colors(vals, cmap, vmin, vmax).astype(np.float32)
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

        sizes = {}
        frames = as_array(vertices_frames, "vertices_frames", ("n_frames", self.n_verts, 3), sizes)
        joint_frames = None if joints_frames is None else as_array(
            joints_frames, "joints_frames", ("n_frames", self.n_joints, 3), sizes)
        fps = as_positive(fps, "fps")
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

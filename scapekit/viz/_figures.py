"""Static matplotlib pictures of bodies (no browser, no GUI backend needed).

:func:`plot_bodies` draws one or more meshes side by side as a fast
flat-shaded render: the triangles are projected orthographically
(front view: X right, Y up; side view: Z right, Y up), back faces are culled,
the rest are sorted far-to-near (painter's algorithm) and drawn as a single
:class:`~matplotlib.collections.PolyCollection` per body with Lambert shading
computed from the face normals.  Skeletons are overlaid as lines and dots.

All bodies share one axes and one scale, so differences in height and girth
between reshaped avatars are directly visible.

:func:`save_figure` writes a figure atomically (temporary file in the same
folder, then :func:`os.replace`), so a crash never leaves a half-written PNG.

Nothing here changes global matplotlib state: when no figure is given, a
:class:`matplotlib.figure.Figure` is created directly with an Agg canvas
(not through :mod:`matplotlib.pyplot`), so it needs no display and is not
kept alive by pyplot's figure registry.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .._checks import as_faces, as_parents, as_points
from ..errors import BadInputError
from ._viewer_scene import DEFAULT_MESH_COLOR
from ._viewer_scene import SKELETON_COLOR as _SKELETON_COLOR

__all__ = ["plot_bodies", "save_figure"]

_BODY_RGB = np.array(DEFAULT_MESH_COLOR)
_AMBIENT = 0.25


def _new_figure(data_aspect: float):
    """Agg-backed Figure (no pyplot) 5 in tall, as wide as the data needs."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    height = 5.0
    width = float(np.clip(height * data_aspect, 2.0, 30.0))
    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _resolve_axes(ax_or_fig, data_aspect: float):
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

    if ax_or_fig is None:
        fig = _new_figure(data_aspect)
        return fig.add_axes((0.0, 0.0, 1.0, 1.0))
    if isinstance(ax_or_fig, Axes):
        return ax_or_fig
    if isinstance(ax_or_fig, (Figure, SubFigure)):
        return ax_or_fig.add_axes((0.0, 0.0, 1.0, 1.0))
    raise BadInputError(
        "ax_or_fig should be a matplotlib Axes, a Figure, or None, got "
        f"{type(ax_or_fig).__name__}"
    )


def _shaded_triangles(v: np.ndarray, faces: np.ndarray, basis: np.ndarray):
    """Project, cull, sort and shade the triangles of one body.

    Returns ``(polys, rgb, xy)``: polys (k, 3, 2) screen triangles, far to
    near; rgb (k, 3) face colours; xy (n_verts, 2) projected vertices.
    """
    from ..geometry.triangle_normals import _triangle_normals

    right, up, toward = basis
    fn = _triangle_normals(v, faces)  # unit, zero for triangles without area
    keep = fn @ toward > 0  # back-face culling (outward CCW normals)
    fn = fn[keep]
    f = faces[keep]

    proj = np.stack([v @ right, v @ up], axis=1)
    depth = v @ toward
    order = np.argsort(depth[f].mean(axis=1), kind="stable")  # far first
    f = f[order]
    fn = fn[order]

    light = toward + 0.35 * up - 0.25 * right
    light = light / np.linalg.norm(light)
    lambert = np.clip(fn @ light, 0.0, 1.0)
    shade = _AMBIENT + (1.0 - _AMBIENT) * lambert
    rgb = np.clip(shade[:, None] * _BODY_RGB[None, :], 0.0, 1.0)
    return proj[f], rgb, proj


def plot_bodies(
    ax_or_fig,
    list_of_vertex_arrays: Sequence[np.ndarray],
    faces: np.ndarray,
    joints_list: Optional[Sequence[Optional[np.ndarray]]] = None,
    parents: Optional[np.ndarray] = None,
    view: str = "front",
    titles: Optional[Sequence[str]] = None,
):
    """Draw several bodies side by side as flat-shaded silhouettes.

    Parameters
    ----------
    ax_or_fig : matplotlib Axes, Figure, or None
        Where to draw.  An Axes is drawn into; a Figure gets one new axes
        covering it; ``None`` creates a new Agg-backed Figure (not registered
        with pyplot, so no GUI backend is needed or selected).
    list_of_vertex_arrays : sequence of array_like, each shape (n_verts, 3)
        Vertex positions of each body, metres, Y up, facing +Z.  A single
        (n_verts, 3) array is accepted as one body.
    faces : array_like of int, shape (n_faces, 3)
        Triangles shared by all bodies (same topology), CCW seen from
        outside.
    joints_list : sequence of (array_like of shape (n_joints, 3) or None), optional
        Joint positions per body (``None`` entries skip a body's skeleton).
        Requires ``parents``.
    parents : array_like of int, shape (n_joints,), optional
        Parent of each joint, -1 for the root.
    view : str
        A view of :data:`scapekit.viz.render.VIEWS`, the one view table the
        renderer, the stimuli and the paper's figures share (screen axes from
        :func:`scapekit.viz.render.view_basis`): ``"front"`` projects onto X
        (horizontal) and Y (vertical), looking down -Z; ``"left"`` (``"side"``)
        looks at the body's left side, from +X (the body faces the viewer's
        left); ``"right"`` at its right side, from -X (it faces right);
        ``"back"`` onto -X and Y.
    titles : sequence of str, optional
        One label per body, written above it.

    Returns
    -------
    ax : matplotlib.axes.Axes
        The axes drawn into (``ax.figure`` is the figure to save).

    Notes
    -----
    Bodies keep their own vertical position (so heights compare directly) and
    are centred horizontally in equal-width slots.  Back faces are culled, so
    open meshes show no interior through holes.
    """
    from .render import VIEWS, view_basis

    if not isinstance(view, str) or view not in VIEWS:
        raise BadInputError(f"view should be one of {', '.join(VIEWS)}, got {view!r}")
    basis = view_basis(view)
    bodies, faces, joints_list, parents, titles = _checked_bodies(
        list_of_vertex_arrays, faces, joints_list, parents, titles)
    layout = _Layout.of(bodies, basis, titled=titles is not None)
    ax = _resolve_axes(ax_or_fig, (layout.right - layout.left) / (layout.top - layout.bottom))
    for i, v in enumerate(bodies):
        offset = layout.offset(i)
        _draw_body(ax, v, faces, basis, offset)
        if joints_list is not None and joints_list[i] is not None:
            _draw_skeleton(ax, joints_list[i], parents, basis, offset)
        if titles is not None:
            ax.text(i * layout.slot, layout.ymax + 0.025 * layout.span, str(titles[i]),
                    ha="center", va="bottom", fontsize=9)
    ax.set_xlim(layout.left, layout.right)
    ax.set_ylim(layout.bottom, layout.top)
    # adjustable="box": keep these limits and shrink the axes box instead.
    ax.set_aspect("equal", adjustable="box")
    ax.set_axis_off()
    return ax


def _checked_bodies(list_of_vertex_arrays, faces, joints_list, parents, titles):
    """:func:`plot_bodies`' inputs checked: (bodies, faces, joints_list, parents, titles)."""
    if isinstance(list_of_vertex_arrays, np.ndarray) and list_of_vertex_arrays.ndim == 2:
        list_of_vertex_arrays = [list_of_vertex_arrays]
    bodies = [as_points(v, f"vertices[{i}]") for i, v in enumerate(list_of_vertex_arrays)]
    if not bodies:
        raise BadInputError("list_of_vertex_arrays should contain at least one body, got none")
    n_verts = bodies[0].shape[0]
    for i, v in enumerate(bodies):
        if v.shape[0] != n_verts:
            raise BadInputError(f"all bodies should share the same faces and vertex count; body 0 "
                                f"has {n_verts} vertices, body {i} has {v.shape[0]}")
    faces = as_faces(faces, n_verts)
    n = len(bodies)
    if joints_list is not None:
        if isinstance(joints_list, np.ndarray) and joints_list.ndim == 2:
            joints_list = [joints_list]
        if len(joints_list) != n:
            raise BadInputError(f"joints_list should have one entry per body ({n}), got {len(joints_list)}")
        if parents is None:
            raise BadInputError("parents is required when joints_list is given")
        joints_list = [None if j is None else as_points(j, f"joints_list[{i}]")
                       for i, j in enumerate(joints_list)]
        shapes = {j.shape[0] for j in joints_list if j is not None}
        if len(shapes) > 1:
            raise BadInputError(f"all skeletons should have the same joint count, got {sorted(shapes)}")
        parents = as_parents(parents, shapes.pop()) if shapes else None
    if titles is not None:
        titles = list(titles)
        if len(titles) != n:
            raise BadInputError(f"titles should have one entry per body ({n}), got {len(titles)}")
    return bodies, faces, joints_list, parents, titles


@dataclass(frozen=True)
class _Layout:
    """Equal-width slots side by side, wide enough for the widest body; the bodies keep their
    own heights. ``left``, ``right``, ``bottom``, ``top``: the axes limits."""

    slot: float
    centres: tuple
    ymax: float
    span: float
    left: float
    right: float
    bottom: float
    top: float

    @classmethod
    def of(cls, bodies, basis, *, titled: bool) -> "_Layout":
        right, up, _ = basis
        xs = [v @ right for v in bodies]
        ys = [v @ up for v in bodies]
        widths = [x.max() - x.min() for x in xs]
        heights = [y.max() - y.min() for y in ys]
        slot = max(max(widths), 0.35 * max(heights), 1e-6) * 1.15
        ymin = min(y.min() for y in ys)
        ymax = max(y.max() for y in ys)
        span = max(ymax - ymin, 1e-6)
        return cls(slot=slot, centres=tuple(0.5 * (x.max() + x.min()) for x in xs), ymax=ymax,
                   span=span, left=-0.5 * slot, right=(len(bodies) - 0.5) * slot,
                   bottom=ymin - 0.03 * span, top=ymax + (0.10 if titled else 0.03) * span)

    def offset(self, i: int) -> float:
        """Horizontal shift that centres body ``i`` in its slot."""
        return i * self.slot - self.centres[i]


def _draw_body(ax, v, faces, basis, offset):
    """One body's shaded triangles, shifted right by ``offset``."""
    from matplotlib.collections import PolyCollection

    polys, rgb, _ = _shaded_triangles(v, faces, basis)
    polys = polys.copy()
    polys[..., 0] += offset
    ax.add_collection(PolyCollection(
        polys,
        facecolors=rgb,
        edgecolors="none",
        linewidths=0.0,
        antialiased=False,  # no hairline seams between adjacent triangles
        rasterized=True,  # keeps vector (PDF/SVG) output small
        zorder=1,
    ), autolim=False)


def _draw_skeleton(ax, j, parents, basis, offset):
    """One skeleton's bones (lines) and joints (dots), shifted right by ``offset``."""
    from matplotlib.collections import LineCollection

    right, up, _ = basis
    jp = np.stack([j @ right + offset, j @ up], axis=1)
    child = np.nonzero(parents >= 0)[0]
    if child.size:
        segs = np.stack([jp[parents[child]], jp[child]], axis=1)
        ax.add_collection(LineCollection(segs, colors=_SKELETON_COLOR, linewidths=1.5, zorder=3),
                          autolim=False)
    ax.scatter(jp[:, 0], jp[:, 1], s=9, c=_SKELETON_COLOR, zorder=4,
               edgecolors="white", linewidths=0.4)


def save_figure(fig, path, **savefig_kwargs) -> str:
    """Save a figure atomically: never leaves a partial file at ``path``.

    The figure is written to a hidden temporary file in the destination
    folder and then moved onto ``path`` (:func:`scapekit._io.atomic_path`).
    On any error the temporary file is removed and the exception re-raised.

    Parameters
    ----------
    fig : matplotlib Figure or Axes
        What to save (an Axes saves its figure).
    path : str or os.PathLike
        Destination; its extension picks the format (``.png`` if none).
        The folder must exist.
    **savefig_kwargs
        Passed to :meth:`matplotlib.figure.Figure.savefig` (e.g. ``dpi``).

    Returns
    -------
    str
        The destination path.
    """
    from matplotlib.axes import Axes

    if isinstance(fig, Axes):
        fig = fig.figure
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lstrip(".").lower()
    fmt = savefig_kwargs.pop("format", None) or ext or "png"
    from .._io import atomic_path

    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fig.savefig(fh, format=fmt, **savefig_kwargs)
    return path

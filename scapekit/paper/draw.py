"""Drawing the paper's Figs. 3–9 from their measured numbers (:mod:`scapekit.paper.numbers`).

Every picture is matplotlib on an Agg canvas (no GUI backend), bodies rendered offline by
:func:`scapekit.viz.render.render_views`, and written atomically by
:func:`scapekit.viz.save_figure`. Screen directions come from the one view table,
:func:`scapekit.viz.render.view_basis` (``"front"`` looks at the body's front, ``"left"`` /
``"side"`` at its left side, ``"right"`` at its right side), the same one
:func:`scapekit.viz.plot_bodies` uses.
"""

from __future__ import annotations

import numpy as np

from .._colormap import scalar_colors
from ..viz import plot_bodies, save_figure
from ..viz.render import view_basis
from .stages import FINGERS, TEST_POSES

__all__ = ["WEIGHT_LABELS", "display_parents", "draw_fig3", "draw_fig4", "draw_reshape", "draw_fig6",
           "draw_fig8", "draw_fig9"]

WEIGHT_LABELS = {"harmonic": "harmonic (eq. 7, ours)", "eq7_printed": "eq. 7 as printed (model pins)",
                 "barycentric": "barycentric projection", "boneheat": "bone heat (Pinocchio's)"}
_MARGIN = 0.04  # render_views' margin, as a share of the picture's height
_TRUE_COLOR, _EQ6_COLOR = "#2b6cb0", "#e4572e"
_ERROR_MAP = "YlOrRd"  # light where a pose is right, so the body still reads


def display_parents(parents, bone_names=None):
    """Parents for drawing: bones hanging off a floor-level ``Root`` are drawn as roots."""
    parents = np.asarray(parents).copy()
    if bone_names is not None and "Root" in bone_names:
        root = list(bone_names).index("Root")
        parents[parents == root] = -1
    return parents


def _new_figure(width, height):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _frame_of(*vertex_arrays):
    """(extent, floor) in metres that show every array at one scale, standing on one line."""
    lo = min(float(np.min(v[:, 1])) for v in vertex_arrays)
    hi = max(float(np.max(v[:, 1])) for v in vertex_arrays)
    return (hi - lo) * (1 + 2 * _MARGIN), lo


def _horizontal(points, view):
    """Screen-horizontal coordinate (metres) of points seen from ``view``."""
    return np.asarray(points) @ view_basis(view)[0]


def _mesh_image(vertices, faces, *, extent, floor, view="front", colors=None, height=520, alpha=1.0):
    """An offline z-buffer render (RGBA, transparent background) and its extent in metres.

    The extent ``(left, right, bottom, top)`` places the picture in the view's own metric
    coordinates (horizontal = ``vertices @ right``, vertical = Y), so skeletons drawn with
    :func:`_draw_skeleton` and several renders in one axes line up.
    """
    from ..viz.render import render_views

    img = render_views(vertices, faces, views=(view,), height=height, extent=extent, floor=floor,
                       vertex_colors=colors, margin=_MARGIN)
    left = float(_horizontal(vertices, view).min()) - _MARGIN * extent
    top = floor - _MARGIN * extent + extent
    opaque = np.where((img == 255).all(axis=2), 0, round(255 * alpha)).astype(np.uint8)
    return np.dstack([img, opaque]), (left, left + img.shape[1] * extent / height, top - extent, top)


def _show(ax, picture, title=None, *, zorder=1):
    image, extent = picture
    ax.imshow(image, extent=extent, interpolation="antialiased", zorder=zorder)
    ax.set_aspect("equal")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    return extent


def _draw_skeleton(ax, joints, parents, bone_names, *, color, view="front", style="-", label=None,
                   width=1.6, zorder=3):
    """The skeleton (fingers left out) as lines and dots over a :func:`_mesh_image`."""
    from matplotlib.collections import LineCollection

    parents = display_parents(parents, bone_names)
    x, y = _horizontal(joints, view), np.asarray(joints)[:, 1]
    shown = [j for j, n in enumerate(bone_names) if n.split("_")[0] not in FINGERS and n != "Root"]
    segments = [[(x[parents[j]], y[parents[j]]), (x[j], y[j])] for j in shown if parents[j] >= 0]
    ax.add_collection(LineCollection(segments, colors=color, linewidths=width, linestyles=style,
                                     zorder=zorder, label=label))
    ax.scatter(x[shown], y[shown], s=4 * width, c=color, zorder=zorder + 1, edgecolors="white",
               linewidths=0.3)


def _bone_palette(n):
    """n well-separated colours (golden-ratio hues), one per bone."""
    from matplotlib.colors import hsv_to_rgb

    hues = (np.arange(n) * 0.618034) % 1.0
    return hsv_to_rgb(np.stack([hues, np.full(n, 0.65), np.full(n, 0.95)], axis=1))


def _caption(fig, text, *, y=0.01):
    fig.text(0.5, y, text, ha="center", va="bottom", fontsize=8.5, family="monospace")


def _colorbar(fig, cax, name, vmin, vmax, label):
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    fig.colorbar(ScalarMappable(Normalize(vmin, vmax), name), cax=cax, label=label)


# ---------------------------------------------------------------- one function per figure

def draw_fig3(model, measured, path, *, note=None):
    """Fig. 3: the bodies of :func:`~scapekit.paper.numbers.fig3_numbers` and their MVC
    skeletons, front and side; ``note`` (default: the numbers' summary) under the title."""
    from matplotlib.figure import Figure

    numbers, arrays = measured.numbers, measured.arrays
    component, steps = numbers["component"], numbers["steps_sigma"]
    fig = Figure(figsize=(12, 6.5))
    for k, view in enumerate(("front", "side")):
        ax = fig.add_subplot(1, 2, k + 1)
        plot_bodies(ax, list(arrays["bodies"]), model.faces, joints_list=list(arrays["joints"]),
                    parents=display_parents(model.parents, model.bone_names), view=view,
                    titles=[f"β{component} = {s:+.1f}σ" for s in steps])
    fig.suptitle(f"Skeleton morphing with shape (eq. 4): component {component}")
    note = numbers.get("summary") if note is None else note
    if note:
        fig.subplots_adjust(bottom=0.1)
        fig.text(0.5, 0.015, note, ha="center", va="bottom", fontsize=8.5, family="monospace")
    return save_figure(fig, path, dpi=110)


def draw_fig4(stages, measured, path):
    """Fig. 4: scan (A), fitted M' (B), eq. 6 skeleton vs the truth (C), eq. 7 weights (D)."""
    s, rig, numbers = stages, stages.rigs["harmonic"], measured.numbers
    names = s.bone_names
    scan_v, model_v = s.upright(s.scan.vertices), s.upright(s.fit.vertices)
    extent, floor = _frame_of(scan_v, model_v)
    fig = _new_figure(12, 7.0)
    axes = fig.subplots(1, 4)
    fig.subplots_adjust(left=0.01, right=0.99, top=0.86, bottom=0.1, wspace=0.04)
    _show(axes[0], _mesh_image(scan_v, s.scan.faces, extent=extent, floor=floor),
          f"A  the scan, {s.scan.n_scan_verts:,} vertices")
    _show(axes[1], _mesh_image(model_v, s.model.faces, extent=extent, floor=floor),
          f"B  M' = M(θ', β'), {s.fit.stats['mean_mm']:.1f} mm from the scan")
    _show(axes[2], _mesh_image(scan_v, s.scan.faces, extent=extent, floor=floor, alpha=0.55),
          f"C  eq. 6 skeleton: {numbers['eq6_mean_mm']:.1f} mm mean error")
    _draw_skeleton(axes[2], s.upright(rig.joints), rig.parents, names, color=_EQ6_COLOR,
                   label="eq. 6 (MVC transfer)", width=2.4)
    _draw_skeleton(axes[2], s.upright(s.true_joints), rig.parents, names, color=_TRUE_COLOR,
                   style="--", label="true skeleton", width=1.1, zorder=5)
    axes[2].legend(loc="lower center", fontsize=7.5, frameon=False, bbox_to_anchor=(0.5, -0.06))
    colours = np.asarray(rig.weights, dtype=np.float64) @ _bone_palette(len(names))
    _show(axes[3], _mesh_image(scan_v, s.scan.faces, extent=extent, floor=floor, colors=colours),
          "D  harmonic skin weights (eq. 7)")
    fig.suptitle("Fig. 4 — fitting, then the skeleton (eq. 6) and skin weights (eq. 7) carried onto the scan")
    _caption(fig, numbers["summary"])
    return save_figure(fig, path, dpi=110)


def draw_reshape(stages, measured, path, title):
    """Figs. 5 / 7: the original and the variants, front (top) and side (bottom), at one
    scale, before → achieved (asked) under each."""
    s = stages
    done = measured.arrays["variants"]
    meshes = [s.upright(s.scan.vertices)] + [s.upright(r.vertices) for *_, r in done]
    extent, floor = _frame_of(*meshes)
    n = len(meshes)
    fig = _new_figure(max(2.0 * n + 0.6, 8.0), 8.2)
    axes = fig.subplots(2, n, squeeze=False)
    before = s.reshaper.measure(s.scan.vertices)
    captions = ["\n".join(f"{k} {v:.1f}" for k, v in before.items())]
    for _, deltas, correlated, r in done:
        lines = [f"{k} {r.before[k]:.1f}→{r.achieved[k]:.1f}\n(asked {r.requested[k]:.1f})" for k in deltas]
        if correlated:  # the others followed the database: say where to
            lines += [f"{k} {r.before[k]:.1f}→{r.achieved[k]:.1f}" for k in r.achieved
                      if k not in deltas and abs(r.achieved[k] - r.before[k]) >= 0.1]
        captions.append("\n".join(lines))
    for col, (vertices, label, caption) in enumerate(zip(meshes, ["original scan"] + [d[0] for d in done], captions)):
        for row, view in enumerate(("front", "side")):
            _show(axes[row, col], _mesh_image(vertices, s.scan.faces, extent=extent, floor=floor, view=view,
                                              height=400), label if row == 0 else None)
        axes[1, col].text(0.5, -0.01, caption, transform=axes[1, col].transAxes, ha="center", va="top",
                          fontsize=7.5, family="monospace")
    fig.suptitle(f"{title}\n{measured.numbers['summary']}", fontsize=11)
    fig.subplots_adjust(bottom=0.14, top=0.88, wspace=0.05, hspace=0.08)
    return save_figure(fig, path, dpi=110)


def draw_fig6(stages, measured, path):
    """Fig. 6: one bone's weights (truth, harmonic, eq. 7 as printed, barycentric), the whole
    body and the shoulder, and the histogram of their jumps along the scan's edges."""
    s, numbers, a = stages, measured.numbers, measured.arrays
    bone, j, methods = numbers["bone"], a["bone_index"], a["methods"]
    fields, jumps, energy, pinned, half_l1 = a["fields"], a["jumps"], a["energy"], a["pinned"], a["half_l1"]
    faces = s.scan.faces
    scan_v = s.upright(s.scan.vertices)
    extent, floor = _frame_of(scan_v)
    joints = s.upright(s.rigs["harmonic"].joints)
    shoulder, elbow = joints[j], joints[s.model.parents.tolist().index(j)] if j in s.model.parents else joints[j]
    centre, half = 0.5 * (shoulder + elbow), 0.8 * max(np.linalg.norm(elbow - shoulder), 0.15)
    fig = _new_figure(15, 8.6)
    grid = fig.add_gridspec(2, 7, height_ratios=(1.6, 1), width_ratios=(1, 1, 1, 1, 0.05, 0.3, 1.3),
                            left=0.02, right=0.95, top=0.88, bottom=0.16, wspace=0.12, hspace=0.08)
    titles = {**WEIGHT_LABELS, "truth": "truth (template weights)"}
    for col, (m, w) in enumerate(fields.items()):
        picture = _mesh_image(scan_v, faces, extent=extent, floor=floor, height=1100,
                              colors=scalar_colors(w, "viridis", 0.0, 1.0))
        extra = (f"∫|∇w|² {energy[m]:.3f}" if m == "truth"
                 else f"½·L1 {half_l1[m]['mean']:.4f}, ∫|∇w|² {energy[m]:.3f}")
        _show(fig.add_subplot(grid[0, col]), picture, f"{titles[m]}\n{extra}")
        zoom = fig.add_subplot(grid[1, col])
        _show(zoom, picture)
        x0 = float(_horizontal(centre[None], "front")[0])
        zoom.set_xlim(x0 - half, x0 + half)
        zoom.set_ylim(centre[1] - half, centre[1] + half)
    hist = fig.add_subplot(grid[:, 6])
    bins = np.logspace(-5, 0, 50)
    for m, colour in (("truth", "#333"), ("harmonic", "#2b6cb0"), ("eq7_printed", "#38a169"),
                      ("barycentric", "#e4572e")):
        g = jumps[m]
        hist.hist(g[g > 0], bins=bins, histtype="step", color=colour,
                  label=f"{m}: 99th pct {np.percentile(g, 99):.4f}/mm")
    hist.set(xscale="log", xlabel=f"|Δw| of {bone} per mm along an edge", ylabel="edges", title="weight jumps")
    hist.legend(fontsize=7, loc="upper left")
    hist.yaxis.tick_right()
    hist.yaxis.set_label_position("right")
    _colorbar(fig, fig.add_subplot(grid[0, 4]), "viridis", 0.0, 1.0, f"weight of {bone}")
    fig.suptitle(f"Fig. 6 — skin weights of {bone}: harmonic interpolation vs barycentric projection\n"
                 f"{s.scan.n_scan_verts:,}-vertex scan, M' has {len(s.model.template_vertices):,}; harmonic "
                 f"(ours) pins {100 * pinned['harmonic']:.0f}% of the scan's vertices (every compatible one), "
                 f"eq. 7 as printed {100 * pinned['eq7_printed']:.0f}% (the model vertices' partners)")
    table = f"{'':<12s} {'½·L1 (all bones)':>16s} {'∫|∇w|²':>8s} {'jump p99 /mm':>13s} {'pinned':>7s}"
    for m in ("truth", *methods):
        row = numbers["methods"].get(m, {})
        table += (f"\n{m:<12s} {row['half_l1_mean'] if row else 0.0:16.4f} {energy[m]:8.3f} "
                  f"{np.percentile(jumps[m], 99):13.4f} "
                  + (f"{100 * pinned[m]:6.0f}%" if m in pinned else f"{'':>7s}"))
    _caption(fig, table)
    return save_figure(fig, path, dpi=110)


def draw_fig8(stages, measured, path, *, vmax_mm=20.0):
    """Fig. 8: the drawn pose with the true weights, then with each method's, coloured by the
    distance from the former (mm, clipped at ``vmax_mm``); the table of every test pose."""
    s, numbers = stages, measured.numbers
    pose, drawn_truth, drawn = numbers["pose_drawn"], measured.arrays["truth"], measured.arrays["drawn"]
    extent, floor = _frame_of(drawn_truth, *(v for v, _ in drawn.values()))
    fig = _new_figure(15, 7.2)
    grid = fig.add_gridspec(1, 2 + len(drawn), width_ratios=(1,) * (1 + len(drawn)) + (0.04,),
                            left=0.01, right=0.94, top=0.86, bottom=0.2, wspace=0.04)
    axes = [fig.add_subplot(grid[0, k]) for k in range(1 + len(drawn))]
    _show(axes[0], _mesh_image(drawn_truth, s.scan.faces, extent=extent, floor=floor, height=700),
          f"posed with the true weights\n(pose: {pose})")
    for ax, (m, (vertices, error)) in zip(axes[1:], drawn.items()):
        _show(ax, _mesh_image(vertices, s.scan.faces, extent=extent, floor=floor, height=700,
                              colors=scalar_colors(np.minimum(error, vmax_mm), _ERROR_MAP, 0.0, vmax_mm)),
              f"{WEIGHT_LABELS.get(m, m)}\nmean {error.mean():.2f} mm, 99th pct {np.percentile(error, 99):.1f} mm")
    _colorbar(fig, fig.add_subplot(grid[0, -1]), _ERROR_MAP, 0.0, vmax_mm,
              "distance from the truth-weighted pose (mm)")
    fig.suptitle("Fig. 8 — posing artefacts of the skin weights: ours (harmonic), eq. 7 as printed, "
                 "barycentric, bone heat")
    table = "mean posed error (mm)  " + "  ".join(f"{p:>11s}" for p in TEST_POSES)
    for m in s.rigs:
        table += f"\n{m:<21s}  " + "  ".join(f"{numbers['posed_mean_mm'][m][p]:11.2f}" for p in TEST_POSES)
    _caption(fig, table)
    return save_figure(fig, path, dpi=110)


def draw_fig9(stages, measured, path):
    """Fig. 9: one row per walker strobing its frames (later frames darker), seen from the
    side the walk goes left to right in, the hips' start and end marked."""
    s = stages
    walkers = measured.arrays["walkers"]
    frames_all = [s.upright(f.reshape(-1, 3)) for _, f, _ in walkers]
    extent, floor = _frame_of(*frames_all)
    travel = s.upright(walkers[0][2])[1] - s.upright(walkers[0][2])[0]
    view = "left" if float(_horizontal(travel[None], "left")[0]) >= 0 else "right"  # walk left to right
    row = 2.9  # inches per walker
    pictures = [[_mesh_image(s.upright(frame), s.scan.faces, extent=extent, floor=floor, view=view, height=300,
                             alpha=0.3 + 0.7 * (k + 1) / len(frames)) for k, frame in enumerate(frames)]
                for _, frames, _ in walkers]
    left = min(p[1][0] for ps in pictures for p in ps)
    right = max(p[1][1] for ps in pictures for p in ps)
    fig = _new_figure(max(6.5, row * (right - left) / extent + 0.5), row * len(walkers) + 0.8)
    axes = fig.subplots(len(walkers), 1, squeeze=False)[:, 0]
    for ax, (w, _, hips), strobe in zip(axes, walkers, pictures):
        for k, picture in enumerate(strobe):
            _show(ax, picture, zorder=1 + k)
        for x in _horizontal(s.upright(hips), view):
            ax.axvline(x, color="#888", lw=0.8, ls=":", zorder=0)
        ax.set_title(f"legs {w['leg_change_cm']:+.0f} cm: leg length {w['leg_length_cm']:.1f} cm, stride "
                     f"{w['stride_cm']:.1f} cm (×{w['stride_over_leg']:.3f}), {w['speed_m_s']:.2f} m/s",
                     fontsize=8.5)
    for ax in axes:
        ax.set_xlim(left, right)
        ax.set_ylim(floor - _MARGIN * extent, floor + (1 - _MARGIN) * extent)
    fig.suptitle("Fig. 9 — one walk cycle of three reshaped avatars:\nlonger legs, longer stride, "
                 "faster walk", fontsize=10)
    fig.subplots_adjust(left=0.01, right=0.99, top=1 - 0.85 / (row * len(walkers) + 0.8), bottom=0.02, hspace=0.22)
    return save_figure(fig, path, dpi=110)

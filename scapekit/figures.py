"""Pictures: the model stage's (database, explained variance, morphing skeleton), and the
paper's Figures 3–9 with the numbers they were measured by.

``write_model_pictures`` is used by ``scapekit model`` / ``scapekit demo``;
``write_paper_figures`` by ``scapekit figures``. Each picture is written atomically.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._colormap import scalar_colors
from .pipeline import WEIGHT_METHODS
from .viz import plot_bodies, save_figure


def _display_parents(parents, bone_names=None):
    """Parents for drawing: bones hanging off a floor-level ``Root`` are drawn as roots."""
    parents = np.asarray(parents).copy()
    if bone_names is not None and "Root" in bone_names:
        root = list(bone_names).index("Root")
        parents[parents == root] = -1
    return parents


def database_picture(database, faces, path, *, n_show=6, parents=None, caption=None,
                     bone_names=None):
    """A row of database bodies with their ground-truth skeletons (front view)."""
    n = min(n_show, database.n_bodies)
    joints = None if database.joints is None else list(database.joints[:n])
    titles = [_describe(database, i) for i in range(n)]
    if parents is not None:
        parents = _display_parents(parents, bone_names)
    ax = plot_bodies(None, list(database.vertices[:n]), faces, joints_list=joints,
                     parents=parents, view="front", titles=titles)
    ax.figure.subplots_adjust(top=0.80)
    ax.figure.suptitle(caption or f"Body database: {n} of {database.n_bodies} bodies, "
                       "ground-truth joints", y=0.98)
    return save_figure(ax.figure, path, dpi=110)


def _describe(database, i):
    names = database.parameter_names
    if not names or "gender" not in names:
        return database.names[i]
    row = dict(zip(names, database.parameters[i]))
    from .database import age_years

    height = np.ptp(database.vertices[i, :, 1])
    return f"g={row['gender']:.2f} age={float(age_years(row['age'])):.0f}\n{height:.2f} m"


def morphing_picture(model, path, *, component=0, steps=(-2.5, 0.0, 2.5), note=None):
    """Fig. 3: the body and its MVC skeleton at β_c = -2.5σ, 0, +2.5σ, front and side.

    ``note`` (the measured numbers) is written under the title.
    """
    betas = np.zeros((len(steps), model.n_components))
    betas[:, component] = steps
    bodies = model.body(betas)
    joints = model.joints(betas)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 6.5))
    for k, view in enumerate(("front", "side")):
        ax = fig.add_subplot(1, 2, k + 1)
        plot_bodies(ax, list(bodies), model.faces, joints_list=list(joints),
                    parents=_display_parents(model.parents, model.bone_names), view=view,
                    titles=[f"β{component + 1} = {s:+.1f}σ" for s in steps])
    fig.suptitle(f"Skeleton morphing with shape (eq. 4): component {component + 1}")
    if note:
        fig.subplots_adjust(bottom=0.1)
        fig.text(0.5, 0.015, note, ha="center", va="bottom", fontsize=8.5, family="monospace")
    return save_figure(fig, path, dpi=110)


def variance_picture(model, path):
    """Cumulative explained variance of deformation-gradient PCA, with the chosen count."""
    from matplotlib.figure import Figure

    ratio = model.cumulative_explained_variance
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot(1, 1, 1)
    k = np.arange(1, len(ratio) + 1)
    ax.semilogx(k, 100 * ratio, color="#345")
    ax.axvline(model.n_components, color="#c44", ls="--",
               label=f"{model.n_components} components, {100 * ratio[model.n_components - 1]:.2f}%")
    ax.set_xlabel("components")
    ax.set_ylabel("explained variance (%)")
    ax.set_title("PCA of deformation gradients")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    return save_figure(fig, path, dpi=110)


def write_model_pictures(model, database, folder):
    """All three pictures into ``folder``; returns their paths.

    ``database`` holds the bodies to show (e.g. the first few of the model's database).
    """
    folder = Path(folder)
    n_total = model.info.get("n_bodies", database.n_bodies)
    caption = (f"Body database: the first {min(6, database.n_bodies)} of {n_total} bodies "
               f"(seed {database.seed}) with their ground-truth joints")
    return [
        Path(database_picture(database, model.faces, folder / "database.png",
                              parents=model.parents, caption=caption,
                              bone_names=model.bone_names)),
        Path(variance_picture(model, folder / "explained_variance.png")),
        Path(morphing_picture(model, folder / "skeleton_morphing.png")),
    ]


# ============================================================ the paper's Figures 3–9
#
# ``write_paper_figures`` runs the pipeline once, on one synthetic scan whose true skeleton,
# body and skin weights are known, and draws each figure from the stage values. Every figure
# carries the numbers it was graded by; ``figures.json`` holds them all.

#: The PNGs, in order: file name, the paper's figure, what it shows.
PAPER_FIGURES = (
    ("fig3_skeleton_morphing.png", "Fig. 3",
     "the body and its eq. 4 (MVC) skeleton morph together along shape component 1"),
    ("fig4_skeleton_transfer.png", "Fig. 4",
     "the scan (A), the fitted model M' (B), the eq. 6 skeleton on the scan against the true one (C), "
     "the eq. 7 harmonic skin weights (D)"),
    ("fig5_reshape_single.png", "Fig. 5", "the scan reshaped one attribute at a time, front and side"),
    ("fig6_weight_interpolation.png", "Fig. 6",
     "one bone's skin weights on the scan: the truth, harmonic (eq. 7 with every compatible scan vertex "
     "pinned, as rig_scan does), eq. 7 as printed (only the model vertices' partners pinned), barycentric "
     "projection"),
    ("fig7_reshape_combined.png", "Fig. 7",
     "the same scan reshaped by several attributes at once (the paper shows other subjects)"),
    ("fig8_posing_artefacts.png", "Fig. 8",
     "the scan posed with harmonic, eq. 7-as-printed, barycentric and bone-heat weights (bone heat "
     "stands in for Pinocchio), coloured by the distance from the same pose skinned with the true weights"),
    ("fig9_walk_stride.png", "Fig. 9",
     "walkers with shorter and longer legs, side view, one cycle: the retargeted stride follows the leg"),
)

SCAN_SEED = 1003  # seeds >= 1000 are held out of the model's database
_WEIGHT_LABELS = {"harmonic": "harmonic (eq. 7, ours)", "eq7_printed": "eq. 7 as printed (model pins)",
                  "barycentric": "barycentric projection", "boneheat": "bone heat (Pinocchio's)"}
_FINGERS = ("thumb", "index", "middle", "ring", "pinky")
_MARGIN = 0.04  # render_views' margin, as a share of the picture's height
_TRUE_COLOR, _EQ6_COLOR = "#2b6cb0", "#e4572e"
_ERROR_MAP = "YlOrRd"  # light where a pose is right, so the body still reads

#: Fig. 5: one attribute at a time (label, changes in cm, correlated).
SINGLE_CHANGES = (("height −8 cm", {"height": -8.0}, False), ("height +8 cm", {"height": 8.0}, False),
                  ("weight +4 cm", {"weight": 4.0}, False), ("hip +4 cm", {"hip": 4.0}, False),
                  ("legs +6 cm", {"leg_length": 6.0}, False))
#: Fig. 7: several at once; the last lets the unnamed attributes follow the database.
COMBINED_CHANGES = (("taller, heavier", {"height": 6.0, "weight": 4.0}, False),
                    ("shorter, slimmer hips", {"height": -6.0, "hip": -3.0}, False),
                    ("longer legs and arms", {"leg_length": 5.0, "arm_length": 4.0}, False),
                    ("fuller chest and hips", {"chest": 3.0, "hip": 3.0}, False),
                    ("taller, others follow", {"height": 8.0}, True))
#: Fig. 8: test poses (arms raised, elbows bent, left knee bent; radians); the last is drawn.
TEST_POSES = {"arms raised": (1.4, 0.0, 0.0), "elbows bent": (0.3, 1.4, 0.0),
              "knee bent": (0.0, 0.0, 1.5), "everything": (1.2, 1.2, 1.2)}
#: Fig. 9: leg-length changes (cm) of the walkers.
LEG_CHANGES = (-6.0, 0.0, 6.0)


@dataclass(frozen=True)
class PaperStages:
    """One synthetic scan through the pipeline, with its truth: what Figs. 4–9 draw.

    Attributes
    ----------
    model : scapekit.model.ShapeModel
    scan : scapekit.scan.Scan
        Model frame: metres, Y up.
    fit : scapekit.fit.Fit
    rigs : dict of str -> scapekit.rig.Rig
        One per weight method (:data:`WEIGHT_METHODS`), and ``"eq7_printed"``: the harmonic
        weights with eq. 7's pins as printed (only the model vertices' partners,
        ``harmonic_weights(..., pairing="model")``; ``rig_scan`` pins every compatible scan
        vertex). All share the eq. 6 joints.
    true_joints : (n_joints, 3) float array
        The scan's true skeleton, model frame.
    true_weights : (n_scan_verts, n_joints) float array
        The template's weights at each scan vertex's closest point on the true body.
    reshaper : scapekit.reshape.Reshaper
        Set up with the harmonic rig.
    timings : dict of str -> float
        Seconds per stage.
    """

    model: object
    scan: object
    fit: object
    rigs: dict
    true_joints: np.ndarray
    true_weights: np.ndarray
    reshaper: object
    timings: dict = field(default_factory=dict)

    @property
    def bone_names(self) -> list:
        return list(self.model.bone_names)

    @property
    def graded(self) -> np.ndarray:
        """Joints graded against the truth: not the (unposed) fingers, not the floor-level Root."""
        return np.array([i for i, n in enumerate(self.bone_names)
                         if n.split("_")[0] not in _FINGERS and n != "Root"])

    def upright(self, points) -> np.ndarray:
        """Points turned about the vertical by minus the fitted yaw, so the body faces +Z."""
        R = np.asarray(self.fit.rotation)
        yaw = np.arctan2(-R[2, 0], R[0, 0])
        c, s = np.cos(yaw), np.sin(yaw)
        turn = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        centre = self.scan.vertices.mean(axis=0) * np.array([1.0, 0.0, 1.0])
        return (np.asarray(points, dtype=np.float64) - centre) @ turn.T + centre


def prepare_paper_stages(model, *, scan_verts=60_000, seed=SCAN_SEED, fit_options=None,
                         progress=None) -> PaperStages:
    """Scan → fit → rigs (four sets of weights) → reshaper, and the truth to grade them by.

    The scan is ``make_synthetic_scan(seed, pose="mild")`` with 1 mm noise, two holes, the
    soles cropped and a 20° turn, written to PLY and read back as any scan is. The stages are
    :class:`scapekit.pipeline.Pipeline`'s with ``throw=False``: a fit that fails its quality
    check is recorded (``fit.passed``), not fatal, so that a small model still draws every
    figure. The baselines' rigs are made beside the pipeline's harmonic one.
    """
    import tempfile

    from .pipeline import Pipeline
    from .rig import harmonic_weights, interpolation_matrix, rig_scan
    from .synthetic import make_synthetic_scan

    say = progress or (lambda message: None)
    timings, tic = {}, time.perf_counter()

    def lap(name):
        nonlocal tic
        timings[name] = time.perf_counter() - tic
        tic = time.perf_counter()

    syn = make_synthetic_scan(seed, pose="mild", target_verts=scan_verts, noise_mm=1.0, holes=2,
                              crop_soles_mm=10, yaw=0.35)
    with tempfile.TemporaryDirectory(prefix="scapekit-figures-") as folder:
        pipeline = Pipeline(syn.write(Path(folder) / "scan.ply"), model=model, fit_options=fit_options,
                            throw=False, progress=say)
        scan = pipeline.scan
    lap("scan_s")
    say(f"scan (synthetic, seed {seed}, mild pose): {scan.n_scan_verts:,} vertices")
    fit = pipeline.fit
    lap("fit_s")
    rigs = {"harmonic": pipeline.rig, **{m: rig_scan(scan, fit, model, method=m, throw=False)
                                         for m in WEIGHT_METHODS if m != "harmonic"}}
    printed = harmonic_weights(scan.vertices, scan.faces, fit.vertices, model.faces, model.weights,
                               pairing="model")
    rigs["eq7_printed"] = dataclasses.replace(rigs["harmonic"], weights=printed.weights.astype(np.float32),
                                              report=dict(printed.report))
    rigs = {m: rigs[m] for m in ("harmonic", "eq7_printed", "barycentric", "boneheat")}
    lap("rig_s")
    say(f"rigged four ways ({', '.join(rigs)}) in {timings['rig_s']:.1f} s")
    true_joints = scan.frame.to_model(syn.model_to_file(syn.true_joints))
    true_body = scan.frame.to_model(syn.model_to_file(syn.true_vertices_model_frame))
    P, _ = interpolation_matrix(scan.vertices, true_body, model.faces)
    true_weights = np.asarray(P @ model.weights)
    reshaper = pipeline.reshaper  # on rigs["harmonic"]
    lap("reshaper_s")
    return PaperStages(model, scan, fit, rigs, true_joints, true_weights, reshaper, timings)


# ---------------------------------------------------------------- drawing helpers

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


def _mesh_image(vertices, faces, *, extent, floor, view="front", colors=None, height=520, alpha=1.0):
    """An offline z-buffer render (RGBA, transparent background) and its extent in metres.

    The extent ``(left, right, bottom, top)`` places the picture in the view's own metric
    coordinates (horizontal = ``vertices @ right``, vertical = Y), so skeletons drawn with
    :func:`_draw_skeleton` and several renders in one axes line up.
    """
    from .viz.render import VIEWS, render_views

    img = render_views(vertices, faces, views=(view,), height=height, extent=extent, floor=floor,
                       vertex_colors=colors, margin=_MARGIN)
    right = np.cross([0.0, 1.0, 0.0], VIEWS[view])
    left = float((np.asarray(vertices) @ right).min()) - _MARGIN * extent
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


def _horizontal(points, view):
    from .viz.render import VIEWS

    return np.asarray(points) @ np.cross([0.0, 1.0, 0.0], VIEWS[view])


def _draw_skeleton(ax, joints, parents, bone_names, *, color, view="front", style="-", label=None,
                   width=1.6, zorder=3):
    """The skeleton (fingers left out) as lines and dots over a :func:`_mesh_image`."""
    from matplotlib.collections import LineCollection

    parents = _display_parents(parents, bone_names)
    x, y = _horizontal(joints, view), np.asarray(joints)[:, 1]
    shown = [j for j, n in enumerate(bone_names) if n.split("_")[0] not in _FINGERS and n != "Root"]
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

def fig3_skeleton_morphing(model, path, *, component=0, steps=(-2.5, 0.0, 2.5)) -> dict:
    """Fig. 3: bodies along one shape component, with the skeleton eq. 4 places in each.

    Numbers: stature, the hip joints' height as a share of stature (constant when the
    skeleton follows the body), and the shoulder joints' spacing, per step.
    """
    betas = np.zeros((len(steps), model.n_components))
    betas[:, component] = steps
    bodies, joints = model.body(betas), model.joints(betas)
    names = list(model.bone_names)
    floor = bodies[:, :, 1].min(axis=1)
    stature = bodies[:, :, 1].max(axis=1) - floor
    hips = joints[:, [names.index("thigh_l"), names.index("thigh_r")], 1].mean(axis=1) - floor
    shoulders = np.linalg.norm(joints[:, names.index("upperarm_l")] - joints[:, names.index("upperarm_r")], axis=1)

    def row(values, fmt):
        return " / ".join(format(v, fmt) for v in values)

    summary = (f"β{component + 1} = {row(steps, '+.1f')} σ: stature {row(stature, '.2f')} m, "
               f"hip joints at {row(hips / stature, '.3f')} of stature, "
               f"shoulder joints {row(shoulders, '.3f')} m apart")
    morphing_picture(model, path, component=component, steps=steps, note=summary)
    return {"component": component + 1, "steps_sigma": list(steps), "stature_m": stature,
            "hip_joint_height_m": hips, "hip_height_over_stature": hips / stature,
            "shoulder_joint_width_m": shoulders, "summary": summary}


def fig4_skeleton_transfer(stages, path) -> dict:
    """Fig. 4: scan (A), fitted M' (B), eq. 6 skeleton vs the truth (C), eq. 7 weights (D).

    Numbers: the fit's mean scan-to-model distance; the eq. 6 joints' mean and largest error
    against the true skeleton, and the error of M''s joints copied over unchanged.
    """
    s, rig = stages, stages.rigs["harmonic"]
    names, graded = s.bone_names, s.graded
    eq6 = 1000 * np.linalg.norm(rig.joints - s.true_joints, axis=1)[graded]
    copied = 1000 * np.linalg.norm(s.fit.joints - s.true_joints, axis=1)[graded]
    numbers = {"fit_mean_mm": s.fit.stats["mean_mm"], "fit_passed": bool(s.fit.passed),
               "n_joints_graded": len(graded), "eq6_mean_mm": eq6.mean(), "eq6_max_mm": eq6.max(),
               "eq6_worst_joint": names[graded[eq6.argmax()]], "copied_mean_mm": copied.mean()}
    numbers["summary"] = (f"fit {numbers['fit_mean_mm']:.2f} mm mean ({'passed' if s.fit.passed else 'FAILED'}); "
                          f"eq. 6 joints {eq6.mean():.1f} mm mean error, max {eq6.max():.1f} mm "
                          f"({numbers['eq6_worst_joint']}), over {len(graded)} joints; "
                          f"M' joints copied: {copied.mean():.1f} mm")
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
          f"C  eq. 6 skeleton: {eq6.mean():.1f} mm mean error")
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
    save_figure(fig, path, dpi=110)
    return numbers


def reshape_variants(reshaper, changes) -> list:
    """``(label, deltas, correlated, Reshape or the refusal's message)`` per change."""
    from .errors import ScapekitError

    out = []
    for label, deltas, correlated in changes:
        try:
            result = reshaper.reshape(deltas, correlated=correlated)
        except ScapekitError as exc:  # a request the database does not span is refused
            result = str(exc)
        out.append((label, deltas, correlated, result))
    return out


def _variant_numbers(label, deltas, correlated, result) -> dict:
    if isinstance(result, str):
        return {"label": label, "change_cm": deltas, "correlated": correlated, "refused": result}
    held = [k for k in result.requested if k not in deltas]
    numbers = {"label": label, "change_cm": deltas, "correlated": correlated,
               "before_cm": result.before, "requested_cm": result.requested, "achieved_cm": result.achieved,
               "max_error_named_cm": max(abs(result.achieved[k] - result.requested[k]) for k in deltas)}
    if held and not correlated:  # held attributes should not move
        numbers["max_change_held_cm"] = max(abs(result.achieved[k] - result.before[k]) for k in held)
    return numbers


def _reshape_figure(stages, variants, path, title) -> dict:
    """Original + variants, front (top) and side (bottom), at one scale, numbers under each."""
    s = stages
    done = [(label, deltas, correlated, r) for label, deltas, correlated, r in variants if not isinstance(r, str)]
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
    numbers = {"variants": [_variant_numbers(*v) for v in variants]}
    ok = [v for v in numbers["variants"] if "refused" not in v]
    worst = max((v["max_error_named_cm"] for v in ok), default=float("nan"))
    held = [v["max_change_held_cm"] for v in ok if "max_change_held_cm" in v]
    numbers["max_error_named_cm"] = worst
    if held:
        numbers["max_change_held_cm"] = max(held)
    numbers["n_refused"] = len(variants) - len(ok)
    numbers["summary"] = (f"{len(ok)} variants: achieved within {worst:.2f} cm of the asked value"
                          + (f", held attributes moved at most {max(held):.2f} cm" if held else "")
                          + (f"; {numbers['n_refused']} refused (outside the database)"
                             if numbers["n_refused"] else ""))
    fig.suptitle(f"{title}\n{numbers['summary']}", fontsize=11)
    fig.subplots_adjust(bottom=0.14, top=0.88, wspace=0.05, hspace=0.08)
    save_figure(fig, path, dpi=110)
    return numbers


def fig5_reshape_single(stages, path, *, changes=SINGLE_CHANGES) -> dict:
    """Fig. 5: the scan reshaped one attribute at a time (others held); asked vs achieved cm."""
    return _reshape_figure(stages, reshape_variants(stages.reshaper, changes), path,
                           "Fig. 5 — the scan reshaped one attribute at a time (cm; the others held)")


def fig7_reshape_combined(stages, path, *, changes=COMBINED_CHANGES) -> dict:
    """Fig. 7: several attributes at once (and one change the database's correlations follow)."""
    return _reshape_figure(stages, reshape_variants(stages.reshaper, changes), path,
                           "Fig. 7 — the scan reshaped by several attributes at once (cm)")


def _weight_errors(stages) -> dict:
    """½·L1 distance of each method's weights to the truth, per vertex: mean and 99th percentile."""
    out = {}
    for method, rig in stages.rigs.items():
        err = 0.5 * np.abs(np.asarray(rig.weights, dtype=np.float64) - stages.true_weights).sum(axis=1)
        out[method] = {"mean": float(err.mean()), "p99": float(np.percentile(err, 99))}
    return out


def fig6_weight_interpolation(stages, path, *, bone="upperarm_l") -> dict:
    """Fig. 6: one bone's weights, truth / harmonic / barycentric, whole body and shoulder.

    Numbers, per method: the ½·L1 distance of all weights to the truth (mean), the bone's
    mean absolute weight error, the 99th percentile of its weight jump per mm along the
    scan's edges, and its Dirichlet energy ∫|∇w|² on the scan (wᵀLw, cotangent L): the
    roughness eq. 7 minimises, where the barycentric projection's kinks and steps show.
    """
    from .geometry import cotangent_laplacian

    s = stages
    j = s.bone_names.index(bone)
    faces = s.scan.faces
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    lengths = 1000 * np.linalg.norm(s.scan.vertices[edges[:, 0]] - s.scan.vertices[edges[:, 1]], axis=1)
    edges, lengths = edges[lengths > 1e-3], lengths[lengths > 1e-3]
    half_l1 = _weight_errors(s)
    fields = {"truth": s.true_weights[:, j]}
    methods = ("harmonic", "eq7_printed", "barycentric")
    fields.update({m: np.asarray(s.rigs[m].weights[:, j], dtype=np.float64) for m in methods})
    jumps = {m: np.abs(w[edges[:, 0]] - w[edges[:, 1]]) / lengths for m, w in fields.items()}
    L = cotangent_laplacian(s.scan.vertices, faces)
    energy = {m: float(w @ (L @ w)) for m, w in fields.items()}
    pinned = {m: s.rigs[m].report.get("n_boundary", float("nan")) / s.scan.n_scan_verts
              for m in ("harmonic", "eq7_printed")}
    numbers = {"bone": bone, "methods": {}, "truth_bone_dirichlet_energy": energy["truth"],
               "truth_bone_jump_p99_per_mm": float(np.percentile(jumps["truth"], 99))}
    for m in methods:
        numbers["methods"][m] = {"half_l1_mean": half_l1[m]["mean"], "half_l1_p99": half_l1[m]["p99"],
                                 "bone_abs_error_mean": float(np.abs(fields[m] - fields["truth"]).mean()),
                                 "bone_jump_p99_per_mm": float(np.percentile(jumps[m], 99)),
                                 "bone_dirichlet_energy": energy[m]}
        if m in pinned:
            numbers["methods"][m]["pinned_share"] = pinned[m]
    numbers["summary"] = ("½·L1 to the true weights: " + ", ".join(
        f"{m} {half_l1[m]['mean']:.4f}" for m in methods) + f"; {bone} ∫|∇w|²: " + ", ".join(
        f"{m} {energy[m]:.3f}" for m in (*methods, "truth")) + "; eq. 7 pins " + ", ".join(
        f"{m} {100 * pinned[m]:.0f}%" for m in pinned) + " of the scan's vertices")
    scan_v = s.upright(s.scan.vertices)
    extent, floor = _frame_of(scan_v)
    joints = s.upright(s.rigs["harmonic"].joints)
    shoulder, elbow = joints[j], joints[s.model.parents.tolist().index(j)] if j in s.model.parents else joints[j]
    centre, half = 0.5 * (shoulder + elbow), 0.8 * max(np.linalg.norm(elbow - shoulder), 0.15)
    fig = _new_figure(15, 8.6)
    grid = fig.add_gridspec(2, 7, height_ratios=(1.6, 1), width_ratios=(1, 1, 1, 1, 0.05, 0.3, 1.3),
                            left=0.02, right=0.95, top=0.88, bottom=0.16, wspace=0.12, hspace=0.08)
    titles = {**_WEIGHT_LABELS, "truth": "truth (template weights)"}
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
    save_figure(fig, path, dpi=110)
    return numbers


def fig8_posing_artefacts(stages, path, *, pose="everything", vmax_mm=20.0) -> dict:
    """Fig. 8: the scan posed with each method's weights, coloured by the error against the
    same pose skinned with the true weights (same skeleton, so only the weights differ).

    Numbers, per method: ½·L1 of the weights, and the mean posed-vertex error (mm) in each of
    :data:`TEST_POSES`; the 99th percentile in the pose drawn.
    """
    from .rig import limb_pose, pose_rig

    s = stages
    base = s.rigs["harmonic"]
    numbers = {"pose_drawn": pose, "half_l1_mean": {m: v["mean"] for m, v in _weight_errors(s).items()},
               "posed_mean_mm": {m: {} for m in s.rigs}, "posed_p99_mm": {}}
    drawn = {}
    for name, args in TEST_POSES.items():
        theta = limb_pose(base, *args)
        truth, _ = pose_rig(base, theta, s.scan.vertices, weights=s.true_weights)
        for m, rig in s.rigs.items():
            posed, _ = pose_rig(rig, theta, s.scan.vertices)
            error = 1000 * np.linalg.norm(posed - truth, axis=1)
            numbers["posed_mean_mm"][m][name] = float(error.mean())
            if name == pose:
                numbers["posed_p99_mm"][m] = float(np.percentile(error, 99))
                drawn[m] = (s.upright(posed), error)
        if name == pose:
            drawn_truth = s.upright(truth)
    numbers["summary"] = "; ".join(
        f"{m}: ½·L1 {numbers['half_l1_mean'][m]:.4f}, posed {numbers['posed_mean_mm'][m][pose]:.2f} mm mean "
        f"({numbers['posed_p99_mm'][m]:.1f} mm 99th pct)" for m in s.rigs)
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
              f"{_WEIGHT_LABELS.get(m, m)}\nmean {error.mean():.2f} mm, 99th pct {np.percentile(error, 99):.1f} mm")
    _colorbar(fig, fig.add_subplot(grid[0, -1]), _ERROR_MAP, 0.0, vmax_mm,
              "distance from the truth-weighted pose (mm)")
    fig.suptitle("Fig. 8 — posing artefacts of the skin weights: ours (harmonic), eq. 7 as printed, "
                 "barycentric, bone heat")
    table = "mean posed error (mm)  " + "  ".join(f"{p:>11s}" for p in TEST_POSES)
    for m in s.rigs:
        table += f"\n{m:<21s}  " + "  ".join(f"{numbers['posed_mean_mm'][m][p]:11.2f}" for p in TEST_POSES)
    _caption(fig, table)
    save_figure(fig, path, dpi=110)
    return numbers


def _walker(stages, change, n_frames):
    """One reshaped walker: its numbers, and ``n_frames`` skinned frames over one cycle."""
    import dataclasses

    from .export.animation import pose_clip, skin_clip, walk_cycle_for_rig

    rig = stages.rigs["harmonic"]
    r = stages.reshaper.reshape({"leg_length": change})
    clip = walk_cycle_for_rig(dataclasses.replace(rig, joints=r.joints))
    rig_args = dict(rest_frames=rig.bone_rotations, joints=r.joints, parents=rig.parents, bone_names=rig.bone_names)
    _, world = pose_clip(clip, **rig_args)
    hips = world[:, list(rig.bone_names).index("pelvis")]
    stride = float(np.linalg.norm(hips[-1, [0, 2]] - hips[0, [0, 2]]))
    period = float(clip["times"][-1] - clip["times"][0])
    keys = np.unique(np.linspace(0, len(clip["times"]) - 1, n_frames).round().astype(int))
    frames, _ = skin_clip(r.vertices, rig.weights, clip, keys=keys, **rig_args)
    leg = r.achieved["leg_length"]
    numbers = {"leg_change_cm": change, "leg_length_cm": leg, "leg_length_asked_cm": r.requested["leg_length"],
               "stride_cm": 100 * stride, "stride_over_leg": 100 * stride / leg, "cycle_s": period,
               "speed_m_s": stride / period}
    return numbers, frames, hips[[0, -1]]


def fig9_walk_stride(stages, path, *, leg_changes=LEG_CHANGES, n_frames=5) -> dict:
    """Fig. 9: walkers of one person with shorter and longer legs; the stride follows the leg.

    Each row strobes ``n_frames`` keys of one walk cycle (side view, later frames darker).
    Numbers, per walker: leg length (cm, measured), stride (cm the hips travel per cycle),
    their ratio, the cycle's duration and the walking speed.
    """
    s = stages
    walkers = [_walker(s, change, n_frames) for change in leg_changes]
    frames_all = [s.upright(f.reshape(-1, 3)) for _, f, _ in walkers]
    extent, floor = _frame_of(*frames_all)
    travel = s.upright(walkers[0][2])[1] - s.upright(walkers[0][2])[0]
    view = "side" if float(_horizontal(travel[None], "side")[0]) >= 0 else "right"  # walk left to right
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
    rows = [w for w, _, _ in walkers]

    def column(key, fmt):
        return " / ".join(format(w[key], fmt) for w in rows)

    numbers = {"walkers": rows,
               "summary": (f"leg length {column('leg_length_cm', '.1f')} cm → stride {column('stride_cm', '.1f')} "
                           f"cm, speed {column('speed_m_s', '.2f')} m/s (stride/leg "
                           f"{column('stride_over_leg', '.3f')})")}
    fig.suptitle("Fig. 9 — one walk cycle of three reshaped avatars:\nlonger legs, longer stride, "
                 "faster walk", fontsize=10)
    fig.subplots_adjust(left=0.01, right=0.99, top=1 - 0.85 / (row * len(walkers) + 0.8), bottom=0.02, hspace=0.22)
    save_figure(fig, path, dpi=110)
    return numbers


# ---------------------------------------------------------------- the driver

def _plain(value):
    """JSON-ready: NumPy arrays and scalars as lists and floats."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    return value


def write_paper_figures(out, *, n_bodies=1000, scan_verts=60_000, model=None, fit_options=None,
                        progress=print) -> dict:
    """Regenerate Figs. 3–9 of Feng, Casas & Shapiro into ``out``, with the measured numbers.

    Writes :data:`PAPER_FIGURES` (PNGs, each with its numbers in the picture),
    ``figures.json`` (all the numbers, settings and timings) and ``README.md`` (one line per
    figure). ``out`` is created if its parent exists.

    Parameters
    ----------
    out : str or os.PathLike
    n_bodies : int
        Database size of the model (:func:`scapekit.model.load_or_build_model`; cached).
    scan_verts : int
        Vertices of the synthetic scan (at least the template's 13,380).
    model : ShapeModel, optional
        Use this model instead (e.g. a test's small one).
    fit_options : scapekit.fit.FitOptions, optional
    progress : callable or None

    Returns
    -------
    dict
        What ``figures.json`` holds: ``fig3`` … ``fig9`` (each with a ``summary`` line),
        ``settings``, ``timings_s``.
    """
    from ._io import atomic_write_bytes

    out = Path(out)
    out.mkdir(exist_ok=True)
    start = time.perf_counter()
    say = progress or (lambda message: None)

    def step(message):
        say(f"[{time.perf_counter() - start:5.1f} s] {message}")

    if model is None:
        from .model import load_or_build_model

        model = load_or_build_model(n_bodies, progress=step)
    numbers = {"settings": {"n_bodies": int(model.info.get("n_bodies", n_bodies)), "scan_verts": scan_verts,
                            "scan_seed": SCAN_SEED, "n_components": int(model.n_components)}}
    timings = {}
    tic = time.perf_counter()
    numbers["fig3"] = fig3_skeleton_morphing(model, out / PAPER_FIGURES[0][0])
    timings["fig3_s"] = time.perf_counter() - tic
    step(f"{PAPER_FIGURES[0][0]}: {numbers['fig3']['summary']}")
    stages = prepare_paper_stages(model, scan_verts=scan_verts, fit_options=fit_options, progress=step)
    timings.update(stages.timings)
    numbers["settings"]["fit_passed"] = bool(stages.fit.passed)
    draw = (fig4_skeleton_transfer, fig5_reshape_single, fig6_weight_interpolation,
            fig7_reshape_combined, fig8_posing_artefacts, fig9_walk_stride)
    for (name, _, _), func in zip(PAPER_FIGURES[1:], draw):
        key = name.split("_")[0]
        tic = time.perf_counter()
        numbers[key] = func(stages, out / name)
        timings[f"{key}_s"] = time.perf_counter() - tic
        step(f"{name}: {numbers[key]['summary']}")
    timings["total_s"] = time.perf_counter() - start
    numbers["timings_s"] = timings
    numbers = _plain(numbers)
    atomic_write_bytes(out / "figures.json", (json.dumps(numbers, indent=1, ensure_ascii=False) + "\n").encode())
    lines = [f"# Feng, Casas & Shapiro, Figs. 3–9, regenerated by scapekit {_version()}", "",
             f"Model: {numbers['settings']['n_bodies']} bodies, {model.n_components} components. Scan: synthetic "
             f"(seed {SCAN_SEED}, mild pose, {stages.scan.n_scan_verts:,} vertices), ground truth known; fit "
             f"{'passed' if stages.fit.passed else 'FAILED'} its quality check. All numbers: `figures.json`.", ""]
    for name, paper, shows in PAPER_FIGURES:
        lines.append(f"- `{name}` — {paper}: {shows}. {numbers[name.split('_')[0]]['summary']}.")
    atomic_write_bytes(out / "README.md", ("\n".join(lines) + "\n").encode())
    step(f"wrote {len(PAPER_FIGURES)} figures, figures.json and README.md into {out}")
    return numbers


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("scapekit")
    except Exception:  # not installed (a source checkout)
        return "(source)"

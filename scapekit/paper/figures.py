"""The paper's Figs. 3–9, each measured (:mod:`.numbers`) then drawn (:mod:`.draw`), and
``write_paper_figures``, which ``scapekit figures`` runs."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from . import draw, numbers as measure
from .stages import COMBINED_CHANGES, LEG_CHANGES, SCAN_SEED, SINGLE_CHANGES, prepare_paper_stages

__all__ = ["PAPER_FIGURES", "fig3_skeleton_morphing", "fig4_skeleton_transfer", "fig5_reshape_single",
           "fig6_weight_interpolation", "fig7_reshape_combined", "fig8_posing_artefacts", "fig9_walk_stride",
           "write_paper_figures"]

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


def fig3_skeleton_morphing(model, path, *, component=0, steps=(-2.5, 0.0, 2.5)) -> dict:
    """Fig. 3 (:func:`.numbers.fig3_numbers`), drawn into ``path``; its numbers."""
    measured = measure.fig3_numbers(model, component=component, steps=steps)
    draw.draw_fig3(model, measured, path)
    return measured.numbers


def fig4_skeleton_transfer(stages, path) -> dict:
    """Fig. 4 (:func:`.numbers.fig4_numbers`), drawn into ``path``; its numbers."""
    measured = measure.fig4_numbers(stages)
    draw.draw_fig4(stages, measured, path)
    return measured.numbers


def fig5_reshape_single(stages, path, *, changes=SINGLE_CHANGES) -> dict:
    """Fig. 5: the scan reshaped one attribute at a time (others held); asked vs achieved cm."""
    measured = measure.reshape_numbers(measure.reshape_variants(stages.reshaper, changes))
    draw.draw_reshape(stages, measured, path,
                      "Fig. 5 — the scan reshaped one attribute at a time (cm; the others held)")
    return measured.numbers


def fig7_reshape_combined(stages, path, *, changes=COMBINED_CHANGES) -> dict:
    """Fig. 7: several attributes at once (and one change the database's correlations follow)."""
    measured = measure.reshape_numbers(measure.reshape_variants(stages.reshaper, changes))
    draw.draw_reshape(stages, measured, path, "Fig. 7 — the scan reshaped by several attributes at once (cm)")
    return measured.numbers


def fig6_weight_interpolation(stages, path, *, bone="upperarm_l") -> dict:
    """Fig. 6 (:func:`.numbers.fig6_numbers`), drawn into ``path``; its numbers."""
    measured = measure.fig6_numbers(stages, bone=bone)
    draw.draw_fig6(stages, measured, path)
    return measured.numbers


def fig8_posing_artefacts(stages, path, *, pose="everything", vmax_mm=20.0) -> dict:
    """Fig. 8 (:func:`.numbers.fig8_numbers`), drawn into ``path``; its numbers."""
    measured = measure.fig8_numbers(stages, pose=pose)
    draw.draw_fig8(stages, measured, path, vmax_mm=vmax_mm)
    return measured.numbers


def fig9_walk_stride(stages, path, *, leg_changes=LEG_CHANGES, n_frames=5) -> dict:
    """Fig. 9 (:func:`.numbers.fig9_numbers`), drawn into ``path``; its numbers."""
    measured = measure.fig9_numbers(stages, leg_changes=leg_changes, n_frames=n_frames)
    draw.draw_fig9(stages, measured, path)
    return measured.numbers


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
    from .._io import atomic_write_bytes

    out = Path(out)
    out.mkdir(exist_ok=True)
    start = time.perf_counter()
    say = progress or (lambda message: None)

    def step(message):
        say(f"[{time.perf_counter() - start:5.1f} s] {message}")

    if model is None:
        from ..model import load_or_build_model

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
    figures = (fig4_skeleton_transfer, fig5_reshape_single, fig6_weight_interpolation,
               fig7_reshape_combined, fig8_posing_artefacts, fig9_walk_stride)
    for (name, _, _), figure in zip(PAPER_FIGURES[1:], figures):
        key = name.split("_")[0]
        tic = time.perf_counter()
        numbers[key] = figure(stages, out / name)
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

"""``scapekit demo``: the whole pipeline on the bundled scan, into one folder.

The bundled scan is made, deterministically, from the CC0 MakeHuman assets: a body held out of
the model's database (seed 1001), re-meshed to a scanner-like 60K-vertex topology with noise,
and coloured per vertex like a clothed person (so the exports show that colours survive).
Then: the model (built once and cached), the fit, the rig (eq. 6 joints, eq. 7 weights), three
reshaped variants, and a self-contained HTML page with all four avatars walking.
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path

import numpy as np

__all__ = ["bundled_scan", "run_demo", "VARIANTS"]

#: the demo's reshaped variants: file stem, caption, changes (cm, kg, kg/m² or %), correlated.
VARIANTS = (
    ("avatar-taller", "stature +8 cm", {"stature": 8.0}, True),   # limbs follow the database
    ("avatar-heavier", "BMI +15 %", {"bmi": "+15%"}, False),      # mass as the database puts it on
    ("avatar-long-legs", "inseam +6 cm", {"inseam": 6.0}, False),
)

SCAN_SEED = 1001


def _clothing_colours(vertices: np.ndarray) -> np.ndarray:
    """RGBA per vertex: shoes, trousers, shirt and skin, by height and distance from the axis."""
    y = vertices[:, 1] - vertices[:, 1].min()
    h = y.max()
    r = np.abs(vertices[:, 0] - np.median(vertices[:, 0]))
    skin = np.array([224, 182, 152])
    colours = np.tile(skin, (len(vertices), 1))
    colours[y < 0.48 * h] = [52, 72, 112]                      # trousers
    colours[y < 0.045 * h] = [40, 36, 34]                      # shoes
    shirt = (y >= 0.48 * h) & (y < 0.82 * h) & (r < 0.2)       # torso, not the arms
    colours[shirt] = [168, 48, 44]
    return np.hstack([colours, np.full((len(vertices), 1), 255)]).astype(np.uint8)


def bundled_scan(path: Path, *, target_verts: int = 60_000) -> Path:
    """Write the demo scan (coloured binary PLY) to ``path``; deterministic bytes."""
    import trimesh

    from ._io import atomic_write_bytes
    from .synthetic import make_synthetic_scan

    syn = make_synthetic_scan(SCAN_SEED, pose="rest", target_verts=target_verts, noise_mm=0.5, yaw=0.35)
    mesh = trimesh.Trimesh(syn.vertices, syn.faces, vertex_colors=_clothing_colours(syn.vertices), process=False)
    return atomic_write_bytes(path, mesh.export(file_type="ply"))


def run_demo(out: Path, *, n_bodies: int = 1000, skeleton: str = "game_engine",
             progress=print) -> list[Path]:
    """Run the pipeline into ``out`` (which must exist); returns the files written.

    ``skeleton`` (``"game_engine"`` or ``"mixamo"``) is the model's, so every avatar's.

    The stages are :class:`scapekit.pipeline.Pipeline`'s, with its default failure policy: a
    fit that fails its quality check stops the demo at the rig, after ``fit.npz`` and ``fit.glb``.
    """
    from .export import write_avatar, write_fit
    from .pipeline import Pipeline
    from .reshape import unit_of

    start = time.perf_counter()

    def step(message):
        progress(f"[{time.perf_counter() - start:5.1f} s] {message}")

    written = []
    pipeline = Pipeline(out / "scan.ply", n_bodies=n_bodies, skeleton=skeleton, progress=step)
    model = pipeline.model
    step(f"model: {model.n_components} shape components, {model.n_joints} bones")
    written.append(bundled_scan(out / "scan.ply"))
    scan, fit = pipeline.scan, pipeline.fit
    written.append(Path(fit.save(out / "fit.npz")))
    written.append(Path(write_fit(out / "fit.glb", fit, model)))
    rig, parts = pipeline.rig, pipeline.parts
    written.append(Path(write_avatar(out / "avatar.glb", parts, scan.vertices, rig.joints)))

    reshaper = pipeline.reshaper
    rows, avatars = [], [("the scan, rigged", out / "avatar.glb", reshaper.measure(scan.vertices))]
    for stem, caption, change, correlated in VARIANTS:
        result = reshaper.reshape(change, correlated=correlated)
        path = Path(write_avatar(out / f"{stem}.glb", parts, result.vertices, result.joints))
        written.append(path)
        # achieved: the file as written, read back and measured by the definitions
        measured = reshaper.measure_file(path, result.betas, shift=parts.shift)
        avatars.append((caption, path, measured))
        step(f"{stem}: " + ", ".join(f"{k} {result.before[k]:.1f}→{measured[k]:.1f} {unit_of(k)}"
                                     for k in result.named))
        for a in reshaper.names:
            asked = result.requested.get(a)
            rows.append({"avatar": stem, "measurement": a, "unit": unit_of(a), "before": f"{result.before[a]:.2f}",
                         "requested": "" if asked is None else f"{asked:.2f}",
                         "achieved": f"{measured[a]:.2f}" if a in measured else "",
                         "held": "yes" if a in result.held else ""})
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    from ._io import atomic_write_bytes

    written.append(atomic_write_bytes(out / "measurements.csv", buffer.getvalue().encode()))
    from .export import write_player_html

    def caption(m):
        heavy = f" · {m['mass']:.1f} kg · BMI {m['bmi']:.1f}" if "mass" in m else ""
        return (f"stature {m['stature']:.1f} cm{heavy}\n"
                f"chest {m['chest_girth']:.1f} · waist {m['waist_girth']:.1f} · hip {m['hip_girth']:.1f} cm\n"
                f"inseam {m['inseam']:.1f} · arm {m['arm_length']:.1f} cm")

    captions = [caption(m) for _, _, m in avatars]
    written.append(Path(write_player_html(out / "index.html", [(label, p) for label, p, _ in avatars],
                                          captions=captions, title="scapekit demo: one scan, four avatars")))
    step("wrote index.html: open it in a browser (offline) to see the avatars walk")
    step("done")
    return written

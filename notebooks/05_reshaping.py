# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 05 — Reshaping the scan itself
#
# Notebooks 02–04 fitted the morphable model to a scan and carried its rig onto the scan.
# This lab follows §5.1 of Feng, Casas & Shapiro — change a person's body by measurements and
# see the change on **their own scan**, its vertices, triangles, UVs and texture kept, not on
# the model's mesh (Fig. 5 and 7) — in the units a tape, a scale or a study uses: stature,
# mass and BMI, and ISO 8559-1 girths and lengths. By the end you should be able to say:
#
# - **Measurements are defined once and measured the same way on every mesh** (the scan, the
#   fitted model, a reshaped avatar read back from its GLB): stature from the floor the soles
#   stand on to the crown, girths as a tape reads them (the convex hull of a cross-section at a
#   landmark plane), mass as enclosed volume × density. The landmarks are defined once on the
#   template and carried to the scan through the fit (`docs/measurements.md`). The paper's six
#   landmark distances stay available (`attributes="paper"`).
# - **Regression: f(γ) = β.** Over the database, a linear map from the measurements γ to
#   the shape coefficients β (Allen et al. 2003); a change Δγ becomes β* = β' + A Δγ, and the
#   exact path re-measures the reshaped scan until it measures what was asked.
# - **Deformation transfer** (Sumner & Popović 2004). M' = M(θ', β') and M* = M(θ', β*)
#   differ by a deformation Q per triangle; each scan triangle takes the Q of its closest
#   compatible triangle of M', and the scan's vertices are the Poisson (least-squares)
#   solution that best matches those deformed triangles. Its matrix — the scan's cotangent
#   Laplacian — is factorised once per scan.
# - **Why the sliders are exact and fast.** With θ' fixed, M* is affine in β, and the
#   transfer is linear in M*: the reshaped scan is an affine function of the sliders, so a
#   slider move is a sum of precomputed scan-sized arrays, not a new solve.

# %%
import os
import tempfile
import time
from pathlib import Path

import ipywidgets as widgets
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

from scapekit.fit import FitOptions, fit_scan
from scapekit.model import load_or_build_model
from scapekit.reshape import Reshaper, load_or_build_regression, measure, unit_of
from scapekit.rig import rig_scan
from scapekit.scan import load_scan
from scapekit.synthetic import make_synthetic_scan
from scapekit.viz import MeshViewer
from scapekit.viz.render import render_views

# %% [markdown]
# ## Parameters
#
# As in notebooks 02–03: a smaller model, scan and fit on a CI run.

# %%
N_BODIES = int(os.environ.get("SCAPEKIT_BODIES", "1000"))  # CI sets 60
SMALL = N_BODIES < 200
SCAN_VERTS = int(os.environ.get("SCAPEKIT_SCAN_VERTS", "20000" if SMALL else "100000"))
MAX_ROUNDS = int(os.environ.get("SCAPEKIT_MAX_ROUNDS", "6" if SMALL else "24"))
SCAN_SEED = 1005
FORCE = SMALL  # a CI-sized fit may fail its quality check; reshape it anyway there

# %% [markdown]
# ## 1. A scan, its fit and its rig
#
# The recipe of notebooks 02 and 03, in three calls.

# %%
tic = time.perf_counter()
syn = make_synthetic_scan(SCAN_SEED, pose="rest", target_verts=SCAN_VERTS, noise_mm=0.5)
path = syn.write(Path(tempfile.mkdtemp(prefix="scapekit-05-")) / "scan.ply")
scan = load_scan(path)
model = load_or_build_model(N_BODIES, progress=True)
fit = fit_scan(scan, model, options=FitOptions(max_rounds=MAX_ROUNDS, min_rounds=min(8, MAX_ROUNDS)),
               progress=True)
rig = rig_scan(scan, fit, model, throw=not FORCE)
print(f"{scan.n_scan_verts:,} scan vertices; fit {fit.stats['mean_mm']:.2f} mm mean "
      f"({'passed' if fit.passed else 'FAILED'}); rigged; {time.perf_counter() - tic:.1f} s")

# %% [markdown]
# ## 2. Measuring a body
#
# `scapekit.reshape.measure` takes the ISO 7250-1 / 8559-1 measurements a tape or stadiometer
# would: stature from the floor the soles stand on to the crown, body mass as enclosed volume ×
# density (1000 kg/m³ by default), BMI, girths as a tape reads them (the convex hull of the
# body's section at the landmark's plane, arms left out), inseam, arm length, shoulder
# breadth — every value with its unit. The paper's six attributes (landmark distances such
# as its "weight", a belly depth) are `attributes="paper"`.

# %%
body = model.body(fit.betas)  # V'(β'), the fitted shape in the rest pose
for name, value in measure(body, faces=model.faces).items():
    print(f"  {name:17s} {value:7.1f} {unit_of(name)}")

# %% [markdown]
# ## 3. The regression f(γ) = β
#
# Over the database (the bodies the model was built from), each body's β and its measured
# γ give the least-squares map A (solved for whichever measurements are held). R² says how much of each attribute's spread across the
# database a linear function of β explains (cross-validated). With the full 1000-body model
# every R² is above 0.99; a CI run's 60-body model has nearly as many components as bodies,
# so its cross-validated R² is low — that is the honest number, not a bug.

# %%
regression = load_or_build_regression(model, progress=True)
print(regression.summary())

fig, ax = plt.subplots(figsize=(4.5, 3.5))
ax.scatter(regression.column("stature"), regression.column("inseam"), s=4)
ax.set(xlabel="stature (cm)", ylabel="inseam (cm)", title="the database: measurements co-vary")
plt.show()

# %% [markdown]
# ## 4. Setting up the reshaper
#
# `Reshaper` does the per-scan work once: the triangle correspondence (closest compatible
# triangle of M' for each scan triangle), the factorisation of the scan's Laplacian, the
# landmarks and body parts carried onto the scan, the regression's directions, and J: how
# much the scan's own measurements change along each (close to, not exactly, the identity —
# the scan is posed and is not M'), which starts the solver.

# %%
tic = time.perf_counter()
reshaper = Reshaper(scan, fit, model, regression, rig, throw=not FORCE)
print(f"set up in {time.perf_counter() - tic:.2f} s: correspondence "
      f"{reshaper.transfer.report['correspondence_s']:.2f} s, factorisation "
      f"{reshaper.transfer.report['factor_s']:.2f} s ({reshaper.transfer.report['factorization']}), "
      f"{100 * reshaper.transfer.report['matched_faces']:.1f}% of scan triangles matched")
print("the scan measures:", {k: f"{v:.1f} {unit_of(k)}" for k, v in zip(reshaper.names, reshaper.before)})
print("notes:", reshaper.notes or "none")

# %% [markdown]
# **Check the claim of linearity.** The zero change gives the scan back, and the fast path
# (`preview`) equals the full solve of the same β.

# %%
zero = reshaper.reshape({})
print(f"zero change: max vertex move {1e3 * np.abs(zero.vertices - scan.vertices).max():.2e} mm")
d = {"stature": 4.0, "waist_girth": 1.0, "inseam": 2.0}
fast, _ = reshaper.preview(d)
u = np.array([d.get(k, 0.0) for k in reshaper.controls]) @ reshaper._sliders
full = reshaper.transfer.apply(reshaper.body(fit.betas + reshaper.directions @ u)[0])
print(f"preview vs full solve: max {1e3 * np.abs(fast - full).max():.2e} mm")

# %% [markdown]
# ## 5. Sliders
#
# One slider per measurement, in its unit (cm, kg). Each move calls `reshaper.preview`
# (vertices and skeleton) and `reshaper.measure` (the ISO readout: stature, mass, BMI and the
# girths re-cut on the faces near each plane), and replaces the viewer's position buffers —
# nothing is rebuilt.

# %%
viewer = MeshViewer(scan.vertices, scan.faces, joints=rig.joints, parents=rig.parents, width=420, height=520)
sliders = {a: widgets.FloatSlider(value=0.0, min=-8.0, max=8.0, step=0.5, description=a,
                                  continuous_update=True) for a in reshaper.controls}
readout = widgets.HTML()
timing = widgets.Label()


def show(_=None):
    tic = time.perf_counter()
    delta = np.array([sliders[a].value for a in reshaper.controls])
    vertices, joints = reshaper.preview(delta)
    got = reshaper.measure(vertices)
    compute_ms = 1e3 * (time.perf_counter() - tic)
    viewer.update(vertices=vertices, joints=joints)
    rows = "".join(f"<tr><td>{a}</td><td>{reshaper.before[i]:.1f}</td><td><b>{got[a]:.1f}</b></td>"
                   f"<td>{unit_of(a)}</td></tr>" for i, a in enumerate(reshaper.names))
    readout.value = f"<table class='scapekit-readout'><tr><th></th><th>before</th><th>now</th><th></th></tr>{rows}</table>"
    timing.value = f"computed in {compute_ms:.1f} ms"


for s in sliders.values():
    s.observe(show, names="value")
show()
display(widgets.HBox([viewer.widget, widgets.VBox([*sliders.values(), readout, timing])]))

# %% [markdown]
# How long does one slider step take, away from the browser? (Issue target: 16 ms on a
# 100K-vertex scan.)

# %%
rng = np.random.default_rng(0)
times = []
for _ in range(30):
    tic = time.perf_counter()
    v, j = reshaper.preview(rng.uniform(-2, 2, len(reshaper.controls)))
    reshaper.measure(v)
    times.append(1e3 * (time.perf_counter() - tic))
print(f"{scan.n_scan_verts:,} vertices: median {np.median(times):.1f} ms per update")

# %% [markdown]
# ## 6. Exact changes and targets
#
# `reshape` is the exact path: it re-measures the reshaped scan until it measures what was
# asked (a few iterations). Lengths and girths not named are held — except that a mass or BMI
# change lets the girths follow the database's weight direction; `correlated=True` lets
# everything follow the database instead ("taller" then also means longer legs).

# %%
def table(result):
    print(result.table())


taller = reshaper.reshape({"height": 8.0})
print(f"height +8 cm, others held ({taller.report['iterations']} iterations, {taller.report['seconds']:.2f} s):")
table(taller)
free = reshaper.reshape({"height": 8.0}, correlated=True)
print("height +8 cm, the others following the database:")
table(free)
now = dict(zip(reshaper.names, reshaper.before))
target = reshaper.reshape(targets={"stature": now["stature"] + 5, "waist_girth": now["waist_girth"] - 2})
print("targets: stature = before + 5 cm, waist girth = before − 2 cm:")
table(target)

# %% [markdown]
# A request the database does not span is refused, not extrapolated into a body nobody has:

# %%
try:
    reshaper.reshape({"bmi": "-60%"})
except Exception as exc:
    print(type(exc).__name__, "—", exc)

# %% [markdown]
# ## 7. Fig. 5 / 7: the same person, reshaped
#
# Front and side views of the scan (centre) and of variants, drawn at one scale by the
# offline renderer `scapekit stimuli` uses for its PNGs.

# %%
# The database decides what is reachable: BMI 10 % up if that stays inside its span, else down.
bmi_now, (_, bmi_high) = dict(zip(reshaper.names, reshaper.before))["bmi"], regression.span("bmi")
bmi_step = 10 if 1.1 * bmi_now <= bmi_high else -10
variants = [("stature −8 cm", {"stature": -8.0}), ("original", {}), ("stature +8 cm", {"stature": 8.0}),
            (f"BMI {bmi_step:+d} %", {"bmi": f"{bmi_step:+d}%"}), ("inseam +6 cm", {"inseam": 6.0})]
upright = fit.rotation  # undo the scan's yaw for the pictures
fig, axes = plt.subplots(1, len(variants), figsize=(3.0 * len(variants), 4.2))
for ax, (label, change) in zip(axes, variants):
    v = reshaper.reshape(change).vertices
    c = v.mean(axis=0)
    img = render_views((v - c) @ upright + c, scan.faces, height=360, extent=2.1,
                       floor=float(scan.vertices[:, 1].min()))
    ax.imshow(img)
    ax.set(title=label)
    ax.axis("off")
plt.show()

# %% [markdown]
# ## 7b. A BMI series, measured on the files
#
# Body-image studies change a participant's BMI in steps (±10, 20 %). Each variant is written
# as a GLB, read back, and measured by the same definitions — the numbers under each picture
# are the file's, not the solver's.

# %%
from scapekit.errors import BadInputError  # noqa: E402
from scapekit.export import AvatarParts, write_avatar  # noqa: E402

series_dir = Path(tempfile.mkdtemp(prefix="scapekit-05-bmi-"))
parts = AvatarParts.from_rig(scan, rig, animate=False)
steps_pct = (-20, -10, 0, 10, 20)
fig, axes = plt.subplots(1, len(steps_pct), figsize=(2.8 * len(steps_pct), 5.0))
for ax, pct in zip(axes, steps_pct):
    try:
        r = reshaper.reshape({"bmi": f"{pct:+d}%"})
    except BadInputError as exc:                    # a small (CI) database spans less
        ax.set(title=f"BMI {pct:+d} %: refused")
        ax.text(0.5, 0.5, str(exc)[:60] + "…", ha="center", wrap=True, fontsize=7, transform=ax.transAxes)
        ax.axis("off")
        continue
    glb = write_avatar(series_dir / f"bmi{pct:+d}.glb", parts, r.vertices, r.joints)
    m = reshaper.measure_file(glb, r.betas, shift=parts.shift)
    c = r.vertices.mean(axis=0)
    ax.imshow(render_views((r.vertices - c) @ upright + c, scan.faces, height=360, extent=2.1,
                           floor=float(scan.vertices[:, 1].min())))
    ax.set(title=f"BMI {pct:+d} %")
    ax.text(0.5, -0.02, f"BMI {m['bmi']:.1f} · {m['mass']:.1f} kg\nstature {m['stature']:.1f} cm\n"
            f"waist {m['waist_girth']:.1f} · hip {m['hip_girth']:.1f} cm", transform=ax.transAxes,
            ha="center", va="top", fontsize=8)
    ax.axis("off")
plt.show()

# %% [markdown]
# ## 8. What was kept
#
# The reshaped scan has the same vertices (count and order), the same triangles and so the
# same UVs; only positions moved. The skeleton was re-placed by the eq. 6 coordinates of
# notebook 03 and the skin weights are unchanged, so the avatar still animates (notebook 06).

# %%
print(f"vertices {taller.vertices.shape} (scan {scan.vertices.shape}); faces untouched: "
      f"{reshaper.scan.faces is scan.faces}")
moved = 1e3 * np.linalg.norm(taller.vertices - scan.vertices, axis=1)
print(f"stature +8: vertices moved {moved.min():.1f}–{moved.max():.1f} mm; soles "
      f"{moved[reshaper.transfer.soles].mean():.2f} mm (the feet stay on the floor)")
head = list(rig.bone_names).index("head")
print(f"head joint: {rig.joints[head, 1]:.3f} m → {taller.joints[head, 1]:.3f} m")

# %% [markdown]
# ## 9. Stimuli a study can show
#
# `scapekit stimuli` renders every variant with `scapekit.viz.render`: one orthographic camera
# per view for the whole set (same scale, same floor line), 3 × 3 supersampling, smooth shading
# from vertex normals under a fixed key / fill / rim light rig, in the scan's own colours
# (`look="scan"`) or a neutral clay. Here a small grid — stature down the rows, BMI across —
# at 320² a picture; `describe()` is what a methods section reports.

# %%
from scapekit.viz.render import Renderer, frame_cameras, sheet  # noqa: E402

centre = scan.vertices.mean(axis=0)
cam = frame_cameras((scan.vertices - centre) @ upright + centre, ("front",), size=320)[0]
renderer = Renderer(scan.faces, look="neutral")
rows = []
for dh in (-6.0, 0.0, 6.0):
    row = []
    for dw in (0, bmi_step):
        v = reshaper.reshape({"stature": dh, "bmi": f"{dw:+d}%"}).vertices
        row.append(renderer.image((v - v.mean(axis=0)) @ upright + v.mean(axis=0), cam))
    rows.append(sheet(row))
grid = np.concatenate(rows, axis=0)
fig, ax = plt.subplots(figsize=(4.4, 6.6))
ax.imshow(grid)
ax.set(title=f"stature −6 / 0 / +6 cm (rows), BMI +0 / {bmi_step:+d} % (columns)")
ax.axis("off")
plt.show()
print({k: renderer.describe()[k] for k in ("look", "antialiasing", "shading")})

# %% [markdown]
# ## Exercise
#
# 1. **Held vs correlated.** Make a "taller" variant both ways and render them. Which looks
#    more like a real taller person? Look at
#    `regression.conditional_change({"stature": 8}, reshaper.controls)`.
# 2. **The normal term.** `scapekit.reshape.transfer` keeps each triangle's normal direction
#    unchanged (Q = J + n nᵀ) to stay linear. Scale M' by 1.2 along one axis and compare
#    `DeformationTransfer.apply` with the scan scaled the same way: how large is the error,
#    and where?
# 3. **Batches.** On the command line, `scapekit stimuli SCAN --grid bmi=-20%:+20%:10%
#    -o stimuli` writes every variant as GLB + PNG with a manifest.
#    Kill it half-way (Ctrl-C) and run it again: what is redone?

# %% [markdown] tags=["solution"]
# ## Solutions
#
# *For the instructor.* The cells below are tagged `solution` and collapsed. `scapekit lab`
# leaves them out of the students' copies; `scapekit lab FOLDER --solutions` hands them out
# in `FOLDER/solutions/`. The test suite runs them, so they keep working with the library.
#
# **1. Held vs correlated.** "Taller, all else held" keeps the legs and arms at their old
# length, so the extra height goes into the torso and neck; "taller, the rest following
# the database" lengthens the limbs too, the way taller people in the database have longer
# legs — usually the more natural-looking of the two. `conditional_change` prints that
# expected change of every measurement.

# %% tags=["solution"] jupyter={"source_hidden": true}
expected = regression.conditional_change({"stature": 8.0}, reshaper.controls)
print("with stature +8 cm, the database expects:",
      ", ".join(f"{a} {d:+.1f} {unit_of(a)}" for a, d in expected.items()))
pair = [("taller, others held", reshaper.reshape({"stature": 8.0})),
        ("taller, correlated", reshaper.reshape({"stature": 8.0}, correlated=True))]
fig, axes = plt.subplots(1, 3, figsize=(9, 4.2))
for ax, (label, v) in zip(axes, [("original", scan.vertices)] + [(k, r.vertices) for k, r in pair]):
    c = v.mean(axis=0)
    ax.imshow(render_views((v - c) @ upright + c, scan.faces, height=360, extent=2.1,
                           floor=float(scan.vertices[:, 1].min())))
    ax.set(title=label)
    ax.axis("off")
plt.show()
for label, r in pair:
    print(f"{label:22s} inseam {r.achieved['inseam'] - r.before['inseam']:+.1f} cm, "
          f"arms {r.achieved['arm_length'] - r.before['arm_length']:+.1f} cm")

# %% [markdown] tags=["solution"]
# **2. The normal term.** A stretch by 1.2 along X, applied to M' and carried onto the scan
# with `DeformationTransfer.apply`, against the scan stretched the same way. The transfer
# keeps each triangle's normal direction (Q = J + n nᵀ), so it cannot tilt a normal the way
# the stretch does; the Poisson solve absorbs most of the mismatch, leaving an error that is
# largest where the surface is oblique to the stretch (shoulders, the sides of the chest
# and hips) and near zero where the surface faces along X or across it.

# %% tags=["solution"] jupyter={"source_hidden": true}
m_prime = reshaper.body(fit.betas)[0]
centre = m_prime.mean(axis=0)
stretch = np.array([1.2, 1.0, 1.0])
carried = reshaper.transfer.apply((m_prime - centre) * stretch + centre)
wanted = (scan.vertices - centre) * stretch + centre
miss = 1000 * np.linalg.norm(carried - wanted, axis=1)
print(f"stretch 1.2 along X: error mean {miss.mean():.1f} mm, 95th percentile {np.percentile(miss, 95):.1f} mm, "
      f"max {miss.max():.1f} mm (the stretch moves vertices up to "
      f"{1000 * np.abs(wanted - scan.vertices).max():.0f} mm)")
fig, ax = plt.subplots(figsize=(4, 5))
front = (scan.vertices - centre) @ upright
dots = ax.scatter(front[:, 0], front[:, 1], c=miss, s=0.3, cmap="magma", vmin=0, vmax=np.percentile(miss, 99))
ax.set(aspect="equal", title="error of the transfer (mm)")
ax.axis("off")
fig.colorbar(dots, ax=ax, shrink=0.6)
plt.show()

# %% [markdown] tags=["solution"]
# **3. Batches.** The same as `scapekit stimuli`, from Python, on a 2 × 2 grid. To play the
# interrupted run, one variant's GLB is deleted after the batch, as if the process had been
# killed while writing it. The rerun checks every file against the manifest's SHA-256:
# the complete variants are kept, only the missing one is written again (and temporaries
# of a killed run are removed first).

# %% tags=["solution"] jupyter={"source_hidden": true}
from scapekit.reshape.stimuli import make_stimuli, parse_grid  # noqa: E402

batch = Path(tempfile.mkdtemp(prefix="scapekit-05-stimuli-")) / "stimuli"
grids = [parse_grid("stature=-4:4:8"), parse_grid(f"bmi=+0%,{bmi_step:+d}%")]  # bmi_step: §7
parts = AvatarParts.from_rig(scan, rig)
first = make_stimuli(reshaper, parts, grids, batch, workers=0)
(batch / first[-1]["glb"]).unlink()  # "killed" while writing the last variant
lines = []
again = make_stimuli(reshaper, parts, grids, batch, workers=0, progress=lines.append)
print("\n".join(lines))
print(f"{len(again)} variants in the manifest; files: {sorted(p.name for p in batch.iterdir())}")

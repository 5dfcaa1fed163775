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
# # 03 — Carrying the rig onto the scan
#
# Notebook 02 fitted the morphable model to a raw scan and got M' = M(θ', β'), a body with
# a skeleton and skin weights that lies close to the scan but is not the scan. This lab
# follows §5.2 of Feng, Casas & Shapiro, *Avatar Reshaping and Automatic Rigging Using a
# Deformable Model*: it carries M''s skeleton and skin weights onto the scan's own vertices
# (Fig. 4 C and D). By the end you should be able to say:
#
# - **Eq. 6: joints from the scan's own vertices.** Copying M''s joints would put the
#   skeleton where M' is, not where the scan is. Instead each joint's mean-value coordinates
#   m^j(v_k) on M' are interpolated onto every scan vertex z_i (project z_i onto its closest
#   triangle of M', blend the three corners' values with the barycentric coordinates λ^k),
#   weighted by the vertex area A(z_i)/A(Z), and normalised so Σ_i m^j(z_i) = 1. Each joint
#   is then a fixed linear combination of *scan* vertices, b_j = Σ_i m^j(z_i) z_i.
# - **Why that matters for reshaping.** The coordinates do not change when the scan moves,
#   so after any reshaping Z → Z* the skeleton is re-placed by one matrix product.
# - **Eq. 7: harmonic weights vs barycentric transfer.** Projecting each of ~100K scan
#   vertices onto M' (~10K vertices) and blending the corner weights gives weights that are
#   piecewise linear on M''s coarse triangles, with kinks and steps (Fig. 6, left). The paper
#   instead pins only the scan vertices that are the closest *compatible* partners of model
#   vertices (the pairs C^{M'}) and fills in the rest by solving the Laplace equation L h = 0
#   on the scan: weights as smooth as the scan's own surface allows (Fig. 6, right).
#
# As in notebook 02 the scan is synthetic, so the true skeleton is known and the transfer
# can be graded.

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
from scapekit.rig import rig_scan
from scapekit.scan import load_scan
from scapekit.synthetic import make_synthetic_scan
from scapekit.viz import MeshViewer, plot_bodies

# %% [markdown]
# ## Parameters
#
# The model's database size (notebook 01), the scan's resolution and the fit's most ICP
# rounds (notebook 02), and the bone whose skin weights we look at.

# %%
N_BODIES = int(os.environ.get("SCAPEKIT_BODIES", "1000"))  # CI sets 60
SMALL = N_BODIES < 200  # a CI-sized run
SCAN_VERTS = int(os.environ.get("SCAPEKIT_SCAN_VERTS", "20000" if SMALL else "100000"))
MAX_ROUNDS = int(os.environ.get("SCAPEKIT_MAX_ROUNDS", "6" if SMALL else "24"))
SCAN_SEED = 1003  # seeds >= 1000 are held out of the model's database (seed 0)
BONE = "upperarm_l"  # the bone whose weights we draw
# A 60-body model fitted in 6 rounds may fail the fit's quality check, and rig_scan then
# refuses the scan. A CI run rigs it anyway (throw=False) so every cell still runs; with the
# full model and rounds a failed fit is a real failure and should stop the notebook.
FORCE = SMALL

# %% [markdown]
# ## 1. A scan and its fit
#
# The same recipe as notebook 02: a synthetic scan in a mild random pose, written to a PLY
# file and read back, then fitted. See notebook 02 for what each step does.

# %%
tic = time.perf_counter()
syn = make_synthetic_scan(SCAN_SEED, pose="mild", target_verts=SCAN_VERTS, noise_mm=1.0,
                          holes=2, crop_soles_mm=10, units="mm", up="z")
path = syn.write(Path(tempfile.mkdtemp(prefix="scapekit-03-")) / "scan.ply")
scan = load_scan(path)
print(f"scan: {scan.n_scan_verts:,} vertices, {scan.n_scan_faces:,} triangles "
      f"({time.perf_counter() - tic:.1f} s)")

model = load_or_build_model(N_BODIES, progress=True)
names = list(model.bone_names)
print(f"model: {model.n_components} shape components, {model.n_joints} joints, "
      f"{len(model.faces):,} triangles")

# %%
tic = time.perf_counter()
fit = fit_scan(scan, model, options=FitOptions(max_rounds=MAX_ROUNDS, min_rounds=min(8, MAX_ROUNDS)),
               progress=True)
print(f"fit in {time.perf_counter() - tic:.1f} s, {fit.info['rounds']} rounds; "
      f"quality check {'passed' if fit.passed else 'FAILED'}")
if not fit.passed:
    print("  reasons:", "; ".join(fit.quality["reasons"]))
    print("  rigging anyway (throw=False, a small CI run)" if FORCE else "  rig_scan will refuse it")

# %% [markdown]
# ## 2. Rigging, two ways
#
# `rig_scan` does both halves of §5.2. The joints are always eq. 6; the weights are eq. 7
# (`method="harmonic"`, the default) or the barycentric projection baseline
# (`method="barycentric"`). Both rigs share the same joints.

# %%
tic = time.perf_counter()
rig = rig_scan(scan, fit, model, method="harmonic", throw=not FORCE)
harmonic_s = time.perf_counter() - tic
tic = time.perf_counter()
rig_bary = rig_scan(scan, fit, model, method="barycentric", throw=not FORCE)
bary_s = time.perf_counter() - tic
print(f"harmonic rig in {harmonic_s:.1f} s, barycentric rig in {bary_s:.1f} s")
print(f"coordinates {rig.coordinates.shape} (joints × scan vertices), "
      f"weights {rig.weights.shape} (scan vertices × joints)")
print(f"same joints both ways: max difference "
      f"{1e3 * np.abs(rig.joints - rig_bary.joints).max():.3f} mm")

# %% [markdown]
# The rig's report: how long the joints (eq. 6) and the weights took, and for the harmonic
# weights how many scan vertices were pinned by a model partner, how many separate pieces
# ("islands") the scan's mesh falls into, and how many vertices fell back to the
# barycentric baseline (an island no model vertex paired with, or a degenerate triangle).

# %%
for key, value in rig.report.items():
    print(f"  {key:28s} {value:.3f}" if isinstance(value, float) else f"  {key:28s} {value}")
share = rig.report.get("n_boundary", 0) / scan.n_scan_verts
print(f"pinned scan vertices: {100 * share:.1f}% — the rest come from L h = 0")

# %% [markdown]
# ## 3. Eq. 6: the skeleton on the scan
#
# Each row of `rig.coordinates` is one joint's m^j(z_i) over the scan's vertices,
# normalised to sum to one, so `rig.coordinates @ scan.vertices` is a weighted mean of scan
# vertices. (The rig adds back a small constant `joint_offset`: the model's own learned
# correction between that mean on M' and its joints.)

# %%
print(f"row sums of the coordinates: {rig.coordinates.sum(axis=1).min():.4f} … "
      f"{rig.coordinates.sum(axis=1).max():.4f}")
again = rig.coordinates.astype(float) @ scan.vertices + rig.joint_offset
print(f"coordinates @ scan + offset vs rig.joints: max {1e3 * np.abs(again - rig.joints).max():.3f} mm")
support = (rig.coordinates > 1e-6).sum(axis=1)
print(f"scan vertices each joint uses: median {int(np.median(support)):,}, "
      f"fewest {support.min():,} ({names[support.argmin()]})")

# %% [markdown]
# Graded against the truth as in notebook 02: the fingers are not posed and are left out,
# and so is Root (a skinless bone on the floor). We compare the transferred skeleton with
# the naive one, M''s joints copied over (`fit.joints`).

# %%
true_joints = scan.frame.to_model(syn.model_to_file(syn.true_joints))
fingers = [i for i, n in enumerate(names)
           if n.split("_")[0] in ("thumb", "index", "middle", "ring", "pinky")]
body = [i for i, n in enumerate(names) if i not in fingers and n != "Root"]
rig_error = 1000 * np.linalg.norm(rig.joints - true_joints, axis=1)
copy_error = 1000 * np.linalg.norm(fit.joints - true_joints, axis=1)
print(f"body joints ({len(body)}): eq. 6 mean {rig_error[body].mean():.1f} mm "
      f"(max {rig_error[body].max():.1f}); copied from M' mean {copy_error[body].mean():.1f} mm")
worst = sorted(body, key=lambda i: -rig_error[i])[:5]
print("worst:", ", ".join(f"{names[i]} {rig_error[i]:.0f} mm" for i in worst))

# %% [markdown]
# The scan with its transferred skeleton (left) and the true skeleton on the same scan
# (right). The scan is turned so its shoulder line faces the camera, using the fitted
# global rotation.

# %%
def face_camera(points):
    """Model-frame points turned by minus the fitted yaw about +Y, so the body faces +Z."""
    yaw = np.arctan2(-fit.rotation[2, 0], fit.rotation[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # rotation by -yaw about Y
    return np.asarray(points) @ turn.T


fig, ax = plt.subplots(figsize=(6, 4.5))
plot_bodies(ax, [face_camera(scan.vertices)] * 2, scan.faces,
            joints_list=[face_camera(rig.joints), face_camera(true_joints)], parents=rig.parents,
            titles=[f"eq. 6 skeleton\n{rig_error[body].mean():.1f} mm mean error", "true skeleton"])
plt.show()

# %% [markdown]
# ## 4. Eq. 7: the weights of one bone
#
# Left: the harmonic weights of `BONE` on the scan; right: the barycentric projection.
# Drag to orbit; look at the armpit and the shoulder, where the weight falls from 1 to 0.

# %%
bone = names.index(BONE)
views = []
for r in (rig, rig_bary):
    viewer = MeshViewer(scan.vertices, scan.faces, joints=r.joints, parents=r.parents,
                        width=380, height=500)
    viewer.set_scalar(r.weights[:, bone], cmap="viridis", vmin=0, vmax=1)
    views.append(viewer.widget)
display(widgets.HBox(views))

# %% [markdown]
# The same as a static picture, seen from the front. To put a number on "smoother" we
# measure, over every edge of the scan, how much the weight of `BONE` jumps along it per
# millimetre; the barycentric weights are linear inside each coarse triangle of M' and kink
# wherever neighbouring scan vertices project onto different ones.
#
# How big the difference is depends on how much denser the scan is than M'. At the paper's
# ~100K scan vertices (the full-size run) each triangle of M' covers many scan vertices and
# the barycentric kinks show. A CI run's 20K-vertex scan is hardly denser than M' (~13K
# vertices), so the two methods nearly agree there. Read the numbers below with that in mind
# (and see exercise 3).

# %%
edges = np.concatenate([scan.faces[:, [0, 1]], scan.faces[:, [1, 2]], scan.faces[:, [2, 0]]])
lengths = 1000 * np.linalg.norm(scan.vertices[edges[:, 0]] - scan.vertices[edges[:, 1]], axis=1)
keep = lengths > 1e-3


def gradient(weights):
    """|Δw| per mm along each scan edge."""
    return np.abs(weights[edges[keep, 0]] - weights[edges[keep, 1]]) / lengths[keep]


front = face_camera(scan.vertices)
drawn = slice(None, None, max(1, scan.n_scan_verts // 50_000))  # ≤ ~50K dots: the same picture, faster
fig, axes = plt.subplots(1, 3, figsize=(12, 4.5), gridspec_kw={"width_ratios": [1, 1, 1.3]})
for ax, r, label in zip(axes, (rig, rig_bary), ("harmonic (eq. 7)", "barycentric")):
    w = r.weights[:, bone]
    dots = ax.scatter(front[drawn, 0], front[drawn, 1], c=w[drawn], s=0.3, cmap="viridis", vmin=0, vmax=1)
    ax.set(aspect="equal", title=f"{BONE}: {label}")
    ax.axis("off")
fig.colorbar(dots, ax=axes[:2], shrink=0.6, label="weight")
bins = np.logspace(-5, 0, 50)
for r, label in ((rig, "harmonic"), (rig_bary, "barycentric")):
    g = gradient(r.weights[:, bone])
    axes[2].hist(g[g > 0], bins=bins, histtype="step", label=f"{label}: 99th pct {np.percentile(g, 99):.3f}/mm")
axes[2].set(xscale="log", xlabel="|Δw| per mm along an edge", ylabel="edges", title="weight jumps")
axes[2].legend(fontsize=8)
plt.show()

# %%
for r, label in ((rig, "harmonic"), (rig_bary, "barycentric")):
    all_jumps = np.abs(r.weights[edges[keep, 0]] - r.weights[edges[keep, 1]]).sum(axis=1) / lengths[keep]
    print(f"{label:12s}: rows sum to {r.weights.sum(axis=1).min():.4f}…{r.weights.sum(axis=1).max():.4f}, "
          f"all bones' jump per mm: mean {all_jumps.mean():.4f}, 99.9th pct {np.percentile(all_jumps, 99.9):.3f}")
print(f"mean |harmonic − barycentric| weight of {BONE}: "
      f"{np.abs(rig.weights[:, bone] - rig_bary.weights[:, bone]).mean():.4f}")

# %% [markdown]
# ## 5. Re-placing the skeleton after reshaping
#
# Because every joint is a fixed combination of scan vertices, a changed scan Z* (same
# vertices, new positions) gets its skeleton by one product, `rig.joints_for(Z*)`. Here the
# "reshaping" is simply the scan stretched 5 % in height; the joints should stretch with it.

# %%
stretched = scan.vertices * np.array([1.0, 1.05, 1.0])
tic = time.perf_counter()
new_joints = rig.joints_for(stretched)
print(f"joints_for on {len(stretched):,} vertices: {1e3 * (time.perf_counter() - tic):.1f} ms")
expected = rig.joints * np.array([1.0, 1.05, 1.0])
print(f"vs the old joints stretched the same way: max {1e3 * np.abs(new_joints - expected)[body].max():.2f} mm "
      f"(only the constant joint_offset does not stretch)")
head = names.index("head") if "head" in names else int(np.argmax(rig.joints[:, 1]))
print(f"{names[head]} height {rig.joints[head, 1]:.3f} m → {new_joints[head, 1]:.3f} m")

# %%
fig, ax = plt.subplots(figsize=(6, 4.5))
plot_bodies(ax, [face_camera(scan.vertices), face_camera(stretched)], scan.faces,
            joints_list=[face_camera(rig.joints), face_camera(new_joints)], parents=rig.parents,
            titles=["scan", "stretched 5 %, joints_for"])
plt.show()

# %% [markdown]
# ## Exercise
#
# 1. **The printed formula.** `scapekit.rig.transfer_joint_coordinates` takes
#    `area_weighting="paper"` (eq. 6 exactly as printed), `"density"` (the default) or
#    `"none"`. Call it with `scan.vertices, scan.faces, fit.vertices, model.faces,
#    model.joint_regressor`, add `rig.joint_offset`, and grade the three skeletons as in
#    §3. Which joints move most, and why do the dense hands and face of the template matter?
# 2. **Where the pins are.** `scapekit.rig.harmonic_weights(scan.vertices, scan.faces,
#    fit.vertices, model.faces, model.weights)` returns `.boundary` and `.source`. Colour the
#    scan by `.source` in a `MeshViewer`: where are the pinned vertices, and which vertices
#    fell back to the barycentric baseline?
# 3. **Resolution.** Rerun with `SCAPEKIT_SCAN_VERTS=14000` (about as dense as M'; a
#    synthetic scan needs at least the template's 13,380 vertices) and `100000`. How do the
#    jump statistics of §4 change for each method? The paper says barycentric transfer
#    "would suffice" when |Z| < |V|: what do you see as |Z| approaches |V|?
# 4. **A bad fit.** Fit with `FitOptions(max_rounds=1, min_rounds=1)` and rig with
#    `throw=False`. How much worse are the copied joints and the eq. 6 joints? Which one
#    degrades more gracefully, and why?

# %% [markdown] tags=["solution"]
# ## Solutions
#
# *For the instructor.* The cells below are tagged `solution` and collapsed. `scapekit lab`
# leaves them out of the students' copies; `scapekit lab FOLDER --solutions` hands them out
# in `FOLDER/solutions/`. The test suite runs them, so they keep working with the library.
#
# **1. The printed formula.** Eq. 6 as printed multiplies the interpolated m^j(z_i) by the
# scan vertex area. But MVC weights on the template are not a density: where the template's
# vertices crowd (hands, face) each carries a small area and a correspondingly small
# coordinate. On a uniform scan the printed formula hands those regions the scan's own,
# larger areas, over-weighting them — the joints are pulled towards the hands and the head.
# `"density"` first divides by the model vertex area (coordinates per square metre), which
# is why it reproduces the MVC joints exactly when the scan *is* the template.

# %% tags=["solution"] jupyter={"source_hidden": true}
from scapekit.rig import harmonic_weights, transfer_joint_coordinates  # noqa: E402

skeletons = {}
for weighting in ("paper", "density", "none"):
    coords = transfer_joint_coordinates(scan.vertices, scan.faces, fit.vertices, model.faces,
                                        model.joint_regressor, area_weighting=weighting)
    skeletons[weighting] = coords @ scan.vertices + rig.joint_offset
for weighting, joints in skeletons.items():
    err = 1000 * np.linalg.norm(joints - true_joints, axis=1)
    moved = 1000 * np.linalg.norm(joints - skeletons["density"], axis=1)
    most = sorted(body, key=lambda i: -moved[i])[:3]
    print(f"{weighting:8s}: body joints mean {err[body].mean():5.1f} mm, max {err[body].max():5.1f} mm; "
          f"moved most from 'density': " + ", ".join(f"{names[i]} {moved[i]:.0f} mm" for i in most))

# %% [markdown] tags=["solution"]
# **2. Where the pins are.** Called as written, `harmonic_weights` pairs as eq. 7 is printed
# (`pairing="model"`): a scan vertex is pinned (`source == 0`) when it is the closest
# compatible partner of a model vertex, so there are at most as many pins as M' has
# vertices, spread over the body with M''s own density (dense on the hands and face), and
# the harmonic fill (`1`) covers the rest. `rig_scan` uses `pairing="scan"`: every scan
# vertex with a close, normal-compatible point on M' is pinned, and the fill is left to the
# holes' rims, the cut soles, the armpits and the crotch, where no compatible partner
# exists. The barycentric fallback (`2`) is for pieces of the scan no pin reaches (islands)
# and degenerate triangles.

# %% tags=["solution"] jupyter={"source_hidden": true}
kinds = ["pinned", "harmonic", "barycentric"]
source_views = []
for pairing in ("model", "scan"):
    pins = harmonic_weights(scan.vertices, scan.faces, fit.vertices, model.faces, model.weights,
                            pairing=pairing)
    print(f"pairing={pairing!r:8s}: " + ", ".join(f"{kinds[k]} {100 * np.mean(pins.source == k):.1f}%"
                                                  for k in range(3)))
    source_view = MeshViewer(scan.vertices, scan.faces, width=380, height=500)
    source_view.set_scalar(pins.source.astype(float), cmap="viridis", vmin=0, vmax=2)
    source_views.append(source_view.widget)
display(widgets.HBox(source_views))

# %% [markdown] tags=["solution"]
# **3. Resolution.** The same recipe on a 14,000-vertex scan, compared with §4's numbers at
# this notebook's resolution (100,000 vertices at full size). When the scan is about as
# dense as M', most scan vertices project onto triangles of their own and the barycentric
# weights are about as smooth as the scan can show: the two methods' jump statistics come
# close, which is the paper's point that barycentric transfer would suffice for |Z| < |V|.
# At ~100K vertices many scan vertices share each coarse triangle of M', and the barycentric
# kinks appear as the heavy tail of the histogram.

# %% tags=["solution"] jupyter={"source_hidden": true}
def jump_statistics(loaded, fitted):
    """99th percentile of |Δw| per mm of BONE's weight along the scan's edges, both methods."""
    e = np.concatenate([loaded.faces[:, [0, 1]], loaded.faces[:, [1, 2]], loaded.faces[:, [2, 0]]])
    length = 1000 * np.linalg.norm(loaded.vertices[e[:, 0]] - loaded.vertices[e[:, 1]], axis=1)
    ok = length > 1e-3
    out = {}
    for method in ("harmonic", "barycentric"):
        w = rig_scan(loaded, fitted, model, method=method, throw=False).weights[:, bone]
        out[method] = np.percentile(np.abs(w[e[ok, 0]] - w[e[ok, 1]]) / length[ok], 99)
    return out


coarse_syn = make_synthetic_scan(SCAN_SEED, pose="mild", target_verts=14_000, noise_mm=1.0, holes=2,
                                 crop_soles_mm=10, units="mm", up="z")
coarse = load_scan(coarse_syn.write(path.with_name("scan-14000.ply")))
coarse_fit = fit_scan(coarse, model, options=FitOptions(max_rounds=MAX_ROUNDS, min_rounds=min(8, MAX_ROUNDS)))
for label, loaded, fitted in ((f"{coarse.n_scan_verts:,} vertices", coarse, coarse_fit),
                              (f"{scan.n_scan_verts:,} vertices (§4)", scan, fit)):
    stats = jump_statistics(loaded, fitted)
    print(f"{label:24s} 99th pct |Δw|/mm: harmonic {stats['harmonic']:.4f}, "
          f"barycentric {stats['barycentric']:.4f}")

# %% [markdown] tags=["solution"]
# **4. A bad fit.** After one round M' is off, and both skeletons suffer. The copied joints
# sit wherever the bad M' put them. The eq. 6 joints are weighted means of the *scan's*
# vertices, so they stay inside the scan's limbs and degrade more gracefully: a misfit moves
# which scan vertices a joint averages, not where the scan is.

# %% tags=["solution"] jupyter={"source_hidden": true}
bad_fit = fit_scan(scan, model, options=FitOptions(max_rounds=1, min_rounds=1))
bad_rig = rig_scan(scan, bad_fit, model, throw=False)
for label, f, r in (("full fit", fit, rig), ("one round", bad_fit, bad_rig)):
    copied = 1000 * np.linalg.norm(f.joints - true_joints, axis=1)[body].mean()
    carried = 1000 * np.linalg.norm(r.joints - true_joints, axis=1)[body].mean()
    print(f"{label:10s}: fit {f.stats['mean_mm']:5.1f} mm mean; joints copied from M' {copied:5.1f} mm, "
          f"eq. 6 {carried:5.1f} mm")

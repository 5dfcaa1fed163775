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
# # 04 — Skin weights: harmonic, barycentric and bone heat
#
# Notebook 03 carried the fitted model's skeleton onto the scan (eq. 6). A skeleton alone does
# not move a mesh: every scan vertex needs *skin weights*, how much each bone moves it
# (eq. 2). This lab compares three ways to get them on the scan (Feng et al. Fig. 6 and 8):
#
# - **Barycentric transfer** — project each scan vertex onto its closest triangle of M' and
#   blend the corners' weights. Cheap, but the weights inherit M''s coarse triangles, and a
#   vertex that projects onto the wrong limb (armpit, crotch) takes that limb's weights.
# - **Harmonic interpolation (eq. 7)** — keep the transferred weights only where the pairing
#   between scan and model is trustworthy (close and normal-compatible), and fill in the rest
#   by solving the Laplace equation L h = 0 on the scan: the smoothest weights that agree with
#   the trusted ones.
# - **Bone heat** (Baran & Popović 2007, Blender's "automatic weights") — no model at all:
#   each bone "heats" the surface it can see; the weights solve (−L + H) w = H p. The classic
#   baseline, and the one that fails on real scans' holes and islands.
#
# By the end you should be able to say where each method goes wrong, and why posing — not
# looking at the weights — is how to judge them.

# %%
import os
import tempfile
import time
from pathlib import Path

import ipywidgets as widgets
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

from scapekit.assets import load_template
from scapekit.fit import FitOptions, fit_scan
from scapekit.model import load_or_build_model
from scapekit.rig import interpolation_matrix, limb_pose, pose_rig, rig_scan
from scapekit.scan import load_scan
from scapekit.synthetic import make_synthetic_scan
from scapekit.viz import MeshViewer

# %% [markdown]
# ## Parameters

# %%
N_BODIES = int(os.environ.get("SCAPEKIT_BODIES", "1000"))  # CI sets 60
SMALL = N_BODIES < 200
SCAN_VERTS = int(os.environ.get("SCAPEKIT_SCAN_VERTS", "20000" if SMALL else "100000"))
MAX_ROUNDS = int(os.environ.get("SCAPEKIT_MAX_ROUNDS", "6" if SMALL else "24"))
FORCE = SMALL
BONE = "upperarm_l"
METHODS = ("harmonic", "barycentric", "boneheat")

# %% [markdown]
# ## 1. A scan, its fit, and three rigs
#
# Same joints (eq. 6) for all three; only the weights differ.

# %%
syn = make_synthetic_scan(1004, pose="rest", target_verts=SCAN_VERTS, noise_mm=1.0, holes=2, yaw=0.0)
scan = load_scan(syn.write(Path(tempfile.mkdtemp(prefix="scapekit-04-")) / "scan.ply"))
model = load_or_build_model(N_BODIES, progress=True)
fit = fit_scan(scan, model, options=FitOptions(max_rounds=MAX_ROUNDS, min_rounds=min(8, MAX_ROUNDS)),
               progress=True)
print(f"{scan.n_scan_verts:,} vertices; fit {fit.stats['mean_mm']:.2f} mm ({'passed' if fit.passed else 'FAILED'})")
rigs = {}
for method in METHODS:
    tic = time.perf_counter()
    rigs[method] = rig_scan(scan, fit, model, method=method, throw=not FORCE)
    print(f"{method:12s} weights in {time.perf_counter() - tic:.1f} s")
names = list(model.bone_names)

# %% [markdown]
# ## 2. The ground truth
#
# The scan is synthetic: we know the true posed body in the template's topology, so the true
# weight of a scan vertex is the template's weights at its closest point on the true body.
# We grade each method by the mean per-vertex ½·L1 distance to it (0: identical, 1: disjoint).

# %%
template = load_template()
true_body = scan.frame.to_model(syn.model_to_file(syn.true_vertices_model_frame))
P, _ = interpolation_matrix(scan.vertices, true_body, template.faces)
true_w = np.asarray(P @ model.weights)
for method, rig in rigs.items():
    err = 0.5 * np.abs(rig.weights - true_w).sum(axis=1)
    print(f"{method:12s} ½·L1 mean {err.mean():.4f}, 99th pct {np.percentile(err, 99):.3f}; rows sum to "
          f"{rig.weights.sum(axis=1).min():.4f}…{rig.weights.sum(axis=1).max():.4f}")

# %% [markdown]
# ## 3. One bone's weights, side by side (Fig. 6)
#
# The weight of `BONE` on the scan. Look at the armpit and at the side of the chest: the
# barycentric weights keep M''s triangles as facets; bone heat lets the arm's heat leak into
# whatever it "sees".

# %%
bone = names.index(BONE)
views = {}
for method, rig in rigs.items():
    v = MeshViewer(scan.vertices, scan.faces, joints=rig.joints, parents=rig.parents, width=300, height=420)
    v.set_scalar(rig.weights[:, bone], cmap="viridis", vmin=0, vmax=1)
    views[method] = v
display(widgets.HBox([widgets.VBox([widgets.Label(m), v.widget]) for m, v in views.items()]))

# %% [markdown]
# ## 4. Posing is the test
#
# Weights matter when the body moves. The sliders bend the arms and a knee; each view is the
# scan skinned with its method's weights (`scapekit.rig.pose_rig`). The number under each is
# the mean distance, in mm, from the same pose skinned with the *true* weights.

# %%
def pose_from(raise_arms, bend_elbows, bend_knee):
    """θ for the sliders: `scapekit.rig.limb_pose` raises the arms (about the body's forward
    axis, expressed in each upper arm's bind frame), bends the elbows and the left knee."""
    return limb_pose(rigs["harmonic"], raise_arms, bend_elbows, bend_knee)


sliders = {"raise_arms": widgets.FloatSlider(value=0.0, min=-0.3, max=1.5, step=0.05, description="arms"),
           "bend_elbows": widgets.FloatSlider(value=0.0, min=0.0, max=1.6, step=0.05, description="elbows"),
           "bend_knee": widgets.FloatSlider(value=0.0, min=0.0, max=1.6, step=0.05, description="knee")}
labels = {m: widgets.Label() for m in METHODS}


def show(_=None):
    theta = pose_from(**{k: s.value for k, s in sliders.items()})
    truth, _ = pose_rig(rigs["harmonic"], theta, scan.vertices, weights=true_w)
    for m, rig in rigs.items():
        posed, joints = pose_rig(rig, theta, scan.vertices)
        views[m].update(vertices=posed, joints=joints)
        labels[m].value = f"{m}: {1000 * np.linalg.norm(posed - truth, axis=1).mean():.2f} mm from the truth"


for s in sliders.values():
    s.observe(show, names="value")
sliders["raise_arms"].value = 1.0
sliders["bend_elbows"].value = 1.0
display(widgets.VBox([*sliders.values(), *labels.values()]))

# %% [markdown]
# The same comparison over a fixed set of poses, as a table:

# %%
poses = {"arms raised": (1.4, 0.0, 0.0), "elbows bent": (0.3, 1.4, 0.0), "knee bent": (0.0, 0.0, 1.5),
         "everything": (1.2, 1.2, 1.2)}
print(f"{'pose':14s}" + "".join(f"{m:>13s}" for m in METHODS) + "   (mean vertex error, mm)")
for name, args in poses.items():
    theta = pose_from(*args)
    truth, _ = pose_rig(rigs["harmonic"], theta, scan.vertices, weights=true_w)
    errs = [1000 * np.linalg.norm(pose_rig(r, theta, scan.vertices)[0] - truth, axis=1).mean()
            for r in rigs.values()]
    print(f"{name:14s}" + "".join(f"{e:13.2f}" for e in errs))

# %% [markdown]
# ## 5. Where the error is (Fig. 8)
#
# Per-vertex error of each method in the "everything" pose, front view. Bone heat's errors
# sit where bones are close together (armpits, between the legs); barycentric's where the
# projection jumps between limbs.

# %%
theta = pose_from(*poses["everything"])
truth, _ = pose_rig(rigs["harmonic"], theta, scan.vertices, weights=true_w)
fig, axes = plt.subplots(1, len(METHODS), figsize=(4 * len(METHODS), 5))
for ax, (m, rig) in zip(axes, rigs.items()):
    posed, _ = pose_rig(rig, theta, scan.vertices)
    e = 1000 * np.linalg.norm(posed - truth, axis=1)
    # back to front; ≤ ~50K dots (every other vertex of a 100K scan): the same picture, faster
    order = np.argsort(posed[:, 2])[::max(1, len(posed) // 50_000)]
    dots = ax.scatter(posed[order, 0], posed[order, 1], c=e[order], s=0.4, cmap="magma", vmin=0, vmax=20)
    ax.set(aspect="equal", title=f"{m}: mean {e.mean():.1f} mm")
    ax.axis("off")
fig.colorbar(dots, ax=axes, shrink=0.6, label="error vs true weights (mm)")
plt.show()

# %% [markdown]
# ## Exercise
#
# 1. **Islands.** Add 200 small loose triangles ("scanner dust") around the scan and rig it
#    again with each method. Which methods give every vertex valid weights? (Read
#    `rig.report` — how are islands without a pinned vertex handled?)
# 2. **The pins.** `scapekit.rig.harmonic_weights(..., pairing="model")` is eq. 7 exactly as
#    printed (pins only at the closest partners of model vertices). Compare its ½·L1 and
#    posed errors with the default `pairing="scan"`. Why does pinning more help here?
# 3. **Resolution.** Rerun at 14,000 and 100,000 scan vertices (`SCAPEKIT_SCAN_VERTS`; a
#    synthetic scan needs at least the template's 13,380). Which method's error depends most
#    on how much denser the scan is than M'?

# %% [markdown] tags=["solution"]
# ## Solutions
#
# *For the instructor.* The cells below are tagged `solution` and collapsed. `scapekit lab`
# leaves them out of the students' copies; `scapekit lab FOLDER --solutions` hands them out
# in `FOLDER/solutions/`. The test suite runs them, so they keep working with the library.
#
# **1. Islands.** 200 loose triangles a few centimetres off the surface, added to the scan
# (same fit: the dust changes nothing about the body). Barycentric transfer projects every
# vertex, dust included, so every row is defined. Harmonic interpolation pins vertices that
# have a compatible model partner; a speck no model vertex pairs with is an island without
# a pinned vertex, where L h = 0 has no unique solution — scapekit falls back to the
# barycentric weights there and says so in `rig.report`. Bone heat solves on the whole mesh
# too; read its report for how it treats pieces no bone sees.

# %% tags=["solution"] jupyter={"source_hidden": true}
import dataclasses  # noqa: E402

from scapekit.geometry import vertex_normals  # noqa: E402
from scapekit.rig import harmonic_weights  # noqa: E402

rng = np.random.default_rng(4)
anchors = scan.vertices[rng.choice(scan.n_scan_verts, 200, replace=False)]
centres = anchors + rng.normal(scale=0.03, size=anchors.shape)
corners = centres[:, None, :] + rng.normal(scale=0.003, size=(200, 3, 3))
dust_faces = scan.n_scan_verts + np.arange(600).reshape(200, 3)
V_dusty = np.vstack([scan.vertices, corners.reshape(-1, 3)])
F_dusty = np.vstack([scan.faces, dust_faces])
dusty = dataclasses.replace(scan, vertices=V_dusty, faces=F_dusty, normals=vertex_normals(V_dusty, F_dusty),
                            uvs=None, vertex_colors=None, texture=None)
for method in METHODS:
    r = rig_scan(dusty, fit, model, method=method, throw=False)
    w = r.weights
    valid = np.isfinite(w).all(axis=1) & (np.abs(w.sum(axis=1) - 1) < 1e-3) & (w >= -1e-6).all(axis=1)
    islands = {k: v for k, v in r.report.items() if "island" in k or "barycentric" in k}
    print(f"{method:12s}: {valid.sum():,} of {len(w):,} rows valid (dust: {valid[-600:].sum()} of 600); {islands}")

# %% [markdown] tags=["solution"]
# **2. The pins.** `pairing="model"` pins only the scan vertices that are the closest
# partners of model vertices: about as many pins as M' has vertices, so on a denser scan
# most vertices are filled by L h = 0 — smooth, but smoothed across places where the
# true weights change quickly (joints). `pairing="scan"` pins every scan vertex with a
# compatible point on M', so the harmonic fill is left only where the pairing is not
# trustworthy. More pins, closer to the transferred (here: nearly true) weights.

# %% tags=["solution"] jupyter={"source_hidden": true}
theta = pose_from(*poses["everything"])
truth, _ = pose_rig(rigs["harmonic"], theta, scan.vertices, weights=true_w)
for pairing in ("model", "scan"):
    hw = harmonic_weights(scan.vertices, scan.faces, fit.vertices, model.faces, model.weights, pairing=pairing)
    half_l1 = 0.5 * np.abs(hw.weights - true_w).sum(axis=1).mean()
    posed, _ = pose_rig(rigs["harmonic"], theta, scan.vertices, weights=hw.weights)
    print(f"pairing={pairing!r:8s}: {len(hw.boundary):,} pinned vertices; ½·L1 {half_l1:.4f}; "
          f"'everything' pose {1000 * np.linalg.norm(posed - truth, axis=1).mean():.2f} mm from the truth")

# %% [markdown] tags=["solution"]
# **3. Resolution.** The three methods on a 14,000-vertex scan of the same body (about as
# dense as M'), against §2's numbers at this notebook's resolution (100,000 vertices at full
# size). Compare how each method's error moves: barycentric transfer is the one tied to M''s
# triangles — on a scan about as dense as M' each scan vertex sits on a triangle of its own,
# on a dense scan the facets of M' and the projection's limb mistakes cover many vertices —
# while the harmonic weights follow the scan's own surface and bone heat ignores M'.

# %% tags=["solution"] jupyter={"source_hidden": true}
def half_l1_by_method(loaded, truth_syn, fitted):
    """Mean ½·L1 distance to the true weights of each method's weights on ``loaded``."""
    body_true = loaded.frame.to_model(truth_syn.model_to_file(truth_syn.true_vertices_model_frame))
    P_true, _ = interpolation_matrix(loaded.vertices, body_true, template.faces)
    w_true = np.asarray(P_true @ model.weights)
    return {m: 0.5 * np.abs(rig_scan(loaded, fitted, model, method=m, throw=False).weights - w_true).sum(axis=1).mean()
            for m in METHODS}


coarse_syn = make_synthetic_scan(1004, pose="rest", target_verts=14_000, noise_mm=1.0, holes=2, yaw=0.0)
coarse = load_scan(coarse_syn.write(Path(tempfile.mkdtemp(prefix="scapekit-04-")) / "scan-14000.ply"))
coarse_fit = fit_scan(coarse, model, options=FitOptions(max_rounds=MAX_ROUNDS, min_rounds=min(8, MAX_ROUNDS)))
for label, loaded, truth_syn, fitted in ((f"{coarse.n_scan_verts:,} vertices", coarse, coarse_syn, coarse_fit),
                                         (f"{scan.n_scan_verts:,} vertices (§2)", scan, syn, fit)):
    errors = half_l1_by_method(loaded, truth_syn, fitted)
    print(f"{label:24s}" + "".join(f"  {m} {e:.4f}" for m, e in errors.items()))

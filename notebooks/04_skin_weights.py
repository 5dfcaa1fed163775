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
model = load_or_build_model(N_BODIES, progress=print)
fit = fit_scan(scan, model, options=FitOptions(max_rounds=MAX_ROUNDS, min_rounds=min(8, MAX_ROUNDS)))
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
    order = np.argsort(posed[:, 2])  # draw back to front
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
# 3. **Resolution.** Rerun at 5,000 and 100,000 scan vertices (`SCAPEKIT_SCAN_VERTS`). Which
#    method's error depends most on how much denser the scan is than M'?

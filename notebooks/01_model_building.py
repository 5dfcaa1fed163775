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
# # 01 — Building the morphable model
#
# This lab builds the morphable human model of Feng, Casas & Shapiro, *Avatar Reshaping and
# Automatic Rigging Using a Deformable Model* (§4.1–4.2), a simplified SCAPE
# (Anguelov et al. 2005), from a rigged template and a database of bodies that share its
# mesh. By the end you should be able to say:
#
# - **What SCAPE's shape space is.** A body is described not by its vertices but by one
#   3×3 *deformation gradient* S_k per triangle: the linear map that takes the template's
#   triangle k onto the body's. PCA over these gradients, across the database, gives
#   S(β) = S̄ + Σ_c β_c σ_c U_c, with β measured in standard deviations.
# - **Eq. 1, the Poisson solve.** Gradients are not vertices; the body V'(β) is the mesh
#   whose triangle edges best follow S_k(β):
#   argmin_V' Σ_k ‖S_k(β) ∇p_k − ∇p'_k‖².
# - **Eq. 2, linear blend skinning.** The template's skin weights w^l(v_i) and bone
#   transforms R_l(θ) pose the body: T(θ, v_i) = Σ_l w^l(v_i) R_l(θ) v_i, and
#   M(θ, β) = T(θ, V'(β)) (eq. 3).
# - **Eq. 4, the skeleton follows the shape.** Each joint is stored as mean-value
#   coordinates (MVC) of the template surface, b_j = Σ_i m^j(v_i) v_i, so a reshaped body
#   carries its skeleton along.
# - **Why V'(β) is affine in β.** S(β) is affine in β, and the Poisson solve is *linear* in
#   its right-hand side (the system matrix depends on the template only). So
#   V'(β) = V̄ + Σ_c β_c B_c, where V̄ is the solve of S̄ and B_c the solve of σ_c U_c.
#   scapekit runs one Poisson solve per component at build time; evaluating a body later
#   is a small matrix product, cheap enough for fitting to call thousands of times.
#
# The library does the work; each cell calls one stage and shows what it produced.

# %%
import os
import time

import equinox as eqx
import ipywidgets as widgets
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display
from scipy.spatial.transform import Rotation

from scapekit.assets import euler_xyz_matrix, load_template
from scapekit.database import age_years, synthesize_bodies
from scapekit.geometry import PoissonReconstruction, deformation_gradients, mean_value_coordinates
from scapekit.model import build_model
from scapekit.viz import MeshViewer, plot_bodies

# %% [markdown]
# ## Parameters
#
# The number of synthetic bodies in the database. More bodies give a smoother shape space
# and a more reliable joint correction, at a higher build cost.

# %%
N_BODIES = int(os.environ.get("SCAPEKIT_BODIES", "300"))  # CI sets 60; the full model uses 1000
SEED = 0

# %% [markdown]
# ## 1. The template and its rig
#
# The template X = {V, P, B} is the CC0 MakeHuman base mesh (metres, Y up, facing +Z, soles
# on y = 0) with the `game_engine` skeleton: bone names, a parent per bone, and the
# artists' skin weights w(v_i) (one row per vertex, summing to one). Each bone's *head* is
# its joint. Drag to orbit the view.

# %%
template = load_template()
rig = template.skeleton("game_engine")
template_joints = rig.heads(template.points)

print(f"vertices  |V| = {template.n_verts:,}")
print(f"triangles |P| = {template.n_faces:,}")
print(f"joints    |B| = {rig.n_joints} (root: {rig.bone_names[0]})")
print(f"skin weights: {rig.weights.shape}, {rig.weights.nnz / template.n_verts:.1f} bones per vertex on average")

template_viewer = MeshViewer(template.vertices, template.faces, joints=template_joints,
                             parents=rig.parents, width=420, height=520)
template_viewer

# %% [markdown]
# ## 2. The body database
#
# The paper uses a database of scanned bodies registered to the template. We synthesize
# one instead: MakeHuman macro parameters (gender, age, muscle, weight, height,
# proportions, ethnic mix) and local modifiers are sampled from a seed and blended with
# the CC0 morph targets. Every body has the template's vertex order, and comes with its
# ground-truth joints (the rig's joint cubes move with the skin), which we use in §5.

# %%
tic = time.perf_counter()
database = synthesize_bodies(N_BODIES, seed=SEED, progress=True)
print(f"{database.n_bodies} bodies in {time.perf_counter() - tic:.1f} s: "
      f"vertices {database.vertices.shape}, joints {database.joints.shape}")
print("macro parameters:", ", ".join(database.parameter_names[:9]))


def describe(parameters, vertices):
    """Title line: gender, age (years), height (metres) of one synthetic body."""
    gender, age = parameters[0], parameters[1]
    height = vertices[:, 1].max() - vertices[:, 1].min()
    sex = "male" if gender >= 0.5 else "female"
    return f"{sex} ({gender:.2f})\n{age_years(age):.0f} y, {height:.2f} m"


fig, ax = plt.subplots(figsize=(11, 4.5))
shown = range(5)
plot_bodies(ax, [database.vertices[i] for i in shown], template.faces,
            joints_list=[database.joints[i] for i in shown], parents=rig.parents,
            titles=[describe(database.parameters[i], database.vertices[i]) for i in shown])
plt.show()

# %% [markdown]
# ## 3. Deformation gradients and the Poisson solve (eq. 1)
#
# For triangle k, `deformation_gradients` builds a frame from its two edges and its scaled
# normal, on the template (W_k) and on the body (W'_k), and returns S_k = W'_k W_k⁻¹.
# Three checks make eq. 1 concrete:
#
# 1. the template's gradients relative to itself are identities;
# 2. the Poisson solve of a body's gradients gives the body back (the solve fixes the mesh
#    only up to a translation, so we align centroids before measuring);
# 3. the solve is linear: the gradients halfway between template and body, ½(I + S),
#    reconstruct the vertex average ½(V + U). This is the property that makes V'(β)
#    affine in β.

# %%
V, F = template.vertices, template.faces
body = database.vertices[0]

S_template = deformation_gradients(V, V, F)
S_body = deformation_gradients(V, body, F)
print(f"S_k: {S_body.shape} (one 3x3 per triangle)")
print(f"template vs itself: max |S_k - I| = {np.abs(S_template - np.eye(3)).max():.1e}")

poisson = PoissonReconstruction(V, F)  # factorizes the template's Laplacian once
rebuilt = poisson.solve(S_body, centroid=poisson.centroid(body))
print(f"Poisson(S_body) vs body:          max error = {1e3 * np.abs(rebuilt - body).max():.2e} mm")

halfway = poisson.solve(0.5 * (np.eye(3) + S_body))
average = 0.5 * (V + body)
average = average - poisson.centroid(average)
print(f"Poisson(½(I+S)) vs ½(V+U):        max error = {1e3 * np.abs(halfway - average).max():.2e} mm")

# %% [markdown]
# How far is the body from the template, triangle by triangle? The Frobenius norm
# ‖S_k − I‖ is zero where the body keeps the template's triangle and grows with stretch,
# shear and rotation.

# %%
stretch = np.linalg.norm(S_body - np.eye(3), axis=(1, 2))
print(f"‖S_k − I‖: median {np.median(stretch):.3f}, 99th percentile {np.percentile(stretch, 99):.3f}")

# %% [markdown]
# ## 4. Building the model: PCA of gradients, one Poisson solve per component
#
# `build_model` runs the pipeline of §4.1–4.2 on the database: area-weighted gradient
# features of every body, PCA, the fewest components that explain 99.8 % of the variance,
# the Poisson solves for V̄ and each B_c, and the MVC joints. It returns an immutable
# `ShapeModel`.
#
# On the right, the variance left unexplained: with enough bodies it shows a knee where the
# real modes of body shape end and the small, noisy ones begin.

# %%
model = build_model(database, progress=True)

info = model.info
print(f"{info['n_components']} components explain {100 * info['explained']:.2f} % of the "
      f"gradient variance (threshold {100 * info['explained_threshold']:.1f} %)")
print("timings:", ", ".join(f"{k.removesuffix('_s')} {v:.2f} s" for k, v in info["timings"].items()))
print(f"basis B_c: {model.basis.shape}")

ratio = model.cumulative_explained_variance
ranks = np.arange(1, len(ratio) + 1)
fig, (left, right) = plt.subplots(1, 2, figsize=(11, 3.5))
left.plot(ranks, 100 * ratio, marker=".", lw=1)
left.set(ylabel="cumulative explained variance (%)")
# The tail is easier to read as what is left unexplained, on a log scale.
right.semilogy(ranks[:-1], 100 * (1 - ratio[:-1]), marker=".", lw=1)
right.set(ylabel="unexplained variance (%)")
for ax, threshold in ((left, 100 * info["explained_threshold"]),
                      (right, 100 * (1 - info["explained_threshold"]))):
    ax.axhline(threshold, color="grey", ls="--", lw=0.8)
    ax.axvline(model.n_components, color="tab:red", lw=0.8, label=f"{model.n_components} components kept")
    ax.set(xlabel="number of components")
left.legend(loc="lower right")
fig.suptitle(f"PCA of deformation gradients ({database.n_bodies} bodies)")
plt.show()

# %% [markdown]
# What do the leading components do? Each pair below is V'(β) with one β_c at −3σ and +3σ
# and all others at zero. V'(β) is placed at the database's mean centroid, so short
# bodies float above the floor: that is a translation, which LBS and fitting handle.

# %%
bodies, titles = [], []
for c in range(min(4, model.n_components)):
    for sigma in (-3.0, 3.0):
        beta = np.zeros(model.n_components)
        beta[c] = sigma
        bodies.append(model.body(beta))
        titles.append(f"β{c} = {sigma:+.0f}σ")
fig, ax = plt.subplots(figsize=(12, 3.5))
plot_bodies(ax, bodies, model.faces, titles=titles)
plt.show()

# %% [markdown]
# ## 5. The skeleton follows the shape (eq. 4)
#
# The mean-value coordinates m^j of a joint are weights on *every* template vertex, summing
# to one, with linear precision: Σ_i m^j(v_i) v_i reproduces the joint exactly on the
# template it was computed on.

# %%
mvc = mean_value_coordinates(V, F, template_joints)
print(f"MVC: {mvc.shape}, rows sum to 1 within {np.abs(mvc.sum(axis=1) - 1).max():.1e}")
print(f"Σ m^j(v_i) v_i vs template joints: max error {1e3 * np.abs(mvc @ V - template_joints).max():.1e} mm")

# %% [markdown]
# On a reshaped body, eq. 4 is an approximation: a joint placed as a smooth average of the
# whole surface is pulled by a bigger belly or longer arms, while the artists' joints stay
# put. scapekit keeps eq. 4 (`model.joints(β, corrected=False)`) and adds a correction
# linear in β, learned from the database's true joints (`model.joints(β)`, the default).
#
# We compare both against ground truth for a few database bodies and for fresh bodies the
# model never saw (another seed), using each body's β from `model.project` (its gradients
# projected onto the shape space). V'(β) sits at the database mean centroid, so model and
# truth joints are both measured from their own body's vertex mean. The `surface` column
# is the mean vertex error of V'(β) against the body itself.

# %%
fresh = synthesize_bodies(4, seed=SEED + 1)
cases = [("database", database.vertices[i], database.joints[i]) for i in range(4)]
cases += [("new", fresh.vertices[i], fresh.joints[i]) for i in range(4)]
betas = model.project(np.stack([c[1] for c in cases]))


def mean_mm(a, b):
    return 1e3 * np.linalg.norm(a - b, axis=-1).mean()


print(f"{'body':>4} {'set':>9} {'surface':>9} {'eq. 4 MVC':>10} {'corrected':>10}   (mean error, mm)")
for n, ((kind, true_body, true_joints), beta) in enumerate(zip(cases, betas)):
    model_body = model.body(beta)
    truth = true_joints - true_body.mean(axis=0)
    plain = model.joints(beta, corrected=False) - model_body.mean(axis=0)
    corrected = model.joints(beta) - model_body.mean(axis=0)
    surface = mean_mm(model_body - model_body.mean(axis=0), true_body - true_body.mean(axis=0))
    print(f"{n:>4} {kind:>9} {surface:>9.2f} {mean_mm(plain, truth):>10.2f} {mean_mm(corrected, truth):>10.2f}")

# %% [markdown]
# ## 6. Explore the model: shape sliders and a pose
#
# Four sliders drive β_0 … β_3 (in standard deviations); the fifth blends the body from
# the rest pose towards MakeHuman's T-pose with the JAX model M(θ, β) of eq. 3 (LBS with
# the skeleton of eq. 4). The T-pose is stored as per-bone XYZ Euler angles in each
# bone's frame; we convert them to the axis-angle vectors `MorphableModel` takes, and the
# blend simply scales those vectors (fine for a demo, not a proper rotation
# interpolation).
#
# The viewer is built once; each slider move only replaces its vertex and joint buffers.
# In a headless run (CI, `nbclient`) the widgets do not render, but the callback still
# runs: the cell after this one sets the sliders from Python and checks the buffers.

# %%
jax_model = model.to_jax()
posed = eqx.filter_jit(jax_model)  # (pose (n_joints, 3), β) -> (vertices, joints)

t_pose = np.zeros((model.n_joints, 3))
for bone, angles in template.poses["t-pose"]["bone_rotations_euler_xyz"].items():
    t_pose[model.bone_names.index(bone)] = Rotation.from_matrix(euler_xyz_matrix(angles)).as_rotvec()

shape_sliders = [widgets.FloatSlider(value=0.0, min=-3.0, max=3.0, step=0.1, description=f"β{c} (σ)")
                 for c in range(min(4, model.n_components))]
pose_slider = widgets.FloatSlider(value=0.0, min=0.0, max=1.0, step=0.05, description="T-pose")

viewer = MeshViewer(model.body(), model.faces, joints=model.joints(), parents=model.parents,
                    width=480, height=560)


def current_beta():
    beta = np.zeros(model.n_components)
    beta[: len(shape_sliders)] = [s.value for s in shape_sliders]
    return beta


def on_change(change=None):
    beta = current_beta()
    if pose_slider.value == 0.0:
        vertices, joints = model.body(beta), model.joints(beta)
    else:
        vertices, joints = posed(jnp.asarray(pose_slider.value * t_pose, jnp.float32),
                                 jnp.asarray(beta, jnp.float32))
    viewer.update(vertices=np.asarray(vertices), joints=np.asarray(joints))


for s in [*shape_sliders, pose_slider]:
    s.observe(on_change, names="value")

display(widgets.HBox([widgets.VBox([*shape_sliders, pose_slider]), viewer.widget]))

# %% [markdown]
# Move the sliders from Python, as a student would by hand. Each assignment fires
# `on_change`; the viewer's position buffer must then hold V'(β), and after the T-pose
# assignment the JAX model's posed body (the first call also compiles it).

# %%
shape_sliders[0].value = 2.0
shape_sliders[1].value = -1.5
beta = current_beta()
shown = viewer.geometry.attributes["position"].array
print(f"β = {np.round(beta[:4], 2)}: buffer matches V'(β) within "
      f"{1e3 * np.abs(shown - model.body(beta)).max():.1e} mm (float32 buffer)")
assert np.allclose(shown, model.body(beta), atol=1e-5)

tic = time.perf_counter()
pose_slider.value = 1.0
print(f"T-pose (JAX compile + first evaluation): {time.perf_counter() - tic:.2f} s")
tic = time.perf_counter()
pose_slider.value = 0.95
print(f"T-pose, next slider step: {1e3 * (time.perf_counter() - tic):.1f} ms")
pose_slider.value = 1.0
arm_span = np.ptp(viewer.geometry.attributes["position"].array[:, 0])
print(f"arm span in the T-pose: {arm_span:.2f} m (rest pose {np.ptp(model.body(beta)[:, 0]):.2f} m)")

# %% [markdown]
# ## Exercise
#
# 1. **Which component is height?** For each c, compute the height (y extent) of
#    `model.body(β)` with β_c = +1σ and all others zero. Which components change height
#    most, and do they also change girth? Compare with the −3σ/+3σ figure in §4.
# 2. **Is V'(β) really affine?** Check numerically that
#    `model.body(a + b) − model.body(0) == (model.body(a) − model.body(0)) + (model.body(b) − model.body(0))`
#    for two random β. Which step of the pipeline would break this if it were not linear?
# 3. **Where does eq. 4 go wrong?** For the fresh bodies of §5, print the error of
#    `model.joints(β, corrected=False)` per bone (`model.bone_names`). Which joints does the
#    whole-surface average pull furthest, and why?
# 4. **Rebuild with fewer bodies** (`synthesize_bodies(30)`): how many components does
#    99.8 % need, and what happens to the `new` rows of the §5 table?
#
# ## Something to look at
#
# The viewer above now shows β_0 = +2σ, β_1 = −1.5σ in the T-pose; drag the sliders to
# explore. Below, the same T-pose on five shapes along β_0, from −2σ to +2σ: the skeleton
# is carried by eq. 4 (plus its correction) and the skin follows it by eq. 2.

# %%
lineup, lineup_joints, lineup_titles = [], [], []
pose = jnp.asarray(t_pose, jnp.float32)
for sigma in (-2.0, -1.0, 0.0, 1.0, 2.0):
    beta = np.zeros(model.n_components)
    beta[0] = sigma
    vertices, joints = posed(pose, jnp.asarray(beta, jnp.float32))
    lineup.append(np.asarray(vertices))
    lineup_joints.append(np.asarray(joints))
    lineup_titles.append(f"β0 = {sigma:g}σ")
fig, ax = plt.subplots(figsize=(13, 3.5))
plot_bodies(ax, lineup, model.faces, joints_list=lineup_joints, parents=model.parents,
            titles=lineup_titles)
plt.show()

# %% [markdown] tags=["solution"]
# ## Solutions
#
# *For the instructor.* The cells below are tagged `solution` and collapsed. `scapekit lab`
# leaves them out of the students' copies; `scapekit lab FOLDER --solutions` hands them out
# in `FOLDER/solutions/`. The test suite runs them, so they keep working with the library.
#
# **1. Which component is height?** Each component's +1σ body against the mean body: its
# height, and the girth of the waist band (an ellipse through the band's width and depth).
# PCA finds the directions in which the database varies most, not named attributes, so the
# leading components mix height with build; that is why notebook 05 regresses the
# attributes on β instead of reading them off single components.

# %% tags=["solution"] jupyter={"source_hidden": true}
def height_and_waist(vertices):
    """Height (y extent) and the girth of the band at 58–62 % of it (Ramanujan's ellipse), m."""
    y = vertices[:, 1]
    low, height = y.min(), np.ptp(y)
    band = vertices[(y > low + 0.58 * height) & (y < low + 0.62 * height)]
    a, b = np.ptp(band[:, 0]) / 2, np.ptp(band[:, 2]) / 2
    return height, np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))


h0, w0 = height_and_waist(model.body())
changes = []
for c in range(model.n_components):
    beta = np.zeros(model.n_components)
    beta[c] = 1.0
    h, w = height_and_waist(model.body(beta))
    changes.append((c, 100 * (h - h0), 100 * (w - w0)))
print("β_c = +1σ    Δheight (cm)   Δwaist girth (cm)")
for c, dh, dw in sorted(changes, key=lambda r: -abs(r[1]))[:5]:
    print(f"  β{c:<9d} {dh:+10.2f}   {dw:+14.2f}")

# %% [markdown] tags=["solution"]
# **2. Is V'(β) really affine?** Yes, to rounding: `model.body(β)` is V̄ + Σ_c β_c B_c. It is
# the Poisson solve of eq. 1 that makes it so — its system matrix depends on the template
# only, so the solve is linear in the gradients, and the gradients S(β) are affine in β. A
# step that is not linear in S (SCAPE's own per-triangle rotations, a polar decomposition, a
# normalisation of the gradients) would break it, and with it the cheap evaluation fitting
# relies on.

# %% tags=["solution"] jupyter={"source_hidden": true}
rng = np.random.default_rng(1)
a, b = rng.normal(size=(2, model.n_components))
zero = model.body(np.zeros(model.n_components))
gap = (model.body(a + b) - zero) - ((model.body(a) - zero) + (model.body(b) - zero))
print(f"max |V'(a+b) − V'(0) − (V'(a) − V'(0)) − (V'(b) − V'(0))| = {1e3 * np.abs(gap).max():.2e} mm")
assert np.abs(gap).max() < 1e-5  # metres: float32 rounding, nothing more

# %% [markdown] tags=["solution"]
# **3. Where does eq. 4 go wrong?** Per bone, the mean error over the four fresh bodies of
# §5, uncorrected (eq. 4) and corrected. A joint's mean-value coordinates weigh the whole
# surface, most heavily the part nearest the joint but never nothing elsewhere; when a body
# changes shape unevenly (a bigger belly, longer legs) the far surface pulls the joint
# along. The bones at the top of the list are the ones the learned correction has the most
# to undo.

# %% tags=["solution"] jupyter={"source_hidden": true}
plain_err = np.zeros(model.n_joints)
fixed_err = np.zeros(model.n_joints)
new_cases = [(c, beta) for c, beta in zip(cases, betas) if c[0] == "new"]
for (_, true_body, true_joints), beta in new_cases:
    model_body = model.body(beta)
    truth = true_joints - true_body.mean(axis=0)
    plain_err += 1e3 * np.linalg.norm(model.joints(beta, corrected=False) - model_body.mean(axis=0) - truth, axis=1)
    fixed_err += 1e3 * np.linalg.norm(model.joints(beta) - model_body.mean(axis=0) - truth, axis=1)
plain_err /= len(new_cases)
fixed_err /= len(new_cases)
print(f"{'bone':16s} {'eq. 4':>8s} {'corrected':>10s}   (mean error over the new bodies, mm)")
for j in np.argsort(-plain_err)[:8]:
    print(f"{model.bone_names[j]:16s} {plain_err[j]:8.1f} {fixed_err[j]:10.1f}")

# %% [markdown] tags=["solution"]
# **4. Rebuild with fewer bodies.** Thirty bodies span at most 29 directions, so the
# threshold is met with fewer components, and the shape space is poorer: the `new` bodies'
# surface error grows, and the joint correction, learned from 30 examples, helps less.

# %% tags=["solution"] jupyter={"source_hidden": true}
small = build_model(synthesize_bodies(30, seed=SEED))
print(f"30 bodies: {small.n_components} components for {100 * small.info['explained']:.2f} % "
      f"(the {database.n_bodies}-body model: {model.n_components})")
print(f"{'body':>4} {'surface':>9} {'eq. 4 MVC':>10} {'corrected':>10}   (new bodies, mean error, mm)")
small_betas = small.project(np.stack([c[1] for c, _ in new_cases]))
for n, ((_, true_body, true_joints), beta) in enumerate(zip([c for c, _ in new_cases], small_betas)):
    model_body = small.body(beta)
    truth = true_joints - true_body.mean(axis=0)
    plain = small.joints(beta, corrected=False) - model_body.mean(axis=0)
    corrected = small.joints(beta) - model_body.mean(axis=0)
    surface = mean_mm(model_body - model_body.mean(axis=0), true_body - true_body.mean(axis=0))
    print(f"{n:>4} {surface:>9.2f} {mean_mm(plain, truth):>10.2f} {mean_mm(corrected, truth):>10.2f}")

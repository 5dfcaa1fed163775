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
# # 02 — Fitting the model to a scan
#
# This lab fits the morphable model of notebook 01 to a raw body scan, as in §4.3 of Feng,
# Casas & Shapiro, *Avatar Reshaping and Automatic Rigging Using a Deformable Model*. The
# fitted body M' = M(θ', β') is what the later stages use to reshape and rig the scan. By
# the end you should be able to say:
#
# - **Why no landmarks are needed.** The scan Y = {Z, F} has its own vertices and
#   triangles, with no point known to match any template vertex. The fit starts from a
#   pose guessed from the scan alone (here, its shoulder line and arm span; in the paper,
#   a Pinocchio skeleton) and finds its own correspondences, ICP-style, round after round.
# - **Eq. 5.** argmin_{θ,β} Σ_{(a,b)∈C} ‖T(θ, v'_a(β)) − z_b‖²: the posed model vertex a
#   should land on its scan partner b, for every pair in the current pair set C.
# - **Nearest *compatible* pairs, both ways.** Each model vertex is paired with its nearest
#   scan point and each scan point with its nearest model vertex, but only when their
#   normals agree (within 60°), so the front of an arm never pairs with the chest beside it.
#   Pairing both ways means a hole in the scan cannot pull the model in, and extra scan
#   geometry cannot be ignored.
# - **A random tenth per round (Masuda et al. 1996).** Each round draws a fresh random
#   tenth of the points, which keeps each solve small and shakes the fit out of the local
#   minimum one fixed pair set would hold it in.
# - **Pose and shape in alternation.** For fixed β the pose step is a nonlinear least
#   squares in θ (Levenberg–Marquardt). For fixed θ the shape step is *linear* in β: the
#   bone rotations do not depend on β, and the rest body V'(β) and its joints are affine in
#   β (notebook 01), so every posed vertex T(θ, v'_a(β)) is affine in β and eq. 5 is an
#   ordinary linear least squares, solved in one step.
#
# We fit a *synthetic* scan, so every answer is known and the fit can be graded.

# %%
import os
import tempfile
import time
from pathlib import Path

import ipywidgets as widgets
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display
from scipy.spatial.transform import Rotation

from scapekit.assets import load_template
from scapekit.fit import FitOptions, fit_scan
from scapekit.model import load_or_build_model
from scapekit.scan import load_scan
from scapekit.synthetic import make_synthetic_scan
from scapekit.viz import MeshViewer, plot_bodies
from scapekit.viz.render import view_basis

# %% [markdown]
# ## Parameters
#
# The model's database size (as in notebook 01), the scan's resolution, and the most ICP
# rounds the fit may take.

# %%
N_BODIES = int(os.environ.get("SCAPEKIT_BODIES", "1000"))  # CI sets 60
SMALL = N_BODIES < 200  # a CI-sized run
# The paper's scans have ~100K vertices. A CI run keeps the scan at 20K: the fit's cost per
# round does not depend on it (a fixed number of pairs), but making, loading and measuring
# the scan does.
SCAN_VERTS = int(os.environ.get("SCAPEKIT_SCAN_VERTS", "20000" if SMALL else "100000"))
MAX_ROUNDS = int(os.environ.get("SCAPEKIT_MAX_ROUNDS", "6" if SMALL else "24"))
SCAN_SEED = 1001  # seeds >= 1000 are held out of the model's database (seed 0)

# %% [markdown]
# ## 1. A scan with a known answer
#
# `make_synthetic_scan` poses a fresh MakeHuman body (a random mild pose: bent elbows and
# knees, turned head), re-meshes its surface with new vertices and triangles, adds 1 mm of
# noise, cuts two holes and the soles, turns it by a random yaw, and stores it Z up in
# millimetres, as many scanners do. We write it to a PLY file and read it back with
# `load_scan`, which sees only the file.

# %%
tic = time.perf_counter()
syn = make_synthetic_scan(SCAN_SEED, pose="mild", target_verts=SCAN_VERTS, noise_mm=1.0,
                          holes=2, crop_soles_mm=10, units="mm", up="z")
path = syn.write(Path(tempfile.mkdtemp(prefix="scapekit-02-")) / "scan.ply")
print(f"made {syn.description} in {time.perf_counter() - tic:.1f} s")

scan = load_scan(path)
print(f"loaded {path.name}: {scan.n_scan_verts:,} vertices, {scan.n_scan_faces:,} triangles")
print(f"  units {scan.units!r} ({scan.detected['units']}), up {scan.up!r} ({scan.detected['up']}, "
      f"feet/head end spread ratio {scan.detected['end_spread_ratio']:.2f})")
print(f"  height {scan.height:.3f} m; file extents {np.round(scan.detected['extents'], 1)} {scan.units}")
print(f"truth: units {syn.units!r}, up {syn.up!r}, "
      f"yaw {np.degrees(syn.yaw):.1f}° (the loader does not look for it)")

# %% [markdown]
# The loader stood the scan up (metres, Y up, soles on y = 0) but left its yaw alone: seen
# from where the model's front (+Z) and side (+X, the body's left) views look, it is turned
# by an angle nobody told us.

# %%
fig, (front, side) = plt.subplots(1, 2, figsize=(7, 4.5))
plot_bodies(front, scan.vertices, scan.faces, titles=["scan, model front view"])
plot_bodies(side, scan.vertices, scan.faces, view="side", titles=["scan, model side view"])
plt.show()

# %% [markdown]
# ## 2. The model and the initial pose
#
# We load (or build and cache) the model of notebook 01, then make the starting guesses.
# The fit reads the scan's **shoulder line** as the widest horizontal direction of the band
# between 60 % and 85 % of its height, and turns the model so its left–right axis lies
# along it. That fixes the facing only up to 180°, so both are tried. The arms may hang
# (the template's rest A-pose) or spread (a T-pose); the arm span along the shoulder line
# decides, and both are tried when it is ambiguous. Each hypothesis starts with the mean
# shape at scale 1 (β explains height), placed at the centre of the scan's *surface*: the mean
# of the 2 cm cells it occupies, for the scan and the model alike. The plain vertex mean will
# not do — a third of the template's vertices are on its head, so its vertex mean sits
# ~15 cm higher on the body than a scan's, and fits started that low converged slowly into
# bodies whose knees and elbows were centimetres off.
#
# This is the one cell of the notebook that reaches into the library's internals
# (`shoulder_yaws`), to draw the four candidates before the fit picks one. To compare them
# with the scan we turn everything back by the first yaw, so the shoulder line runs along
# X: the front view shows the arms, the side view which way each candidate faces (the view
# looks at the body's left side, so a body facing +Z faces the viewer's left).

# %%
model = load_or_build_model(N_BODIES, progress=True)
print(f"model: {model.n_components} shape components, {model.n_joints} joints")

from scapekit.fit.initial_pose import shoulder_yaws  # noqa: E402  (internal: the facing hypotheses)
from scapekit.fit.solver import POSE_BONES, initial_params, posed_model  # noqa: E402

jax_model = model.to_jax()
names = list(model.bone_names)
pose_index = jnp.asarray([names.index(b) for b in POSE_BONES if b in names])
t_pose = load_template().pose_axis_angles("t-pose", model.skeleton)[np.asarray(pose_index)]
scale = scan.height / np.ptp(model.body()[:, 1])
yaws = shoulder_yaws(scan.vertices)


def turn_about_y(points, angle):
    """Points (n, 3) turned about +Y by ``angle`` radians (counter-clockwise seen from above)."""
    return np.asarray(points) @ Rotation.from_rotvec([0.0, angle, 0.0]).as_matrix().T



candidates, titles = [], []
for yaw in yaws:
    for arms, pose in (("rest", None), ("t-pose", t_pose)):
        params = initial_params(jax_model, len(pose_index), yaw=yaw, scale=scale, pose=pose,
                                dtype=jax_model.mean_vertices.dtype)
        vertices = np.asarray(posed_model(jax_model, pose_index, params)[0], dtype=float)
        vertices += scan.vertices.mean(axis=0) - vertices.mean(axis=0)
        candidates.append(turn_about_y(vertices, -yaws[0]))
        titles.append(f"yaw {np.degrees(yaw):.0f}°\n{arms}")
scan_squared = turn_about_y(scan.vertices, -yaws[0])  # shoulder line onto X

fig, axes = plt.subplots(2, 2, figsize=(12, 7), gridspec_kw={"width_ratios": [1, 4]})
for row, view in enumerate(("front", "side")):
    plot_bodies(axes[row, 1], candidates, model.faces, view=view, titles=titles)
    plot_bodies(axes[row, 0], scan_squared, scan.faces, view=view, titles=[f"scan ({view})"])
    # one slot of the candidates' axes, so the scan is drawn at their scale
    lo, hi = axes[row, 1].get_xlim()
    slot = (hi - lo) / len(candidates)
    axes[row, 0].set(xlim=(-slot / 2, slot / 2), ylim=axes[row, 1].get_ylim())
fig.suptitle(f"initial hypotheses: shoulder line at yaw {np.degrees(yaws[0]):.1f}° or "
             f"{np.degrees(yaws[1]):.1f}°")
plt.show()

# %% [markdown]
# ## 3. The fit
#
# `fit_scan` runs the whole of §4.3: a few pose-only rounds per hypothesis, the best one
# kept (mean robust pair distance over the share of pairs that are compatible), then rounds
# of *pairs → pose step → shape step* until the mean pair distance stops improving (after
# at least `min_rounds`) or `max_rounds` is reached. The pair set has a fixed size, padded
# when a tenth holds fewer points, so the solvers see the same shapes every round and every
# scan. The first call compiles the JAX solvers (several seconds on a CPU; the compiled
# programs are cached on disk).

# %%
options = FitOptions(max_rounds=MAX_ROUNDS, min_rounds=min(8, MAX_ROUNDS))
print(f"pairs per round: {options.n_model_pairs} model→scan + {options.n_scan_pairs} scan→model, "
      f"from a fresh random {options.fraction:.0%} of each side, normals within {options.max_angle:g}°")
tic = time.perf_counter()
fit = fit_scan(scan, model, options=options, progress=True)
print(f"fit in {time.perf_counter() - tic:.1f} s: {fit.info['rounds']} rounds, "
      f"hypotheses {fit.info['hypothesis_s']:.1f} s, rounds {fit.info['fit_s']:.1f} s")
print(fit.summary())

# %% [markdown]
# Which hypothesis won, and was it right? The truth's yaw in the loaded frame is the turn
# that takes the synthetic body's model frame (facing +Z) through the file into the scan's
# frame; the fit's is the yaw of its global rotation (which also absorbs a little of the
# spine's and pelvis's tilt).

# %%
for h in (h for h in fit.history if h["stage"] == "hypothesis"):
    print(f"  tried yaw {h['yaw_deg']:7.1f}°, arms {h['arms']:7s}: {h['mean_pair_mm']:5.1f} mm mean pair "
          f"distance, {100 * h['compatible']:.0f}% compatible")
print(f"chosen: yaw {fit.info['yaw_deg']:.1f}°, arms {fit.info['arms']}")


def yaw_of(matrix):
    """Angle about +Y (degrees) of a linear map's image of the X axis."""
    return np.degrees(np.arctan2(-matrix[2, 0], matrix[0, 0]))


origin = scan.frame.to_model(syn.model_to_file(np.zeros((1, 3))))
# columns: where the truth's x, y, z axes land in the loaded scan's frame
truth_to_scan = (scan.frame.to_model(syn.model_to_file(np.eye(3))) - origin).T
true_yaw, fit_yaw = yaw_of(truth_to_scan), yaw_of(fit.rotation)
print(f"true yaw {true_yaw:.1f}°, fitted global rotation yaw {fit_yaw:.1f}° "
      f"(off by {(fit_yaw - true_yaw + 180) % 360 - 180:+.1f}°)")

# %% [markdown]
# The round history: the mean (robustly weighted) distance of each round's pairs, and the
# share of pairs that were compatible. The hypothesis trials are on the left (the chosen one
# in blue). The curve is
# not monotone: every round measures a fresh random tenth of the points.

# %%
trials = [h for h in fit.history if h["stage"] == "hypothesis"]
rounds = [h for h in fit.history if h["stage"] == "fit"]
fig, (left, right) = plt.subplots(1, 2, figsize=(11, 3.5), gridspec_kw={"width_ratios": [1, 3]})
chosen = [(h["yaw_deg"], h["arms"]) == (fit.info["yaw_deg"], fit.info["arms"]) for h in trials]
left.bar(range(len(trials)), [h["mean_pair_mm"] for h in trials],
         color=["tab:blue" if c else "tab:grey" for c in chosen])
left.set_xticks(range(len(trials)), [f"{h['yaw_deg']:.0f}°\n{h['arms']}" for h in trials], fontsize=8)
left.set(ylabel="mean pair distance (mm)", title="hypotheses")
x = [h["round"] + 1 for h in rounds]
right.plot(x, [h["mean_pair_mm"] for h in rounds], marker="o", label="mean pair distance")
right.set(xlabel="round", ylabel="mean pair distance (mm)", title="pose / shape rounds")
right.xaxis.get_major_locator().set_params(integer=True)
share = right.twinx()
share.plot(x, [100 * h["compatible"] for h in rounds], marker=".", color="tab:orange", label="compatible")
share.set_ylabel("compatible pairs (%)", color="tab:orange")
plt.show()

# %% [markdown]
# ## 4. What the fit produced
#
# `Fit` records M' (`vertices`), its skeleton (`joints`), θ' (`pose`), β' (`betas`) and
# the global similarity (`scale`, `rotation`, `translation`) in the scan's model frame. The
# JAX model of notebook 01 rebuilds M' from them, and with θ' fixed M(θ', β) is affine in
# β: the property that makes the shape step a linear solve. It is not linear in θ.

# %%
def posed(pose, betas):
    """M(θ, β) of notebook 01 (rest placement, no global similarity), as float64 NumPy."""
    dtype = jax_model.mean_vertices.dtype
    return np.asarray(jax_model(jnp.asarray(pose, dtype), jnp.asarray(betas, dtype))[0], dtype=float)


rebuilt = fit.scale * posed(fit.pose, fit.betas) @ fit.rotation.T + fit.translation
print(f"M(θ', β') placed vs fit.vertices: max {1e3 * np.abs(rebuilt - fit.vertices).max():.2f} mm")
print(f"β' (σ): {np.round(fit.betas[:6], 2)} ..., largest |β'| {np.abs(fit.betas).max():.2f}; "
      f"scale {fit.scale:.3f}")

rng = np.random.default_rng(0)
a, b = rng.normal(size=(2, model.n_components))
zero = posed(fit.pose, 0 * a)
gap = (posed(fit.pose, a + b) - zero) - ((posed(fit.pose, a) - zero) + (posed(fit.pose, b) - zero))
print(f"fixed θ': M(a+b) − M(0) vs the sum of the parts: max {1e3 * np.abs(gap).max():.3f} mm (float32)")
rest = posed(0 * fit.pose, fit.betas)
gap = (posed(2 * fit.pose, fit.betas) - rest) - 2 * (posed(fit.pose, fit.betas) - rest)
print(f"fixed β': M(2θ') − M(0) vs twice M(θ') − M(0): max {1e3 * np.abs(gap).max():.0f} mm")

# %% [markdown]
# Where does the fitted body miss the scan? Left: the scan coloured by `fit.residuals`, the
# distance from each scan vertex to the surface of M' (black 0 mm, yellow 10 mm and more).
# Right: M' with the skeleton the fit carries along (eq. 4). Drag to orbit.

# %%
residual_view = MeshViewer(scan.vertices, scan.faces, width=380, height=500)
residual_view.set_scalar(1000 * fit.residuals, cmap="magma", vmin=0, vmax=10)
fitted_view = MeshViewer(fit.vertices, model.faces, joints=fit.joints, parents=model.parents,
                         width=380, height=500)
display(widgets.HBox([residual_view.widget, fitted_view.widget]))
mm = 1000 * fit.residuals
print("scan vertices within 2 / 5 / 10 mm of M': "
      + " / ".join(f"{100 * np.mean(mm < t):.1f}%" for t in (2, 5, 10)))

# %% [markdown]
# ### Skin, garment or hair
#
# Clothed people are scanned in their clothes, and the body is *inside* them (Bălan & Black
# 2008; Zhang et al. 2017, BUFF). The fit labels every scan vertex (`fit.scan_labels`: 0 skin,
# 1 garment, 2 hair) from its signed distance to M' — farther than 8 mm outside it is cloth,
# and so is the region around such cloth farther than 6 mm out (a hysteresis), made coherent
# over the scan's edges; cloth on the head is hair — and from round
# `label_from` on it weights the pairs on cloth asymmetrically: cloth outside the body pulls
# it out weakly, the body poking through the cloth is pushed back strongly, skin stays
# symmetric. The verdict says `passed with clothing` and where (`fit.quality["garments"]`).
# This scan is bare, so it should be skin throughout. Below it, the same fit labels a
# pretend loose shirt — the scan's torso pushed out by 25 mm — without refitting.

# %%
from scapekit.fit.labels import LABEL_NAMES, describe_garments, label_scan, signed_offsets  # noqa: E402
from scapekit.geometry import vertex_normals  # noqa: E402

label_colors = np.array([[0.86, 0.70, 0.60], [0.25, 0.42, 0.75], [0.35, 0.22, 0.12]])  # skin, garment, hair
print(f"verdict: {fit.verdict}; labels: "
      + ", ".join(f"{name} {100 * np.mean(fit.scan_labels == k):.1f}%" for k, name in enumerate(LABEL_NAMES)))
offsets, _, nearest = signed_offsets(scan.vertices, fit.vertices, vertex_normals(fit.vertices, model.faces))
torso = np.asarray(model.weights)[nearest][:, [names.index(b) for b in ("spine_01", "spine_02", "spine_03")]].sum(1) > 0.5
shirt = scan.vertices + vertex_normals(scan.vertices, scan.faces) * (0.025 * torso)[:, None]
offsets, _, nearest = signed_offsets(shirt, fit.vertices, vertex_normals(fit.vertices, model.faces))
shirt_labels = label_scan(shirt, offsets, nearest, model.weights, model.bone_names, faces=scan.faces)
print("pretend shirt: " + ", ".join(f"{name} {100 * np.mean(shirt_labels == k):.1f}%"
                                    for k, name in enumerate(LABEL_NAMES))
      + f"; found on: {', '.join(describe_garments(shirt_labels, nearest, model.weights, model.bone_names))}")
display(widgets.HBox([MeshViewer(scan.vertices, scan.faces, colors=label_colors[fit.scan_labels],
                                 width=380, height=500).widget,
                      MeshViewer(shirt, scan.faces, colors=label_colors[shirt_labels], width=380, height=500).widget]))

# %% [markdown]
# ## 5. Grading against the truth
#
# The synthetic scan knows its posed joints and its posed body *in the template's vertex
# order*, both in the synthetic model frame. Through the file (`syn.model_to_file`) and the
# loader (`scan.frame.to_model`) they land in the frame the fit worked in.
#
# We grade the joints in three groups. The **fingers** are not posed (a scan rarely
# resolves them): they ride on the hand, at the end of the arm's lever, so their error
# mostly repeats the hand's and the wrist's twist, magnified; they are reported apart.
# **Root** is left out: it is a skinless bone on the floor that no surface locates. The
# **body** joints are all the others (`fit.info["pose_bones"]` lists those the fit
# rotates; the rest, like the pelvis, move with their parents and their shape). Because M' shares the truth's vertex
# order, we can also measure the correspondence itself, vertex to vertex, which is stricter
# than the surface distance (a vertex may slide along the surface and still lie on it).

# %%
true_joints = scan.frame.to_model(syn.model_to_file(syn.true_joints))
true_body = scan.frame.to_model(syn.model_to_file(syn.true_vertices_model_frame))
error = 1000 * np.linalg.norm(fit.joints - true_joints, axis=1)
fingers = [i for i, n in enumerate(names)
           if n.split("_")[0] in ("thumb", "index", "middle", "ring", "pinky")]
body = [i for i, n in enumerate(names) if i not in fingers and n != "Root"]
print(f"body joints ({len(body)}):    mean {error[body].mean():5.1f} mm, max {error[body].max():5.1f} mm")
print(f"finger joints ({len(fingers)}): mean {error[fingers].mean():5.1f} mm")
print(f"Root:                {error[names.index('Root')]:5.1f} mm (not graded)")
worst = sorted(body, key=lambda i: -error[i])[:5]
print("worst body joints:", ", ".join(f"{names[i]} {error[i]:.0f} mm" for i in worst))
vertex_error = 1000 * np.linalg.norm(fit.vertices - true_body, axis=1)
print(f"M' vs the true body, vertex to vertex: mean {vertex_error.mean():.1f} mm, "
      f"95th percentile {np.percentile(vertex_error, 95):.1f} mm")

# %% [markdown]
# Side by side, turned by the fitted yaw so that both face the camera: the true posed body
# with its true skeleton, and M' with the fitted one.

# %%
def face_camera(points):
    """Model-frame points turned by minus the fitted yaw, so M' faces +Z (the front view)."""
    return turn_about_y(points, -np.radians(fit_yaw))


fig, ax = plt.subplots(figsize=(6, 4.5))
plot_bodies(ax, [face_camera(true_body), face_camera(fit.vertices)], model.faces,
            joints_list=[face_camera(true_joints), face_camera(fit.joints)],
            parents=model.parents, titles=["truth", f"fit ({fit.info['rounds']} rounds)"])
plt.show()

# %% [markdown]
# ## Exercise
#
# 1. **Compatibility matters.** Refit with `FitOptions(max_angle=180.0)`, which accepts
#    every nearest pair whatever its normals. Compare the history plot, the residual map
#    (arms against the chest, the inner thighs) and the joint errors of §5.
# 2. **A T-posed scan.** Make the scan with `pose="t-pose"`. Which hypotheses does the fit
#    try, and which wins? What goes wrong with `FitOptions(hypotheses=("rest",))`?
# 3. **The shape prior.** `FitOptions(weights=FitWeights(betas=0.3))` (from `scapekit.fit`)
#    holds β closer to the mean body, `betas=3.0` lets it roam. How do the residuals, the
#    largest |β'| and the vertex-to-vertex error of §5 move? Why can the residuals improve
#    while the correspondence gets worse?
# 4. **Harder scans.** Raise `noise_mm` to 5 and `holes` to 10. Which numbers of §5 suffer
#    most? Then try `units="cm"` and `up="y"`: nothing downstream should notice.
# 5. **Watch it converge.** `fit.history` keeps the score of each round but not its
#    parameters. Write a loop over `FitOptions(max_rounds=r, min_rounds=r)` for r = 1, 2, 4, 8
#    and draw the fitted bodies side by side with `plot_bodies` (same seed, so the first
#    rounds are the same).
#
# ## Something to look at
#
# The two viewers of §4: orbit the residual map and find where the scan is far from M'
# (the holes are simply missing surface; the hands and the cut soles of the feet are
# the usual suspects), then compare that spot on M' and its skeleton. Below, the same in a
# static picture, turned to face the camera as above: M' shaded, and over it every scan
# vertex farther than 5 mm from M', coloured by that distance.

# %%
far = mm > 5
fig, axes = plt.subplots(1, 2, figsize=(8, 5))
for ax, view in zip(axes, ("front", "side")):
    plot_bodies(ax, face_camera(fit.vertices), model.faces, view=view)
    screen_right = view_basis(view)[0]  # the view table plot_bodies draws with
    fitted = face_camera(fit.vertices) @ screen_right
    shift = 0.5 * (fitted.max() + fitted.min())  # plot_bodies centres each body in its slot
    points = face_camera(scan.vertices[far])
    dots = ax.scatter(points @ screen_right - shift, points[:, 1], c=mm[far], s=1,
                      cmap="magma", vmin=0, vmax=10, zorder=5)
    ax.set_title(f"{view}: {100 * far.mean():.1f}% of the scan > 5 mm from M'", fontsize=9)
fig.colorbar(dots, ax=axes, shrink=0.6, label="scan to M' (mm)")
plt.show()

# %% [markdown] tags=["solution"]
# ## Solutions
#
# *For the instructor.* The cells below are tagged `solution` and collapsed. `scapekit lab`
# leaves them out of the students' copies; `scapekit lab FOLDER --solutions` hands them out
# in `FOLDER/solutions/`. The test suite runs them, so they keep working with the library.
#
# Every exercise refits, so first one helper that grades a fit against its synthetic truth
# as §5 does, and one that makes, writes and loads a scan like §1's.

# %% tags=["solution"] jupyter={"source_hidden": true}
import dataclasses  # noqa: E402

from scapekit.fit import FitWeights  # noqa: E402

scratch = Path(tempfile.mkdtemp(prefix="scapekit-02-solutions-"))


def scan_like(**changes):
    """§1's synthetic scan with some of its settings changed; (truth, loaded scan)."""
    settings = dict(pose="mild", target_verts=SCAN_VERTS, noise_mm=1.0, holes=2, crop_soles_mm=10,
                    units="mm", up="z") | changes
    truth = make_synthetic_scan(SCAN_SEED, **settings)
    return truth, load_scan(truth.write(scratch / f"scan-{len(list(scratch.iterdir()))}.ply"))


def grade(f, loaded=None, truth=None):
    """§5's numbers for fit ``f`` of ``loaded`` (default: this notebook's scan), in mm."""
    loaded = scan if loaded is None else loaded
    truth = syn if truth is None else truth
    joints = loaded.frame.to_model(truth.model_to_file(truth.true_joints))
    vertices = loaded.frame.to_model(truth.model_to_file(truth.true_vertices_model_frame))
    return {"body joints": 1000 * np.linalg.norm(f.joints - joints, axis=1)[body].mean(),
            "vertex to vertex": 1000 * np.linalg.norm(f.vertices - vertices, axis=1).mean(),
            "scan residual": 1000 * f.residuals.mean(),
            "largest |β'|": np.abs(f.betas).max()}


def table(fits):
    """One row per named fit: the grades (mm; |β'| in σ)."""
    keys = list(grade(fit))
    print(f"{'':24s}" + "".join(f"{k:>18s}" for k in keys))
    for name, (f, loaded, truth) in fits.items():
        g = grade(f, loaded, truth)
        print(f"{name:24s}" + "".join(f"{g[k]:18.2f}" for k in keys))


# %% [markdown] tags=["solution"]
# **1. Compatibility matters.** With every normal accepted, a model vertex on the inner arm
# pairs with the chest beside it and an inner thigh with the other thigh: those pairs pull
# the limbs inwards. The history starts lower (more, closer pairs — all "compatible") but
# the joints of §5, which the surface distance does not see, are what to compare.

# %% tags=["solution"] jupyter={"source_hidden": true}
any_angle = fit_scan(scan, model, options=dataclasses.replace(options, max_angle=180.0))
table({"normals within 60°": (fit, scan, syn), "any normal": (any_angle, scan, syn)})
fig, ax = plt.subplots(figsize=(7, 3))
for f, label in ((fit, "normals within 60°"), (any_angle, "any normal")):
    rounds_ = [h for h in f.history if h["stage"] == "fit"]
    ax.plot([h["round"] + 1 for h in rounds_], [h["mean_pair_mm"] for h in rounds_], marker="o", label=label)
ax.set(xlabel="round", ylabel="mean pair distance (mm)")
ax.legend()
plt.show()

# %% [markdown] tags=["solution"]
# **2. A T-posed scan.** The arm span along the shoulder line is wide, so the fit tries (or
# goes straight to) the T-pose start. With `hypotheses=("rest",)` it must swing the arms
# up from the A-pose by ICP alone: nearest pairs pull the model's arms into the scan's
# flanks, and the arm joints come out far off.

# %% tags=["solution"] jupyter={"source_hidden": true}
syn_t, scan_t = scan_like(pose="t-pose")
fit_t = fit_scan(scan_t, model, options=options)
for h in (h for h in fit_t.history if h["stage"] == "hypothesis"):
    print(f"  tried yaw {h['yaw_deg']:7.1f}°, arms {h['arms']:7s}: {h['mean_pair_mm']:5.1f} mm")
print(f"chosen: arms {fit_t.info['arms']}")
fit_t_rest = fit_scan(scan_t, model, options=dataclasses.replace(options, hypotheses=("rest",)))
table({"T-pose, all starts": (fit_t, scan_t, syn_t), "T-pose, rest start only": (fit_t_rest, scan_t, syn_t)})

# %% [markdown] tags=["solution"]
# **3. The shape prior.** A looser prior (`betas=3.0`) lets β reach further, so the surface
# can follow the scan's noise and fill its holes with whatever shape fits best, and the
# residuals may drop; but the residual only measures distance to the *surface*. A vertex
# can slide along the surface and still lie on it, so the vertex-to-vertex error (the
# correspondence) and the joints can get worse while the residuals get better. A tight
# prior (`0.3`) keeps the body near the mean: larger residuals, a plausible body.

# %% tags=["solution"] jupyter={"source_hidden": true}
priors = {f"betas={s:g}": fit_scan(scan, model, options=dataclasses.replace(options, weights=FitWeights(betas=s)))
          for s in (0.3, 3.0)}
table({"betas=1 (default)": (fit, scan, syn)} | {k: (f, scan, syn) for k, f in priors.items()})

# %% [markdown] tags=["solution"]
# **4. Harder scans.** More noise and holes raise the residuals first (the noise is in the
# scan itself); the joints and the correspondence suffer less, as the pairs average the
# noise out. In centimetres and Y up the loader finds the units and the axis, and the fit
# sees the same body in the same frame: its numbers match §5's to within the scan's
# resampling.

# %% tags=["solution"] jupyter={"source_hidden": true}
syn_hard, scan_hard = scan_like(noise_mm=5.0, holes=10)
syn_cm, scan_cm = scan_like(units="cm", up="y")
print(f"cm / Y-up scan detected as units {scan_cm.units!r}, up {scan_cm.up!r}")
table({"§1's scan": (fit, scan, syn),
       "5 mm noise, 10 holes": (fit_scan(scan_hard, model, options=options), scan_hard, syn_hard),
       "cm, Y up": (fit_scan(scan_cm, model, options=options), scan_cm, syn_cm)})

# %% [markdown] tags=["solution"]
# **5. Watch it converge.** The same seed draws the same pairs, so a fit of r rounds is the
# first r rounds of a longer one. The first rounds turn and scale the body as a whole (the
# skeleton is stiff); the limbs and the shape settle after.

# %% tags=["solution"] jupyter={"source_hidden": true}
steps_ = [r for r in (1, 2, 4, 8) if r <= MAX_ROUNDS]
stages = [fit_scan(scan, model, options=dataclasses.replace(options, max_rounds=r, min_rounds=r))
          for r in steps_]
fig, ax = plt.subplots(figsize=(3 * len(stages) + 2, 4))
plot_bodies(ax, [face_camera(true_body)] + [face_camera(f.vertices) for f in stages], model.faces,
            joints_list=[face_camera(true_joints)] + [face_camera(f.joints) for f in stages],
            parents=model.parents, titles=["truth"] + [f"{r} round{'s' * (r > 1)}\n{grade(f)['body joints']:.0f} mm joints"
                                                       for r, f in zip(steps_, stages)])
plt.show()

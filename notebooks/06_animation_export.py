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
# # 06 — Animating the reshaped avatars, and exporting them
#
# The last lab of the course puts the pieces together: the scan, rigged (notebooks 03–04)
# and reshaped (notebook 05), walks. This is the paper's Fig. 9: avatars of one person with
# different leg lengths walk side by side, and **the stride follows the leg**. Then the
# avatars leave Python as glTF files that Blender, three.js or a game engine open. By the end
# you should be able to say:
#
# - **Retargeting.** The CC0 walk cycle was keyed on MakeHuman's own rig. It is carried onto
#   our skeleton as *world-space rotation changes* of each bone relative to its rest frame,
#   so it works on any rig whose bones map onto it; the hips' travel is scaled by the ratio
#   of leg lengths.
# - **Skinning.** At every frame the bones' transforms move each scan vertex by its skin
#   weights (eq. 2, linear blend skinning) — the same computation a glTF viewer does.
# - **Why reshaping then animating just works.** The reshaped scan keeps its vertices and
#   weights; the skeleton was re-placed by eq. 6; so the same clip, retargeted to the new
#   joints, animates it.

# %%
import dataclasses
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import ipywidgets as widgets
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

from scapekit.export import AvatarParts, write_avatar
from scapekit.export.animation import pose_clip, skin_clip, walk_cycle_for_rig
from scapekit.fit import FitOptions, fit_scan
from scapekit.model import load_or_build_model
from scapekit.reshape import Reshaper, load_or_build_regression
from scapekit.rig import rig_scan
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
LEG_CHANGES = (-6.0, 0.0, 6.0)  # cm of leg length for the three walkers
STEP = 3 if SMALL else 2        # show every STEP-th key of the clip (15 fps at full size: half the data)
OUT = Path(tempfile.mkdtemp(prefix="scapekit-06-"))

# %% [markdown]
# ## 1. A rigged scan and its reshaper
#
# Notebooks 02, 03 and 05 in four calls.

# %%
tic = time.perf_counter()
syn = make_synthetic_scan(1006, pose="rest", target_verts=SCAN_VERTS, noise_mm=0.5, yaw=0.0)
scan = load_scan(syn.write(OUT / "scan.ply"))
model = load_or_build_model(N_BODIES, progress=True)
fit = fit_scan(scan, model, options=FitOptions(max_rounds=MAX_ROUNDS, min_rounds=min(8, MAX_ROUNDS)),
               progress=True)
rig = rig_scan(scan, fit, model, throw=not FORCE)
reshaper = Reshaper(scan, fit, model, load_or_build_regression(model), rig, throw=not FORCE,
                    attributes="paper")  # the paper's leg length (hip joint over knee and ankle to the sole)
print(f"ready in {time.perf_counter() - tic:.1f} s; the scan's leg length is "
      f"{reshaper.before[4]:.1f} cm")

# %% [markdown]
# ## 2. Three walkers: the same person with shorter and longer legs
#
# Each variant is an exact reshape (notebook 05) with its skeleton re-placed; the walk is
# retargeted to *its* joints. We measure the stride: how far the hips travel in one cycle.

# %%
walkers = []
PELVIS = list(rig.bone_names).index("pelvis")
for change in LEG_CHANGES:
    r = reshaper.reshape({"leg_length": change})
    clip = walk_cycle_for_rig(dataclasses.replace(rig, joints=r.joints))  # the reshaped skeleton
    # the clip's translations are local (the hips' parent is the Root bone): FK gives world positions
    _, world = pose_clip(clip, rest_frames=rig.bone_rotations, joints=r.joints, parents=rig.parents,
                         bone_names=rig.bone_names)
    hips = world[:, PELVIS]
    stride = float(np.linalg.norm(hips[-1, [0, 2]] - hips[0, [0, 2]]))
    walkers.append({"change": change, "reshape": r, "clip": clip, "stride": stride, "hips": hips})
    print(f"leg length {r.achieved['leg_length']:5.1f} cm ({change:+.0f}): stride {100 * stride:.1f} cm "
          f"per {clip['times'][-1]:.2f} s cycle")

legs = np.array([w["reshape"].achieved["leg_length"] for w in walkers])
strides = np.array([100 * w["stride"] for w in walkers])
print(f"stride / leg length: {np.round(strides / legs, 3)} (constant: the stride follows the leg)")

# %% [markdown]
# ## 3. Skinning the clip
#
# `skin_clip` runs the glTF viewer's computation in NumPy: forward kinematics of the clip's
# local rotations, then linear blend skinning of the scan's vertices with the rig's weights.

# %%
tic = time.perf_counter()
for w in walkers:
    keys = range(0, len(w["clip"]["times"]), STEP)
    w["frames"], w["joint_frames"] = skin_clip(
        w["reshape"].vertices, rig.weights, w["clip"], rest_frames=rig.bone_rotations,
        joints=w["reshape"].joints, parents=rig.parents, bone_names=rig.bone_names, keys=keys)
print(f"skinned {sum(len(w['frames']) for w in walkers)} frames of {scan.n_scan_verts:,} vertices "
      f"in {time.perf_counter() - tic:.1f} s")
lowest = [1000 * w["frames"][:, :, 1].min(axis=1) for w in walkers]
print("lowest point above the floor over the cycle, mm:",
      [f"{x.min():.0f}…{x.max():.0f}" for x in lowest])

# %% [markdown]
# ## 4. Watching them walk (Fig. 9)
#
# Three viewers, one play button: the sliders are linked so the walkers stay in step. The
# walk has root motion — the avatars travel forward.

# %%
views, controls = [], []
for w in walkers:
    v = MeshViewer(w["frames"][0], scan.faces, joints=w["joint_frames"][0], parents=rig.parents,
                   width=300, height=420)
    views.append(v.widget)
    controls.append(v.playback(w["frames"], w["joint_frames"], fps=30 / STEP))
for c in controls[1:]:
    widgets.jslink((controls[0].children[1], "value"), (c.children[1], "value"))
display(widgets.VBox([widgets.HBox(views), controls[0]]))

# %%
fig, ax = plt.subplots(figsize=(7, 3))
for w, c in zip(walkers, ("tab:blue", "tab:gray", "tab:red")):
    hips = w["hips"]
    t = w["clip"]["times"]
    ax.plot(t, 100 * np.linalg.norm(hips[:, [0, 2]] - hips[0, [0, 2]], axis=1), color=c,
            label=f"legs {w['change']:+.0f} cm: stride {100 * w['stride']:.0f} cm")
ax.set(xlabel="time (s)", ylabel="hips travel (cm)", title="one walk cycle: longer legs, longer stride")
ax.legend()
plt.show()

# %% [markdown]
# ## 5. Export
#
# `write_avatar` writes each walker as one binary glTF: the scan's own triangles (and UVs,
# texture and colours when the scan has them), the skeleton as a node hierarchy with the
# game_engine bone names, inverse bind matrices, four skin influences per vertex, and the
# walk clip. If Node.js is installed, the Khronos glTF-Validator checks each file.

# %%
parts = AvatarParts.from_rig(scan, rig)
paths = []
for w in walkers:
    paths.append(write_avatar(OUT / f"walker{w['change']:+.0f}.glb", parts, w["reshape"].vertices,
                              w["reshape"].joints))
    print(f"{paths[-1].name}: {paths[-1].stat().st_size / 1e6:.1f} MB")

validator = Path.cwd().parent / "tools" / "gltf_validate.mjs"
if shutil.which("node") and validator.exists() and (validator.parent / "node_modules").exists():
    for p in paths:
        r = subprocess.run(["node", str(validator), str(p)], capture_output=True, text=True)
        print(p.name, "numErrors" in r.stdout and r.stdout.split('"numErrors":')[1].split(",")[0].strip(),
              "validator errors")
else:
    print("(the glTF validator is not installed here; the test suite runs it)")

# %% [markdown]
# Open a `.glb` in Blender (File → Import → glTF 2.0) and press play, or drop it on
# <https://gltf-viewer.donmccurdy.com/>. `scapekit demo` also writes an offline HTML page
# with the avatars walking side by side.

# %% [markdown]
# ## Exercise
#
# 1. **In place.** `walk_cycle_for_rig(rig, in_place=True)` removes the forward travel. Which
#    do you want for a game engine, and which for a film shot?
# 2. **Arms.** Reshape `arm_length` by ±6 cm instead. Do the hands still swing beside the
#    thighs? What in the retargeting keeps them there?
# 3. **Mixamo.** Rig with the mixamo skeleton (`load_or_build_model(skeleton="mixamo")`
#    builds a model with it) and export. Which bones does the walk drive?

# %% [markdown] tags=["solution"]
# ## Solutions
#
# *For the instructor.* The cells below are tagged `solution` and collapsed. `scapekit lab`
# leaves them out of the students' copies; `scapekit lab FOLDER --solutions` hands them out
# in `FOLDER/solutions/`. The test suite runs them, so they keep working with the library.
#
# **1. In place.** With `in_place=True` the hips keep their sway and bob but no longer
# travel. A game engine wants the clip in place: its character controller moves the
# avatar (and loops the clip without the avatar snapping back). A film shot or a stimulus
# wants root motion, so the feet plant on the ground instead of sliding.

# %% tags=["solution"] jupyter={"source_hidden": true}
def hips_path(clip, joints):
    """World positions of the pelvis over a clip, (n_keys, 3) metres."""
    _, world = pose_clip(clip, rest_frames=rig.bone_rotations, joints=joints, parents=rig.parents,
                         bone_names=rig.bone_names)
    return world[:, PELVIS]


for in_place in (False, True):
    hips = hips_path(walk_cycle_for_rig(rig, in_place=in_place), rig.joints)
    print(f"in_place={in_place!s:5s}: hips travel {100 * np.linalg.norm(hips[-1, [0, 2]] - hips[0, [0, 2]]):5.1f} cm "
          f"per cycle, bob {100 * np.ptp(hips[:, 1]):.1f} cm")

# %% [markdown] tags=["solution"]
# **2. Arms.** The clip is carried over as each bone's *rotation change* relative to its own
# rest frame, and the rest frames come from the reshaped skeleton (eq. 6). Longer or
# shorter arms swing through the same angles about their own shoulders, so the hands still
# pass beside the thighs — reaching lower or higher on them.

# %% tags=["solution"] jupyter={"source_hidden": true}
bones = list(rig.bone_names)
hand, thigh = bones.index("hand_l"), bones.index("thigh_l")
for change in (-6.0, 0.0, 6.0):
    r = reshaper.reshape({"arm_length": change})
    clip = walk_cycle_for_rig(dataclasses.replace(rig, joints=r.joints))
    _, world = pose_clip(clip, rest_frames=rig.bone_rotations, joints=r.joints, parents=rig.parents,
                         bone_names=rig.bone_names)
    side = 100 * np.abs(world[:, hand, 0] - world[:, thigh, 0])
    drop = 100 * (world[:, thigh, 1] - world[:, hand, 1])
    print(f"arms {change:+.0f} cm ({r.achieved['arm_length']:.1f} cm): hand beside the thigh at "
          f"{side.min():.0f}–{side.max():.0f} cm to the side, {drop.min():.0f}–{drop.max():.0f} cm below its top")

# %% [markdown] tags=["solution"]
# **3. Mixamo.** A model built with the mixamo skeleton, fitted and rigged the same way; its
# walk is the same CC0 clip through the mixamo bone map. The bones it drives are those
# whose rotation changes over the cycle (printed below): the bones the bone map pairs with
# a keyed bone of MakeHuman's walk; every other bone keeps its rest rotation.

# %% tags=["solution"] jupyter={"source_hidden": true}
mixamo = load_or_build_model(N_BODIES, skeleton="mixamo", progress=True)
mixamo_fit = fit_scan(scan, mixamo, options=FitOptions(max_rounds=MAX_ROUNDS, min_rounds=min(8, MAX_ROUNDS)))
mixamo_rig = rig_scan(scan, mixamo_fit, mixamo, throw=not FORCE)
mixamo_clip = walk_cycle_for_rig(mixamo_rig)
moving = sorted(b for b, q in mixamo_clip["rotations"].items() if np.ptp(np.asarray(q), axis=0).max() > 1e-4)
still = [b for b in mixamo_rig.bone_names if b not in moving]
print(f"mixamo: {len(mixamo_rig.bone_names)} bones; the walk drives {len(moving)}: {', '.join(moving)}")
print(f"left at rest: {len(still)} (e.g. {', '.join(still[:6])})")
path_mixamo = write_avatar(OUT / "walker-mixamo.glb", AvatarParts.from_rig(scan, mixamo_rig),
                           scan.vertices, mixamo_rig.joints)
print(f"{path_mixamo.name}: {path_mixamo.stat().st_size / 1e6:.1f} MB")

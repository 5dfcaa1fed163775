"""Rig-transfer benchmark (issue: rigging), on the synthetic scans with ground truth.

    python bench/make_scans.py && python bench/bench_rig.py [--only mild-1 ...] [--fits DIR]

Per case, after fitting the scan (or loading the fit from ``--fits DIR``, where missing fits
are saved):

* joints placed on the scan by eq. 6 vs the true joints (posed bones, no fingers, no Root);
* skin weights vs the truth (the template's weights interpolated at each scan vertex's
  closest point on the true posed body), as mean per-vertex ½·L1, for four methods:
  ``harmonic`` (eq. 7 as ``rig_scan`` runs it, scan-side pairing), ``eq7`` (eq. 7 as printed:
  model vertices pick scan vertices), ``barycentric`` (closest triangle of M') and
  ``boneheat`` (Baran & Popović 2007, Blender's automatic weights, from the scan and the
  eq. 6 bones alone);
* posed-vertex error: the scan skinned (LBS, eq. 2) with each method's weights and with the
  true weights, on the rig's joints and bind-pose frames, under five fixed test poses
  (:data:`TEST_POSES`, mild to strong); mean vertex distance in mm, averaged over the poses;
* cost of each method's weights: seconds and peak memory above the process's resident set
  when it starts (each method runs in a forked child, so ``resource.getrusage`` measures it
  alone; in-process where fork is unavailable).

Targets (issue #4): joints ≤ 12 mm; harmonic ½·L1 ≤ 0.08 and below both baselines
(barycentric and bone heat). Writes ``bench/results/rig.json``.

A missing input (manifest, case file, real mesh, ``--only`` name) is a printed error, a case
that raises is an ERROR row with the exception's type, and either makes the exit code 1
(``bench/_inputs.py``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import resource
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from _inputs import SCANS, Inputs, error_row
from _truth import scored_joints, truth_in_scan_frame

HERE = Path(__file__).resolve().parent

METHODS = ("harmonic", "eq7", "barycentric", "boneheat")

#: Test poses: {bone: (axis, radians)}. Axes are in the model's frame (X: the body's left,
#: Y up, Z forward) for the "model" entries, turned into each bone's local frame with the
#: model's rest frames, or local (X: the flexion axis of elbows and knees, Y along the bone)
#: for the "local" ones; the result is θ as the fit uses it, one axis-angle per bone.
TEST_POSES = {
    "arms-raised": {"upperarm_l": ("model", (0, 0, 1), 1.5), "upperarm_r": ("model", (0, 0, -1), 1.5)},
    "elbows-bent": {"lowerarm_l": ("local", (1, 0, 0), 1.3), "lowerarm_r": ("local", (1, 0, 0), 1.3),
                    "upperarm_l": ("model", (-1, 0, 0), 0.6), "upperarm_r": ("model", (-1, 0, 0), 0.6)},
    "knee-bent": {"thigh_l": ("model", (-1, 0, 0), 1.2), "calf_l": ("local", (1, 0, 0), 1.6),
                  "thigh_r": ("model", (-1, 0, 0), 0.4), "calf_r": ("local", (1, 0, 0), 0.6)},
    "spine-twist": {"spine_01": ("local", (0, 1, 0), 0.3), "spine_02": ("local", (0, 1, 0), 0.3),
                    "spine_03": ("local", (0, 1, 0), 0.3), "neck_01": ("local", (0, 1, 0), 0.3)},
    "bend-forward": {"spine_01": ("model", (1, 0, 0), 0.3), "spine_02": ("model", (1, 0, 0), 0.3),
                     "spine_03": ("model", (1, 0, 0), 0.3), "head": ("model", (1, 0, 0), 0.3),
                     "foot_l": ("local", (1, 0, 0), 0.4), "foot_r": ("local", (1, 0, 0), 0.4)},
}


def test_pose(model, spec):
    """θ (n_joints, 3) of one :data:`TEST_POSES` entry."""
    pose = np.zeros((model.n_joints, 3))
    for bone, (frame, axis, angle) in spec.items():
        j = model.bone_names.index(bone)
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        pose[j] = angle * (model.rest_frames[j].T @ axis if frame == "model" else axis)
    return pose


def pose_transforms(rig, pose):
    """Rest-relative bone transforms of the rig (its joints and bind frames) under θ."""
    import jax.numpy as jnp

    from scapekit.model import axis_angle_to_matrix, forward_kinematics

    R, t, _ = forward_kinematics(axis_angle_to_matrix(jnp.asarray(pose)), jnp.asarray(rig.bone_rotations),
                                 jnp.asarray(rig.joints), rig.parents)
    return np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64)


def _peak_rss_mb():
    per_mb = 2.0**20 if sys.platform == "darwin" else 1024.0  # ru_maxrss: bytes on macOS, KiB on Linux
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / per_mb


def _current_rss_mb():
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return _peak_rss_mb()


def _child(conn, fn):
    start = _current_rss_mb()
    tic = time.perf_counter()
    weights = np.asarray(fn(), dtype=np.float32)
    seconds = time.perf_counter() - tic
    conn.send((weights, seconds, _peak_rss_mb() - start))
    conn.close()


def measured(fn):
    """(weights, seconds, peak MB above the starting resident set) of ``fn()``."""
    if "fork" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("fork")
        parent, child = ctx.Pipe(duplex=False)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"os\.fork\(\)")  # the child runs no JAX
            process = ctx.Process(target=_child, args=(child, fn))
            process.start()
        child.close()
        result = parent.recv()
        process.join()
        return result
    start = _peak_rss_mb()
    tic = time.perf_counter()
    weights = np.asarray(fn(), dtype=np.float32)
    return weights, time.perf_counter() - tic, max(_peak_rss_mb() - start, 0.0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scans", type=Path, default=SCANS)
    parser.add_argument("--fits", type=Path, help="folder of saved fits: loaded if there, else fitted and saved")
    parser.add_argument("--only", nargs="*")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "rig.json")
    args = parser.parse_args(argv)
    inputs = Inputs(args.only)
    cases = inputs.synthetic(args.scans)
    inputs.check_only()
    if not cases:
        return inputs.exit_code()

    from scapekit.assets import load_template
    from scapekit.model import load_or_build_model

    model = load_or_build_model()
    template = load_template()
    scored = scored_joints(model.bone_names)
    poses = {name: test_pose(model, spec) for name, spec in TEST_POSES.items()}
    deform = np.asarray(model.weights).sum(axis=0) > 0
    rows = []
    for case in cases:
        try:
            row = bench_case(case, args, model, template, scored, poses, deform)
        except Exception as exc:  # a synthetic case must rig: any exception is an ERROR row
            row = error_row(case["name"], exc)
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()
                          if not k.endswith("by_pose")}), flush=True)
    ok = [r for r in rows if "error" not in r]
    if ok:
        _print_tables(ok)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    poses = {name: {bone: list(entry) for bone, entry in spec.items()} for name, spec in TEST_POSES.items()}
    args.json.write_text(json.dumps({"poses": poses, "cases": rows}, indent=1))
    return inputs.exit_code(rows)


def bench_case(case, args, model, template, scored, poses, deform):
    """One row: the case's fit (or saved fit), its rig, and the four methods' weights."""
    from scapekit.fit import Fit, fit_scan
    from scapekit.geometry import linear_blend_skinning
    from scapekit.rig import (barycentric_weights, bone_heat_weights, harmonic_weights, interpolation_matrix,
                              rig_scan)
    from scapekit.rig.stage import bone_tails
    from scapekit.scan import load_scan
    from scapekit.synthetic import load_truth

    scan = load_scan(args.scans / case["file"])
    saved = args.fits / f"{case['name']}.fit.npz" if args.fits else None
    if saved is not None and saved.exists():
        fit = Fit.load(saved)
    else:
        fit = fit_scan(scan, model)
        if saved is not None:
            saved.parent.mkdir(parents=True, exist_ok=True)
            fit.save(saved)
    rig = rig_scan(scan, fit, model, method="barycentric", throw=False)  # joints and frames only
    truth = load_truth(args.scans / case["truth"])
    joints = truth_in_scan_frame(truth["true_joints"], case, scan)
    true_body = truth_in_scan_frame(truth["true_vertices_model_frame"], case, scan)
    P, _ = interpolation_matrix(scan.vertices, true_body, template.faces)
    true_w = np.asarray(P @ model.weights)

    V, F = np.asarray(scan.vertices, dtype=np.float64), np.asarray(scan.faces)
    tails = bone_tails(fit, model, rig.joints)
    runs = {
        "harmonic": lambda: harmonic_weights(V, F, fit.vertices, model.faces, model.weights,
                                             pairing="scan").weights,
        "eq7": lambda: harmonic_weights(V, F, fit.vertices, model.faces, model.weights,
                                        pairing="model").weights,
        "barycentric": lambda: barycentric_weights(V, fit.vertices, model.faces, model.weights),
        "boneheat": lambda: bone_heat_weights(V, F, rig.joints, tails, deform=deform,
                                              model_vertices=fit.vertices, model_faces=model.faces,
                                              model_weights=model.weights).weights,
    }
    transforms = [pose_transforms(rig, pose) for pose in poses.values()]
    true_posed = [linear_blend_skinning(V, true_w, R, t) for R, t in transforms]
    row = {"case": case["name"], "n_scan_verts": len(V), "fit_mm": fit.stats["mean_mm"],
           "joints_mm": float(1000 * np.linalg.norm(rig.joints - joints, axis=1)[scored].mean()),
           "fit_joints_mm": float(1000 * np.linalg.norm(fit.joints - joints, axis=1)[scored].mean())}
    for method, run in runs.items():
        weights, seconds, peak_mb = measured(run)
        weights = weights.astype(np.float64)
        per_pose = [float(1000 * np.linalg.norm(linear_blend_skinning(V, weights, R, t) - truth_posed,
                                                axis=1).mean())
                    for (R, t), truth_posed in zip(transforms, true_posed)]
        row[f"{method}_l1"] = float(0.5 * np.abs(weights - true_w).sum(axis=1).mean())
        row[f"{method}_posed_mm"] = float(np.mean(per_pose))
        row[f"{method}_posed_mm_by_pose"] = dict(zip(poses, per_pose))
        row[f"{method}_s"] = seconds
        row[f"{method}_peak_mb"] = peak_mb
    return row


def _print_tables(rows):
    names = {"harmonic": "harmonic", "eq7": "eq. 7 printed", "barycentric": "barycentric", "boneheat": "bone heat"}
    print("\n½·L1 weight error, and posed-vertex error (mm, mean of the test poses)\n")
    print("| case | fit mm | joints eq. 6 mm | fit joints mm | " + " | ".join(f"{names[m]} ½L1" for m in METHODS)
          + " | " + " | ".join(f"{names[m]} mm" for m in METHODS) + " |")
    print("|---" * (4 + 2 * len(METHODS)) + "|")
    for r in rows:
        print(f"| {r['case']} | {r['fit_mm']:.2f} | {r['joints_mm']:.1f} | {r['fit_joints_mm']:.1f} | "
              + " | ".join(f"{r[f'{m}_l1']:.4f}" for m in METHODS) + " | "
              + " | ".join(f"{r[f'{m}_posed_mm']:.2f}" for m in METHODS) + " |")
    mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0] if isinstance(rows[0][k], float)}
    print("| **mean** | {fit_mm:.2f} | {joints_mm:.1f} | {fit_joints_mm:.1f} | ".format(**mean)
          + " | ".join(f"**{mean[f'{m}_l1']:.4f}**" for m in METHODS) + " | "
          + " | ".join(f"**{mean[f'{m}_posed_mm']:.2f}**" for m in METHODS) + " |")

    print("\nposed-vertex error by test pose (mm, mean over the cases)\n")
    print("| pose | " + " | ".join(names[m] for m in METHODS) + " |")
    print("|---" * (1 + len(METHODS)) + "|")
    for pose in TEST_POSES:
        print(f"| {pose} | " + " | ".join(f"{np.mean([r[f'{m}_posed_mm_by_pose'][pose] for r in rows]):.2f}"
                                          for m in METHODS) + " |")

    print("\ncost of the weights: seconds, peak MB above the resident set at the start\n")
    print("| case | scan verts | " + " | ".join(f"{names[m]} s" for m in METHODS) + " | "
          + " | ".join(f"{names[m]} MB" for m in METHODS) + " |")
    print("|---" * (2 + 2 * len(METHODS)) + "|")
    for r in rows:
        print(f"| {r['case']} | {r['n_scan_verts']:,} | " + " | ".join(f"{r[f'{m}_s']:.2f}" for m in METHODS)
              + " | " + " | ".join(f"{r[f'{m}_peak_mb']:.0f}" for m in METHODS) + " |")
    print("| **mean** | | " + " | ".join(f"**{mean[f'{m}_s']:.2f}**" for m in METHODS) + " | "
          + " | ".join(f"**{mean[f'{m}_peak_mb']:.0f}**" for m in METHODS) + " |")

    h, b, bh = mean["harmonic_l1"], mean["barycentric_l1"], mean["boneheat_l1"]
    verdict = "PASS" if h < b and h < bh and h <= 0.08 else "FAIL"
    print(f"\nmean: joints {mean['joints_mm']:.1f} mm; ½L1 harmonic {h:.4f}, eq. 7 printed "
          f"{mean['eq7_l1']:.4f}, barycentric {b:.4f}, bone heat {bh:.4f}; posed mm harmonic "
          f"{mean['harmonic_posed_mm']:.2f}, eq. 7 printed {mean['eq7_posed_mm']:.2f}, barycentric "
          f"{mean['barycentric_posed_mm']:.2f}, bone heat {mean['boneheat_posed_mm']:.2f}. "
          f"Issue #4 (harmonic ≤ 0.08 and below both baselines): {verdict}")


if __name__ == "__main__":
    sys.exit(main())

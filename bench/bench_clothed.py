"""Clothed benchmark (issue 14): fit and rig under clothing, against the truth of bench/clothing.py.

    python bench/clothing.py                 # once: the clothed scans with their truth
    python bench/bench_clothed.py [--only skirt-rest ...] [--cold] [--no-boneheat] [--seed N]

Per case (``bench/data/clothed/manifest.json``): the scan is loaded (a plinth removed by the
loader), fitted (:func:`scapekit.fit.fit_scan`, defaults) and rigged with ``throw=True`` —
a case whose fit fails its quality check is rigged anyway with ``throw=False`` to be measured,
and its row says ``forced``. Measured:

* the verdict (``fit.quality["verdict"]`` where the fit gives one) and the garments it lists;
* joints: eq. 6 joints on the scan (``Rig.joints``) against the body's own posed joints
  (every bone but fingers and Root, ``bench/_truth.py``), their mean in mm; the elbows
  (``lowerarm_*`` heads) and knees (``calf_*`` heads) alone; the fitted model's own joints;
* the body under the clothes: mean distance of M' (``Fit.vertices``) to the true posed body,
  vertex by vertex (both in the template's topology);
* skin weights ½·L1 against the truth (a garment point has the weights of the body point it
  was made from; support vertices left out) for ``harmonic`` (what ``rig_scan`` gives),
  ``barycentric`` (closest triangle of M') and ``boneheat`` (Baran & Popović 2007, from the
  scan and the eq. 6 bones), over all scored vertices and over garment/hair vertices alone,
  and which method wins each case;
* the scan labels (``Fit.scan_labels`` where the fit gives them): share of scan vertices whose
  skin vs garment-or-hair label matches the truth.

``--cold`` also times ``scapekit rig`` on the 100K-vertex case (``dress-tpose``) in a fresh
process with the cached model. Targets (issue 14): joints ≤ 12 mm mean, ½L1 ≤ 0.06 mean, every
case rigged without ``--force``, harmonic below barycentric on the skirt/dress cases by a
reported margin, elbows and knees of the T-pose characters within 25 mm, the cold rig ≤ 10 s.
Writes ``bench/results/clothed.json``; a missing input or a raising case makes the exit code 1
(``bench/_inputs.py``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _inputs import Inputs, error_row
from _truth import scored_joints, truth_in_scan_frame
from clothing import DEFAULT_OUT, GARMENT, HAIR, SKIN, SUPPORT, load_case_truth, truth_at

HERE = Path(__file__).resolve().parent
METHODS = ("harmonic", "barycentric", "boneheat")
HINGES = ("lowerarm_l", "lowerarm_r", "calf_l", "calf_r")
COLD_CASE = "dress-tpose"
#: (head, head) pairs whose distance is a segment's length: upper arm, forearm, thigh, shank (left)
SEGMENTS = (("upperarm_l", "lowerarm_l"), ("lowerarm_l", "hand_l"), ("thigh_l", "calf_l"), ("calf_l", "foot_l"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scans", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--only", nargs="*")
    parser.add_argument("--cold", action="store_true", help=f"time `scapekit rig` on {COLD_CASE}, fresh process")
    parser.add_argument("--no-boneheat", action="store_true", help="skip the bone-heat baseline (slow)")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "clothed.json")
    parser.add_argument("--seed", type=int, default=0,
                        help="the fit's random pair samples (FitOptions.seed): how much a figure moves with them")
    args = parser.parse_args(argv)
    inputs = Inputs(args.only)
    cases = inputs.synthetic(args.scans)
    inputs.check_only()
    if not cases and not args.cold:
        return inputs.exit_code()

    from scapekit.model import load_or_build_model

    model = load_or_build_model()
    methods = METHODS[:2] if args.no_boneheat else METHODS
    rows = []
    for case in cases:
        try:
            row = bench_case(case, args.scans, model, methods, seed=args.seed)
        except Exception as exc:  # a clothed case must fit and rig: any exception is an ERROR row
            row = error_row(case["name"], exc)
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
    cold = cold_rig(args.scans) if args.cold else None
    ok = [r for r in rows if "error" not in r]
    if ok:
        print_tables(ok, methods)
    if cold:
        print(f"\n`scapekit rig` on {COLD_CASE} ({cold.get('verts', '?')} vertices), fresh process, cached model: "
              f"{cold['seconds']:.1f} s (rc {cold['rc']})")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"cases": rows, "cold": cold, "seed": args.seed}, indent=1))
    return inputs.exit_code([*rows, *([cold] if cold and "error" in cold else [])])


def bench_case(case, folder, model, methods, seed=0):
    """One row: fit, rig (throw=True, else forced), joints, body, weights, labels."""
    from scapekit.errors import QualityError
    from scapekit.fit import FitOptions, fit_scan
    from scapekit.rig import barycentric_weights, bone_heat_weights, rig_scan
    from scapekit.rig.stage import bone_tails
    from scapekit.scan import load_scan

    scan = load_scan(folder / case["file"])
    tic = time.perf_counter()
    fit = fit_scan(scan, model, options=FitOptions(seed=seed))
    fit_s = time.perf_counter() - tic
    forced = False
    tic = time.perf_counter()
    try:
        rig = rig_scan(scan, fit, model, throw=True)
    except QualityError:
        forced = True
        rig = rig_scan(scan, fit, model, throw=False)
    rig_s = time.perf_counter() - tic

    truth = load_case_truth(folder / case["truth"])
    names = list(model.bone_names)
    scored = scored_joints(model.bone_names)
    joints = truth_in_scan_frame(truth["true_joints"], case, scan)
    err = 1000 * np.linalg.norm(rig.joints - joints, axis=1)
    fit_err = 1000 * np.linalg.norm(fit.joints - joints, axis=1)
    hinge = [names.index(b) for b in HINGES]
    body = truth_in_scan_frame(truth["true_body"], case, scan)

    V, F = np.asarray(scan.vertices, dtype=np.float64), np.asarray(scan.faces)
    source = truth_in_scan_frame(truth["source_vertices"], case, scan)
    true_w, true_labels = truth_at(V, source, truth["source_faces"], truth["source_weights"],
                                   truth["source_labels"])
    scored_v = true_labels != SUPPORT
    clothed_v = scored_v & (true_labels != SKIN)
    weights = {"harmonic": np.asarray(rig.weights, dtype=np.float64)}
    if "barycentric" in methods:
        weights["barycentric"] = barycentric_weights(V, fit.vertices, model.faces, model.weights)
    if "boneheat" in methods:
        tails = bone_tails(fit, model, rig.joints)
        deform = np.asarray(model.weights).sum(axis=0) > 0
        weights["boneheat"] = bone_heat_weights(V, F, rig.joints, tails, deform=deform, model_vertices=fit.vertices,
                                                model_faces=model.faces, model_weights=model.weights).weights

    quality = fit.quality
    row = {
        "case": case["name"], "verts": int(len(V)), "height_m": case["height_m"], "pose": case["pose"],
        "garments": case["garments"], "skirt": bool(case["skirt"]), "character": bool(case["character"]),
        "verdict": quality.get("verdict", "passed" if fit.passed else "failed"),
        "found": quality.get("garments", []), "reasons": quality.get("reasons", []), "forced": forced,
        "fit_s": fit_s, "rig_s": rig_s, "arms": fit.info.get("arms"),
        "joints_mm": float(err[scored].mean()), "fit_joints_mm": float(fit_err[scored].mean()),
        "hinges_mm": float(err[hinge].mean()), "hinges_max_mm": float(err[hinge].max()),
        "elbows_mm": float(err[hinge[:2]].mean()), "knees_mm": float(err[hinge[2:]].mean()),
        "segments_mm": {f"{a}-{b}": [_length(joints, names, a, b), _length(rig.joints, names, a, b)]
                        for a, b in SEGMENTS},
        "fit_hinges_mm": float(fit_err[hinge].mean()),
        "body_mm": float(1000 * np.linalg.norm(fit.vertices - body, axis=1).mean()),
        "skin_fit_mm": float(1000 * fit.residuals[true_labels == SKIN].mean()) if (true_labels == SKIN).any() else None,
    }
    for method, w in weights.items():
        l1 = 0.5 * np.abs(w - true_w).sum(axis=1)
        row[f"{method}_l1"] = float(l1[scored_v].mean())
        row[f"{method}_l1_clothed"] = float(l1[clothed_v].mean()) if clothed_v.any() else None
    row["winner"] = min(methods, key=lambda m: row[f"{m}_l1"])
    labels = getattr(fit, "scan_labels", None)
    if labels is not None and len(labels) == len(V):
        labels = np.asarray(labels)
        row["label_agreement"] = float(np.mean((labels[scored_v] != SKIN) == (true_labels[scored_v] != SKIN)))
        row["hair_found"] = float(np.mean(labels[true_labels == HAIR] == HAIR)) if (true_labels == HAIR).any() else None
        row["garment_found"] = float(np.mean(labels[true_labels == GARMENT] != SKIN)) if (true_labels == GARMENT).any() else None
    return row


def _length(joints, names, a, b):
    return float(1000 * np.linalg.norm(joints[names.index(a)] - joints[names.index(b)]))


def cold_rig(folder):
    """``scapekit rig`` on the 100K case in a fresh process (model cached), wall seconds."""
    path = folder / f"{COLD_CASE}.ply"
    if not path.is_file():
        return {"case": "cold", "error": f"{path} missing: run python bench/clothing.py", "seconds": float("nan"), "rc": None}
    out = HERE / "results" / "clothed-cold.glb"
    out.parent.mkdir(parents=True, exist_ok=True)
    tic = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "scapekit", "rig", str(path), "-o", str(out)], capture_output=True, text=True)
    cold = {"case": "cold", "seconds": time.perf_counter() - tic, "rc": r.returncode, "stdout": r.stdout[-600:]}
    try:
        import trimesh

        cold["verts"] = len(trimesh.load(path, process=False).vertices)
    except Exception:  # the count is for the printout only
        pass
    if r.returncode != 0:
        cold["error"] = f"scapekit rig exited {r.returncode}: {r.stderr.strip()[-400:]}"
    return cold


def _f(v, fmt):
    return "—" if v is None else format(v, fmt)


def print_tables(rows, methods):
    names = {"harmonic": "harmonic", "barycentric": "barycentric", "boneheat": "bone heat"}
    print("\n| case | m | pose | verdict | forced | joints mm | elbows+knees mm (max) | M' joints mm | body mm | "
          + " | ".join(f"{names[m]} ½L1" for m in methods) + " | harmonic ½L1 clothed | barycentric ½L1 clothed | "
          "winner | labels agree |")
    print("|---" * (13 + len(methods)) + "|")
    for r in rows:
        print(f"| {r['case']} | {r['height_m']:.2f} | {r['pose']} | {r['verdict']} | {'yes' if r['forced'] else 'no'} | "
              f"{r['joints_mm']:.1f} | {r['hinges_mm']:.1f} ({r['hinges_max_mm']:.0f}) | {r['fit_joints_mm']:.1f} | "
              f"{r['body_mm']:.1f} | " + " | ".join(f"{r[f'{m}_l1']:.4f}" for m in methods)
              + f" | {_f(r.get('harmonic_l1_clothed'), '.4f')} | {_f(r.get('barycentric_l1_clothed'), '.4f')} | "
              f"{names[r['winner']]} | {_f(r.get('label_agreement'), '.3f')} |")
    mean = lambda k, rs=rows: float(np.mean([r[k] for r in rs]))  # noqa: E731
    print(f"| **mean** | | | | {sum(r['forced'] for r in rows)} forced | **{mean('joints_mm'):.1f}** | "
          f"**{mean('hinges_mm'):.1f}** | {mean('fit_joints_mm'):.1f} | {mean('body_mm'):.1f} | "
          + " | ".join(f"**{mean(f'{m}_l1'):.4f}**" for m in methods) + " | | | | |")

    skirts = [r for r in rows if r["skirt"]]
    if skirts and "barycentric" in methods:
        diff = [r["barycentric_l1"] - r["harmonic_l1"] for r in skirts]
        print(f"\nskirt/dress cases ({len(skirts)}): ½L1 harmonic {mean('harmonic_l1', skirts):.4f} vs barycentric "
              f"{mean('barycentric_l1', skirts):.4f}: margin {np.mean(diff):.4f} mean, {np.min(diff):.4f} smallest "
              f"(harmonic lower on {sum(d > 0 for d in diff)} of {len(diff)})")
    chars = [r for r in rows if r["character"]]
    for r in chars:
        segments = "; ".join(f"{k} {t:.0f} mm (rig {g:.0f})" for k, (t, g) in r.get("segments_mm", {}).items())
        print(f"T-pose character {r['case']}: elbows and knees {r['hinges_mm']:.1f} mm mean, {r['hinges_max_mm']:.1f} mm "
              f"worst (target 25 mm); elbows {r.get('elbows_mm', float('nan')):.1f}, knees "
              f"{r.get('knees_mm', float('nan')):.1f} mm; lengths {segments}")
    wins = {m: [r["case"] for r in rows if r["winner"] == m] for m in methods}
    print("wins: " + "; ".join(f"{names[m]} {len(c)} ({', '.join(c)})" for m, c in wins.items() if c))
    targets = {
        "joints ≤ 12 mm mean": mean("joints_mm") <= 12,
        "½L1 ≤ 0.06 mean": mean("harmonic_l1") <= 0.06,
        "none forced": not any(r["forced"] for r in rows),
        "T-pose characters' elbows and knees ≤ 25 mm": all(r["hinges_max_mm"] <= 25 for r in chars),
    }
    if skirts and "barycentric" in methods:
        targets["harmonic below barycentric on every skirt/dress case"] = all(
            r["barycentric_l1"] > r["harmonic_l1"] for r in skirts)
    print(f"\nmean: joints {mean('joints_mm'):.1f} mm, harmonic ½L1 {mean('harmonic_l1'):.4f}, "
          f"{sum(r['forced'] for r in rows)} of {len(rows)} forced. Issue 14 targets: "
          f"{'PASS' if all(targets.values()) else 'FAIL'} ("
          + "; ".join(f"{name}: {'met' if ok else 'NOT met'}" for name, ok in targets.items()) + ")")


if __name__ == "__main__":
    sys.exit(main())

"""Arms posed apart: bare bodies with one hand on the hip or at the face and the other arm down,
and where the fit puts their joints.

    python bench/bench_arms.py [--no-refit] [--only NAME ...] [--json PATH]

The fit's starting poses (:func:`scapekit.fit.initial_pose.pose_candidates`) are symmetric but
for the two face poses, whose other arm lies across the body. From them a body with one hand
on its hip and the other arm down is fitted with both arms alike, and one of them lies where
the scan has none. The check measures each limb's cover (:func:`scapekit.fit.report.limb_coverage`)
and refuses that fit; :func:`scapekit.fit.fit_scan` then fits again from starts whose arms are
posed apart (:func:`scapekit.fit.initial_pose.mixed_arms`), up to ``MAX_REFITS`` times.

Each case is a held-out synthetic body (:func:`scapekit.synthetic.make_synthetic_scan`, 30,000
vertices, turned 17° about the vertical) posed with the rotations the fit's own starts use
(:data:`~scapekit.fit.initial_pose.HANDS_ON_HIPS`, :data:`~scapekit.fit.initial_pose.HAND_AT_FACE`),
written to PLY and loaded as a user's scan. Columns: the verdict, the start the answer came from,
how many refits it took, the mean scan-to-model distance, and the rig's joints (``Fit.joints``)
against the body's own (``true_joints``, brought into the scan's frame): the mean over the graded
joints (``bench/_truth.py``), the wrists (``hand_*``) and the elbows (``lowerarm_*``).
``--no-refit`` fits with ``FitOptions(retry=False)``: the first answer, as the fit gave it
before the refits.

Exit 1 when a case passes with a wrist or an elbow over 50 mm from its own: a wrong rig the
check let through.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _truth import scored_joints  # noqa: E402

YAW = 0.3
#: name -> (synthetic body seed, {side: pose of that arm}); an arm not named hangs as at rest
CASES = {
    "hip-right": (1011, {"r": "hip"}),
    "hip-left": (1012, {"l": "hip"}),
    "face-right": (1013, {"r": "face"}),
    "hip-right-other-out": (1014, {"r": "hip", "l": "out"}),
    "face-left-other-hip": (1015, {"l": "face", "r": "hip"}),
}
#: a wrist or an elbow farther than this (m) from the body's own, in a fit that passed, is a wrong rig
WRONG = 0.05


def arm_pose(template, arms):
    """θ for the template's skeleton with each named arm posed (the rest of the body at rest)."""
    from scapekit.fit.initial_pose import HAND_AT_FACE, HANDS_ON_HIPS, _mirrored

    rig = template.skeleton("game_engine")
    frames = rig.rest_frames(template.points)
    pose = np.zeros((rig.n_joints, 3))
    for side, kind in arms.items():
        if kind == "out":  # the upper arm 25° further from the body than at rest
            j = rig.index(f"upperarm_{side}")
            pose[j] = np.radians(25.0) * (frames[j].T @ np.array([0.0, 0.0, 1.0 if side == "l" else -1.0]))
            continue
        table = HANDS_ON_HIPS if kind == "hip" else HAND_AT_FACE    # the right arm's are the left's mirrored
        left = {bone: rotation for bone, rotation in table.items() if bone.endswith("_l")}
        for bone, rotation in (left if side == "l" else _mirrored(left)).items():
            pose[rig.index(bone)] = rotation
    return pose


def run_case(name, model, template, folder, refit=True):
    import trimesh

    from scapekit.fit import FitOptions, fit_scan
    from scapekit.scan import load_scan
    from scapekit.synthetic import make_synthetic_scan, model_to_file

    seed, arms = CASES[name]
    syn = make_synthetic_scan(seed, pose=arm_pose(template, arms), target_verts=30_000, yaw=YAW)
    path = folder / f"{name}.ply"
    trimesh.Trimesh(syn.vertices, syn.faces, process=False).export(path)
    scan = load_scan(path, units="m", up="y")
    fit = fit_scan(scan, model, options=FitOptions(retry=refit))
    truth = scan.frame.to_model(model_to_file(np.asarray(syn.true_joints), YAW, "y", "m"))
    names = list(model.bone_names)
    error = np.linalg.norm(fit.joints - truth, axis=1)
    at = lambda *bones: [float(error[names.index(b)]) for b in bones]  # noqa: E731
    row = {"case": name, "arms": arms, "verdict": fit.quality["verdict"], "start": fit.info["arms"],
           "refits": fit.info.get("refits", 0), "fit_mm": fit.stats["mean_mm"],
           "joints_mm": 1000 * float(error[scored_joints(names)].mean()),
           "wrists_mm": [1000 * e for e in at("hand_l", "hand_r")],
           "elbows_mm": [1000 * e for e in at("lowerarm_l", "lowerarm_r")],
           "reasons": fit.quality["reasons"]}
    row["wrong_rig"] = bool(fit.passed and max(row["wrists_mm"] + row["elbows_mm"]) > 1000 * WRONG)
    return row


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--no-refit", action="store_true", help="fit with FitOptions(retry=False): the first answer only")
    parser.add_argument("--only", nargs="*", choices=sorted(CASES), help="run these cases only")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "arms.json")
    args = parser.parse_args(argv)
    from scapekit.assets import load_template
    from scapekit.model import load_or_build_model

    model, template = load_or_build_model(), load_template()
    rows = []
    print("| case | verdict | start | refits | fit mm | joints mm | wrists l / r mm | elbows l / r mm |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        for name in args.only or CASES:
            r = run_case(name, model, template, Path(folder), refit=not args.no_refit)
            rows.append(r)
            flag = " **wrong rig**" if r["wrong_rig"] else ""
            print(f"| {name} | {r['verdict']}{flag} | {r['start']} | {r['refits']} | {r['fit_mm']:.2f} | "
                  f"{r['joints_mm']:.1f} | {r['wrists_mm'][0]:.0f} / {r['wrists_mm'][1]:.0f} | "
                  f"{r['elbows_mm'][0]:.0f} / {r['elbows_mm'][1]:.0f} |", flush=True)
    passed = [r for r in rows if r["verdict"].startswith("passed")]
    wrong = [r["case"] for r in rows if r["wrong_rig"]]
    print(f"\n{len(passed)} of {len(rows)} passed; wrong rigs passed (a wrist or an elbow over "
          f"{1000 * WRONG:.0f} mm off): {', '.join(wrong) if wrong else 'none'}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"refit": not args.no_refit, "cases": rows}, indent=1))
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.exit(main())

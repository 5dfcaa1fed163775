"""Benchmark of the model stage (issue: foundation). Prints a markdown table.

    python bench/bench_model.py            # 1000-body build, 100 held-out bodies
    python bench/bench_model.py --bodies 200 --held-out 20   # quicker

Measures, on these machines' 2 cores:
- build time from N synthetic bodies (synthesis + gradients + PCA + Poisson basis + MVC),
  no cache; model load time; one compiled evaluation of M(θ, β) on the full template;
- held-out bodies (another seed, so not in the database) projected onto the model:
  mean / max vertex error at the chosen component count, and the curve against components;
- joints of the held-out bodies: the paper's pure MVC (eq. 4) and MVC + the learned
  β-correction, against the ground-truth joint cubes.
Targets (issue #2): mean ≤ 2 mm, max ≤ 10 mm; joints mean ≤ 5 mm; build ≤ 60 s; load ≤ 1 s;
eval ≤ 5 ms.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bodies", type=int, default=1000)
    parser.add_argument("--held-out", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--explained", type=float, default=None)
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "model.json")
    args = parser.parse_args(argv)

    tic = time.perf_counter()
    import jax
    import jax.numpy as jnp

    from scapekit.assets import load_template
    from scapekit.database import synthesize_bodies
    from scapekit.geometry import PoissonReconstruction
    from scapekit.model import ShapeModel, build_model
    from scapekit.model.build import DEFAULT_EXPLAINED
    import_s = time.perf_counter() - tic
    explained = args.explained or DEFAULT_EXPLAINED

    tic = time.perf_counter()
    template = load_template()
    template_s = time.perf_counter() - tic

    tic = time.perf_counter()
    database = synthesize_bodies(args.bodies, args.seed, template=template)
    synth_s = time.perf_counter() - tic
    tic = time.perf_counter()
    model = build_model(database, template=template, explained=explained)
    build_s = time.perf_counter() - tic
    del database

    with tempfile.TemporaryDirectory() as tmp:
        path = model.save(Path(tmp) / "model.npz")
        size_mb = path.stat().st_size / 1e6
        loads = []
        for _ in range(3):
            tic = time.perf_counter()
            ShapeModel.load(path)
            loads.append(time.perf_counter() - tic)

    jm = model.to_jax()
    evaluate = jax.jit(lambda p, b: jm(p, b)[0])
    pose = jnp.zeros((model.n_joints, 3))
    betas = jnp.zeros(model.n_components)
    tic = time.perf_counter()
    evaluate(pose, betas).block_until_ready()
    compile_s = time.perf_counter() - tic
    times = []
    rng = np.random.default_rng(0)
    for _ in range(200):
        p = jnp.asarray(rng.normal(scale=0.1, size=(model.n_joints, 3)), pose.dtype)
        b = jnp.asarray(rng.normal(size=model.n_components), betas.dtype)
        tic = time.perf_counter()
        evaluate(p, b).block_until_ready()
        times.append(time.perf_counter() - tic)
    eval_ms = 1000 * float(np.median(times))

    # Held-out bodies: another seed, so none is in the database.
    held = synthesize_bodies(args.held_out, seed=10_000 + args.seed, template=template)
    solver = PoissonReconstruction(template.vertices, template.faces)
    beta = model.project(held.vertices)
    truth_c = np.array([solver.centroid(v) for v in held.vertices])

    def vertex_errors(k):
        bodies = model.mean_vertices + np.tensordot(beta[:, :k], model.basis[:k], axes=(1, 0))
        c = np.array([solver.centroid(v) for v in bodies])
        d = (bodies - c[:, None]) - (held.vertices - truth_c[:, None])
        return 1000 * np.linalg.norm(d, axis=2)

    curve = []
    for k in sorted({5, 10, 20, 50, 100, 150, 200, model.n_components} & set(range(1, model.n_components + 1))):
        e = vertex_errors(k)
        curve.append({"components": k, "mean_mm": float(e.mean()), "max_mm": float(e.max()),
                      "p99_mm": float(np.percentile(e, 99))})
    at_chosen = next(c for c in curve if c["components"] == model.n_components)

    bodies = model.body(beta)
    shift = truth_c - np.array([solver.centroid(v) for v in bodies])
    skinned = [j for j, n in enumerate(model.bone_names) if n != "Root"]  # Root has no skin
    joints = {}
    for corrected in (False, True):
        e = 1000 * np.linalg.norm(model.joints(beta, corrected=corrected) + shift[:, None] - held.joints, axis=2)
        joints["mvc+correction" if corrected else "mvc (eq. 4)"] = {
            "mean_mm": float(e.mean()), "max_mm": float(e.max()),
            "mean_skinned_mm": float(e[:, skinned].mean()),
        }

    result = {
        "bodies": args.bodies, "held_out": args.held_out, "explained_threshold": explained,
        "n_components": model.n_components, "explained": model.info["explained"],
        "synthesis_s": synth_s, "build_s": build_s, "total_build_s": synth_s + build_s,
        "build_timings": model.info["timings"], "model_file_mb": size_mb,
        "load_s": min(loads), "import_s": import_s, "template_load_s": template_s,
        "jit_compile_s": compile_s, "eval_ms_median": eval_ms, "eval_dtype": str(pose.dtype),
        "heldout_curve": curve, "heldout_at_chosen": at_chosen, "joints": joints,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2))

    ok = lambda good: "yes" if good else "**no**"  # noqa: E731
    rows = [
        ("held-out mean vertex error", f"{at_chosen['mean_mm']:.2f} mm", "≤ 2 mm", ok(at_chosen["mean_mm"] <= 2)),
        ("held-out max vertex error", f"{at_chosen['max_mm']:.2f} mm", "≤ 10 mm", ok(at_chosen["max_mm"] <= 10)),
        ("joints, MVC + learned correction (mean)", f"{joints['mvc+correction']['mean_mm']:.2f} mm", "≤ 5 mm",
         ok(joints["mvc+correction"]["mean_mm"] <= 5)),
        ("joints, pure MVC eq. 4 (mean)", f"{joints['mvc (eq. 4)']['mean_mm']:.2f} mm", "(paper's method)", ""),
        (f"build from {args.bodies} bodies (synthesis + model)", f"{synth_s + build_s:.1f} s", "≤ 60 s",
         ok(synth_s + build_s <= 60)),
        ("model load", f"{min(loads):.2f} s", "≤ 1 s", ok(min(loads) <= 1)),
        (f"one M(θ, β) evaluation ({pose.dtype}, jitted)", f"{eval_ms:.2f} ms", "≤ 5 ms", ok(eval_ms <= 5)),
    ]
    print(f"\nModel: {model.n_components} components explain {100 * model.info['explained']:.2f}% "
          f"(threshold {explained}); {args.bodies} bodies; {args.held_out} held-out bodies\n")
    print("| measure | value | target | met |\n|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print("\nHeld-out error against components:\n\n| components | mean mm | p99 mm | max mm |\n|---|---|---|---|")
    for c in curve:
        print(f"| {c['components']} | {c['mean_mm']:.2f} | {c['p99_mm']:.2f} | {c['max_mm']:.2f} |")
    print(f"\nbuild timings: {json.dumps({k: round(v, 2) for k, v in model.info['timings'].items()})}, "
          f"synthesis {synth_s:.1f} s; JIT compile {compile_s:.2f} s; model file {size_mb:.0f} MB")
    print(f"joints excluding Root (no skin): MVC {joints['mvc (eq. 4)']['mean_skinned_mm']:.2f} mm, "
          f"corrected {joints['mvc+correction']['mean_skinned_mm']:.2f} mm")


if __name__ == "__main__":
    main()

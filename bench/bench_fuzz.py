"""Fuzz benchmark (issue 18 item 1): thousands of damaged files through the loaders.

    python bench/bench_fuzz.py                         # 5,000 scan cases over the 8 formats
    python bench/bench_fuzz.py --stages 1000 --cached 200   # and the stage files, the cache entries
    python bench/bench_fuzz.py --count 800 --seed 3    # another draw

The cases are ``tests/fuzz_inputs.py``'s: small valid files (PLY binary and ASCII, OBJ with its
material and texture, STL binary and ASCII, OFF, GLB, glTF with its buffers; the fit, rig,
reshape, regression and model stage files) damaged by seeded bit flips, truncations, splices,
zeroed runs, header edits and duplicated chunks. Each is loaded by ``scapekit.scan.load_scan``
(or the stage's public ``load``); a load must give a sane result (finite, faces in range, the
first step of fitting runs on it) and a refusal must be a one-line ``ScapekitError`` naming the
file and saying what to do. Prints one row per kind (cases, loaded, refused, other) and every
"other" case; exits 1 if there is one.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

import fuzz_inputs as fz  # noqa: E402  (tests/fuzz_inputs.py: the cases and the contract)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=5000, help="scan cases (spread over the formats)")
    parser.add_argument("--stages", type=int, default=0, help="stage-file cases (spread over the stages)")
    parser.add_argument("--cached", type=int, default=0, help="cache-entry cases (the regression's and the model's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=HERE / "results" / "fuzz.json")
    args = parser.parse_args(argv)

    warnings.simplefilter("ignore")               # the loader's warnings are not what is counted
    tic = time.perf_counter()
    originals = fz.Originals()
    todo = (fz.cases(args.count, fz.FORMATS, args.seed) + fz.cases(args.stages, fz.STAGES, args.seed)
            + fz.cases(args.cached, fz.CACHED, args.seed))
    loaders = originals.loaders() if args.stages or args.cached else None
    for kind in sorted({c.kind for c in todo}):
        originals.files(kind)
    setup_s = time.perf_counter() - tic
    table = collections.defaultdict(collections.Counter)
    seconds = collections.Counter()
    others = []
    with tempfile.TemporaryDirectory() as folder:
        for case in todo:
            t0 = time.perf_counter()
            outcome = fz.run_case(case, Path(folder) / case.kind, originals, loaders)
            seconds[case.kind] += time.perf_counter() - t0
            table[case.kind][outcome.kind] += 1
            if outcome.kind == "other":
                others.append(f"{case.name}: {outcome.detail.replace(folder, '')}")
    kinds = [k for k in fz.FORMATS + fz.STAGES + fz.CACHED if k in table]
    print(f"{'format':<17} {'cases':>6} {'loaded':>7} {'refused':>8} {'other':>6} {'ms/case':>8}")
    for kind in kinds + ["total"]:
        row = (sum(table.values(), collections.Counter()) if kind == "total" else table[kind])
        n = sum(row.values())
        s = sum(seconds.values()) if kind == "total" else seconds[kind]
        print(f"{kind:<17} {n:>6} {row['loaded']:>7} {row['refused']:>8} {row['other']:>6} {1000 * s / n:>8.1f}")
    print(f"set-up {setup_s:.1f} s, loads {sum(seconds.values()):.1f} s")
    for line in others:
        print("OTHER", line)
    args.json.parent.mkdir(exist_ok=True)
    args.json.write_text(json.dumps({"count": args.count, "stages": args.stages, "cached": args.cached, "seed": args.seed,
                                     "table": {k: dict(table[k]) for k in kinds}, "others": others}, indent=1))
    return 1 if others else 0


if __name__ == "__main__":
    sys.exit(main())

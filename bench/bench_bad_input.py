"""Bad-input benchmark (issue #7): every case of ``tests/bad_inputs.py`` through the command line.

    python bench/bench_bad_input.py                        # the CLI's own model and fit settings
    python bench/bench_bad_input.py --bodies 40 --quick    # small model, 4-round fits (minutes)
    python bench/bench_bad_input.py --only chair "two people"

Each case's input is generated into a temporary folder and ``scapekit.cli.main`` runs on it in
this process, exactly as ``scapekit fit|rig|reshape|stimuli ...`` would (nothing is patched
unless ``--bodies`` / ``--quick`` ask for it). Per case: the outcome (handled, refused, or
FAILED CONTRACT with the reasons), the exit code, the seconds, and the line a user reads (the
error, else the warnings). The contract (issue #7): exit 0 and the output written, or exit 2
and one line saying what is wrong and what to do; no traceback, no output left behind, the
input byte-identical. Exits 1 if any case fails it, or if an ``--only`` name is no case.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

import bad_inputs as bi  # noqa: E402  (tests/bad_inputs.py: the cases and the contract)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", help="case names to run")
    parser.add_argument("--bodies", type=int, help="build (or load) a model of this many bodies "
                        "instead of the command line's default one")
    parser.add_argument("--quick", action="store_true", help="4-round fits (as the tests use)")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "bad_input.json")
    args = parser.parse_args(argv)

    import scapekit.fit
    import scapekit.model

    if args.bodies:
        build = scapekit.model.load_or_build_model
        scapekit.model.load_or_build_model = lambda *a, **k: build(args.bodies, progress=k.get("progress"))
    if args.quick:
        scapekit.fit.FitOptions = functools.partial(scapekit.fit.FitOptions, max_rounds=4, min_rounds=2,
                                                    hypothesis_rounds=1)
    cases = [c for c in bi.CASES if not args.only or c.name in args.only]
    unknown = sorted(set(args.only or ()) - {c.name for c in bi.CASES})
    for name in unknown:  # a case asked for and not run is an error, not a shorter table
        print(f"ERROR: --only {name!r}: no such case in tests/bad_inputs.py", file=sys.stderr, flush=True)
    if not cases:
        return 1
    bodies = bi.Bodies()
    rows = []
    with tempfile.TemporaryDirectory(prefix="scapekit-bad-input-") as root:
        for k, case in enumerate(cases):
            folder = Path(root) / f"case-{k:02d}"
            result = bi.run_case(case, folder, bodies)
            bad = bi.violations(result)
            message = result.message.replace(f"{folder}/", "").replace(str(folder), ".")
            rows.append({"case": case.name, "command": case.command, "expected": case.expect,
                         "outcome": result.outcome, "exit": result.code, "seconds": result.seconds,
                         "message": message, "violations": bad})
            print(f"[{k + 1}/{len(cases)}] {case.name}: {result.outcome} (exit {result.code}, "
                  f"{result.seconds:.1f} s)" + (f" {bad}" if bad else ""), flush=True)
            bi.clear(folder)

    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rows, indent=2, ensure_ascii=False))
    print("\n| case | command | outcome | exit | time s | message |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        text = r["message"] or "—"
        text = text if len(text) <= 160 else text[:157] + "..."
        outcome = r["outcome"] + (f" ({'; '.join(r['violations'])})" if r["violations"] else "")
        print(f"| {r['case']} | {r['command']} | {outcome} | {r['exit']} | {r['seconds']:.1f} | "
              f"{text.replace('|', '/')} |")
    failed = [r for r in rows if r["violations"]]
    counts = {o: sum(r["outcome"] == o for r in rows) for o in ("handled", "refused", "FAILED CONTRACT")}
    print(f"\n{len(rows)} cases: {counts['handled']} handled, {counts['refused']} refused, "
          f"{counts['FAILED CONTRACT']} failed the contract; {sum(r['seconds'] for r in rows):.0f} s")
    for name in unknown:
        print(f"ERROR: --only {name!r}: no such case in tests/bad_inputs.py", file=sys.stderr)
    return 1 if failed or unknown else 0


if __name__ == "__main__":
    sys.exit(main())

"""Cache benchmark (issue 18 item 2): a damaged cached model heals, racing processes build once.

    python bench/bench_cache.py                   # 16-body model; damage cases, 2 and 4 racers
    python bench/bench_cache.py --bodies 40 --racers 2 4 8

Everything runs through the command line a user types, each command in a fresh process with
its own ``SCAPEKIT_CACHE``:

* **damage**: ``scapekit model --bodies N -o OUT`` builds the model into an empty cache; its
  file is then truncated to half, zeroed, overwritten with random bytes of the same size
  ("foreign"), or replaced by another seed's sound model under this one's name ("stale"); the
  next ``scapekit model`` must exit 0, say it rebuilt (one ``CacheWarning`` line on stderr)
  and leave a file that ``scapekit cache info --verify`` reports as ok.
* **races**: N processes started together (a go-file they all wait on) each run
  ``scapekit model`` on one empty cache: all must exit 0, exactly one builds (the others load
  its file), and the cache holds one model file, its record and its lock — no temporary file.

The table is printed and written to ``bench/results/cache.json``; the exit code is 1 if any
row fails.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DAMAGES = ("truncated", "zeroed", "foreign", "stale")

RACER = """
import sys, time, subprocess
from pathlib import Path
go = Path(sys.argv[1])
print("ready", flush=True)
while not go.exists():
    time.sleep(0.005)
sys.exit(subprocess.call(sys.argv[2:]))
"""


def scapekit(*args):
    return [sys.executable, "-m", "scapekit", *args]


def run(cmd, cache, timeout=1800):
    env = {**os.environ, "SCAPEKIT_CACHE": str(cache)}
    tic = time.monotonic()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    return p, time.monotonic() - tic


def model_file(cache: Path) -> Path:
    files = sorted(cache.glob("model-*.npz"))
    if len(files) != 1:
        raise SystemExit(f"expected one cached model in {cache}, found {[f.name for f in files]}")
    return files[0]


def verified(cache: Path) -> bool:
    p, _ = run(scapekit("cache", "info", "--verify"), cache)
    lines = [line for line in p.stdout.splitlines() if "model-" in line]
    return p.returncode == 0 and bool(lines) and all(" ok" in line for line in lines)


def damage_row(kind, bodies, root: Path, rng):
    cache, out = root / f"cache-{kind}", root / f"out-{kind}"
    p, _ = run(scapekit("model", "--bodies", str(bodies), "-o", str(out)), cache)
    if p.returncode != 0:
        return {"case": kind, "ok": False, "note": "first build failed: " + p.stderr.strip()[-200:]}
    path = model_file(cache)
    data = path.read_bytes()
    if kind == "stale":   # another seed's sound model, under this key's name
        other = root / f"cache-{kind}-other"
        q, _ = run(scapekit("model", "--bodies", str(bodies), "--seed", "1", "-o", str(root / "other")), other)
        if q.returncode != 0:
            return {"case": kind, "ok": False, "note": "seed-1 build failed"}
        theirs = model_file(other)
        path.write_bytes(theirs.read_bytes())
        path.with_name(path.name + ".json").write_bytes(theirs.with_name(theirs.name + ".json").read_bytes())
    else:
        path.write_bytes({"truncated": data[: len(data) // 2], "zeroed": bytes(len(data)),
                          "foreign": rng.integers(0, 256, len(data), dtype=np.uint8).tobytes()}[kind])
    p, seconds = run(scapekit("model", "--bodies", str(bodies), "-o", str(out)), cache)
    warned = [line for line in p.stderr.splitlines() if "CacheWarning" in line or "rebuilding" in line]
    healed = p.returncode == 0 and verified(cache) and len(sorted(cache.glob("model-*.npz"))) == 1
    return {"case": kind, "exit": p.returncode, "warning_lines": len(warned), "seconds": round(seconds, 1),
            "verified": healed, "ok": healed and len(warned) >= 1,
            "note": (warned[0].strip()[:140] if warned else p.stderr.strip()[-200:])}


def race_row(n, bodies, root: Path):
    cache, go = root / f"race-{n}", root / f"go-{n}"
    script = root / "racer.py"
    script.write_text(RACER)
    env = {**os.environ, "SCAPEKIT_CACHE": str(cache)}
    procs = [subprocess.Popen([sys.executable, str(script), str(go),
                               *scapekit("model", "--bodies", str(bodies), "-o", str(root / f"race-{n}-out{k}"))],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k in range(n)]
    for p in procs:
        p.stdout.readline()
    tic = time.monotonic()
    go.touch()
    results = [p.communicate(timeout=3600) for p in procs]
    seconds = time.monotonic() - tic
    codes = [p.returncode for p in procs]
    text = [out + err for out, err in results]
    built = sum("synthesizing" in t for t in text)
    loaded = sum("loading cached model" in t for t in text)
    files = sorted(f.name for f in cache.iterdir())
    models = [f for f in files if f.endswith(".npz")]
    clean = len(models) == 1 and files == [models[0], models[0] + ".json", models[0] + ".lock"]
    ok = all(c == 0 for c in codes) and built == 1 and loaded == n - 1 and clean and verified(cache)
    return {"case": f"{n} racers", "exit": max(codes), "built": built, "loaded": loaded,
            "files": len(files), "seconds": round(seconds, 1), "verified": ok, "ok": ok,
            "note": "" if clean else "cache holds: " + ", ".join(files)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bodies", type=int, default=16, help="database size of the model (default 16)")
    parser.add_argument("--racers", type=int, nargs="*", default=[2, 4], help="process counts (default 2 4)")
    parser.add_argument("--json", type=Path, default=HERE / "results" / "cache.json")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    rows = []
    with tempfile.TemporaryDirectory(prefix="scapekit-bench-cache-") as tmp:
        root = Path(tmp)
        for kind in DAMAGES:
            rows.append(damage_row(kind, args.bodies, root, rng))
            print(json.dumps(rows[-1]), flush=True)
        for n in args.racers:
            rows.append(race_row(n, args.bodies, root))
            print(json.dumps(rows[-1]), flush=True)
    print("\n| case | exit | healed / one model, verified | built | loaded | warning lines | s | note |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r.get('exit', '—')} | {'yes' if r['ok'] else 'NO'} | {r.get('built', '—')} | "
              f"{r.get('loaded', '—')} | {r.get('warning_lines', '—')} | {r.get('seconds', '—')} | {r['note']} |")
    failed = [r["case"] for r in rows if not r["ok"]]
    print(f"\n{len(rows) - len(failed)} of {len(rows)} rows pass" + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"bodies": args.bodies, "rows": rows}, indent=1))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

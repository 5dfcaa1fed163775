"""Harmonic skin weights (eq. 7) against scan size: CHOLMOD (cholespy) vs SuperLU. A table.

    python bench/bench_harmonic.py                  # the template subdivided 1 and 2 times
    python bench/bench_harmonic.py --subdivide 2    # the ~214K-vertex case only

The "scan" is the template itself, midpoint-subdivided (``trimesh.remesh.subdivide``) into
~53K and ~214K vertices, and the "model" is the template with its game_engine weights, so no
fit is needed and the pairing is exact: the template's own vertices are the fixed ones, the
new ones are solved for (``--subdivide 0`` leaves nothing to solve). Per size and
factorization: total seconds of ``harmonic_weights``, the factorisation's seconds (with the
Laplacian's assembly) and the solve's (53 columns), and the mean per-vertex ½·L1 distance to
the subdivision's own weights (the template's weights interpolated linearly onto the new
vertices), which both factorizations should give alike. Needs no data from ``bench/make_scans.py``. Exits 1 if any run fails; a failure is
printed as an ERROR row with its exception type, never dropped.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time

import numpy as np

FACTORIZATIONS = ("cholespy", "splu")


@functools.lru_cache(maxsize=1)
def subdivided_template(times):
    """(vertices, faces, weights) of the template midpoint-subdivided ``times`` times, and
    the template's own (vertices, faces, weights)."""
    import trimesh

    from scapekit.assets import load_template

    template = load_template()
    V, F = template.vertices, template.faces
    W = template.skeleton("game_engine").weights.toarray()
    Vs, Fs, Ws = V, F, W
    for _ in range(times):
        Vs, Fs, attrs = trimesh.remesh.subdivide(Vs, Fs, vertex_attributes={"w": Ws})
        Ws = attrs["w"]
    return (Vs, Fs, Ws), (V, F, W)


def run(times, factorization):
    """One row of the table."""
    from scapekit.rig import harmonic_weights

    (Vs, Fs, Ws), (V, F, W) = subdivided_template(times)
    tic = time.perf_counter()
    result = harmonic_weights(Vs, Fs, V, F, W, factorization=factorization)
    seconds = time.perf_counter() - tic
    report = result.report
    return {"subdivisions": times, "verts": len(Vs), "factorization": report["factorization"],
            "seconds": seconds, "factor_s": report["factor_seconds"],
            "solve_s": report["solve_seconds"] - report["factor_seconds"],
            "half_l1": float(0.5 * np.abs(result.weights - Ws).sum(axis=1).mean())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subdivide", nargs="*", type=int, default=[1, 2],
                        help="how many times to subdivide the template (each ×4 faces)")
    parser.add_argument("--factorization", nargs="*", choices=FACTORIZATIONS, default=list(FACTORIZATIONS))
    args = parser.parse_args(argv)

    rows = []
    for times in args.subdivide:
        for factorization in args.factorization:
            try:
                row = run(times, factorization)
            except Exception as exc:  # a crash is a result to show, not a row to drop
                row = {"subdivisions": times, "factorization": factorization,
                       "error": f"{type(exc).__name__}: {exc}"}
            rows.append(row)
            print(row, flush=True)

    print("\n| subdivisions | scan verts | factorization | total s | factor s (with assembly) | solve s | ½L1 vs subdivided |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['subdivisions']} | — | {r['factorization']} | ERROR {r['error']} | | | |")
        else:
            print(f"| {r['subdivisions']} | {r['verts']:,} | {r['factorization']} | {r['seconds']:.2f} | "
                  f"{r['factor_s']:.2f} | {r['solve_s']:.2f} | {r['half_l1']:.5f} |")
    failed = [r for r in rows if "error" in r]
    if failed:
        print(f"\n{len(failed)} of {len(rows)} runs failed", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

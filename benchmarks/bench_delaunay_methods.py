"""2-D Delaunay methods: ``incremental`` and ``layers`` against ``dnc`` and Triangle, in one run.

Run: ``./dev python -m benchmarks.bench_delaunay_methods [--repeats 5] [--quick]``.

For every distribution the four tools run interleaved (dnc, incremental, layers,
Triangle per repeat); the table shows medians and the ratios to dnc (goal: incremental
within 2x). The numba compile time of each method's first call (empty cache, fresh
process) is reported apart. Prints markdown tables.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from benchmarks.bench_delaunay import GENERATORS, _run_triangle, _uniform
from benchmarks.harness import fmt_time, fresh_runs, importable, interleaved, versions

METHODS = ("dnc", "incremental", "layers")
CASES = [("uniform", 10**5), ("uniform", 10**6), ("grid", 10**6), ("clusters", 10**6)]


def _runner(method):
    from scanmesh.delaunay2d import delaunay

    return lambda P: delaunay(P, method=method)


def _speed_table(repeats, cases):
    tools = {m: _runner(m) for m in METHODS}
    if importable("triangle"):
        tools["Triangle"] = _run_triangle
    for m in METHODS:
        tools[m](_uniform(1000))  # compile / load the cache outside the timings
    rows = []
    for dist, n in cases:
        P = GENERATORS[dist](n)
        med, _ = interleaved({name: (lambda fn=fn, P=P: fn(P)) for name, fn in tools.items()}, repeats)
        tri = med.get("Triangle")
        rows.append(
            [dist, f"{len(P):,}"]
            + [fmt_time(med[name]) for name in tools]
            + [f"{med['incremental'] / med['dnc']:.2f}x", f"{med['layers'] / med['dnc']:.2f}x"]
            + ([f"{med['incremental'] / tri:.2f}x"] if tri else [])
        )
        print(f"  {dist} {len(P)}: " + ", ".join(f"{k} {fmt_time(v)}" for k, v in med.items()), file=sys.stderr, flush=True)
    head = ["points", "n", *tools, "incremental / dnc", "layers / dnc"] + (["incremental / Triangle"] if "Triangle" in tools else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


_FIRST_CALL = """
import sys, time, numpy as np
from scanmesh.delaunay2d import delaunay
P = np.random.default_rng(0).random((10**4, 2))
t = time.perf_counter(); delaunay(P, method=sys.argv[1]); print(time.perf_counter() - t)
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="only 10^5 uniform, 3 repeats")
    args = parser.parse_args(argv)
    cases = CASES[:1] if args.quick else CASES
    repeats = 3 if args.quick else args.repeats

    print(f"# Delaunay 2-D methods, median of {repeats}, {time.strftime('%Y-%m-%d')}, {os.cpu_count()} CPUs; {versions('triangle')}\n")
    print(_speed_table(repeats, cases))
    print("\n| first call at 10^4 points, fresh process | empty cache (compile) | warm cache |")
    print("|---|---|---|")
    for m in METHODS:
        cold, warm = map(float, fresh_runs(_FIRST_CALL, m))
        print(f"| {m} | {cold:.2f} s | {warm:.2f} s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Convex hulls and convex layers: scanmesh against Qhull and a read-once floor, in the same run.

    ./dev python -m benchmarks.bench_hull [--repeat 5] [--quick]

1. 2-D hull, 10^6 and 10^7 points uniform in a square, uniform in a disk, Gaussian, and
   10^5 points on a circle: ``convex_hull`` (sampled, monotone) against
   scipy.spatial.ConvexHull (Qhull) and the read-once floor ``np.min(P)`` — one pass
   over the same array (``np.min(P, axis=0)`` is shown too: numpy reduces that layout
   far slower than it reads it, so it is no floor). Every run checks sampled ==
   monotone; Qhull's vertex count is shown where its set differs (it decides in floats).
2. Convex layers of uniform points, 10^4 .. 10^6: time, number of layers, and the
   growth exponents fitted on log-log scale; the naive peel (one full sampled hull per
   layer) on the small sizes for comparison.
3. 3-D hull of 10^5 and 10^6 points against Qhull (same facets checked).
4. numba first-call times in fresh processes with an empty cache.

Times are medians of ``--repeat`` rounds in which every case runs once in turn (five
times as many rounds for the short 10^5 cases).
"""

from __future__ import annotations

import argparse
import ast
import os
import platform
import sys
from datetime import date
from pathlib import Path

import numba
import numpy as np
import scipy
from scipy.spatial import ConvexHull

from benchmarks.harness import fresh_runs, interleaved
from scanmesh.hull import convex_hull, convex_hull_3d, convex_layers

_FIRST_CALLS = """
import time
import numpy as np
t = {}
rng = np.random.default_rng(0)
t0 = time.perf_counter(); import scanmesh.hull as h; t["import"] = time.perf_counter() - t0
P = rng.random((20000, 2))
for name, f in [("convex_hull sampled", lambda: h.convex_hull(P)),
                ("convex_hull monotone", lambda: h.convex_hull(P, method="monotone")),
                ("convex_layers", lambda: h.convex_layers(P[:500])),
                ("convex_hull_3d", lambda: h.convex_hull_3d(rng.random((500, 3))))]:
    t0 = time.perf_counter(); f(); t[name] = time.perf_counter() - t0
print(t)
"""


def _markdown(header: list[str], rows: list[list[str]]) -> None:
    print("| " + " | ".join(header) + " |")
    print("|---|" + "---:|" * (len(header) - 1))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print()


def _t(seconds: float) -> str:
    return f"{seconds * 1e3:,.1f} ms" if seconds < 10 else f"{seconds:,.1f} s"


def datasets_2d(n: int, rng) -> dict:
    r, t = np.sqrt(rng.random(n)), rng.random(n) * 2 * np.pi
    return {
        "uniform square": rng.random((n, 2)),
        "uniform disk": np.column_stack([r * np.cos(t), r * np.sin(t)]),
        "Gaussian": rng.standard_normal((n, 2)),
    }


def hull_section(sizes, repeat: int, rng) -> None:
    print("### 2-D convex hull\n")
    header = ["data", "n", "floor np.min(P)", "np.min(P, axis=0)", "sampled", "monotone", "Qhull",
              "sampled / floor", "Qhull / sampled", "sampled / monotone", "hull (Qhull)"]  # fmt: skip
    rows = []
    sets = [(name, n, P) for n in sizes for name, P in datasets_2d(n, rng).items()]
    t = rng.random(100_000) * 2 * np.pi
    sets.append(("circle", 100_000, np.column_stack([np.cos(t), np.sin(t)])))
    for name, n, P in sets:
        cases = {
            "floor": lambda P=P: np.min(P),
            "axis0": lambda P=P: np.min(P, axis=0),
            "sampled": lambda P=P: convex_hull(P),
            "monotone": lambda P=P: convex_hull(P, method="monotone"),
            "qhull": lambda P=P: ConvexHull(P).vertices,
        }
        med, last = interleaved(cases, repeat if n > 10**5 else 5 * repeat)  # short cases: more rounds, less noise
        assert np.array_equal(last["sampled"], last["monotone"]), name
        # Qhull decides in floats with a tolerance: on the circle it drops nearly collinear vertices
        qhull = "" if set(last["sampled"].tolist()) == set(last["qhull"].tolist()) else f" ({len(last['qhull']):,})"
        rows.append([name, f"{n:,}", _t(med["floor"]), _t(med["axis0"]), _t(med["sampled"]), _t(med["monotone"]),
                     _t(med["qhull"]), f"{med['sampled'] / med['floor']:.2f}", f"{med['qhull'] / med['sampled']:.1f}",
                     f"{med['sampled'] / med['monotone']:.3f}", f"{len(last['sampled']):,}{qhull}"])  # fmt: skip
        print(f"  {name} {n:,} done", file=sys.stderr, flush=True)
    _markdown(header, rows)


def _naive_layers(P: np.ndarray) -> int:
    """Layers by one full hull (collinear points kept) per layer; returns their number."""
    left = P
    k = 0
    while len(left):
        on = np.zeros(len(left), dtype=bool)
        on[convex_hull(left, collinear=True)] = True
        if np.unique(left, axis=0).shape[0] <= 2 or on.all():
            return k + 1
        left = left[~on]
        k += 1
    return k


def layers_section(sizes, naive_sizes, repeat: int, rng) -> None:
    print("### Convex layers (uniform in a square)\n")
    rows = []
    ns, times, counts = [], [], []
    for n in sizes:
        P = rng.random((n, 2))
        cases = {"tree": lambda P=P: convex_layers(P)}
        if n in naive_sizes:
            cases["naive"] = lambda P=P: _naive_layers(P)
        med, last = interleaved(cases, repeat if n < 10**6 else max(3, repeat // 2 + 1))
        layers = int(last["tree"].max()) + 1
        if "naive" in last:
            assert last["naive"] == layers
        ns.append(n)
        times.append(med["tree"])
        counts.append(layers)
        rows.append([f"{n:,}", f"{layers:,}", _t(med["tree"]), f"{med['tree'] / n * 1e9:,.0f} ns",
                     _t(med["naive"]) if "naive" in med else "-"])  # fmt: skip
        print(f"  layers {n:,} done", file=sys.stderr, flush=True)
    _markdown(["n", "layers", "scanmesh (chain tree)", "per point", "naive peel (hull per layer)"], rows)
    slope_t = np.polyfit(np.log(ns), np.log(times), 1)[0]
    slope_l = np.polyfit(np.log(ns), np.log(counts), 1)[0]
    print(f"Fitted growth {ns[0]:,} .. {ns[-1]:,}: time ~ n^{slope_t:.2f}, layers ~ n^{slope_l:.2f} "
          f"(n log n over this range would fit ~ n^{np.polyfit(np.log(ns), np.log(np.array(ns) * np.log(ns)), 1)[0]:.2f}).\n")  # fmt: skip


def hull3d_section(sizes, repeat: int, rng) -> None:
    print("### 3-D convex hull\n")
    rows = []
    for n in sizes:
        v = rng.standard_normal((n, 3))
        for name, P in (("Gaussian", v), ("uniform cube", rng.random((n, 3))),
                        ("on a sphere", v / np.linalg.norm(v, axis=1)[:, None])):  # fmt: skip
            if name == "on a sphere" and n > 10**5:
                continue
            med, last = interleaved({"ours": lambda P=P: convex_hull_3d(P), "qhull": lambda P=P: ConvexHull(P).simplices}, repeat)
            same = {tuple(sorted(f)) for f in last["ours"].tolist()} == {tuple(sorted(f)) for f in last["qhull"].tolist()}
            assert same, name
            rows.append([name, f"{n:,}", _t(med["ours"]), _t(med["qhull"]), f"{med['ours'] / med['qhull']:.2f}",
                         f"{len(last['ours']):,}"])  # fmt: skip
    _markdown(["data", "n", "scanmesh", "Qhull", "scanmesh / Qhull", "facets"], rows)


def first_call_times() -> list[dict]:
    """First-call times in fresh processes: with an empty numba cache (compile), then with it filled (load)."""
    return [ast.literal_eval(out.strip().splitlines()[-1]) for out in fresh_runs(_FIRST_CALLS)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="rounds per case (median reported)")
    parser.add_argument("--quick", action="store_true", help="10^6 only for the hull, layers up to 10^5")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(20240607)
    info = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    cpu = next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")), platform.processor())
    print(f"Machine: {cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, numpy {np.__version__}, "
          f"scipy {scipy.__version__}, numba {numba.__version__}; {date.today()}; median of {args.repeat}.\n")  # fmt: skip
    convex_hull(rng.random((20000, 2)))  # compile (or load) outside the timings
    convex_layers(rng.random((300, 2)))
    convex_hull_3d(rng.random((300, 3)))
    hull_section([10**6] if args.quick else [10**6, 10**7], args.repeat, rng)
    layer_sizes = [10**4, 3 * 10**4, 10**5] if args.quick else [10**4, 3 * 10**4, 10**5, 3 * 10**5, 10**6]
    layers_section(layer_sizes, {10**4, 3 * 10**4}, args.repeat, rng)
    hull3d_section([10**5] if args.quick else [10**5, 10**6], args.repeat, rng)
    cold, warm = first_call_times()
    print("### numba first call (fresh process)\n")
    _markdown(["call", "empty cache (compile)", "cache filled (load)"],
              [[name, _t(cold[name]), _t(warm[name])] for name in cold])  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())

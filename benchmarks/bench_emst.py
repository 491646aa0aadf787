"""Euclidean MST: scanmesh's spanning-tree step against scipy.sparse.csgraph on the same
candidate graph, in the same run.

    ./dev python -m benchmarks.bench_emst [--n2d 1000000] [--n3d 100000] [--repeat 5]

- 2-D, uniform in the unit square: the Delaunay time (scanmesh.delaunay2d, or Qhull when
  the engine is missing, said so), then Kruskal and Prim on the Delaunay edges against
  scipy's ``minimum_spanning_tree`` (given the CSR matrix, and with the COO -> CSR
  conversion an edge list needs), the whole ``emst()``, and the edge-sorting options.
- 3-D: uniform in the unit cube, Gaussian clusters (a disconnected k-NN graph, so the
  component join runs) and the Stanford bunny's vertices: k-NN graph time, the same MST
  comparison on that graph, the whole ``emst()``, and how far the k-NN tree is from the
  exact EMST (scipy on the complete graph up to 10^4 points; beyond, scipy on Qhull's
  3-D Delaunay edges, which contain the EMST).

Times are medians of ``--repeat`` interleaved runs; numba's first-call compile time is
measured in a fresh process with an empty cache, apart from everything else.
"""

from __future__ import annotations

import argparse
import ast
import itertools
import os
import platform
import sys
import time
from datetime import date
from pathlib import Path

import numba
import numpy as np
import scipy
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree as scipy_mst
from scipy.spatial import Delaunay

import scanmesh
from benchmarks.harness import fresh_runs, interleaved
from scanmesh import spanning_tree as em

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
BUNNY = {
    "bunny res2 vertices": SHARED / "bunny" / "reconstruction" / "bun_zipper_res2.ply",
    "bunny full vertices": SHARED / "bunny" / "reconstruction" / "bun_zipper.ply",
}
COMPLETE_GRAPH_MAX = 10_000

_FIRST_CALLS = """
import time
import numpy as np
from scanmesh.spanning_tree import emst, minimum_spanning_tree
rng = np.random.default_rng(0)
e, w = rng.integers(0, 50, (200, 2)), rng.random(200)
out = {}
for m in ("kruskal", "prim"):
    t = time.perf_counter(); minimum_spanning_tree(50, e, w, method=m); out[m] = time.perf_counter() - t
p = np.concatenate([rng.random((40, 3)), rng.random((40, 3)) + 10])
t = time.perf_counter(); emst(p, k=4); out["3-D kNN tree + join"] = time.perf_counter() - t
print(out)
"""


@njit(cache=True)
def _numba_argsort(w):
    return np.argsort(w)


@njit(cache=True)
def _numba_mergesort(w):
    return np.argsort(w, kind="mergesort")


def table(header, rows):
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print()


def ms(seconds):
    return f"{seconds * 1e3:,.1f} ms"


def simplex_edges(simplices):
    """Unique undirected edges (i < j) of an (m, d+1) simplex array."""
    e = np.concatenate([simplices[:, [a, b]] for a, b in itertools.combinations(range(simplices.shape[1]), 2)])
    e = np.sort(e, axis=1).astype(np.int64)
    key = np.sort(e[:, 0] * (e.max() + 1) + e[:, 1])
    key = key[np.concatenate([[True], key[1:] != key[:-1]])]
    return np.stack([key // (e.max() + 1), key % (e.max() + 1)], axis=1)


def csr(n, edges, w):
    return coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()


def first_call_times():
    """numba first-call times in fresh processes: empty cache (compile), then warm cache (load)."""
    return [ast.literal_eval(out.strip().splitlines()[-1]) for out in fresh_runs(_FIRST_CALLS)]


def mst_rows(n, edges, w, repeat):
    """Kruskal, Prim and scipy on one graph; returns table rows and checks the totals agree."""
    g = csr(n, edges, w)
    cases = {
        "scanmesh kruskal": lambda: em.minimum_spanning_tree(n, edges, w, method="kruskal").weights.sum(),
        "scanmesh prim": lambda: em.minimum_spanning_tree(n, edges, w, method="prim").weights.sum(),
        "scipy csgraph (CSR given)": lambda: scipy_mst(g).sum(),
        "scipy csgraph + COO->CSR": lambda: scipy_mst(csr(n, edges, w)).sum(),
    }
    med, totals = interleaved(cases, repeat)
    ref = totals["scipy csgraph (CSR given)"]
    for name, total in totals.items():
        assert abs(total - ref) <= 1e-9 * ref, (name, total, ref)
    base = med["scipy csgraph (CSR given)"]
    return [[name, ms(t), f"{t / base:.2f}"] for name, t in med.items()]


def sort_rows(w, repeat):
    cases = {
        "packed keys, np.sort + run fix-up (used)": lambda: em._weight_order(w),
        "np.argsort (introsort)": lambda: np.argsort(w),
        "np.argsort(kind='stable')": lambda: np.argsort(w, kind="stable"),
        "np.argsort inside numba": lambda: _numba_argsort(w),
        "np.argsort(kind='mergesort') inside numba": lambda: _numba_mergesort(w),
    }
    _numba_argsort(w[:8]), _numba_mergesort(w[:8])  # compile (or load) outside the timing
    med, out = interleaved(cases, repeat)
    for order in out.values():
        assert (np.diff(w[order]) >= 0).all()
    base = med["np.argsort (introsort)"]
    return [[name, ms(t), f"{t / base:.2f}"] for name, t in med.items()]


def delaunay_2d(pts, repeat):
    """Delaunay edges and (triangulation time, edge extraction time, engine name)."""
    try:
        from scanmesh.delaunay2d import delaunay
    except ImportError:
        t = time.perf_counter()
        edges = simplex_edges(Delaunay(pts).simplices)
        return edges, time.perf_counter() - t, 0.0, "scipy.spatial.Delaunay (Qhull; scanmesh.delaunay2d missing)"
    tri_t, edge_t = [], []
    for _ in range(min(repeat, 3)):
        t0 = time.perf_counter()
        tri = delaunay(pts)
        t1 = time.perf_counter()
        edges = np.asarray(tri.edges)
        edge_t.append(time.perf_counter() - t1)
        tri_t.append(t1 - t0)
    return edges, float(np.median(tri_t)), float(np.median(edge_t)), "scanmesh.delaunay2d"


def exact_tree(pts):
    """Exact EMST edge set and total by scipy: complete graph (small n) or Qhull 3-D Delaunay edges."""
    n = pts.shape[0]
    if n <= COMPLETE_GRAPH_MAX:
        i, j = np.triu_indices(n, 1)
        cand, how = np.stack([i, j], axis=1), "complete graph"
    else:
        cand, how = simplex_edges(Delaunay(pts).simplices), "Qhull 3-D Delaunay edges"
    t = scipy_mst(csr(n, cand, em._edge_lengths(pts, cand))).tocoo()
    del cand
    pairs = np.sort(np.stack([t.row, t.col], axis=1), axis=1)
    return {tuple(p) for p in pairs}, float(t.data.sum()), how


def section_2d(n, repeat, rng):
    pts = rng.random((n, 2))
    edges, t_tri, t_edges, engine = delaunay_2d(pts, repeat)
    w = em._edge_lengths(pts, edges)
    print(f"### 2-D: {n:,} uniform points, {edges.shape[0]:,} Delaunay edges\n")
    print(f"Delaunay ({engine}): triangulation {ms(t_tri)}, `.edges` {ms(t_edges)}\n")
    rows = mst_rows(n, edges, w, repeat)
    if engine == "scanmesh.delaunay2d":
        med, _ = interleaved({"emst": lambda: em.emst(pts)}, repeat)
        rows.append(["whole `emst()` (dedupe + Delaunay + lengths + Kruskal)", ms(med["emst"]), ""])
    table(["MST step on the Delaunay edges", "median", "ratio to scipy"], rows)
    print(f"Sorting the {w.shape[0]:,} edge lengths:\n")
    table(["sort", "median", "ratio to np.argsort"], sort_rows(w, repeat))


def datasets_3d(n, rng):
    yield f"uniform cube, {n:,} points", rng.random((n, 3))
    centres = rng.random((200, 3)) * 100
    yield f"200 Gaussian clusters, {n:,} points", (centres[:, None, :] + rng.standard_normal((200, n // 200, 3))).reshape(-1, 3)
    for name, path in BUNNY.items():
        if path.is_file():
            yield name, np.asarray(scanmesh.read(path).vertices, dtype=np.float64)
        else:
            print(f"({name}: {path} not found, skipped)\n")


def section_3d(n, repeat, rng, k=16):
    accuracy = []
    for name, pts in datasets_3d(n, rng):
        m = pts.shape[0]
        med, out = interleaved({"knn": lambda pts=pts: em._knn_edges(pts, k)}, repeat)
        edges = out["knn"]
        w = em._edge_lengths(pts, edges)
        forest = em.minimum_spanning_tree(m, edges, w)
        print(f"### 3-D: {name}, k = {k}: {edges.shape[0]:,} edges, {forest.n_components} component(s)\n")
        rows = [["k-NN graph (cKDTree query + symmetrize)", ms(med["knn"]), ""]]
        rows += mst_rows(m, edges, w, repeat)
        cases = {"emst": lambda pts=pts: em.emst(pts, k=k)}
        if forest.n_components > 1:
            cases["join"] = lambda pts=pts, forest=forest: em._join_components(pts, forest.labels, forest.n_components)
        med, out = interleaved(cases, repeat)
        if "join" in med:
            rows.append([f"join of the {forest.n_components} components (Boruvka rounds)", ms(med["join"]), ""])
        rows.append(["whole `emst()` (k-NN graph + Kruskal + join)", ms(med["emst"]), ""])
        table(["step", "median", "ratio to scipy"], rows)
        r = out["emst"]
        t = time.perf_counter()
        exact, exact_total, how = exact_tree(pts)
        t_exact = time.perf_counter() - t
        common = len(exact & {tuple(e) for e in r.edges}) / max(len(exact), 1)
        accuracy.append([name, f"{r.total:.9g}", f"{exact_total:.9g}", f"{r.total / exact_total - 1:.2e}", f"{common:.4%}", f"{how} ({t_exact:.1f} s)"])
    print(f"How close the k-NN tree (k = {k}) is to the exact EMST:\n")
    table(["data", "k-NN tree length", "exact EMST length", "excess", "exact edges kept", "exact EMST by scipy on"], accuracy)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n2d", type=int, default=1_000_000)
    ap.add_argument("--n3d", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    cpu = next(
        (line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("model name")),
        platform.processor(),
    )
    print(
        f"{date.today()}, {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}, numba {numba.__version__}\n"
    )
    cold, warm = first_call_times()
    table(["numba first call", "empty cache (compile)", "warm cache (load)"], [[name, ms(cold[name]), ms(warm[name])] for name in cold])
    warm_up = np.random.default_rng(1).random((60, 3))
    for method in em.METHODS:  # load the kernels here, outside every timing below
        em.emst(warm_up[:, :2], method=method)
        em.emst(np.concatenate([warm_up, warm_up + 10]), method=method, k=3)
    rng = np.random.default_rng(20240501)
    section_2d(args.n2d, args.repeat, rng)
    section_3d(args.n3d, args.repeat, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())

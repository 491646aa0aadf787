"""Euclidean minimum spanning trees and minimum spanning forests (scanmesh.spanning_tree).

Oracles: scipy.sparse.csgraph.minimum_spanning_tree on the complete graph of the
distinct points (small n) and on the same candidate graph (large n); brute-force
closest pairs for the component joins.

2-D candidate edges come from the project's Delaunay engine (scanmesh.delaunay2d). Until
that package exports ``delaunay``, the module-wide fixture below injects scipy.spatial.Delaunay's
edges (raising DegenerateInputError on collinear input, as the engine does), and
``test_project_delaunay_engine_is_used`` is skipped, saying so.
"""

from __future__ import annotations

import math
import os
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, reject, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.sparse.csgraph import minimum_spanning_tree as scipy_mst
from scipy.spatial import Delaunay, QhullError, distance

import scanmesh
import scanmesh.spanning_tree as emst_mod
from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.spanning_tree import emst, local_spacing, minimum_spanning_tree, mst_adjacency


def _engine_available() -> bool:
    try:
        from scanmesh.delaunay2d import delaunay  # noqa: F401
    except ImportError:
        return False
    return True


# SCANMESH_TEST_SCIPY_DELAUNAY=1 runs the 2-D tests on the stand-in even when the engine
# exists, to tell an EMST bug from an engine bug.
HAVE_ENGINE = _engine_available() and not os.environ.get("SCANMESH_TEST_SCIPY_DELAUNAY")


def scipy_delaunay_edges(pts):
    """Unique Delaunay edges by Qhull, with the engine's contract on collinear input.

    Only hypothesis examples reach the reject() calls (fixed tests use points in general position).
    """
    try:
        tri = Delaunay(pts)
    except QhullError as exc:
        if all_collinear(pts):
            raise DegenerateInputError("all points are collinear") from exc
        reject()  # Qhull gave up on a thin but proper triangle set: no stand-in for an exact engine
    if len(tri.coplanar):  # Qhull left points out (rounding)
        reject()
    s = tri.simplices
    e = np.sort(np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0).astype(np.int64)


def all_collinear(pts):
    """Exact test by rational arithmetic."""
    (ax, ay), (bx, by) = (map(Fraction, pts[i]) for i in (0, 1))
    if ax == bx and ay == by:
        raise AssertionError("the stand-in expects distinct points")
    return all((bx - ax) * (Fraction(y) - ay) == (by - ay) * (Fraction(x) - ax) for x, y in pts[2:])


@pytest.fixture(scope="module", autouse=True)
def delaunay_engine():
    with pytest.MonkeyPatch.context() as mp:
        if not HAVE_ENGINE:
            mp.setattr(emst_mod, "_delaunay_edges", scipy_delaunay_edges)
        yield


def distinct(pts):
    return np.unique(pts + 0.0, axis=0)  # + 0.0 turns -0.0 into 0.0; np.unique compares rows bytewise


def exact_total(pts):
    """EMST length by scipy on the complete graph of the distinct points.

    Sparse input: scipy reads a dense matrix's entries within 1e-8 of 0 as "no edge".
    It also drops stored zeros, so a distance that underflows to 0 is stored as the
    smallest subnormal instead.
    """
    u = distinct(pts)
    n = u.shape[0]
    if n < 2:
        return 0.0
    i, j = np.triu_indices(n, 1)
    w = distance.pdist(u)
    w[w == 0] = np.nextafter(0.0, 1.0)
    return float(scipy_mst(coo_matrix((w, (i, j)), shape=(n, n)).tocsr()).sum())


def scipy_forest_total(n, edges, w):
    """scipy's minimum spanning forest weight of a graph with positive weights."""
    g = coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    return float(scipy_mst(g).sum())


def assert_spanning_tree(result, pts):
    n = pts.shape[0]
    e = result.edges
    assert e.shape == (max(n - 1, 0), 2) and e.dtype == np.int64
    assert result.lengths.shape == (e.shape[0],) and result.lengths.dtype == np.float64
    if n:
        assert (e[:, 0] < e[:, 1]).all() and e.min(initial=0) >= 0 and e.max(initial=0) < n
        g = coo_matrix((np.ones(e.shape[0]), (e[:, 0], e[:, 1])), shape=(n, n))
        assert connected_components(g, directed=False)[0] == 1
    np.testing.assert_allclose(result.lengths, [math.dist(pts[a], pts[b]) for a, b in e], rtol=4e-16, atol=0)
    assert result.total == pytest.approx(result.lengths.sum(), rel=1e-15, abs=0)


def grid_points(dim, max_n, span):
    """Small integer coordinates: duplicates, collinear runs and equal-length edges."""
    coords = st.integers(-span, span)
    return st.lists(st.tuples(*[coords] * dim), min_size=0, max_size=max_n).map(
        lambda rows: np.array(rows, dtype=np.float64).reshape(-1, dim)
    )


def float_points(dim, max_n):
    """Floats in [-1, 1] (below 1e-12 flushed to 0), scaled by 1e-9 .. 1e9 and offset by up to 1e6."""
    coords = st.floats(-1, 1).map(lambda x: x if abs(x) > 1e-12 else 0.0)
    rows = st.lists(st.tuples(*[coords] * dim), min_size=3, max_size=max_n)
    scale = st.sampled_from([1e-9, 1.0, 1e9])
    offset = st.sampled_from([0.0, 1e6])
    return st.builds(lambda r, s, o: np.array(r, dtype=np.float64) * s + o, rows, scale, offset)


PROPERTY = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@PROPERTY
@given(st.one_of(grid_points(2, 300, 12), grid_points(2, 60, 2), float_points(2, 200)))
def test_2d_matches_complete_graph(pts):
    expect = exact_total(pts)
    for method in ("kruskal", "prim"):
        r = emst(pts, method=method)
        assert_spanning_tree(r, pts)
        assert r.exact
        assert r.n_unique == distinct(pts).shape[0]
        assert r.total == pytest.approx(expect, rel=1e-12, abs=1e-12)


@PROPERTY
@given(st.one_of(grid_points(3, 150, 4), float_points(3, 150)), st.integers(1, 20))
def test_3d_is_one_tree_never_shorter_than_exact(pts, k):
    expect = exact_total(pts)
    r = emst(pts, k=k)
    assert_spanning_tree(r, pts)
    assert not r.exact and r.n_unique == distinct(pts).shape[0]
    assert r.total >= expect * (1 - 1e-12)
    assert r.n_join_edges == max(r.n_components_candidate - 1, 0)
    assert emst(pts, method="prim", k=k).total == pytest.approx(r.total, rel=1e-12)


@PROPERTY
@given(st.one_of(grid_points(3, 80, 3), float_points(3, 80)))
def test_3d_with_all_neighbours_is_exact(pts):
    r = emst(pts, k=max(pts.shape[0] - 1, 1))
    assert r.n_components_candidate == min(r.n_unique, 1)
    assert r.total == pytest.approx(exact_total(pts), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("method", ["kruskal", "prim"])
def test_integer_grids_with_ties_and_duplicates(method):
    rng = np.random.default_rng(13)
    grid = np.stack(np.meshgrid(np.arange(20.0), np.arange(25.0)), axis=-1).reshape(-1, 2)
    pts = np.concatenate([grid, grid[rng.integers(0, 500, 40)]])[rng.permutation(540)]
    r = emst(pts, method=method)
    assert_spanning_tree(r, pts)
    assert r.total == 499.0 and (r.lengths == 0).sum() == 40
    cloud = rng.integers(0, 30, (500, 2)).astype(float)
    assert emst(cloud, method=method).total == pytest.approx(exact_total(cloud), rel=1e-13)
    cube = rng.integers(0, 8, (500, 3)).astype(float)
    assert emst(cube, method=method, k=499).total == pytest.approx(exact_total(cube), rel=1e-13)


def test_collinear_points_give_the_sorted_chain():
    t = np.arange(50.0)
    pts = np.stack([3 * t - 7, -2 * t + 5], axis=1)[np.random.default_rng(0).permutation(50)]
    r = emst(pts)
    assert_spanning_tree(r, pts)
    assert r.exact and r.n_candidate_edges == 49
    assert r.total == pytest.approx(49 * np.hypot(3, 2), rel=1e-14)
    vertical = np.stack([np.zeros(7), [5.0, -1, 3, 0, 2, 9, 4]], axis=1)
    assert emst(vertical).total == 10.0


def test_duplicates_hang_off_their_first_occurrence_by_zero_length_edges():
    base = np.random.default_rng(1).random((40, 2))
    pts = np.concatenate([base, base[[3, 3, 7]], [[-0.0, 0.5], [0.0, 0.5]]])
    r = emst(pts)
    assert_spanning_tree(r, pts)
    assert r.n_unique == 41
    zero = r.edges[r.lengths == 0]
    assert sorted(map(tuple, zero)) == [(3, 40), (3, 41), (7, 42), (43, 44)]
    assert r.total == pytest.approx(exact_total(pts), rel=1e-13)


@pytest.mark.parametrize("dim", [2, 3])
def test_tiny_inputs(dim):
    for n in range(3):
        pts = np.arange(n * dim, dtype=float).reshape(n, dim)
        r = emst(pts)
        assert_spanning_tree(r, pts)
        assert r.total == pytest.approx(np.sqrt(dim) * dim * max(n - 1, 0))
    same = np.ones((5, dim))
    r = emst(same)
    assert_spanning_tree(r, same)
    assert r.n_unique == 1 and r.total == 0.0 and (r.edges[:, 0] == 0).all()


def test_kruskal_and_prim_give_the_same_tree_on_distinct_weights():
    pts = np.random.default_rng(2).random((3000, 2))
    a, b = emst(pts, method="kruskal"), emst(pts, method="prim")
    assert {tuple(e) for e in a.edges} == {tuple(e) for e in b.edges}
    assert a.total == pytest.approx(b.total, rel=1e-14)


def test_result_does_not_depend_on_input_order():
    rng = np.random.default_rng(3)
    pts = rng.random((2000, 3))
    perm = rng.permutation(2000)
    a, b = emst(pts), emst(pts[perm])
    assert {tuple(e) for e in a.edges} == {tuple(sorted(perm[e])) for e in b.edges}


def test_inputs_are_accepted_as_given_and_not_modified():
    pts = np.random.default_rng(4).integers(0, 30, (200, 2)).astype(np.int32)
    keep = pts.copy()
    a = emst(pts)
    np.testing.assert_array_equal(pts, keep)
    assert a.total == pytest.approx(emst(pts.astype(np.float32)).total, rel=1e-14)
    assert a.total == pytest.approx(exact_total(pts.astype(float)), rel=1e-13)


def test_bad_input_is_refused():
    with pytest.raises(InvalidDataError, match="point 1 has a non-finite"):
        emst([[0.0, 0.0], [np.nan, 1.0], [1.0, 2.0]])
    with pytest.raises(ValueError, match=r"\(n, 2\) or \(n, 3\)"):
        emst(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="method"):
        emst(np.zeros((4, 2)), method="boruvka")
    with pytest.raises(ValueError, match="k must"):
        emst(np.zeros((4, 3)), k=0)
    with pytest.raises(ValueError, match=r"\[0, 3\)"):
        minimum_spanning_tree(3, [[0, 3]], [1.0])
    with pytest.raises(InvalidDataError, match="NaN"):
        minimum_spanning_tree(3, [[0, 1]], [np.nan])
    with pytest.raises(ValueError, match="reduce"):
        local_spacing(2, [[0, 1]], [1.0], reduce="median")


def random_graph(rng, n, m, *, integer_weights):
    edges = rng.integers(0, n, (m, 2))
    w = rng.integers(1, 5, m).astype(float) if integer_weights else rng.random(m) + 0.01
    return edges, w


@pytest.mark.parametrize("integer_weights", [False, True])
def test_forest_of_a_disconnected_multigraph_matches_scipy(integer_weights):
    rng = np.random.default_rng(5)
    n = 3000
    edges, w = random_graph(rng, n, 2500, integer_weights=integer_weights)
    edges = np.concatenate([edges, edges[:300], [[7, 7]]])  # parallel edges, a self loop
    w = np.concatenate([w, w[:300] + 1, [0.001]])
    simple = np.sort(edges, axis=1)
    key, first = np.unique(simple[:, 0] * n + simple[:, 1], return_index=True)
    lightest = np.full(key.shape[0], np.inf)
    np.minimum.at(lightest, np.searchsorted(key, simple[:, 0] * n + simple[:, 1]), w)
    loops = key // n == key % n
    expect = scipy_forest_total(n, simple[first][~loops], lightest[~loops])
    n_comp, comp = connected_components(coo_matrix((np.ones(len(w)), (edges[:, 0], edges[:, 1])), shape=(n, n)), directed=False)
    results = [minimum_spanning_tree(n, edges, w, method=m) for m in ("kruskal", "prim")]
    for f in results:
        assert f.n_components == n_comp and f.edges.shape == (n - n_comp, 2)
        assert f.weights.sum() == pytest.approx(expect, rel=1e-12)
        np.testing.assert_array_equal(np.sort(edges[f.index], axis=1), f.edges)
        np.testing.assert_array_equal(w[f.index], f.weights)
        # same partition as scipy, numbered by each component's smallest vertex
        first_vertex = np.unique(f.labels, return_index=True)[1]
        assert (np.diff(first_vertex) > 0).all()
        assert len({(a, b) for a, b in zip(f.labels, comp)}) == n_comp
    np.testing.assert_array_equal(results[0].labels, results[1].labels)
    if not integer_weights:
        assert set(results[0].index) == set(results[1].index)


def test_negative_weights_and_empty_graphs():
    rng = np.random.default_rng(6)
    edges, w = random_graph(rng, 200, 800, integer_weights=False)
    w -= 0.5
    k, p = (minimum_spanning_tree(200, edges, w, method=m) for m in ("kruskal", "prim"))
    assert k.weights.sum() == pytest.approx(p.weights.sum(), rel=1e-12)
    for m in ("kruskal", "prim"):
        f = minimum_spanning_tree(4, np.empty((0, 2), int), [], method=m)
        assert f.n_components == 4 and f.edges.shape == (0, 2)
        np.testing.assert_array_equal(f.labels, np.arange(4))
        assert minimum_spanning_tree(0, [], [], method=m).n_components == 0


def test_large_delaunay_graph_matches_scipy_on_the_same_edges():
    pts = np.random.default_rng(7).random((100_000, 2))
    edges = scipy_delaunay_edges(pts)
    w = np.sqrt(((pts[edges[:, 0]] - pts[edges[:, 1]]) ** 2).sum(axis=1))
    expect = scipy_forest_total(pts.shape[0], edges, w)
    for m in ("kruskal", "prim"):
        f = minimum_spanning_tree(pts.shape[0], edges, w, method=m)
        assert f.n_components == 1 and f.weights.sum() == pytest.approx(expect, rel=1e-12)


def test_large_knn_graph_matches_scipy_on_the_same_edges():
    pts = np.random.default_rng(8).standard_normal((50_000, 3))
    edges = emst_mod._knn_edges(pts, 16)
    w = emst_mod._edge_lengths(pts, edges)
    r = emst(pts)
    assert r.n_candidate_edges == edges.shape[0] and r.n_components_candidate == 1
    assert r.total == pytest.approx(scipy_forest_total(pts.shape[0], edges, w), rel=1e-12)


def brute_component_links(pts, labels):
    """Length of the MST of the graph of components, linked by their closest pairs (brute force)."""
    c = labels.max() + 1
    link = np.zeros((c, c))
    for a in range(c):
        for b in range(a + 1, c):
            link[a, b] = distance.cdist(pts[labels == a], pts[labels == b]).min()
    return float(scipy_mst(link).sum())


@pytest.mark.parametrize("method", ["kruskal", "prim"])
def test_components_are_joined_by_the_mst_of_their_closest_pairs(method):
    rng = np.random.default_rng(9)
    centres = rng.random((37, 3)) * 40
    pts = np.concatenate([c + rng.standard_normal((rng.integers(1, 30), 3)) * 0.3 for c in centres])
    r = emst(pts, k=3, method=method)
    assert_spanning_tree(r, pts)
    assert r.n_components_candidate > 10 and r.n_join_edges == r.n_components_candidate - 1
    forest = minimum_spanning_tree(len(pts), emst_mod._knn_edges(pts, 3), emst_mod._edge_lengths(pts, emst_mod._knn_edges(pts, 3)))
    joined = r.lengths[-r.n_join_edges :].sum()
    assert joined == pytest.approx(brute_component_links(pts, forest.labels), rel=1e-12)
    assert r.total == pytest.approx(forest.weights.sum() + joined, rel=1e-12)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=50),
    st.lists(st.integers(0, 5), min_size=0, max_size=3000),
    st.integers(0, 60),
)
def test_weight_order_sorts_runs_the_truncated_key_cannot_tell_apart(base, picks, ulps):
    """Weights a few ulps apart share the packed key's kept bits; the run fix-up must order them."""
    base = np.array(base + [0.0, -0.0])
    w = base[np.array(picks, dtype=int) % base.shape[0]] if picks else base
    w = np.array([np.nextafter(x, np.inf * (1 if i % 2 else -1)) if i % 3 else x for i, x in enumerate(w)])
    w = w + np.spacing(np.abs(w) + 1e-300) * (np.arange(w.shape[0]) % (ulps + 1))
    order = emst_mod._weight_order(np.ascontiguousarray(w))
    np.testing.assert_array_equal(np.sort(order), np.arange(w.shape[0]))
    assert (np.diff(w[order]) >= 0).all()


def test_weight_order_on_one_run_in_reverse():
    w = 1.0 + np.spacing(1.0) * np.arange(5000)[::-1]  # all share the kept bits; index order is backwards
    order = emst_mod._weight_order(w)
    np.testing.assert_array_equal(order, np.arange(5000)[::-1])


def test_local_spacing_against_loops():
    rng = np.random.default_rng(10)
    n = 60
    edges = rng.integers(0, n - 5, (70, 2))  # the last five points get no edge
    w = rng.random(70)
    for reduce, fn in (("mean", np.mean), ("max", np.max), ("min", np.min)):
        got = local_spacing(n, edges, w, reduce=reduce)
        for x in range(n):
            at = w[(edges == x).any(axis=1)]
            at = np.concatenate([at, w[(edges[:, 0] == x) & (edges[:, 1] == x)]])  # a self loop touches x twice
            if at.size:
                assert got[x] == pytest.approx(fn(at), rel=1e-14)
            else:
                assert np.isnan(got[x])


def test_mst_adjacency_is_symmetric_csr():
    pts = np.random.default_rng(11).random((500, 3))
    r = emst(pts)
    indptr, indices = mst_adjacency(500, r.edges)
    assert indptr.shape == (501,) and indices.shape == (2 * 499,)
    pairs = {(x, int(y)) for x in range(500) for y in indices[indptr[x] : indptr[x + 1]]}
    assert pairs == {(int(a), int(b)) for a, b in r.edges} | {(int(b), int(a)) for a, b in r.edges}


def test_bunny_vertices_knn_tree_is_close_to_exact(shared_data):
    pts = np.asarray(scanmesh.read(shared_data / "bunny" / "reconstruction" / "bun_zipper_res3.ply").vertices, dtype=np.float64)
    assert pts.shape == (1889, 3)
    r = emst(pts)
    assert_spanning_tree(r, pts)
    ratio = r.total / exact_total(pts)
    assert 1.0 - 1e-12 <= ratio < 1.001, ratio


@pytest.mark.skipif(
    not HAVE_ENGINE,
    reason="scanmesh.delaunay2d is not importable yet (or SCANMESH_TEST_SCIPY_DELAUNAY is set): the 2-D tests ran on scipy's Delaunay edges",
)
def test_project_delaunay_engine_is_used():
    pts = np.random.default_rng(12).random((5000, 2))
    edges = emst_mod._delaunay_edges(pts)
    assert {tuple(e) for e in np.sort(edges, axis=1)} == {tuple(e) for e in scipy_delaunay_edges(pts)}
    r = emst(pts)
    assert r.exact and r.n_candidate_edges == edges.shape[0]
    with pytest.raises(DegenerateInputError):
        emst_mod._delaunay_edges(np.stack([np.arange(5.0), np.arange(5.0)], axis=1))

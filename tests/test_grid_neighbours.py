"""PointIndex (grid k nearest neighbours) against brute force and scipy's cKDTree."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from scanmesh.errors import InvalidDataError
from scanmesh.grid_neighbours import (
    MIN_POINTS,
    PointIndex,
    _counting_sort,
    _offset_type,
    _squared_cell_counts,
)
from scanmesh.row_threads import SPLIT_MIN


def _squared(q, p):
    """``(m, n)`` squared distances, summed as the index and cKDTree sum them."""
    d = q[:, None, :] - p[None, :, :]
    return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]


def _brute(p, q, k):
    """The k nearest by (squared distance, index), padded with (inf, n) like cKDTree."""
    d2 = _squared(q, p)
    order = np.argsort(d2, axis=1, kind="stable")[:, :k]  # stable: equal distances by index
    dist = np.sqrt(np.take_along_axis(d2, order, axis=1))
    pad = k - order.shape[1]
    if pad > 0:
        dist = np.hstack([dist, np.full((len(q), pad), np.inf)])
        order = np.hstack([order, np.full((len(q), pad), len(p))])
    return dist, order


def _assert_valid_ties(p, q, dist, idx):
    """Each returned index is at its distance, indices are distinct, tied runs ascend."""
    real = idx < len(p)
    got = np.sqrt(_squared_rows(q, p, idx, real))
    np.testing.assert_array_equal(got[real], dist[real])
    ordered = np.sort(np.where(real, idx, -1 - np.arange(idx.shape[1])), axis=1)
    assert np.all(ordered[:, 1:] != ordered[:, :-1])
    tied = (dist[:, 1:] == dist[:, :-1]) & real[:, 1:]
    assert np.all(idx[:, 1:][tied] > idx[:, :-1][tied])


def _squared_rows(q, p, idx, real):
    """``(m, k)`` squared distances from each query to its returned points (padding columns measured to point 0)."""
    safe = np.where(real, idx, 0)
    d = q[:, None, :] - p[safe]
    return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]


def _assert_like_kdtree(p, q, k, dist, idx, workers=1):
    """Distances equal to cKDTree's bit for bit; indices equal wherever the distance is
    not tied (cKDTree's tie order is unspecified)."""
    kd, ki = cKDTree(p).query(q, k=k, workers=workers)
    if k == 1:
        kd, ki, dist, idx = kd[:, None], ki[:, None], dist[:, None], idx[:, None]
    np.testing.assert_array_equal(dist, kd)
    padded = np.hstack([dist, np.full((len(q), 1), np.inf)])
    alone = np.ones(dist.shape, bool)
    alone[:, 1:] &= dist[:, 1:] != dist[:, :-1]
    alone &= dist != padded[:, 1:]  # nor with the next, nor with a point left out at the k-th
    alone[:, -1] = False
    np.testing.assert_array_equal(idx[alone], ki[alone])
    _assert_valid_ties(p, q, dist, idx)


def _assert_like_brute(index, q, k):
    """``index.query(q, k)`` equals brute force: distances always, indices (ties included)
    on the grid backend, indices up to ties on the kdtree backend."""
    p = index.data
    dist, idx = index.query(q, k=k)
    want_d, want_i = _brute(p, q, k)
    if k == 1:
        want_d, want_i = want_d[:, 0], want_i[:, 0]
    np.testing.assert_array_equal(dist, want_d)
    if index.backend == "grid":
        np.testing.assert_array_equal(idx, want_i)
    else:
        _assert_like_kdtree(p, q, k, dist, idx)


@st.composite
def clouds(draw, max_n=2000):
    """``(points (n, 3) float64, kind)``: uniform cube, sphere, flat integer grid (exact
    ties), clusters, clusters with a far outlier; optionally scaled and offset like UTM
    data; half of them with fewer than MIN_POINTS points (the kdtree backend)."""
    kind = draw(st.sampled_from(["cube", "sphere", "grid", "clusters", "outlier"]))
    n = draw(st.one_of(st.integers(1, MIN_POINTS), st.integers(MIN_POINTS, max_n)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if kind == "cube":
        p = rng.random((n, 3))
    elif kind == "sphere":
        v = rng.normal(size=(n, 3))
        p = v / np.linalg.norm(v, axis=1, keepdims=True)
    elif kind == "grid":
        w = max(1, int(np.sqrt(n)))
        x, y = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(-(-n // w), dtype=np.float64))
        p = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])[:n]
        p = p[rng.permutation(len(p))]
    else:
        centres = rng.random((3, 3))
        p = centres[rng.integers(0, 3, n)] + rng.normal(scale=1e-2, size=(n, 3))
        if kind == "outlier":
            p[rng.integers(0, n)] = [1e6, -1e6, 1e6]
    if kind != "grid" and draw(st.booleans()):
        p = p * draw(st.sampled_from([1e-6, 1e3])) + draw(st.sampled_from([0.0, 5e6]))
    return np.ascontiguousarray(p), kind


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(clouds(max_n=400), st.integers(1, 40))
def test_equals_brute_force_ties_included(cloud, k):
    p, kind = cloud
    index = PointIndex(p)
    event(f"{kind}: {index.backend}")
    _assert_like_brute(index, p, k)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(clouds(), st.integers(1, 70))
def test_equals_kdtree(cloud, k):
    p, kind = cloud
    index = PointIndex(p)
    event(f"{kind}: {index.backend}")
    dist, idx = index.query(p, k=k)
    assert dist.dtype == np.float64 and idx.dtype == np.int64
    _assert_like_kdtree(p, p, k, dist, idx)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(clouds(max_n=1000), st.integers(1, 20), st.integers(0, 2**32 - 1))
def test_queries_off_the_points(cloud, k, seed):
    """Centroids of random triples, and points far outside the bounding box."""
    p, kind = cloud
    rng = np.random.default_rng(seed)
    centroids = p[rng.integers(0, len(p), (50, 3))].mean(axis=1)
    lo, hi = p.min(axis=0), p.max(axis=0)
    span = np.maximum(hi - lo, 1.0)
    far = lo + span * rng.uniform(-50, 50, (20, 3))
    q = np.vstack([centroids, far])
    index = PointIndex(p)
    event(f"{kind}: {index.backend}")
    _assert_like_brute(index, q, k)


def test_grid_ties_go_to_the_lower_index():
    """An integer grid: most neighbours are tied; the k-th place goes to the lowest index."""
    x, y = np.meshgrid(np.arange(40.0), np.arange(30.0))
    p = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    p = p[np.random.default_rng(3).permutation(len(p))]
    index = PointIndex(p)
    assert index.backend == "grid"
    for k in (2, 5, 9, 13):
        _assert_like_brute(index, p, k)


def test_two_workers_give_the_same_arrays():
    rng = np.random.default_rng(5)
    v = rng.normal(size=(3 * SPLIT_MIN, 3))
    p = v / np.linalg.norm(v, axis=1, keepdims=True)
    index = PointIndex(p)
    assert index.backend == "grid"
    q = np.vstack([p, rng.random((SPLIT_MIN, 3))])
    one = index.query(q, k=17, workers=1)
    for workers in (2, -1):
        two = index.query(q, k=17, workers=workers)
        np.testing.assert_array_equal(one[0], two[0])
        np.testing.assert_array_equal(one[1], two[1])
    _assert_like_kdtree(p, q, 17, *one)


def test_input_not_modified_and_read_only_accepted():
    p = np.random.default_rng(7).random((500, 3))
    keep = p.copy()
    p.setflags(write=False)
    index = PointIndex(p)
    assert index.data is p and index.n == 500 and index.backend == "grid"
    q = p[:100]
    dist, idx = index.query(q, k=8, workers=2)
    np.testing.assert_array_equal(p, keep)
    _assert_like_kdtree(keep, keep[:100], 8, dist, idx)


def test_other_dtypes_are_converted_once():
    p32 = np.random.default_rng(8).random((300, 3)).astype(np.float32)
    index = PointIndex(p32)
    assert index.data.dtype == np.float64
    dist, idx = index.query(p32, k=4)
    _assert_like_kdtree(p32.astype(np.float64), p32.astype(np.float64), 4, dist, idx)


def test_shapes_like_kdtree():
    p = np.random.default_rng(9).random((200, 3))
    index = PointIndex(p)
    d, i = index.query(p[:7])
    kd, ki = cKDTree(p).query(p[:7])
    assert d.shape == i.shape == kd.shape == (7,)
    np.testing.assert_array_equal(d, kd)
    np.testing.assert_array_equal(i, ki)
    d, i = index.query(p[:0], k=3)
    assert d.shape == i.shape == (0, 3)
    d, i = index.query(p[:0])
    assert d.shape == i.shape == (0,)


def test_more_neighbours_than_points_are_padded():
    for n in (5, MIN_POINTS + 10):
        p = np.random.default_rng(n).random((n, 3))
        d, i = PointIndex(p).query(p, k=n + 3)
        kd, _ = cKDTree(p).query(p, k=n + 3)
        np.testing.assert_array_equal(d, kd)
        assert np.all(np.isinf(d[:, n:])) and np.all(i[:, n:] == n)


def test_non_finite_points_raise_one_line():
    p = np.random.default_rng(10).random((100, 3))
    p[42, 1] = np.nan
    with pytest.raises(InvalidDataError, match="point 42"):
        PointIndex(p)
    index = PointIndex(np.random.default_rng(11).random((100, 3)))
    with pytest.raises(InvalidDataError, match="point 0"):
        index.query(np.array([[np.inf, 0.0, 0.0]]), k=2)


def test_bad_arguments():
    index = PointIndex(np.random.default_rng(12).random((100, 3)))
    with pytest.raises(ValueError, match="k >= 1"):
        index.query(index.data, k=0)
    with pytest.raises(ValueError, match="workers"):
        index.query(index.data, k=2, workers=0)
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        index.query(index.data[:, :2], k=2)
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        PointIndex(np.zeros((10, 2)))


def test_fallback_to_kdtree():
    rng = np.random.default_rng(13)
    cases = {
        "tiny": rng.random((MIN_POINTS - 1, 3)),
        "all equal": np.ones((500, 3)),
        "far outlier": np.vstack([rng.normal(scale=1e-3, size=(5000, 3)), [[1e9, 1e9, 1e9]]]),
        "box past the float range": rng.uniform(-1.0, 1.0, (200, 3)) * 1.5e308,
    }
    for name, p in cases.items():
        index = PointIndex(p)
        assert index.backend == "kdtree", name
        dist, idx = index.query(p, k=6)
        with np.errstate(over="ignore"):  # the huge box's distances overflow to inf
            _assert_like_kdtree(p, p, 6, dist, idx)


def test_degenerate_but_gridded():
    """Collinear and coplanar clouds still get a grid (one cell thick) and exact answers."""
    t = np.random.default_rng(14).random(800)
    line = np.column_stack([t, 2 * t, -t])
    plane = np.column_stack([t, t[::-1], np.zeros_like(t)])
    for p in (line, plane):
        index = PointIndex(p)
        assert index.backend == "grid"
        _assert_like_brute(index, p, 9)


def test_bunny_vertices_like_kdtree(shared_data):
    from scanmesh import read

    p = np.ascontiguousarray(read(shared_data / "bunny/reconstruction/bun_zipper.ply").vertices, dtype=np.float64)
    index = PointIndex(p)
    assert index.backend == "grid"
    dist, idx = index.query(p, k=17, workers=-1)
    _assert_like_kdtree(p, p, 17, dist, idx, workers=-1)
    rows = np.random.default_rng(15).choice(len(p), 2000, replace=False)
    for k in (33, 65):
        dist, idx = index.query(p[rows], k=k)
        _assert_like_kdtree(p, p[rows], k, dist, idx)


def _sphere(n, seed=0):
    p = np.random.default_rng(seed).normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1)[:, None]


def test_queries_at_huge_distances_are_answered_like_kdtree():
    # squared distances past 1e308 overflow: a grid search would index its cells with NaN
    p = _sphere(3000)
    index = PointIndex(p)
    assert index.backend == "grid"
    q = np.vstack([[[1e300, 0, 0], [0, -1e300, 1e300]], np.random.default_rng(1).normal(size=(20, 3)) * 1e160])
    dist, idx = index.query(q, k=10)
    ref_dist, ref_idx = cKDTree(p).query(q, k=10)
    np.testing.assert_array_equal(dist, ref_dist)
    finite = np.isfinite(ref_dist)
    assert np.array_equal(idx[~finite], ref_idx[~finite])


@pytest.mark.parametrize("scale", [1e-200, 1e-310])
def test_tiny_coordinates_fall_back_and_stay_exact(scale):
    # squared distances of such coordinates underflow to 0 (and 1 / cell size overflows)
    p = _sphere(2000) * scale
    index = PointIndex(p)
    assert index.backend == "kdtree"
    dist, idx = index.query(p[:300], k=20)
    assert all(len(set(row)) == 20 for row in idx.tolist())
    np.testing.assert_array_equal(dist, cKDTree(p).query(p[:300], k=20)[0])


def test_cell_rounding_slack():
    # midpoints of a lattice whose cell walls fall on them: without the slack on the
    # search bounds, rounding of the cell coordinates loses neighbours
    x, y = np.meshgrid(np.arange(18.0), np.arange(18.0))
    p = 7.0 * np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    a, b = np.random.default_rng(0).integers(0, len(p), (2000, 2)).T
    q = (p[a] + p[b]) / 2
    dist, idx = PointIndex(p).query(q, k=3)
    ref_dist, ref_idx = _brute(p, q, 3)
    np.testing.assert_array_equal(dist, ref_dist)
    np.testing.assert_array_equal(idx, ref_idx)


def test_workers_must_be_an_integer():
    index = PointIndex(_sphere(100))
    for bad in (None, 1.5, True):
        with pytest.raises(ValueError, match="workers"):
            index.query(index.data, k=2, workers=bad)


@pytest.mark.parametrize("kind", [np.int32, np.int64])
def test_counting_sort_and_cell_counts_in_either_offset_type(kind):
    rng = np.random.default_rng(3)
    keys = rng.integers(0, 50, size=400).astype(kind)
    start, order = np.zeros(51, kind), np.empty(400, kind)
    _counting_sort(keys, start, order)
    counts = np.bincount(keys, minlength=50)
    np.testing.assert_array_equal(start, np.concatenate([[0], np.cumsum(counts)]))
    np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
    assert _squared_cell_counts(keys, np.zeros(50, kind)) == int((counts.astype(np.int64) ** 2).sum())


def test_offsets_widen_to_int64_only_past_int32():
    assert _offset_type(8 * 10**6, 10**6) is np.int32
    assert _offset_type(2**31 - 2, 10) is np.int32
    assert _offset_type(2**31, 10) is np.int64 and _offset_type(10, 2**31) is np.int64


def test_grid_offsets_are_int32_for_a_usual_cloud():
    rng = np.random.default_rng(4)
    v = rng.normal(size=(5000, 3))
    index = PointIndex(v / np.linalg.norm(v, axis=1, keepdims=True))
    assert index.backend == "grid" and index._start.dtype == np.int32 and index._order.dtype == np.int32


def test_int64_offsets_give_the_same_neighbours(monkeypatch):
    from scanmesh import grid_neighbours

    rng = np.random.default_rng(5)
    v = rng.normal(size=(20_000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    q = rng.normal(size=(3000, 3))
    narrow = PointIndex(v)
    monkeypatch.setattr(grid_neighbours, "_offset_type", lambda n_cells, n: np.int64)
    wide = PointIndex(v)
    assert narrow._start.dtype == np.int32 and wide._start.dtype == np.int64 and wide._order.dtype == np.int64
    for x in (v, q):
        a, b = narrow.query(x, k=17, workers=-1), wide.query(x, k=17, workers=-1)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])

"""The incremental and layer Delaunay methods: validity on hard inputs, agreement with dnc and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from scipy.spatial import Delaunay

from scanmesh.delaunay2d import delaunay
from scanmesh.delaunay2d.flips import make_delaunay
from scanmesh.delaunay2d.layers import neighbors_of
from scanmesh.errors import DegenerateInputError
from tests.oracles import check_delaunay, incircle_exact, triangle_set
from tests.strategies import hard_point_sets
from tests.test_delaunay import HARD, _grid

METHODS = ["incremental", "layers"]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", sorted(HARD))
def test_hard_inputs_are_valid_delaunay(name, method):
    pts = HARD[name]()
    check_delaunay(delaunay(pts, method=method), pts)


def test_million_point_grid_incremental():
    """The 1000x1000 integer grid: every unit square is cocircular, the hull has 3996 points."""
    pts = _grid(1000)
    tri = delaunay(pts, method="incremental")
    check_delaunay(tri, pts, exact=False)
    assert len(tri.hull) == 3996 and len(tri.triangles) == 2 * 10**6 - 2 - 3996


@pytest.mark.parametrize("w,h", [(2, 2), (3, 2), (2, 9), (7, 7), (40, 3), (1, 5)])
def test_small_grids_layers(w, h):
    """Small grids peel into rectangles, the last layer often a segment or a single point."""
    pts = _grid(w, h)
    if w == 1:
        pts = np.vstack([pts, [[3.0, 2.0]]])  # a column plus one point: two layers, the inner a segment
    check_delaunay(delaunay(pts, method="layers"), pts)


@pytest.mark.parametrize("method", METHODS)
@settings(max_examples=120, deadline=None)
@given(pts=hard_point_sets())
def test_hypothesis_hard_sets_valid_and_equal_to_dnc_where_unique(pts, method):
    """Valid on every hard set (or the same DegenerateInputError as dnc); without four
    cocircular points the Delaunay triangulation is unique, so then it equals dnc's."""
    try:
        ref = delaunay(pts, method="dnc")
    except DegenerateInputError:
        with pytest.raises(DegenerateInputError):
            delaunay(pts, method=method)
        return
    tri = delaunay(pts, method=method)
    check_delaunay(tri, pts)
    if not _has_cocircular_edge(ref, pts):
        assert triangle_set(tri) == triangle_set(ref)


def _has_cocircular_edge(tri, pts) -> bool:
    T, N = tri.triangles, tri.neighbors
    for t in range(len(T)):
        for j in range(3):
            u = N[t, j]
            if u > t:
                q = T[u][np.flatnonzero(N[u] == t)[0]]
                if incircle_exact(*pts[T[t]], pts[q]) == 0:
                    return True
    return False


def _coordinate_triangles(tri, pts) -> np.ndarray:
    """(m, 6) the triangles as coordinates, vertices and rows in lexicographic order."""
    c = pts[tri.triangles]
    c = np.take_along_axis(c, np.lexsort((c[..., 1], c[..., 0]), axis=-1)[..., None], axis=1).reshape(-1, 6)
    return c[np.lexsort(c.T[::-1])]


@pytest.mark.parametrize("name", ["uniform", "grid100", "circle625_centre", "grid_duplicates", "collinear_runs"])
def test_independent_of_input_order(name):
    """Each method returns the same triangles (as coordinates) for a shuffled input."""
    pts = HARD[name]()
    perm = np.random.default_rng(8).permutation(len(pts))
    for method in METHODS:
        a = _coordinate_triangles(delaunay(pts, method=method), pts)
        b = _coordinate_triangles(delaunay(pts[perm], method=method), pts[perm])
        assert np.array_equal(a, b), method


@pytest.mark.parametrize("method", METHODS)
def test_real_scan_xy(shared_data, method):
    import scanmesh

    path = shared_data / "bunny" / "scans" / "bun000.ply"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    pts = np.asarray(scanmesh.read(path).points)[:, :2]
    tri = delaunay(pts, method=method)
    check_delaunay(tri, pts, exact=False)
    assert triangle_set(tri) == triangle_set(delaunay(pts, method="dnc")) or _has_cocircular_edge(tri, pts)


def test_unknown_method_lists_all():
    with pytest.raises(ValueError, match="dnc, incremental, layers"):
        delaunay(np.random.default_rng(0).random((5, 2)), method="qhull")


def test_make_delaunay_flips_a_fan():
    """Lawson flips turn a fan over a convex polygon (skinny triangles) into the Delaunay triangulation."""
    t = np.sort(np.random.default_rng(4).random(40)) * 2 * np.pi
    pts = np.column_stack([np.cos(t) * 3, np.sin(t)])  # random points on an ellipse, in convex position
    T = np.array([[0, i, i + 1] for i in range(1, 39)], dtype=np.int32)
    N = neighbors_of(T, 40)
    flips = make_delaunay(pts, T, N, len(T))
    assert flips > 0
    assert triangle_set(T) == triangle_set(Delaunay(pts).simplices)
    assert (neighbors_of(T, 40) == N).all()

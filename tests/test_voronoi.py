"""The Voronoi dual: circumcentres, ridges, and cells clipped to a box that tile it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scanmesh.delaunay2d import delaunay, voronoi
from scanmesh.errors import DegenerateInputError
from tests.test_delaunay import HARD


def _area(poly: np.ndarray) -> float:
    x, y = (poly - poly[0]).T
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _inside(poly: np.ndarray, q: np.ndarray, tol: float) -> bool:
    d = np.roll(poly, -1, axis=0) - poly
    r = q - poly
    return bool((d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0] >= -tol).all())


def _check(pts: np.ndarray, bbox=None, probes: int = 400, seed: int = 0) -> None:
    tri = delaunay(pts)
    vor = voronoi(tri, bbox=bbox)
    box = vor.bbox
    # circumcentres equidistant from the three vertices
    P = tri.points
    dist = np.linalg.norm(P[tri.triangles] - vor.vertices[:, None, :], axis=2)
    scale = np.abs(P).max() + np.ptp(P)
    assert np.allclose(dist, dist[:, :1], rtol=1e-7, atol=1e-12 * scale)
    # ridges join the two triangles of each Delaunay edge; rays exactly on hull edges
    assert vor.ridges.shape == (len(tri.edges), 2) and (vor.ridges[:, 0] >= 0).all()
    on_hull = vor.ridges[:, 1] < 0
    assert on_hull.sum() == len(tri.hull)
    assert (np.linalg.norm(vor.ridge_directions[on_hull], axis=1) > 0).all()
    assert (vor.ridge_directions[~on_hull] == 0).all()
    # cells: CCW polygons containing their site, tiling the box
    box_area = (box[2] - box[0]) * (box[3] - box[1])
    is_unique = tri.duplicates == np.arange(len(P))
    unique = np.flatnonzero(is_unique)
    areas = []
    for i in range(len(P)):
        poly = vor.region(i)
        if not is_unique[i] or (bbox is not None and len(poly) == 0):
            assert len(poly) == 0
            continue
        assert len(poly) >= 3
        areas.append(_area(poly))
        assert areas[-1] > 0
        span = np.ptp(poly, axis=0).max()
        if bbox is None:
            assert _inside(poly - P[i], np.zeros(2), 1e-9 * span * span)
    assert abs(sum(areas) - box_area) <= 1e-9 * box_area
    # random probes lie in the cell of their nearest site
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(box[0], box[2], probes), rng.uniform(box[1], box[3], probes)])
    near = unique[np.argmin(((q[:, None, :] - P[unique][None, :, :]) ** 2).sum(axis=2), axis=1)]
    for k in range(probes):
        d2 = ((P[unique] - q[k]) ** 2).sum(axis=1)
        if np.sort(d2)[1] - d2.min() < 1e-9 * d2.min():  # a tie: the probe sits on a ridge
            continue
        poly = vor.region(near[k])
        span = np.ptp(poly, axis=0).max()
        assert _inside(poly - q[k], np.zeros(2), 1e-9 * span * span)


@pytest.mark.parametrize("name", ["uniform", "clusters", "grid100", "circle625_centre", "duplicates", "offset_1e9", "scale_1e-9"])
def test_hard_inputs(name):
    pts = HARD[name]()
    if len(pts) > 3000:
        pts = pts[:3000]
    _check(pts)


def test_clip_box_smaller_than_the_points():
    pts = np.random.default_rng(3).random((500, 2))
    _check(pts, bbox=(0.25, 0.25, 0.75, 0.6))
    vor = voronoi(delaunay(pts), bbox=(0.25, 0.25, 0.75, 0.6))
    assert (vor.regions >= [0.25, 0.25] - np.array(1e-12)).all() and (vor.regions <= [0.75, 0.6] + np.array(1e-12)).all()


def test_bad_box():
    tri = delaunay(np.random.default_rng(0).random((10, 2)))
    with pytest.raises(ValueError, match="min < max"):
        voronoi(tri, bbox=(1, 0, 0, 1))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 60), grid=st.booleans())
def test_hypothesis_cells_tile_the_box(seed, n, grid):
    rng = np.random.default_rng(seed)
    pts = rng.integers(0, 8, (n, 2)).astype(np.float64) if grid else rng.random((n, 2))
    try:
        delaunay(pts)
    except DegenerateInputError:  # collinear or fewer than 3 distinct points: no cells to check
        return
    _check(pts, probes=100, seed=seed)


def test_triangulation_voronoi_method_matches_the_function():
    import scanmesh
    from scanmesh.delaunay2d.voronoi import voronoi

    pts = np.random.default_rng(5).random((200, 2))
    tri = scanmesh.delaunay(pts)
    a, b = tri.voronoi(), voronoi(tri)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.regions_indptr, b.regions_indptr)
    assert scanmesh.voronoi(tri).regions.shape == b.regions.shape

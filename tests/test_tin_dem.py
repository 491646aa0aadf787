"""The TIN's DEM (scanmesh.tiled_tin.dem): exact cell values, kill rule, independence from tiling,
blocks and cluster, deterministic bytes, CRS, bad input."""

from __future__ import annotations

import os
import sys
from fractions import Fraction

import numpy as np
import pytest

rasterio = pytest.importorskip("rasterio")

from scanmesh import delaunay  # noqa: E402
from scanmesh.errors import FormatError, MissingDependencyError, ScanmeshError  # noqa: E402
from scanmesh.predicates import orient2d  # noqa: E402
from scanmesh.tiled_tin.dem import KILL, NODATA, write_dem  # noqa: E402
from scanmesh.tiled_tin.tile_files import tile_name, vertex_rows, write_index, write_tile  # noqa: E402

UTM = np.array([500000.0, 5000000.0])


def make_tin(folder, xyz, n_tiles=1, *, crs=None, seed=0, scramble=False, spacing=None):
    """Write the Delaunay TIN of ``xyz (n, 3)`` as ``n_tiles`` tile files (triangles dealt out
    at random by their first vertex) plus the index; ``scramble`` rotates each face's
    vertices and reverses the face order; ``spacing`` replaces every tile's median edge
    length. Returns the ``(m, 3)`` triangles."""
    folder.mkdir(exist_ok=True)
    xy = xyz[:, :2]
    tri = delaunay(xy).triangles.astype(np.int64)
    rng = np.random.default_rng(seed)
    owner = rng.integers(0, n_tiles, len(xyz))[tri[:, 0]]
    tiles = []
    for k in range(n_tiles):
        t = tri[owner == k]
        if scramble:
            t = np.array([np.roll(f, r) for f, r in zip(t, rng.integers(0, 3, len(t)))]).reshape(-1, 3)[::-1]
        ids = np.unique(t)
        rows = vertex_rows(len(ids), len(xyz))
        rows["x"], rows["y"], rows["z"], rows["id"] = *xyz[ids].T, ids
        packed = np.empty(len(t), [("n", "u1"), ("v", "<u4", (3,))])
        packed["n"], packed["v"] = 3, np.searchsorted(ids, t)
        write_tile(folder / tile_name(k), rows, packed.view(np.uint8))
        edges = np.concatenate([np.hypot(*(xy[t[:, i]] - xy[t[:, j]]).T) for i, j in ((0, 1), (1, 2), (2, 0))])
        v = xyz[ids]
        tiles.append({"file": tile_name(k), "region": None, "vertices": len(ids), "triangles": len(t),
                      "bounds": [v[:, 0].min(), v[:, 1].min(), v[:, 0].max(), v[:, 1].max()] if len(t) else None,
                      "spacing": spacing or (float(np.median(edges)) if len(t) else None)})
    write_index(folder, {"points": len(xyz), "distinct": len(xyz), "triangles": len(tri), "crs": crs,
                         "bounds": [*map(float, xy.min(0)), *map(float, xy.max(0))], "inputs": [], "tiles": tiles})
    return tri


def read(path):
    with rasterio.open(path) as ds:
        return ds.read(1), ds.transform, ds.crs, ds.nodata


def centres(transform, shape):
    """Cell-centre coordinates ``(x, y)`` of a north-up grid, as the kernel computes them."""
    cell = transform.a
    ix0, iy1 = round(transform.c / cell), round(transform.f / cell)
    rows, cols = np.indices(shape)
    return (ix0 + cols + 0.5) * cell, (iy1 - rows - 0.5) * cell


def plane(x, y, origin):
    return 0.03 * (x - origin[0]) - 0.02 * (y - origin[1]) + 1.0


def jittered_grid(n, step, seed, origin=(0.0, 0.0)):
    g = (np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2) + 0.5) * step
    return g + np.random.default_rng(seed).uniform(-0.3, 0.3, g.shape) * step + origin


def lake_survey(seed=1):
    """A 100 m square at 1 point per m² (jittered grid) with a lake of radius 20 m at (50, 50)."""
    xy = jittered_grid(100, 1.0, seed)
    xy = xy[np.hypot(xy[:, 0] - 50, xy[:, 1] - 50) > 20]
    z = 100 + np.sin(xy[:, 0] / 7) + np.cos(xy[:, 1] / 5)
    return np.column_stack([xy, z])


@pytest.mark.parametrize("origin", [(0.0, 0.0), tuple(UTM)], ids=["local", "utm"])
def test_plane_is_reproduced_and_outside_the_hull_is_nodata(tmp_path, origin):
    xy = np.random.default_rng(2).random((2000, 2)) * 100 + origin
    make_tin(tmp_path / "tin", np.column_stack([xy, plane(xy[:, 0], xy[:, 1], origin)]), 3)
    summary = write_dem(tmp_path / "tin", tmp_path / "dem.tif", 0.5, kill=None)
    dem, transform, _, nodata = read(tmp_path / "dem.tif")
    assert nodata == NODATA and dem.dtype == np.float32
    assert (summary["width"], summary["height"]) == (dem.shape[1], dem.shape[0])
    x, y = centres(transform, dem.shape)
    data = dem != NODATA
    assert summary["data_cells"] == data.sum() and summary["nodata_cells"] == (~data).sum()
    assert np.abs(dem[data] - plane(x[data], y[data], origin)).max() < 1e-6
    # strictly outside the convex hull (exact orientations against every hull edge): nodata;
    # strictly inside: data
    hull = delaunay(xy).hull
    p = np.column_stack([x.ravel(), y.ravel()])
    side = np.stack([np.sign(orient2d(xy[a], xy[b], p)) for a, b in zip(hull, np.roll(hull, -1))])
    outside, inside = (side < 0).any(0), (side > 0).all(0)
    assert outside.any() and not data.ravel()[outside].any()
    assert data.ravel()[inside].all()


def test_grid_is_aligned_to_multiples_of_the_cell(tmp_path):
    xy = np.array([[10.3, 20.7], [13.9, 20.2], [12.1, 24.6], [11.0, 23.0]]) + UTM
    make_tin(tmp_path / "tin", np.column_stack([xy, np.zeros(4)]))
    summary = write_dem(tmp_path / "tin", tmp_path / "dem.tif", 0.5)
    _, transform, _, _ = read(tmp_path / "dem.tif")
    assert (transform.a, transform.e) == (0.5, -0.5)
    assert (transform.c, transform.f) == (np.floor(xy[:, 0].min() / 0.5) * 0.5, np.ceil(xy[:, 1].max() / 0.5) * 0.5)
    assert transform.c + summary["width"] * 0.5 >= xy[:, 0].max() > transform.c + (summary["width"] - 1) * 0.5
    assert transform.f - summary["height"] * 0.5 <= xy[:, 1].min() < transform.f - (summary["height"] - 1) * 0.5


def _oracle(xyz, tri, transform, shape, limit):
    """The DEM by brute force in exact rational arithmetic: for each cell centre, every kept
    closed triangle containing it, and the exact interpolated value (float)."""
    x, y = centres(transform, shape)
    out = np.full(shape, NODATA)
    F = [tuple(map(Fraction, v)) for v in xyz]
    for t in tri:
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = (F[i] for i in t)
        if max((bx - ax) ** 2 + (by - ay) ** 2, (cx - bx) ** 2 + (cy - by) ** 2, (ax - cx) ** 2 + (ay - cy) ** 2) > limit:
            continue
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        box = (x >= float(min(ax, bx, cx))) & (x <= float(max(ax, bx, cx))) & (y >= float(min(ay, by, cy))) & (y <= float(max(ay, by, cy)))
        for r, c in zip(*np.nonzero(box)):
            px, py = Fraction(x[r, c]), Fraction(y[r, c])
            wa = (bx - px) * (cy - py) - (by - py) * (cx - px)
            wb = (cx - px) * (ay - py) - (cy - py) * (ax - px)
            wc = (ax - px) * (by - py) - (ay - py) * (bx - px)
            if min(wa, wb, wc) >= 0:
                out[r, c] = float((wa * az + wb * bz + wc * cz) / area)
    return out


def test_matches_an_exact_oracle_on_vertices_and_edges(tmp_path):
    """Points on the cell-centre lattice (cocircular squares): every centre lies on a vertex or an
    edge. A far point adds long triangles that share the grid's top edges (kept wins)."""
    g = np.stack(np.meshgrid(np.arange(12), np.arange(12)), -1).reshape(-1, 2) + 0.25
    xy = np.vstack([g, [[5.25, 30.25]]])
    z = np.random.default_rng(3).normal(0, 1, len(xy))
    xyz = np.column_stack([xy, z])
    tri = make_tin(tmp_path / "tin", xyz)
    make_tin(tmp_path / "seven", xyz, 7, scramble=True, spacing=1.0)
    for kill, limit in ((KILL, (KILL * 1.0) ** 2), (None, np.inf)):
        write_dem(tmp_path / "tin", tmp_path / "dem.tif", 0.5, kill=kill)
        dem, transform, _, _ = read(tmp_path / "dem.tif")
        expect = _oracle(xyz, tri, transform, dem.shape, limit)
        assert ((dem == NODATA) == (expect == NODATA)).all()
        data = expect != NODATA
        assert np.abs(dem[data] - expect[data]).max() <= 4e-7
        write_dem(tmp_path / "seven", tmp_path / "seven.tif", 0.5, kill=kill)
        assert (read(tmp_path / "seven.tif")[0] == dem).all()  # the same bits from every triangle at an edge
    # the top row of lattice points lies on centres: with the long triangles killed they keep data
    x, y = centres(transform, dem.shape)
    top = (y == 11.25) & (x >= 0.25) & (x <= 11.25)
    write_dem(tmp_path / "tin", tmp_path / "killed.tif", 0.5)
    killed, _, _, _ = read(tmp_path / "killed.tif")
    assert (killed[top] != NODATA).all() and (killed[top] == dem[top]).all()
    assert (killed[y > 12] == NODATA).all() and (dem[(y > 12) & (y < 20) & (np.abs(x - 5.75) < 1)] != NODATA).all()


def test_values_on_edges_and_planes_do_not_depend_on_the_vertex_order():
    """Bit for bit in float64, before the rounding to float32 that hides most differences."""
    from scanmesh.tiled_tin.raster_kernels import _on_edge, _plane

    rng = np.random.default_rng(6)
    for _ in range(200):
        xyz = np.column_stack([rng.random((3, 2)) * 10 + UTM, rng.normal(100, 10, 3)])
        assert _plane(xyz, 0, 1, 2) == _plane(xyz, 1, 2, 0) == _plane(xyz, 2, 0, 1)
        (ax, ay, az), (bx, by, bz) = xyz[0], xyz[1]
        t = rng.random()
        px, py = ax + t * (bx - ax), ay + t * (by - ay)
        assert _on_edge(px, py, ax, ay, az, bx, by, bz) == _on_edge(px, py, bx, by, bz, ax, ay, az)


def test_lake_is_nodata_with_the_default_kill_and_data_without(tmp_path):
    make_tin(tmp_path / "tin", lake_survey(), 4)
    write_dem(tmp_path / "tin", tmp_path / "killed.tif", 0.5)
    write_dem(tmp_path / "tin", tmp_path / "kept.tif", 0.5, kill=0)
    killed, transform, _, _ = read(tmp_path / "killed.tif")
    kept, _, _, _ = read(tmp_path / "kept.tif")
    x, y = centres(transform, killed.shape)
    r = np.hypot(x - 50, y - 50)
    lake, land = r < 18, (r > 23) & (np.minimum(x, y) > 2) & (np.maximum(x, y) < 98)
    assert (killed[lake] == NODATA).all() and (kept[lake] != NODATA).all()
    assert (killed[land] != NODATA).all() and (killed[land] == kept[land]).all()


@pytest.mark.parametrize("kill", [None, KILL])
def test_independent_of_tiling_face_order_and_block_size(tmp_path, kill):
    """Bit for bit. The kill rule reads each tile's spacing, which moves with the tiling, so
    with a kill the tiles are given one spacing: then only the split of the triangles differs."""
    xyz = lake_survey()
    xyz[:, :2] += UTM
    spacing = None if kill is None else 1.13
    make_tin(tmp_path / "one", xyz, 1, spacing=spacing)
    make_tin(tmp_path / "seven", xyz, 7, scramble=True, spacing=spacing)
    a = write_dem(tmp_path / "one", tmp_path / "a.tif", 0.125, block=2048, kill=kill)
    b = write_dem(tmp_path / "seven", tmp_path / "b.tif", 0.125, block=512, kill=kill)
    assert (a["blocks"], b["blocks"]) == (1, 4)
    one, seven = read(tmp_path / "a.tif")[0], read(tmp_path / "b.tif")[0]
    assert (one == seven).all() and a["data_cells"] == b["data_cells"]


def test_same_bytes_twice_and_a_tiled_deflate_geotiff_without_timestamps(tmp_path):
    make_tin(tmp_path / "tin", lake_survey(), 3)
    write_dem(tmp_path / "tin", tmp_path / "a.tif", 0.25, block=512)
    write_dem(tmp_path / "tin", tmp_path / "b.tif", 0.25, block=512)
    assert (tmp_path / "a.tif").read_bytes() == (tmp_path / "b.tif").read_bytes()
    with rasterio.open(tmp_path / "a.tif") as ds:
        assert ds.profile["tiled"] and ds.profile["blockxsize"] == 512
        assert ds.tags(ns="IMAGE_STRUCTURE")["COMPRESSION"] == "DEFLATE"
        assert ds.tags(ns="IMAGE_STRUCTURE")["PREDICTOR"] == "3"
        assert not any("DATETIME" in k for k in ds.tags())
    assert sorted(os.listdir(tmp_path)) == ["a.tif", "b.tif", "tin"]


def test_cluster_gives_the_same_bytes_as_this_process(tmp_path):
    distributed = pytest.importorskip("distributed")
    make_tin(tmp_path / "tin", lake_survey(), 5)
    local = write_dem(tmp_path / "tin", tmp_path / "local.tif", 0.125, block=512)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        remote = write_dem(tmp_path / "tin", tmp_path / "remote.tif", 0.125, block=512, client=client)
    assert remote["data_cells"] == local["data_cells"] and remote["blocks"] == 4
    assert (read(tmp_path / "local.tif")[0] == read(tmp_path / "remote.tif")[0]).all()
    assert (tmp_path / "local.tif").read_bytes() == (tmp_path / "remote.tif").read_bytes()


def test_crs_round_trip(tmp_path):
    wkt = rasterio.crs.CRS.from_epsg(25832).to_wkt()
    xyz = np.column_stack([jittered_grid(10, 1.0, 4, UTM), np.zeros(100)])
    make_tin(tmp_path / "tin", xyz, crs=wkt)
    write_dem(tmp_path / "tin", tmp_path / "dem.tif", 1.0)
    assert read(tmp_path / "dem.tif")[2] == rasterio.crs.CRS.from_wkt(wkt)
    make_tin(tmp_path / "none", xyz)
    write_dem(tmp_path / "none", tmp_path / "none.tif", 1.0)
    assert read(tmp_path / "none.tif")[2] is None


def test_progress_advances_once_per_block(tmp_path):
    from scanmesh.progress import Progress

    make_tin(tmp_path / "tin", lake_survey(), 2)
    with Progress("dem", quiet=True) as progress:
        summary = write_dem(tmp_path / "tin", tmp_path / "dem.tif", 0.125, block=512, progress=progress)
    assert progress.total == progress.done == summary["blocks"] == 4


@pytest.mark.parametrize("cell", [0, -1.0, float("nan"), float("inf")])
def test_bad_cell(tmp_path, cell):
    with pytest.raises(ValueError, match="cell size must be a positive"):
        write_dem(tmp_path, tmp_path / "dem.tif", cell)


def test_bad_kill_and_block(tmp_path):
    with pytest.raises(ValueError, match="kill"):
        write_dem(tmp_path, tmp_path / "dem.tif", 1.0, kill=-2)
    with pytest.raises(ValueError, match="multiple of 512"):
        write_dem(tmp_path, tmp_path / "dem.tif", 1.0, block=1000)


def test_too_large_a_raster_is_refused_before_allocating(tmp_path):
    xyz = np.column_stack([jittered_grid(10, 10.0, 5), np.zeros(100)])
    make_tin(tmp_path / "tin", xyz)
    with pytest.raises(ScanmeshError, match=r"too large .*use a cell of at least") as info:
        write_dem(tmp_path / "tin", tmp_path / "dem.tif", 1e-5)
    assert "cells of 1e-05 m" in str(info.value)
    with pytest.raises(ScanmeshError, match="too large"):
        write_dem(tmp_path / "tin", tmp_path / "dem.tif", 1e-300)
    assert not (tmp_path / "dem.tif").exists()


def test_missing_rasterio(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rasterio", None)
    with pytest.raises(MissingDependencyError, match=r"pip install scanmesh\[tin\]"):
        write_dem(tmp_path, tmp_path / "dem.tif", 1.0)


def test_folder_without_index(tmp_path):
    with pytest.raises(FormatError, match="no TIN index"):
        write_dem(tmp_path, tmp_path / "dem.tif", 1.0)


def test_a_broken_tile_leaves_no_file(tmp_path):
    make_tin(tmp_path / "tin", lake_survey(), 2)
    (tmp_path / "tin" / tile_name(1)).write_bytes((tmp_path / "tin" / tile_name(1)).read_bytes()[:-7])
    with pytest.raises(FormatError, match="after its header"):
        write_dem(tmp_path / "tin", tmp_path / "dem.tif", 0.5)
    assert sorted(os.listdir(tmp_path)) == ["tin"]

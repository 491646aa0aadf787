"""Rasterise a TIN output folder to a GeoTIFF DEM, one task per block of cells (``--dem CELL``).

The grid is north-up with square cells of ``cell`` metres aligned to multiples of
``cell``: the origin is ``x0 = floor(xmin / cell) * cell``, the top ``y1 = ceil(ymax /
cell) * cell``, and it covers the index's ``bounds``. Each cell holds the linear
interpolation of the triangle containing its centre (:mod:`.raster_kernels`: exact
point-in-triangle tests; a centre on a shared edge or vertex gets the same bits from
every triangle there), as float32, or :data:`NODATA` outside every kept triangle.

Killed triangles: a triangle whose longest horizontal edge exceeds ``kill`` times its
tile's ``spacing`` (the median edge length there) is dropped, the rule of LAStools'
``las2dem -kill`` with a length relative to the local point spacing instead of an
absolute one. It removes the long triangles the TIN stretches over lakes, shadows and
the concave parts of the survey outline. A kept triangle wins over a killed one that
shares an edge or vertex with it. As the rule reads each tile's spacing, a triangle
within a fraction of a percent of the limit can change sides under another tiling.

The default :data:`KILL` = 5 was measured at 0.5 m cells, counting land cells (2 m or
more from water) without data and water cells with data:

- :mod:`scanmesh.synthetic.survey`, all returns (lowest per ``x, y``), 3e6 points,
  seeds 1 and 2 at 5 and 10 points per m² (tile spacings 0.38-0.60 and 0.28-0.39 m: the
  density varies 2-3x), a lake and a river: land lost 32 % and 14 % at kill 2, 1.0 % and
  0.1 % at 3, none from 4; water with data: under 0.01 % up to 10, 0.07 % at 20.
- uniform random points, 4 per m² (spacing 0.54 m, the most irregular sampling), and
  scan lines 0.35 m x 0.6 m in strips overlapping by 30 % (tile spacings 0.38-0.58 m),
  600 m squares with five lakes (radii 3 to 60 m) and a 12 m river: land lost (random)
  7.7e-3 at 3, 6.1e-5 at 4, none from 5; (scan lines) 6e-6 at 3, none from 3.5. Water
  with data at 5: 0.03 %, never further than 0.9 m from the shore (1.5 m at 6, 3.6 m at 10).

5 is the smallest multiple that lost no land anywhere, with a margin: for uniform
random points the chance that a triangle's longest edge exceeds 5 median edges is below
3e-9 (it is at most the circumdiameter). Holes wider than about 5 spacings become
nodata; a DTM from ground points that should bridge buildings needs a larger ``kill``.

The raster is cut into blocks of ``block x block`` cells, a multiple of the GeoTIFF's
512 x 512 internal tiles. A block's task reads only the tile files whose ``bounds``
meet it and returns the block; the caller writes the blocks in raster order (GDAL lays
the tiles out in the order they are written, so writing them as they arrive would make
the bytes depend on timing), holding at most ``2 x threads`` of the cluster's blocks at
once. The file is a tiled DEFLATE GeoTIFF (floating-point predictor, compressed on all
of this machine's CPUs), BigTIFF when it may exceed 4 GiB, without timestamps: the same
input gives the same bytes, with or without a cluster.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from ..errors import FormatError, MissingDependencyError, ScanmeshError
from ..io.atomic import atomic_path
from .raster_kernels import rasterise
from .tile_files import read_index, read_tile

NODATA = -9999.0
"""The value of cells without data. -9999 rather than NaN: every GIS and DEM tool
(GDAL, QGIS, ArcGIS, GRASS, SAGA, LAStools, WhiteboxTools) honours it as the nodata
tag, it is exact in float32 so ``dem == NODATA`` finds it, and it is the default of
``las2dem`` and PDAL's ``writers.gdal``; NaN needs every consumer to test ``isnan``
(``dem == nan`` matches nothing) and some tools mishandle NaN nodata tags."""

KILL = 5.0
"""The default ``kill`` multiple of the tile's spacing (module docstring)."""

BLOCK = 2048
"""Default block side in cells: 16 MiB of float32 per task."""

TIFF_TILE = 512
"""The GeoTIFF's internal tile side in cells; ``block`` must be a multiple of it."""

MAX_SIDE = 2**20
MAX_CELLS = 2**31


def write_dem(folder, out_path, cell: float, *, kill: float | None = KILL, block: int = BLOCK,
              client=None, progress=None) -> dict:
    """Rasterise the TIN in ``folder`` to the GeoTIFF ``out_path``, written atomically.

    Parameters
    ----------
    folder : a TIN output folder (its ``index.json`` and tile files).
    out_path : the GeoTIFF to write; it appears only when complete.
    cell : the cell size, metres (> 0).
    kill : drop triangles whose longest horizontal edge exceeds ``kill`` times their
        tile's spacing (default :data:`KILL`); ``None`` or ``0`` keeps every triangle.
    block : the side of a task's block of cells, a multiple of :data:`TIFF_TILE`.
    client : a ``dask.distributed.Client`` whose workers see ``folder``; ``None``
        computes the blocks in this process one after the other (the same bytes).
    progress : a :class:`~scanmesh.progress.Progress`, advanced once per block (its
        ``total`` is set to the number of blocks when it has none).

    Returns
    -------
    ``{"width", "height", "blocks", "data_cells", "nodata_cells", "seconds"}``.

    Raises
    ------
    ValueError for a ``cell``, ``kill`` or ``block`` out of range;
    scanmesh.errors.ScanmeshError for a raster over :data:`MAX_SIDE` cells a side or
    :data:`MAX_CELLS` cells (raised before anything is allocated; the hint names a cell
    that fits); scanmesh.errors.FormatError for a folder without a TIN index;
    scanmesh.errors.MissingDependencyError without rasterio.
    """
    start = time.perf_counter()
    cell = float(cell)
    if not (math.isfinite(cell) and cell > 0):
        raise ValueError(f"the DEM cell size must be a positive number of metres, got {cell!r}")
    if kill is not None and not (math.isfinite(kill) and kill >= 0):
        raise ValueError(f"kill must be a non-negative multiple of the spacing (or None), got {kill!r}")
    if not (isinstance(block, int) and block > 0 and block % TIFF_TILE == 0):
        raise ValueError(f"block must be a positive multiple of {TIFF_TILE} cells, got {block!r}")
    rasterio = _rasterio()
    folder = os.path.abspath(os.fspath(folder))
    index = read_index(folder)
    grid = Grid.covering(index["bounds"], cell, folder)
    crs = _crs(rasterio, index.get("crs"), folder)
    jobs = _block_jobs(index, folder, grid, block, kill)
    if progress is not None and progress.total is None:
        progress.total = len(jobs)
    profile = {
        "driver": "GTiff", "width": grid.width, "height": grid.height, "count": 1,
        "dtype": "float32", "nodata": NODATA, "crs": crs,
        "transform": rasterio.Affine(cell, 0.0, grid.ix0 * cell, 0.0, -cell, grid.iy1 * cell),
        "tiled": True, "blockxsize": TIFF_TILE, "blockysize": TIFF_TILE,
        "compress": "deflate", "predictor": 3, "bigtiff": "IF_SAFER", "num_threads": "ALL_CPUS",
    }
    data = 0
    with atomic_path(out_path) as tmp, rasterio.open(tmp, "w", **profile) as dst:
        for job, values in zip(jobs, _computed(jobs, client)):
            dst.write(values, 1, window=rasterio.windows.Window(job[5], job[4], job[7], job[6]))
            data += int(np.count_nonzero(values != np.float32(NODATA)))
            if progress is not None:
                progress.advance()
    cells = grid.width * grid.height
    return {"width": grid.width, "height": grid.height, "blocks": len(jobs), "data_cells": data,
            "nodata_cells": cells - data, "seconds": time.perf_counter() - start}


def rasterise_block(tiles, cell, ix0, iy1, row0, col0, height, width) -> np.ndarray:
    """The ``(height, width)`` float32 block whose top-left cell is global ``(row0, col0)``,
    rasterised from ``tiles``: ``(path, limit2)`` pairs, ``limit2`` the squared longest
    edge a triangle of that tile may have. A pure function of its arguments (one task)."""
    out = np.full((height, width), NODATA, np.float32)
    for path, limit2 in tiles:
        _, xyz, faces = read_tile(path)
        rasterise(xyz, faces, limit2, cell, ix0, iy1, row0, col0, out)
    return out


@dataclass(frozen=True)
class Grid:
    """The DEM's cells: ``width x height`` cells of ``cell`` metres; the top-left corner
    is at ``(ix0 * cell, iy1 * cell)``."""

    cell: float
    ix0: int
    iy1: int
    width: int
    height: int

    @classmethod
    def covering(cls, bounds, cell: float, folder: str) -> Grid:
        """The aligned grid covering ``bounds`` [xmin, ymin, xmax, ymax]; ScanmeshError when too large."""
        xmin, ymin, xmax, ymax = (float(v) for v in bounds)
        q = (xmin / cell, ymin / cell, xmax / cell, ymax / cell)
        # the centre formula (ix0 + j + 0.5) * cell is exact while |ix0| + j < 2^52
        if max(abs(v) for v in q) < 2**52:
            ix0, iy1 = math.floor(q[0]), math.ceil(q[3])
            width, height = max(math.ceil(q[2]) - ix0, 1), max(iy1 - math.floor(q[1]), 1)
        else:
            width = height = math.inf
        if max(width, height) > MAX_SIDE or width * height > MAX_CELLS:
            size = " x ".join(f"{s + 1:,.0f}" if s < 1e12 else f"{s:.1e}" for s in (q[2] - q[0], q[3] - q[1]))
            raise ScanmeshError(
                f"a DEM of {size} cells of {cell:g} m is too large (at most {MAX_SIDE:,} a side and {MAX_CELLS:,} cells)",
                path=folder, hint=f"use a cell of at least {_fitting_cell(xmax - xmin, ymax - ymin):g} m")
        return cls(cell, ix0, iy1, width, height)

    def blocks(self, block: int) -> list[tuple[int, int, int, int]]:
        """``(row0, col0, height, width)`` of each block, in raster order."""
        return [(r, c, min(block, self.height - r), min(block, self.width - c))
                for r in range(0, self.height, block) for c in range(0, self.width, block)]


def _fitting_cell(dx: float, dy: float) -> float:
    """A round cell size (two significant digits, rounded up) whose grid over ``dx x dy`` metres fits the limits."""
    need = max(dx / (MAX_SIDE - 2), dy / (MAX_SIDE - 2), math.sqrt(dx * dy / MAX_CELLS) * 1.01)
    scale = 10.0 ** (math.floor(math.log10(need)) - 1)
    return math.ceil(need / scale) * scale


def _block_jobs(index: dict, folder: str, grid: Grid, block: int, kill) -> list[tuple]:
    """The arguments of :func:`rasterise_block` for each block in raster order: the tiles whose bounds meet it."""
    tiles = [t for t in index["tiles"] if t["triangles"]]
    paths = [os.path.join(folder, t["file"]) for t in tiles]
    limit2 = [(kill * t["spacing"]) ** 2 if kill else math.inf for t in tiles]
    bx0, by0, bx1, by1 = np.array([t["bounds"] for t in tiles], np.float64).reshape(-1, 4).T
    cell, jobs = grid.cell, []
    for row0, col0, height, width in grid.blocks(block):
        x0, x1 = (grid.ix0 + col0) * cell, (grid.ix0 + col0 + width) * cell
        y1, y0 = (grid.iy1 - row0) * cell, (grid.iy1 - row0 - height) * cell
        meet = np.flatnonzero((bx0 <= x1) & (bx1 >= x0) & (by0 <= y1) & (by1 >= y0))
        jobs.append((tuple((paths[k], limit2[k]) for k in meet), cell, grid.ix0, grid.iy1, row0, col0, height, width))
    return jobs


def _computed(jobs: list[tuple], client):
    """The blocks of ``jobs`` in order, computed here or on ``client`` with at most ``2 x threads`` unwritten."""
    if client is None:
        for job in jobs:
            yield rasterise_block(*job)
        return
    from distributed import as_completed

    window = max(2, 2 * sum(client.nthreads().values()))
    ready, pending, order = {}, as_completed(), {}
    submitted = written = 0
    try:
        while written < len(jobs):
            while submitted < len(jobs) and submitted - written < window:
                job = jobs[submitted]
                if job[0]:
                    future = client.submit(rasterise_block, *job)  # pure: the key is a hash of the job
                    order[future] = submitted
                    pending.add(future)
                else:  # no tile meets the block: nothing to send anywhere
                    ready[submitted] = np.full((job[6], job[7]), NODATA, np.float32)
                submitted += 1
            while written not in ready:
                future = next(pending)
                ready[order.pop(future)] = future.result()
            yield ready.pop(written)
            written += 1
    finally:
        client.cancel(list(order))


def _crs(rasterio, wkt, folder: str):
    """The rasterio CRS of the index's ``crs`` (WKT or null)."""
    if not wkt:
        return None
    try:
        return rasterio.crs.CRS.from_wkt(wkt)
    except rasterio.errors.CRSError as exc:
        raise FormatError(f"the index's crs is not WKT GDAL reads: {str(exc).splitlines()[0]}", path=folder) from None


def _rasterio():
    try:
        import rasterio
        import rasterio.crs
        import rasterio.errors
        import rasterio.windows
    except ImportError:
        raise MissingDependencyError("writing a DEM needs rasterio, which is not installed", hint="pip install scanmesh[tin]") from None
    return rasterio

"""``scanmesh.tin``: the whole run — sample, lay out, spill, triangulate the tiles, index, merge, DEM.

Stages, each a set of Dask tasks that depend only on their arguments (so a retried task
writes the same bytes):

1. *sample* — every range of the input is read: its bounds, every k-th point and its hull
   (joined into the survey's by a task); a range whose reading decodes (LAZ, text) also
   keeps its points in the spill store, so that it is decoded once;
2. *layout* — the client splits the survey's box by the sample into tiles and cells;
3. *spill* — every range (the kept points, else read again) is bucketed by cell into the
   spill store;
4. *triangulate* — one task per tile writes its tile file (and, for ``--merge``, its faces
   in global ids into the spill store);
5. the index, written last; then ``--merge`` copies the points and those faces into one
   PLY, and ``--dem`` reads the tiles.

The spill store lives in ``OUT/.spill`` and is removed at the end. On a remote scheduler,
``OUT`` must be on a file system every worker sees.
"""

from __future__ import annotations

import contextlib
import glob
import math
import os
import shutil
import time

import numpy as np

from ..errors import ScanmeshError
from ..progress import Progress
from .cluster import distributed, open_client, peak_rss, worker_peaks
from .layout import CELLS_PER_TILE, build_layout
from .spill import cell_table, plan_ranges, sample_range, spill_range, survey_hull
from .tile_files import INDEX_NAME, tile_name, write_index

DEFAULT_TILE_MAX = 1 << 19
DEFAULT_TILE_MIN = 1 << 16
SAMPLES_PER_CELL = 32


def default_tile(points: int) -> int:
    """Target points per tile: a sixteenth of the survey, clamped to 2^16 .. 2^19 — a function
    of the input alone, so the output does not depend on the cluster."""
    return int(min(max(points // 16, DEFAULT_TILE_MIN), DEFAULT_TILE_MAX))


def _as_sources(sources):
    from .array_source import ArraySource

    if isinstance(sources, np.ndarray):
        return [ArraySource(np.ascontiguousarray(sources, np.float64))]
    if isinstance(sources, (str, os.PathLike)):
        sources = [sources]
    from .sources import open_sources

    return open_sources([os.fspath(s) for s in sources])


def _prepare_folder(out: str) -> None:
    """Create ``out``; remove the index and tiles of an earlier run there (never other files)."""
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise ScanmeshError(f"cannot create the output folder ({exc.strerror})", path=out) from None
    if not os.access(out, os.W_OK):
        raise ScanmeshError("the output folder is not writable", path=out, hint="choose another -o")
    for name in [os.path.join(out, INDEX_NAME), *glob.glob(os.path.join(out, "tile_*.ply"))]:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(name)


def _same(value):
    return value


def _put(client, value):
    """A future of ``value`` for many tasks to share. Made by a task rather than scattered, so
    the scheduler can make it again when the worker holding it dies (scattered data is lost)."""
    return client.submit(_same, value, pure=False)


def _triangulate_tile(*args) -> dict:
    """:func:`.tile_task.triangulate_tile`, imported where the task runs: the client never
    loads the tile kernels (scipy.spatial and numba caches, 0.35-0.6 s of its start)."""
    from .tile_task import triangulate_tile

    return triangulate_tile(*args)


def _remove_strays(out: str) -> None:
    """Remove the temporary tile files of tasks whose worker was killed while writing (their
    rerun wrote the tile again)."""
    for name in glob.glob(os.path.join(out, ".tile_*.ply.*.tmp")):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(name)


def _gather(client, futures, stage: str, quiet: bool) -> list:
    """Results of ``futures`` in their order, with a progress bar over their completion."""
    dd = distributed()
    with Progress(stage, total=len(futures), quiet=quiet) as progress:
        for _ in dd.as_completed(futures):
            progress.advance()
    try:
        return client.gather(futures)
    except dd.KilledWorker as exc:
        raise ScanmeshError(f"{stage}: workers kept dying on one task ({exc})", hint="raise --memory-limit or lower --tile") from None


def tin(
    sources,
    out,
    *,
    tile: int | None = None,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    memory_limit: str | int = "1GB",
    merge=None,
    dem: float | None = None,
    quiet: bool = True,
) -> dict:
    """Exact Delaunay TIN of the x, y of ``sources`` (file paths, one path, or an (n, 2|3)
    array), written to the folder ``out`` as tile PLYs and ``index.json``.

    The triangles are those of ``scanmesh.delaunay`` on all the points (the same float64
    values, ``x = X * scale + offset`` for LAS; duplicates in x, y keep their first
    occurrence, whose z the triangles use), whatever the tiling. ``tile``: target points
    per tile (default :func:`default_tile`); ``client``: a ``dask.distributed.Client`` to
    use, else ``scheduler`` (an address), else a LocalCluster of ``workers`` processes with
    ``memory_limit`` each. ``merge``: also write one PLY of every point and triangle there;
    ``dem``: also rasterise the TIN to ``out/dem.tif`` with cells of that size.

    Returns a summary: ``points``, ``distinct``, ``triangles``, ``tiles``, ``seconds``,
    ``stages`` (seconds per stage), ``peak_client`` and ``peak_workers`` (bytes).
    """
    out = os.fspath(out)
    started = time.perf_counter()
    stages: dict[str, float] = {}

    def lap(name: str, since: float) -> float:
        now = time.perf_counter()
        stages[name] = round(now - since, 3)
        return now

    srcs = _as_sources(sources)
    counts = [s.count for s in srcs]
    n = sum(counts)
    if n < 3:
        raise ScanmeshError(f"a TIN needs at least 3 points; the input holds {n}", path=srcs[0].path if srcs else None)
    tile = default_tile(n) if tile is None else int(tile)
    if tile < 1:
        raise ScanmeshError(f"--tile must be at least 1 point, got {tile}")
    if merge is not None:
        from .merge import check_mergeable

        check_mergeable(n, os.fspath(merge))
    _prepare_folder(out)
    spill = os.path.join(out, ".spill")
    shutil.rmtree(spill, ignore_errors=True)
    os.makedirs(spill)
    written: list[str] = []
    t = time.perf_counter()
    try:
        with open_client(client, scheduler=scheduler, workers=workers, memory_limit=memory_limit) as cl:
            t = lap("cluster", t)
            ranges = plan_ranges(counts)
            cells = max(1, math.ceil(n / max(tile / CELLS_PER_TILE, 1)))
            stride = max(1, n // min(max(SAMPLES_PER_CELL * cells, 1 << 18), 1 << 24))
            src_f = [_put(cl, s) for s in srcs]  # one each: a task fetches only its file's source
            sampled = _gather(cl, [cl.submit(sample_range, src_f[r.source], r, stride, spill, pure=False) for r in ranges], "sampling", quiet)
            bounds = np.array([b for b, _, _ in sampled])
            hull_f = cl.submit(survey_hull, [h for _, _, h in sampled], pure=False)  # a worker's numba is started; the client's is not
            box = (bounds[:, 0].min(), bounds[:, 1].min(), bounds[:, 3].max(), bounds[:, 4].max())
            z_range = (float(bounds[:, 2].min()), float(bounds[:, 5].max()))
            t = lap("sample", t)
            layout = build_layout(np.concatenate([s for _, s, _ in sampled]), stride, box, tile)
            t = lap("layout", t)
            vertices = None
            if merge is not None:
                vertices = os.path.join(spill, "vertices.bin")
                with open(vertices, "wb") as handle:
                    handle.truncate(24 * n)
            layout_f = _put(cl, layout)
            spilled = _gather(cl, [cl.submit(spill_range, src_f[r.source], r, layout_f, spill, vertices, pure=False) for r in ranges], "bucketing", quiet)
            cell_points = cell_table(layout, spilled)
            table = _put(cl, cell_points)
            t = lap("spill", t)
            counts_per_tile = np.bincount(layout.cell_tile, weights=cell_points.count, minlength=layout.tiles)
            todo = [k for k in range(layout.tiles) if counts_per_tile[k] > 0]
            names = [os.path.join(out, tile_name(k)) for k in todo]
            written = names
            pieces = [os.path.join(spill, f"faces_{k:05d}.bin") if merge is not None else None for k in todo]
            futures = [
                cl.submit(_triangulate_tile, k, layout_f, table, hull_f, spill, path, n, piece, pure=False) for k, path, piece in zip(todo, names, pieces)
            ]
            entries = _gather(cl, futures, "triangulating", quiet)
            t = lap("triangulate", t)
            _remove_strays(out)
            peaks = worker_peaks(cl)
            index = _index(srcs, n, box, z_range, tile, entries)
            write_index(out, index)
            t = lap("index", t)
            if merge is not None:
                from .merge import merge_tiles

                with Progress("merging", quiet=quiet):
                    merge_tiles(index, vertices, pieces, os.fspath(merge))
                t = lap("merge", t)
            if dem is not None:
                from .dem import write_dem

                write_dem(out, os.path.join(out, "dem.tif"), dem, client=cl)
                t = lap("dem", t)
    except BaseException:
        for name in [os.path.join(out, INDEX_NAME), *written]:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(name)
        _remove_strays(out)
        raise
    finally:
        shutil.rmtree(spill, ignore_errors=True)
    return {
        "points": n,
        "distinct": index["distinct"],
        "triangles": index["triangles"],
        "tiles": len(index["tiles"]),
        "seconds": round(time.perf_counter() - started, 3),
        "stages": stages,
        "rounds": max(e["rounds"] for e in entries),
        "loaded": int(sum(e["loaded"] for e in entries)),
        "peak_client": peak_rss(),
        "peak_workers": peaks,
    }


def _index(srcs, n: int, box, z_range, tile: int, entries: list[dict]) -> dict:
    crs = next((s.crs for s in srcs if s.crs), None)
    tiles = []
    for e in entries:
        tiles.append({"file": tile_name(e["tile"]), **{k: e[k] for k in ("region", "bounds", "points", "distinct", "vertices", "triangles", "spacing")}})
    return {
        "points": n,
        "distinct": int(sum(e["distinct"] for e in entries)),
        "triangles": int(sum(e["triangles"] for e in entries)),
        "crs": crs,
        "bounds": [float(v) for v in box],
        "z_range": list(z_range),
        "tile_points": tile,
        "inputs": [{"path": s.path, "points": s.count} for s in srcs],
        "tiles": tiles,
    }

"""The spill store: the survey's points bucketed by cell on disk, read back by the tile tasks.

The input is read in *ranges* — runs of consecutive points of one file, at most
:data:`RANGE_POINTS` long, numbered in input order — so the work does not depend on
the worker count. Each range is written once as ``range_NNNNNN.bin``: records
``(x, y, z float64, id int64)`` sorted by cell, within a cell in input order. Reading a
cell's records range after range therefore gives its points in increasing global id, and
since equal points share a cell, the first occurrence of a duplicate comes first.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidDataError
from ..io.atomic import atomic_output

RANGE_POINTS = 1 << 21
RECORD = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("id", "<i8")])


@dataclass(frozen=True)
class Range:
    """Points ``start .. start + count - 1`` of ``sources[source]``, global ids from ``gid``."""

    number: int
    source: int
    start: int
    count: int
    gid: int


def plan_ranges(counts: list[int]) -> list[Range]:
    """The ranges covering files of ``counts`` points, in input order."""
    out, gid = [], 0
    for s, n in enumerate(counts):
        for start in range(0, n, RANGE_POINTS):
            count = min(RANGE_POINTS, n - start)
            out.append(Range(len(out), s, start, count, gid))
            gid += count
    return out


def read_range(sources, r: Range) -> np.ndarray:
    """(count, 3) float64 points of a range; InvalidDataError names the first NaN or infinite one."""
    src = sources[r.source]
    xyz = src.read(r.start, r.count)
    bad = ~np.isfinite(xyz).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidDataError(f"point {r.start + i} has a non-finite coordinate {tuple(xyz[i])}", path=src.path, hint="drop or fix those points first")
    return xyz


def sample_range(sources, r: Range, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(bounds (6,): xmin, ymin, zmin, xmax, ymax, zmax; sample (k, 2); hull)`` of a range:
    the sample holds the points whose global id is a multiple of ``stride``, ``hull`` the
    records of its convex hull's points (collinear ones included, the first of equal points)."""
    from ..hull import convex_hull

    xyz = read_range(sources, r)
    first = (-r.gid) % stride
    bounds = np.concatenate([xyz.min(axis=0), xyz.max(axis=0)])
    return bounds, np.ascontiguousarray(xyz[first::stride, :2]), _records(xyz, r.gid, convex_hull(xyz[:, :2], collinear=True))


def _records(xyz: np.ndarray, gid: int, rows: np.ndarray) -> np.ndarray:
    out = np.empty(len(rows), RECORD)
    out["x"], out["y"], out["z"] = xyz[rows, 0], xyz[rows, 1], xyz[rows, 2]
    out["id"] = gid + rows
    return out


def survey_hull(parts: list[np.ndarray]) -> np.ndarray:
    """The records of the convex hull (collinear points included, the lowest id of equal
    points) of the union of the ranges' hull records ``parts``."""
    from ..hull import convex_hull

    rec = np.concatenate(parts)
    rec = rec[np.argsort(rec["id"], kind="stable")]
    return rec[convex_hull(np.column_stack([rec["x"], rec["y"]]), collinear=True)]


def spill_range(sources, r: Range, layout, folder: str, vertices: str | None) -> tuple[np.ndarray, np.ndarray]:
    """Bucket a range into ``folder/range_NNNNNN.bin`` (atomically); also write its points
    into the flat ``vertices`` file (float64 x, y, z in input order) when given. Returns the
    cells it holds points of (sorted), how many, and their points' bounding boxes ``(k, 4)``."""
    xyz = read_range(sources, r)
    if vertices is not None:
        fd = os.open(vertices, os.O_WRONLY)
        try:
            os.pwrite(fd, np.ascontiguousarray(xyz).tobytes(), r.gid * 24)
        finally:
            os.close(fd)
    cells = layout.cells_of(xyz[:, :2])
    order = np.argsort(cells, kind="stable")
    records = _records(xyz, r.gid, order)
    with atomic_output(range_file(folder, r.number)) as handle:
        handle.write(records.tobytes())
    present, starts, counts = np.unique(cells[order], return_index=True, return_counts=True)
    box = np.column_stack([np.minimum.reduceat(records[f], starts) for f in ("x", "y")] + [np.maximum.reduceat(records[f], starts) for f in ("x", "y")])
    return present.astype(np.int64), counts.astype(np.int64), box


def range_file(folder: str, number: int) -> str:
    return os.path.join(folder, f"range_{number:06d}.bin")


@dataclass(frozen=True)
class CellTable:
    """Where each cell's records are: entries ``ptr[c]:ptr[c+1]`` give (range, first record, count)
    in range order; ``count (c,)`` the points of each cell, ``box (c, 4)`` their bounding
    box ``x0, y0, x1, y1`` (empty cells: the cell's rectangle; they hold nothing anyway)."""

    ptr: np.ndarray
    range_of: np.ndarray
    first: np.ndarray
    size: np.ndarray
    count: np.ndarray
    box: np.ndarray


def cell_table(layout, spilled: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> CellTable:
    """Join the ranges' ``(present, counts, boxes)`` (in range order) into a :class:`CellTable`."""
    cells = layout.cells
    cell = np.concatenate([p for p, _, _ in spilled])
    size = np.concatenate([c for _, c, _ in spilled])
    boxes = np.concatenate([b for _, _, b in spilled])
    rng = np.concatenate([np.full(len(p), k, np.int64) for k, (p, _, _) in enumerate(spilled)])
    first = np.concatenate([np.cumsum(c) - c for _, c, _ in spilled])
    order = np.lexsort((rng, cell))
    count = np.bincount(cell, weights=size, minlength=cells).astype(np.int64)
    ptr = np.zeros(cells + 1, np.int64)
    np.cumsum(np.bincount(cell, minlength=cells), out=ptr[1:])
    low = np.full((cells, 2), np.inf)
    high = np.full((cells, 2), -np.inf)
    np.minimum.at(low, cell, boxes[:, :2])
    np.maximum.at(high, cell, boxes[:, 2:])
    box = np.where((count > 0)[:, None], np.hstack([low, high]), layout.cell_rects())
    return CellTable(ptr, rng[order], first[order], size[order], count, np.ascontiguousarray(box))


def read_cells(folder: str, table: CellTable, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The records of ``cells`` (sorted), range after range — within each cell, in increasing
    id — and the cell of each record."""
    entries = np.concatenate([np.arange(table.ptr[c], table.ptr[c + 1]) for c in cells]) if len(cells) else np.zeros(0, np.int64)
    if len(entries) == 0:
        return np.zeros(0, RECORD), np.zeros(0, np.int64)
    cell_of = np.repeat(np.asarray(cells, np.int64), np.diff(table.ptr)[cells])
    rng = table.range_of[entries]
    order = np.lexsort((table.first[entries], rng))
    entries, cell_of, rng = entries[order], cell_of[order], rng[order]
    parts = []
    for r in np.unique(rng):
        pick = entries[rng == r]
        parts.extend(_read_runs(range_file(folder, int(r)), table.first[pick], table.size[pick]))
    return np.concatenate(parts), np.repeat(cell_of, table.size[entries])


def _read_runs(path: str, first: np.ndarray, size: np.ndarray) -> list[np.ndarray]:
    """Read the record runs ``[first, first + size)`` (sorted) of one range file, merging adjacent ones."""
    out = []
    with open(path, "rb") as handle:
        i = 0
        while i < len(first):
            j = i + 1
            while j < len(first) and first[j] == first[j - 1] + size[j - 1]:
                j += 1
            start, total = int(first[i]), int(first[j - 1] + size[j - 1] - first[i])
            handle.seek(start * RECORD.itemsize)
            data = np.frombuffer(handle.read(total * RECORD.itemsize), RECORD)
            if len(data) != total:
                raise OSError(f"{path}: spill file truncated (wanted {total} records at {start})")
            out.append(data)
            i = j
    return out

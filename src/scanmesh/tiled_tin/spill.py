"""The spill store: the survey's points bucketed by cell on disk, read back by the tile tasks.

The input is read in *ranges* — runs of consecutive points of one file, at most
:data:`RANGE_POINTS` long, numbered in input order — so the work does not depend on
the worker count. Each range is written once as ``range_NNNNNN.bin``: records
``(x, y, z float64, id int64)`` sorted by cell, within a cell in input order. Reading a
cell's records range after range therefore gives its points in increasing global id, and
since equal points share a cell, the first occurrence of a duplicate comes first.

A range whose read decodes (LAZ, text: ``Source.decoding``) is decoded once: the sample
stage keeps its points in ``raw_NNNNNN.bin`` (float64 x, y, z in input order), which the
spill stage reads and then removes; a spill task that finds no raw file (a retry after
it was removed) reads the source again, so the range file is the same either way. The
store's files are written to a temporary name and renamed, not synced: the store lives
only as long as the run.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import InvalidDataError
from ..io.atomic import atomic_path

RANGE_POINTS = 1 << 20  # 1e7 points: 10 ranges, 5 a worker on 2 (2^21: 5 ranges, 3 waves; 2^19 measured slower)
RECORD = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("id", "<i8")])


@dataclass(frozen=True)
class Range:
    """Points ``start .. start + count - 1`` of input ``source`` (its number), global ids from ``gid``."""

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


def read_range(src, r: Range) -> np.ndarray:
    """(count, 3) float64 points of a range of the source ``src``; InvalidDataError names the first NaN or infinite one."""
    xyz = src.read(r.start, r.count)
    bad = ~np.isfinite(xyz).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidDataError(f"point {r.start + i} has a non-finite coordinate {tuple(xyz[i])}", path=src.path, hint="drop or fix those points first")
    return xyz


def sample_range(src, r: Range, stride: int, folder: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(bounds (6,): xmin, ymin, zmin, xmax, ymax, zmax; sample (k, 2); hull)`` of a range:
    the sample holds the points whose global id is a multiple of ``stride``, ``hull`` the
    records of its convex hull's points (collinear ones included, the first of equal points).
    Keeps the points in ``folder``'s raw file of the range when reading it decodes."""
    from ..hull import convex_hull

    xyz = read_range(src, r)
    if src.decoding:
        with atomic_path(raw_file(folder, r.number)) as tmp:
            xyz.tofile(tmp)
    first = (-r.gid) % stride
    bounds = np.array([xyz[:, j].min() for j in range(3)] + [xyz[:, j].max() for j in range(3)])  # a column at a time: 6x faster than axis=0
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


def spill_range(src, r: Range, layout, folder: str, vertices: str | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bucket a range into ``folder/range_NNNNNN.bin`` (atomically); also write its points
    into the flat ``vertices`` file (float64 x, y, z in input order) when given. Returns the
    cells it holds points of (sorted), how many, and their points' bounding boxes ``(k, 4)``.
    Removes the range's raw file when done."""
    raw = raw_file(folder, r.number)
    xyz = _kept_points(raw, r)
    if xyz is None:
        xyz = read_range(src, r)
    if vertices is not None:
        write_at(vertices, xyz, r.gid * 24)
    records = np.empty(r.count, RECORD)
    count = np.zeros(layout.cells, np.int64)
    box = np.hstack([np.full((layout.cells, 2), np.inf), np.full((layout.cells, 2), -np.inf)])
    words = records.view(np.float64).reshape(r.count, 4)
    _bucket(xyz, layout.cells_of(xyz), r.gid, words, words.view(np.int64), count, box)
    with atomic_path(range_file(folder, r.number)) as tmp:
        records.tofile(tmp)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(raw)
    present = np.flatnonzero(count)
    return present, count[present], box[present]


@njit(cache=True)
def _bucket(xyz, cells, gid, coords, ids, count, box):
    """Stable counting sort of the points ``xyz (n, 3) float64`` by ``cells (n,) int64``: row
    ``i`` goes to ``coords (n, 4) float64`` columns 0-2 and its id ``gid + i`` to column 3 of
    ``ids (n, 4) int64``, the same records seen as integers. ``count (c,)`` (zeros) gets each
    cell's points and ``box (c, 4)`` (``+inf, +inf, -inf, -inf``) their x0, y0, x1, y1."""
    for i in range(len(cells)):
        count[cells[i]] += 1
    at = np.empty(len(count), np.int64)
    total = 0
    for c in range(len(count)):
        at[c] = total
        total += count[c]
    for i in range(len(cells)):
        c = cells[i]
        k = at[c]
        at[c] = k + 1
        x, y = xyz[i, 0], xyz[i, 1]
        coords[k, 0], coords[k, 1], coords[k, 2] = x, y, xyz[i, 2]
        ids[k, 3] = gid + i
        box[c, 0] = min(box[c, 0], x)
        box[c, 1] = min(box[c, 1], y)
        box[c, 2] = max(box[c, 2], x)
        box[c, 3] = max(box[c, 3], y)


def write_at(path: str, data: np.ndarray, at: int) -> None:
    """Write the bytes of the array ``data`` into the existing file ``path`` from byte ``at``."""
    view = memoryview(np.ascontiguousarray(data).reshape(-1).view(np.uint8))
    fd = os.open(path, os.O_WRONLY)
    try:
        done = 0
        while done < len(view):
            done += os.pwrite(fd, view[done:], at + done)
    finally:
        os.close(fd)


def _kept_points(raw: str, r: Range) -> np.ndarray | None:
    """The (count, 3) float64 points the sample stage kept in ``raw``; None when there is no such file."""
    try:
        return np.fromfile(raw, np.float64).reshape(r.count, 3)
    except FileNotFoundError:
        return None


def range_file(folder: str, number: int) -> str:
    return os.path.join(folder, f"range_{number:06d}.bin")


def raw_file(folder: str, number: int) -> str:
    return os.path.join(folder, f"raw_{number:06d}.bin")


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

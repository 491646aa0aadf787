"""One tile of a TIN run: triangulate its points with their neighbourhood until every triangle it owns is final.

The tile loads its own cells, the survey's convex hull, and the points of the cells around
it within a margin of :data:`HALO_SPACINGS` times its mean spacing (the box ``H``). It
triangulates them with the exact in-core engine and asks
:func:`~scanmesh.tiled_tin.finality.unfinished` which triangles and hull edges touching its
points are not yet final, and which parts of which cells could hold a point against them;
it loads those and triangulates again, until none is left. It writes the triangles it
*owns* — those whose lowest-id vertex is one of its points — so each triangle of the survey
is written by exactly one tile, in a canonical order (each triangle starting at its lowest
id, counter-clockwise; rows sorted).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import DegenerateInputError
from .finality import unfinished
from .spill import read_cells
from .tile_files import write_tile
from .tile_kernels import canonical_owned, edge_lengths

HALO_SPACINGS = 4.0
_EMPTY = np.array([np.inf, np.inf, -np.inf, -np.inf])


def _inside(records: np.ndarray, box: np.ndarray) -> np.ndarray:
    x, y = records["x"], records["y"]
    return (x >= box[0]) & (x <= box[2]) & (y >= box[1]) & (y <= box[3])


def _spacing(rect: np.ndarray, points: int) -> float:
    """Mean spacing of ``points`` spread over ``rect`` (metres); from the diagonal when the rectangle is flat."""
    w, h = rect[2] - rect[0], rect[3] - rect[1]
    if w > 0 and h > 0:
        return float(np.sqrt(w * h / max(points, 1)))
    return float(np.hypot(w, h) / max(np.sqrt(points), 1.0)) or 1.0


class _Loaded:
    """The points a tile has loaded, and each cell's known box (see :mod:`scanmesh.tiled_tin.finality`)."""

    def __init__(self, layout, table, spill: str) -> None:
        self.layout, self.table, self.spill = layout, table, spill
        self.known = np.tile(_EMPTY, (layout.cells, 1))
        self.parts: list[np.ndarray] = []

    def load(self, cells: np.ndarray, boxes: np.ndarray) -> bool:
        """Make ``boxes (k, 4)`` (widened to boxes holding the old ones) the known boxes of ``cells``,
        loading the points newly inside; whether any known box grew."""
        cells = np.asarray(cells, np.int64)
        old = self.known[cells]
        new = np.column_stack([np.minimum(old[:, :2], boxes[:, :2]), np.maximum(old[:, 2:], boxes[:, 2:])])
        if len(cells) == 0 or (new == old).all():
            return False
        records = read_cells(self.spill, self.table, cells)
        cell = self.layout.cells_of(np.column_stack([records["x"], records["y"]]))
        slot = np.searchsorted(cells, cell)
        x, y = records["x"], records["y"]
        o, w = old[slot], new[slot]
        fresh = (x >= w[:, 0]) & (x <= w[:, 2]) & (y >= w[:, 1]) & (y <= w[:, 3])
        fresh &= ~((x >= o[:, 0]) & (x <= o[:, 2]) & (y >= o[:, 1]) & (y <= o[:, 3]))
        self.parts.append(records[fresh])
        self.known[cells] = new
        return True

    def unknown_left(self) -> bool:
        box, k, count = self.table.box, self.known, self.table.count
        whole = (k[:, 0] <= box[:, 0]) & (k[:, 1] <= box[:, 1]) & (k[:, 2] >= box[:, 2]) & (k[:, 3] >= box[:, 3])
        return bool(((count > 0) & ~whole).any())

    def missing(self, records: np.ndarray) -> np.ndarray:
        """The rows of ``records`` not loaded yet (outside their cell's known box)."""
        k = self.known[self.layout.cells_of(np.column_stack([records["x"], records["y"]]))]
        x, y = records["x"], records["y"]
        return records[~((x >= k[:, 0]) & (x <= k[:, 2]) & (y >= k[:, 1]) & (y <= k[:, 3]))]


def triangulate_tile(tile: int, layout, table, hull: np.ndarray, spill: str, out_path: str, points: int) -> dict:
    """Triangulate ``tile`` of ``layout`` from the spill store and write its tile file to
    ``out_path``; ``hull`` holds the records of the survey's convex hull, added to every
    tile's points so that its local hull is the survey's; ``points`` is the survey's size.
    Returns the tile's entry for the index (plus ``rounds``, ``loaded`` and ``seconds``)."""
    from ..delaunay2d import delaunay

    start = time.perf_counter()
    own_cells = np.flatnonzero(layout.cell_tile == tile)
    rect = layout.tile_rect(tile)
    loaded = _Loaded(layout, table, spill)
    loaded.load(own_cells, table.box[own_cells])
    own = loaded.parts[0]
    margin = HALO_SPACINGS * _spacing(rect, len(own))
    rounds = 0
    while True:
        H = np.array([rect[0] - margin, rect[1] - margin, rect[2] + margin, rect[3] + margin])
        ring = layout.cells_in_box(H)
        ring = ring[table.count[ring] > 0]
        loaded.load(ring, np.tile(H, (len(ring), 1)))
        while True:
            rounds += 1
            pts = np.concatenate([*loaded.parts, loaded.missing(hull)])
            xy = np.column_stack([pts["x"], pts["y"]])
            try:
                tri = delaunay(xy)
            except DegenerateInputError:
                if not loaded.unknown_left():
                    raise
                break  # collinear so far: widen the box and load again
            own_flag = np.zeros(len(pts), np.bool_)
            own_flag[: len(own)] = True
            need = np.tile(_EMPTY, (layout.cells, 1))
            bad = unfinished(
                xy[:, 0].copy(), xy[:, 1].copy(), tri.triangles, tri.hull, own_flag,
                layout.axis, layout.left, layout.right, layout.leaf_cell, layout.rect,
                table.box, table.count, loaded.known, H, need,
            )  # fmt: skip
            if bad == 0:
                return _write(tile, tri, pts, own_flag, rect, out_path, points, rounds, time.perf_counter() - start)
            grow = np.flatnonzero(need[:, 0] <= need[:, 2])
            if not loaded.load(grow, need[grow]):  # the needs only touch the known boxes: load those cells whole
                loaded.load(grow, table.box[grow])
        margin *= 4.0


def _write(tile, tri, pts, own_flag, rect, out_path, points, rounds, seconds) -> dict:
    ids = pts["id"]
    T = canonical_owned(tri.triangles, ids, own_flag)
    flag = np.zeros(len(pts), np.bool_)
    flag[T.reshape(-1)] = True
    used = np.flatnonzero(flag)
    used = used[np.argsort(ids[used])]  # ids are distinct
    rank = np.empty(len(pts), np.int64)
    rank[used] = np.arange(len(used))
    faces = rank[T]
    xyz = np.column_stack([pts["x"][used], pts["y"][used], pts["z"][used]])
    write_tile(out_path, ids[used], xyz, faces, points)
    distinct = int(np.count_nonzero((tri.duplicates == np.arange(len(pts))) & own_flag))
    if len(faces):
        spacing = float(np.median(edge_lengths(xyz, faces)))
        bounds = [float(xyz[:, 0].min()), float(xyz[:, 1].min()), float(xyz[:, 0].max()), float(xyz[:, 1].max())]
    else:
        spacing, bounds = 0.0, [float(v) for v in rect]
    return {
        "tile": tile,
        "region": [float(v) for v in rect],
        "bounds": bounds,
        "points": int(own_flag.sum()),
        "distinct": distinct,
        "vertices": len(used),
        "triangles": len(faces),
        "spacing": spacing,
        "rounds": rounds,
        "loaded": len(pts),
        "seconds": seconds,
    }

"""One tile of a TIN run: triangulate its points with their neighbourhood until every triangle it owns is final.

The tile loads its own cells, the survey's convex hull, and the points of the cells around
it within a margin of :data:`HALO_SPACINGS` times its mean spacing (the box ``H``). It
triangulates them with the exact in-core engine and asks
:func:`~scanmesh.tiled_tin.finality.unfinished` which triangles and hull edges touching its
points are not yet final, and which parts of which cells could hold a point against them.
Those triangles' own points are *redone*: it loads what they need and triangulates again
the points of a box per cell around them — a band along the tile's edge, the far shore of
a lake — until everything touching them is final. It writes the
triangles it *owns* — those whose lowest-id vertex is one of its points — so each triangle
of the survey is written by exactly one tile, in a canonical order (each triangle starting
at its lowest id, counter-clockwise; rows sorted).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import DegenerateInputError
from .finality import unfinished
from .spill import read_cells
from .tile_files import write_tile
from .tile_kernels import canonical, in_boxes, owned, squared_edge_lengths, touching

HALO_SPACINGS = 4.0
_EMPTY = np.array([np.inf, np.inf, -np.inf, -np.inf])


def _spacing(rect: np.ndarray, points: int) -> float:
    """Mean spacing of ``points`` spread over ``rect`` (metres); from the diagonal when the rectangle is flat."""
    w, h = rect[2] - rect[0], rect[3] - rect[1]
    if w > 0 and h > 0:
        return float(np.sqrt(w * h / max(points, 1)))
    return float(np.hypot(w, h) / max(np.sqrt(points), 1.0)) or 1.0


def _clip(known: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Each row of ``known (c, 4)`` cut to the same row of ``boxes (c, 4)``: what is known of the points inside them."""
    return np.column_stack([np.maximum(known[:, :2], boxes[:, :2]), np.minimum(known[:, 2:], boxes[:, 2:])])


class _Loaded:
    """The points a tile has loaded, in the order loaded (their rows never change), the cell
    of each, and each cell's known box (see :mod:`scanmesh.tiled_tin.finality`)."""

    def __init__(self, layout, table, spill: str) -> None:
        self.layout, self.table, self.spill = layout, table, spill
        self.known = np.tile(_EMPTY, (layout.cells, 1))
        self.parts: list[np.ndarray] = []
        self.cells: list[np.ndarray] = []

    def add(self, records: np.ndarray) -> None:
        """Add points whose cells' known boxes do not say so (the survey's hull points)."""
        self.parts.append(records)
        self.cells.append(self.layout.cells_of(np.column_stack([records["x"], records["y"]])))

    def load(self, cells: np.ndarray, boxes: np.ndarray) -> bool:
        """Make ``boxes (k, 4)`` (widened to boxes holding the old ones) the known boxes of ``cells``,
        loading the points newly inside; whether any known box grew."""
        cells = np.asarray(cells, np.int64)
        old = self.known[cells]
        new = np.column_stack([np.minimum(old[:, :2], boxes[:, :2]), np.maximum(old[:, 2:], boxes[:, 2:])])
        if len(cells) == 0 or (new == old).all():
            return False
        records, cell = read_cells(self.spill, self.table, cells)
        slot = np.searchsorted(cells, cell)
        x, y = records["x"], records["y"]
        fresh = in_boxes(x, y, slot, new) & ~in_boxes(x, y, slot, old)
        self.parts.append(records[fresh])
        self.cells.append(cell[fresh])
        self.known[cells] = new
        return True

    def grow(self, need: np.ndarray) -> None:
        """Load what ``need (c, 4)`` asks for (cells whose need only touches their known box: whole)."""
        grow = np.flatnonzero(need[:, 0] <= need[:, 2])
        if not self.load(grow, need[grow]):
            self.load(grow, self.table.box[grow])

    def unknown_left(self) -> bool:
        box, k, count = self.table.box, self.known, self.table.count
        whole = (k[:, 0] <= box[:, 0]) & (k[:, 1] <= box[:, 1]) & (k[:, 2] >= box[:, 2]) & (k[:, 3] >= box[:, 3])
        return bool(((count > 0) & ~whole).any())

    def missing(self, records: np.ndarray) -> np.ndarray:
        """The rows of ``records`` not loaded yet (outside their cell's known box)."""
        cell = self.layout.cells_of(np.column_stack([records["x"], records["y"]]))
        return records[~in_boxes(records["x"], records["y"], cell, self.known)]

    def all(self) -> tuple[np.ndarray, np.ndarray]:
        """The records loaded and the cell of each."""
        return np.concatenate(self.parts), np.concatenate(self.cells)


def _around(layout, pts: np.ndarray, cell: np.ndarray, margin: float) -> np.ndarray:
    """(c, 4) per cell, the box of its part of the points ``pts`` (records in cells ``cell``)
    widened by ``margin``: the bounding box of each cell's points, widened, is added to every
    cell it meets. Empty boxes (``x0 > x1``) for the cells it does not reach."""
    boxes = np.tile(_EMPTY, (layout.cells, 1))
    order = np.argsort(cell, kind="stable")
    present, starts = np.unique(cell[order], return_index=True)
    x, y = pts["x"][order], pts["y"][order]
    low_x, low_y = np.minimum.reduceat(x, starts), np.minimum.reduceat(y, starts)
    high_x, high_y = np.maximum.reduceat(x, starts), np.maximum.reduceat(y, starts)
    for k in range(len(present)):
        g = np.array([low_x[k] - margin, low_y[k] - margin, high_x[k] + margin, high_y[k] + margin])
        _union(boxes, layout.cells_in_box(g), g[None, :])
    return boxes


def _union(boxes: np.ndarray, cells: np.ndarray, add: np.ndarray) -> None:
    """Widen ``boxes[cells]`` to hold ``add (k, 4)`` too (one box, or one per cell)."""
    b = boxes[cells]
    boxes[cells] = np.column_stack([np.minimum(b[:, :2], add[:, :2]), np.maximum(b[:, 2:], add[:, 2:])])


def _finality(layout, table, pts, tri, own, H, known):
    """``(bad, need, bad_vertex)`` of a local triangulation (see :func:`~scanmesh.tiled_tin.finality.unfinished`)."""
    need = np.tile(_EMPTY, (layout.cells, 1))
    bad_vertex = np.zeros(len(pts), np.bool_)
    bad = unfinished(
        pts["x"].copy(), pts["y"].copy(), tri.triangles, tri.hull, own,
        layout.axis, layout.left, layout.right, layout.leaf_cell, layout.rect,
        table.box, table.count, known, H, need, bad_vertex,
    )  # fmt: skip
    return bad, need, bad_vertex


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
    own = len(loaded.parts[0])
    loaded.add(loaded.missing(hull))
    hull_rows = own + len(loaded.parts[1])  # rows from own to here: the hull's points
    margin = HALO_SPACINGS * _spacing(rect, own)
    rounds = 0
    while True:  # the first triangulation: widen the halo while the points are collinear
        H = np.array([rect[0] - margin, rect[1] - margin, rect[2] + margin, rect[3] + margin])
        ring = layout.cells_in_box(H)
        ring = ring[table.count[ring] > 0]
        loaded.load(ring, np.tile(H, (len(ring), 1)))
        pts, _ = loaded.all()
        rounds += 1
        try:
            tri = delaunay(np.column_stack([pts["x"], pts["y"]]))
            break
        except DegenerateInputError:
            if not loaded.unknown_left():
                raise
        margin *= 4.0
    is_own = np.zeros(len(pts), np.bool_)
    is_own[:own] = True
    distinct = int(np.count_nonzero(tri.duplicates[:own] == np.arange(own)))  # equal points share a cell
    bad, need, redo = _finality(layout, table, pts, tri, is_own, H, loaded.known)
    T = tri.triangles
    faces = [T[owned(T, pts["id"], is_own) & ~touching(T, redo)]]
    if bad:
        # Redo the stars of the ``redo`` points: triangulate the loaded points of a box per
        # cell around them (and the survey's hull), widening each box by what the points
        # outside it would need, until everything touching them is final.
        hull_row = np.zeros(hull_rows, np.bool_)
        hull_row[:own] = np.isin(pts["id"][:own], hull["id"])
        hull_row[own:] = True
        pts, cell = loaded.all()
        boxes = _around(layout, pts[redo], cell[redo], margin)
        widen = np.array([-margin, -margin, margin, margin])
        while bad:
            loaded.grow(need)
            asked = np.flatnonzero(need[:, 0] <= need[:, 2])
            _union(boxes, asked, need[asked] + widen)
            pts, cell = loaded.all()
            keep = in_boxes(pts["x"], pts["y"], cell, boxes)
            keep[:hull_rows] |= hull_row
            rows = np.flatnonzero(keep)
            rounds += 1
            tri = delaunay(np.column_stack([pts["x"][rows], pts["y"][rows]]))
            flag = np.zeros(len(rows), np.bool_)
            flag[np.searchsorted(rows, np.flatnonzero(redo))] = True  # each redo point is in its cell's box
            bad, need, _ = _finality(layout, table, pts[rows], tri, flag, _EMPTY, _clip(loaded.known, boxes))
        T = tri.triangles
        faces.append(rows[T[owned(T, pts["id"][rows], rows < own) & touching(T, flag)]])
    entry = _write(np.concatenate(faces), pts, out_path, points)
    return {
        "tile": tile,
        "region": [float(v) for v in rect],
        "points": own,
        "distinct": distinct,
        **entry,
        "rounds": rounds,
        "loaded": len(pts),
        "seconds": time.perf_counter() - start,
    }


def _write(F: np.ndarray, pts: np.ndarray, out_path: str, points: int) -> dict:
    """Write the tile file of the triangles ``F (f, 3)`` (rows of ``pts``)."""
    ids = pts["id"]
    flag = np.zeros(len(pts), np.bool_)
    flag[F.reshape(-1)] = True
    used = np.flatnonzero(flag)
    used = used[np.argsort(ids[used])]  # distinct ids: the rows of a duplicate id were merged, only one is used
    rank = np.empty(len(pts), np.int64)
    rank[used] = np.arange(len(used))
    faces = canonical(rank[F], len(used))
    xyz = np.column_stack([pts["x"][used], pts["y"][used], pts["z"][used]])
    write_tile(out_path, ids[used], xyz, faces, points)
    if len(faces):
        squared = squared_edge_lengths(xyz, faces)
        middle = len(squared) // 2
        spacing = float(np.sqrt(np.partition(squared, middle)[middle]))
        bounds = [float(xyz[:, 0].min()), float(xyz[:, 1].min()), float(xyz[:, 0].max()), float(xyz[:, 1].max())]
    else:
        spacing, bounds = 0.0, [0.0, 0.0, 0.0, 0.0]
    return {"bounds": bounds, "vertices": len(used), "triangles": len(faces), "spacing": spacing}

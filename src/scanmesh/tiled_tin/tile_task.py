"""One tile of a TIN run: triangulate its points with their neighbourhood until every triangle it owns is final.

The tile loads its own cells, the survey's convex hull, and the points of the cells around
it within a margin of :data:`HALO_SPACINGS` times its mean spacing (the box ``H``). It
triangulates them with the exact in-core engine and asks
:func:`~scanmesh.tiled_tin.finality.unfinished` which triangles and hull edges touching its
points are not yet final, and which parts of which cells could hold a point against them.
Those triangles' own points are *redone*: it loads what they need and triangulates the
points in a box around them again, until everything touching them is final. It writes the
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
from .tile_kernels import canonical, edge_lengths, owned, touching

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


def _clip(known: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Each row of ``known (c, 4)`` cut to ``box``: what is known of the points inside ``box``."""
    return np.column_stack([np.maximum(known[:, :2], box[:2]), np.minimum(known[:, 2:], box[2:])])


class _Loaded:
    """The points a tile has loaded, in the order loaded (their rows never change), and each
    cell's known box (see :mod:`scanmesh.tiled_tin.finality`)."""

    def __init__(self, layout, table, spill: str) -> None:
        self.layout, self.table, self.spill = layout, table, spill
        self.known = np.tile(_EMPTY, (layout.cells, 1))
        self.parts: list[np.ndarray] = []

    def add(self, records: np.ndarray) -> None:
        """Add points whose cells' known boxes do not say so (the survey's hull points)."""
        self.parts.append(records)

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
        o, w = old[slot], new[slot]
        fresh = (x >= w[:, 0]) & (x <= w[:, 2]) & (y >= w[:, 1]) & (y <= w[:, 3])
        fresh &= ~((x >= o[:, 0]) & (x <= o[:, 2]) & (y >= o[:, 1]) & (y <= o[:, 3]))
        self.parts.append(records[fresh])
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
        k = self.known[self.layout.cells_of(np.column_stack([records["x"], records["y"]]))]
        x, y = records["x"], records["y"]
        return records[~((x >= k[:, 0]) & (x <= k[:, 2]) & (y >= k[:, 1]) & (y <= k[:, 3]))]

    def all(self) -> np.ndarray:
        return np.concatenate(self.parts)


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
        pts = loaded.all()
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
        sel = pts[redo]
        box = np.array([sel["x"].min() - margin, sel["y"].min() - margin, sel["x"].max() + margin, sel["y"].max() + margin])
        while bad:
            loaded.grow(need)
            wider = np.concatenate([np.minimum(box[:2], need[:, :2].min(axis=0)), np.maximum(box[2:], need[:, 2:].max(axis=0))])
            # a need that only touches the box's edge (a disc grazing it) widens it by a margin
            box = wider if (wider != box).any() else box + np.array([-margin, -margin, margin, margin])
            pts = loaded.all()
            row = np.arange(len(pts))
            rows = np.flatnonzero(_inside(pts, box) | ((row >= own) & (row < hull_rows)))
            rounds += 1
            tri = delaunay(np.column_stack([pts["x"][rows], pts["y"][rows]]))
            flag = np.zeros(len(rows), np.bool_)
            flag[np.searchsorted(rows, np.flatnonzero(redo))] = True  # redo rows are own rows, all in ``rows``
            bad, need, _ = _finality(layout, table, pts[rows], tri, flag, _clip(H[None, :], box)[0], _clip(loaded.known, box))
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
    F = canonical(F, ids)
    flag = np.zeros(len(pts), np.bool_)
    flag[F.reshape(-1)] = True
    used = np.flatnonzero(flag)
    used = used[np.argsort(ids[used])]  # distinct ids: the rows of a duplicate id were merged, only one is used
    rank = np.empty(len(pts), np.int64)
    rank[used] = np.arange(len(used))
    faces = rank[F]
    xyz = np.column_stack([pts["x"][used], pts["y"][used], pts["z"][used]])
    write_tile(out_path, ids[used], xyz, faces, points)
    if len(faces):
        spacing = float(np.median(edge_lengths(xyz, faces)))
        bounds = [float(xyz[:, 0].min()), float(xyz[:, 1].min()), float(xyz[:, 0].max()), float(xyz[:, 1].max())]
    else:
        spacing, bounds = 0.0, [0.0, 0.0, 0.0, 0.0]
    return {"bounds": bounds, "vertices": len(used), "triangles": len(faces), "spacing": spacing}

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
of the survey is written by exactly one tile, each triangle starting at its lowest id,
counter-clockwise, in the order the tile found them (a function of the input alone).
"""

from __future__ import annotations

import time

import numpy as np

from ..distinct import sorted_unique
from ..errors import DegenerateInputError
from ..io.atomic import atomic_path
from .finality import conflict_among, discs, near_conflicts, unfinished
from .spill import RECORD, read_cells
from .tile_files import FACE_BYTES, vertex_rows, write_tile
from .tile_kernels import in_boxes, owned, pack_faces, touching

HALO_SPACINGS = 4.0
_EMPTY = np.array([np.inf, np.inf, -np.inf, -np.inf])


def _spacing(rect: np.ndarray, points: int) -> float:
    """Mean spacing of ``points`` spread over ``rect`` (metres); from the diagonal when the rectangle is flat."""
    w, h = rect[2] - rect[0], rect[3] - rect[1]
    if w > 0 and h > 0:
        return float(np.sqrt(w * h / max(points, 1)))
    return float(np.hypot(w, h) / max(np.sqrt(points), 1.0)) or 1.0


class _Loaded:
    """The points a tile has loaded, in the order loaded (their rows never change), the cell
    of each, and each cell's known box (see :mod:`scanmesh.tiled_tin.finality`). Kept in
    buffers grown by doubling: joining the parts on every round cost a tile 10 %."""

    def __init__(self, layout, table, spill: str) -> None:
        self.layout, self.table, self.spill = layout, table, spill
        self.known = np.tile(_EMPTY, (layout.cells, 1))
        self.records = np.empty(0, RECORD)
        self.cell = np.empty(0, np.int64)
        self.size = 0

    def _append(self, records: np.ndarray, cell: np.ndarray) -> None:
        end = self.size + len(records)
        if end > len(self.records):
            capacity = max(end, 2 * len(self.records))
            self.records = np.concatenate([self.records[: self.size], np.empty(capacity - self.size, RECORD)])
            self.cell = np.concatenate([self.cell[: self.size], np.empty(capacity - self.size, np.int64)])
        self.records[self.size : end].view(np.uint8)[:] = records.view(np.uint8)  # a structured copy is 20x slower
        self.cell[self.size : end] = cell
        self.size = end

    def add(self, records: np.ndarray) -> None:
        """Add points whose cells' known boxes do not say so (the survey's hull points)."""
        self._append(records, self.layout.cells_of(np.column_stack([records["x"], records["y"]])))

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
        self._append(records[fresh], cell[fresh])
        self.known[cells] = new
        return True

    def grow(self, need: np.ndarray, window: np.ndarray) -> bool:
        """Load what ``need (c, 4)`` asks for (where that only touches the known boxes, the
        cells asked, whole), within the box ``window``; whether any known box grew."""
        part = _cut(need, window)
        asked = np.flatnonzero(_nonempty(part))
        if self.load(asked, part[asked]):
            return True
        whole = _cut(self.table.box[asked], window)
        inside = _nonempty(whole)
        return self.load(asked[inside], whole[inside])

    def unknown_left(self) -> bool:
        box, k, count = self.table.box, self.known, self.table.count
        whole = (k[:, 0] <= box[:, 0]) & (k[:, 1] <= box[:, 1]) & (k[:, 2] >= box[:, 2]) & (k[:, 3] >= box[:, 3])
        return bool(((count > 0) & ~whole).any())

    def missing(self, records: np.ndarray) -> np.ndarray:
        """The rows of ``records`` not loaded yet (outside their cell's known box)."""
        cell = self.layout.cells_of(np.column_stack([records["x"], records["y"]]))
        return records[~in_boxes(records["x"], records["y"], cell, self.known)]

    def all(self) -> tuple[np.ndarray, np.ndarray]:
        """The records loaded and the cell of each (views: later loads add rows after them)."""
        return self.records[: self.size], self.cell[: self.size]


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
        met = layout.cells_in_box(g)
        b = boxes[met]
        boxes[met] = np.column_stack([np.minimum(b[:, :2], g[:2]), np.maximum(b[:, 2:], g[2:])])
    return boxes


def _finality(layout, table, pts, T, hull, own, H, known):
    """``(bad, need, bad_vertex)`` of the triangles ``T`` and hull loop ``hull`` of a local
    triangulation of ``pts`` (see :func:`~scanmesh.tiled_tin.finality.unfinished`)."""
    need = np.tile(_EMPTY, (layout.cells, 1))
    bad_vertex = np.zeros(len(pts), np.bool_)
    bad = unfinished(
        pts["x"].copy(), pts["y"].copy(), T, hull, own,
        layout.axis, layout.left, layout.right, layout.leaf_cell, layout.rect,
        table.box, table.count, known, H, need, bad_vertex,
    )  # fmt: skip
    return bad, need, bad_vertex


def _redo(layout, table, loaded, redo, need, own, hull_rows, hull, H, margin):
    """Triangulate a subset of the loaded points until every triangle touching the ``redo``
    points (a flag per loaded point) is final; ``need`` is what
    the first triangulation asked to load. Returns ``(tri, rows, flag, rounds)``: the last
    triangulation, the loaded rows it is of, which of those are redo points, the rounds.

    The subset starts as the loaded points of a box per cell around the redo points (and the
    survey's hull). A triangle of it is final when its disc lies where every point is
    loaded and no loaded point outside the subset is in conflict with it (inside its circle,
    ties broken as the engine breaks them). Each round loads what the discs need within a
    reach of ``H`` (:func:`_load_near`) and adds, per triangle in conflict, the conflicting
    points among those nearest its disc's centre, every copy of them — so a disc that spans
    a lake to its missing far shore is cut down by the shore's points nearest it, rather
    than by loading and triangulating all the land the disc covers.
    """
    from ..delaunay2d import delaunay

    pts, cell = loaded.all()  # the points of the first triangulation: nothing was loaded since
    keep = in_boxes(pts["x"], pts["y"], cell, _around(layout, pts[redo], cell[redo], margin))
    keep[:own] |= np.isin(pts["id"][:own], hull["id"])
    keep[own:hull_rows] = True
    redo_rows = np.flatnonzero(redo)
    tree = _Nearest()
    rounds = 0
    reach = margin
    rows = np.zeros(0, np.int64)
    while True:
        grew, reach = _load_near(loaded, need, H, reach)
        if grew or tree.size == 0:
            pts, _ = loaded.all()
            keep = np.concatenate([keep, np.zeros(len(pts) - len(keep), np.bool_)])
            PX, PY = pts["x"].copy(), pts["y"].copy()
            tree.extend(PX, PY)
        rounds += 1
        if np.count_nonzero(keep) != len(rows):  # a round that only loaded keeps its triangulation
            rows = np.flatnonzero(keep)
            X, Y = PX[rows], PY[rows]
            tri = delaunay(np.column_stack([X, Y]))
            flag = np.zeros(len(rows), np.bool_)
            flag[np.searchsorted(rows, redo_rows)] = True  # each redo point is in its cell's box
        found, clean = _conflicts(X, Y, tri.triangles, flag, PX, PY, keep, tree)
        bad, need, _ = _finality(layout, table, pts[rows], tri.triangles[clean], tri.hull, flag, H, loaded.known)
        keep[found] = True
        if bad == 0 and len(found) == 0:
            return tri, rows, flag, rounds


class _Nearest:
    """Nearest-point queries over points that only grow: one k-d tree per batch added (a
    tree over all of them, rebuilt on every load, cost more than the rest of a round)."""

    def __init__(self) -> None:
        self.trees: list = []
        self.offsets: list[int] = []
        self.size = 0

    def extend(self, X: np.ndarray, Y: np.ndarray) -> None:
        """Index the points ``X[size:], Y[size:]`` too."""
        from scipy.spatial import cKDTree

        if len(X) > self.size:
            self.trees.append(cKDTree(np.column_stack([X[self.size :], Y[self.size :]]), balanced_tree=False, compact_nodes=False))
            self.offsets.append(self.size)
            self.size = len(X)

    def query(self, centres: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(dist, index)``, both ``(s, k)``: the k points nearest each of ``centres (s, 2)``, ascending
        (distance inf and index 0 where there are fewer than k)."""
        dist, index = [], []
        for tree, offset in zip(self.trees, self.offsets):
            d, q = tree.query(centres, k=k)
            d, q = d.reshape(len(centres), k), q.reshape(len(centres), k)
            dist.append(d)
            index.append(np.where(np.isfinite(d), q + offset, 0))
        dist, index = np.hstack(dist), np.hstack(index)
        order = np.argsort(dist, axis=1, kind="stable")[:, :k]
        return np.take_along_axis(dist, order, axis=1), np.take_along_axis(index, order, axis=1)

    def copies(self, X: np.ndarray, Y: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The indexed points (rows of ``X, Y``) equal to one of ``rows``, those included."""
        found = [rows]
        for tree, offset in zip(self.trees, self.offsets):
            for row, hits in zip(rows, tree.query_ball_point(np.column_stack([X[rows], Y[rows]]), 0.0)):
                hits = np.asarray(hits, np.int64) + offset
                found.append(hits[(X[hits] == X[row]) & (Y[hits] == Y[row])])  # a distance can underflow to 0
        return sorted_unique(np.concatenate(found))

    def ball(self, x: float, y: float, r: float) -> np.ndarray:
        """The points within ``r`` of ``(x, y)``."""
        found = [np.asarray(t.query_ball_point([x, y], r), np.int64) + o for t, o in zip(self.trees, self.offsets)]
        return np.concatenate(found)


def _load_near(loaded, need: np.ndarray, H: np.ndarray, reach: float) -> tuple[bool, float]:
    """Load the part of ``need (c, 4)`` within ``reach`` of the box ``H``, doubling ``reach``
    until something loads (or there is no need); ``(whether anything loaded, reach)``. A disc
    spanning an empty stretch to points not loaded yet is cut down by the nearest of them,
    so the land it would cover further out is never loaded."""
    if not _nonempty(need).any():
        return False, reach
    while True:
        if loaded.grow(need, H + np.array([-reach, -reach, reach, reach])):
            return True, reach
        reach *= 2.0


def _cut(boxes: np.ndarray, window: np.ndarray) -> np.ndarray:
    """The rows of ``boxes (c, 4)`` cut to the box ``window (4,)``."""
    return np.column_stack([np.maximum(boxes[:, :2], window[:2]), np.minimum(boxes[:, 2:], window[2:])])


def _nonempty(boxes: np.ndarray) -> np.ndarray:
    """(c,) bool: the rows of ``boxes (c, 4)`` that are not empty (on either axis)."""
    return (boxes[:, 0] <= boxes[:, 2]) & (boxes[:, 1] <= boxes[:, 3])


def _conflicts(X, Y, T, flag, PX, PY, keep, tree, k: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """``(points, clean)``: loaded rows (of ``PX, PY``, indexed by ``tree``, a :class:`_Nearest`) outside the subset
    ``keep`` in conflict with the triangles of ``T`` (over the subset's ``X, Y``) touching a
    ``flag``-ged vertex — those among the ``k`` loaded points nearest each disc's centre, or
    the nearest one when they do not decide — and the rows of ``T`` touching a flagged
    vertex that are in conflict with no loaded point."""
    tris, cx, cy, r = discs(X, Y, T, flag)
    if len(tris) == 0:
        return np.zeros(0, np.int64), tris
    finite = np.isfinite(r)
    near = np.zeros((len(tris), k), np.int64)
    dist = np.full((len(tris), k), np.inf)
    if finite.any():
        dist[finite], near[finite] = tree.query(np.column_stack([cx[finite], cy[finite]]), k)
    conflict, undecided = near_conflicts(X, Y, T, tris, r, PX, PY, keep, near, dist)
    found = [near[conflict]]
    hit = conflict.any(axis=1)
    for i in np.flatnonzero(undecided & ~hit):
        a, b, c = T[tris[i]]
        if finite[i]:
            candidates = tree.ball(cx[i], cy[i], r[i])
        else:
            candidates = np.arange(len(PX))
        q = conflict_among(X, Y, int(a), int(b), int(c), PX, PY, candidates[~keep[candidates]], cx[i], cy[i])
        if q >= 0:
            found.append(np.array([q]))
            hit[i] = True
    # all copies of a point, so the engine keeps the first (lowest id), as on all the points
    return tree.copies(PX, PY, sorted_unique(np.concatenate(found))), tris[~hit]


def triangulate_tile(tile: int, layout, table, hull: np.ndarray, spill: str, out_path: str, points: int, merged_path: str | None = None) -> dict:
    """Triangulate ``tile`` of ``layout`` from the spill store and write its tile file to
    ``out_path`` (and its faces in global ids to ``merged_path``, when given); ``hull`` holds
    the records of the survey's convex hull, added to every tile's points so that its local
    hull is the survey's; ``points`` is the survey's size.
    Returns the tile's entry for the index (plus ``rounds``, ``loaded`` and ``seconds``)."""
    from ..delaunay2d import delaunay

    start = time.perf_counter()
    own_cells = np.flatnonzero(layout.cell_tile == tile)
    rect = layout.tile_rect(tile)
    loaded = _Loaded(layout, table, spill)
    loaded.load(own_cells, table.box[own_cells])
    own = loaded.size
    loaded.add(loaded.missing(hull))
    hull_rows = loaded.size  # rows from own to here: the hull's points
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
    bad, need, redo = _finality(layout, table, pts, tri.triangles, tri.hull, is_own, H, loaded.known)
    T = tri.triangles
    faces = [T[owned(T, pts["id"], is_own) & ~touching(T, redo)]]
    if bad:
        tri, rows, flag, extra = _redo(layout, table, loaded, redo, need, own, hull_rows, hull, H, margin)
        rounds += extra
        pts, _ = loaded.all()
        T = tri.triangles
        faces.append(rows[T[owned(T, pts["id"][rows], rows < own) & touching(T, flag)]])
    entry = _write(np.concatenate(faces), pts, out_path, points, merged_path)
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


def _write(F: np.ndarray, pts: np.ndarray, out_path: str, points: int, merged_path: str | None) -> dict:
    """Write the tile file of the triangles ``F (f, 3)`` (rows of ``pts``), and their face
    records in global ids to ``merged_path`` when given (the tile's part of ``--merge``)."""
    ids = pts["id"]
    flag = np.zeros(len(pts), np.bool_)
    flag[F.reshape(-1)] = True
    used = np.flatnonzero(flag)
    # distinct ids (the rows of a duplicate id were merged, only one is used); loaded cell by
    # cell, each in increasing id: the stable sort merges those runs (1.9 against 5.9 ms a tile)
    used = used[np.argsort(ids[used], kind="stable")]
    rank = np.empty(len(pts), np.int64)
    rank[used] = np.arange(len(used))
    local = np.empty(FACE_BYTES * len(F), np.uint8)
    merged = np.empty(len(local) if merged_path is not None else 0, np.uint8)
    squared = np.empty(3 * len(F))
    pack_faces(F, rank, ids, pts["x"], pts["y"], local, merged, squared)
    rows = vertex_rows(len(used), points)
    for key in ("x", "y", "z", "id"):
        rows[key] = pts[key][used]
    if merged_path is not None:
        with atomic_path(merged_path) as tmp:  # in the spill store: not synced (see :mod:`.spill`)
            merged.tofile(tmp)
    write_tile(out_path, rows, local)
    if len(F):
        middle = len(squared) // 2
        spacing = float(np.sqrt(np.partition(squared, middle)[middle]))
        bounds = [float(rows["x"].min()), float(rows["y"].min()), float(rows["x"].max()), float(rows["y"].max())]
    else:
        spacing, bounds = 0.0, [0.0, 0.0, 0.0, 0.0]
    return {"bounds": bounds, "vertices": len(used), "triangles": len(F), "spacing": spacing}

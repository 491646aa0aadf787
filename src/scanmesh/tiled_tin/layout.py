"""The spatial layout of a TIN run: a k-d tree over the survey whose leaves are cells, grouped into tiles.

The tree is built on a sample of the points (every k-th point by global id), so cell and
tile sizes follow the density: each tile holds about ``tile`` points and is split
further into cells of about ``tile / CELLS_PER_TILE`` points, the unit in which points
are spilled to disk and in which a tile loads its neighbourhood. A point goes left when
its coordinate along the node's axis is below the split value, else right, so every
point has exactly one cell, decided by its coordinates alone.

Arrays (n nodes, c cells):
- ``axis (n,) int8``: 0 split on x, 1 on y, -1 a leaf; ``split (n,) float64``;
  ``left``, ``right (n,) int64`` child nodes; ``leaf_cell (n,) int64`` the cell of a leaf;
- ``rect (n, 4) float64``: each node's closed rectangle ``x0, y0, x1, y1`` (the root's is
  the points' bounding box);
- ``cell_tile (c,) int64``: the tile of each cell; cells of one tile are consecutive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

CELLS_PER_TILE = 64


@dataclass(frozen=True)
class Layout:
    """The k-d tree of a run (see the module docstring for the arrays)."""

    axis: np.ndarray
    split: np.ndarray
    left: np.ndarray
    right: np.ndarray
    leaf_cell: np.ndarray
    rect: np.ndarray
    cell_node: np.ndarray
    cell_tile: np.ndarray
    bounds: tuple[float, float, float, float]

    @property
    def cells(self) -> int:
        return len(self.cell_node)

    @property
    def tiles(self) -> int:
        return int(self.cell_tile[-1]) + 1 if len(self.cell_tile) else 0

    def cell_rects(self) -> np.ndarray:
        """(c, 4) float64 closed rectangles of the cells."""
        return self.rect[self.cell_node]

    def tile_rect(self, tile: int) -> np.ndarray:
        """(4,) the closed rectangle of ``tile``: the union of its cells' rectangles."""
        r = self.cell_rects()[self.cell_tile == tile]
        return np.array([r[:, 0].min(), r[:, 1].min(), r[:, 2].max(), r[:, 3].max()])

    def cells_of(self, xy: np.ndarray) -> np.ndarray:
        """(m,) int64 cell of each row of ``xy (m, 2|3) float64`` (its x, y). A cell holds
        exactly the points of its half-open box, so a point in the box of the previous
        point's cell is in that cell; the others descend the tree. On points in survey order
        that is 7x faster than descending for every point (10% slower on shuffled ones)."""
        boxes = np.empty((self.cells, 4))
        _leaf_boxes(self.axis, self.split, self.left, self.right, self.leaf_cell, boxes)
        out = np.empty(len(xy), np.int64)
        _cells(np.ascontiguousarray(xy), self.axis, self.split, self.left, self.right, self.leaf_cell, boxes, out)
        return out

    def cells_in_box(self, box) -> np.ndarray:
        """Sorted (k,) int64 cells whose closed rectangle meets the closed ``box`` (x0, y0, x1, y1)."""
        found = np.empty(self.cells, np.int64)
        k = _box_query(self.axis, self.left, self.right, self.leaf_cell, self.rect, np.asarray(box, np.float64), found)
        return np.sort(found[:k])


def build_layout(sample: np.ndarray, weight: float, bounds, tile: int) -> Layout:
    """Split ``bounds`` (x0, y0, x1, y1) by the ``sample (m, 2) float64`` points, each standing for
    ``weight`` points, into tiles of at most about ``tile`` points, each cut into about
    :data:`CELLS_PER_TILE` cells. Deterministic: the same sample gives the same tree."""
    nodes: list[list] = []  # [axis, split, left, right, cell, x0, y0, x1, y1]
    cell_node: list[int] = []
    cell_tile: list[int] = []
    tiles = [0]
    cell_target = max(tile / CELLS_PER_TILE, 1.0)

    def grow(pts: np.ndarray, rect: tuple, target: float, tile_id: int | None) -> int:
        me = len(nodes)
        nodes.append([-1, 0.0, -1, -1, -1, *rect])
        if tile_id is None and len(pts) * weight <= tile:
            tile_id = tiles[0]
            tiles[0] += 1
            target = cell_target
        cut = _cut(pts, rect) if len(pts) * weight > target else None
        if cut is None:
            if tile_id is None:  # an unsplittable node above tile level (all duplicates) is a tile
                tile_id = tiles[0]
                tiles[0] += 1
            nodes[me][4] = len(cell_node)
            cell_node.append(me)
            cell_tile.append(tile_id)
            return me
        axis, value = cut
        low = pts[:, axis] < value
        lo_rect, hi_rect = list(rect), list(rect)
        lo_rect[axis + 2] = value
        hi_rect[axis] = value
        nodes[me][0], nodes[me][1] = axis, value
        nodes[me][2] = grow(pts[low], tuple(lo_rect), target, tile_id)
        nodes[me][3] = grow(pts[~low], tuple(hi_rect), target, tile_id)
        return me

    grow(np.ascontiguousarray(sample, np.float64), tuple(float(b) for b in bounds), float(tile), None)
    table = np.array(nodes, dtype=object)
    return Layout(
        axis=table[:, 0].astype(np.int8),
        split=table[:, 1].astype(np.float64),
        left=table[:, 2].astype(np.int64),
        right=table[:, 3].astype(np.int64),
        leaf_cell=table[:, 4].astype(np.int64),
        rect=np.ascontiguousarray(table[:, 5:9].astype(np.float64)),
        cell_node=np.array(cell_node, np.int64),
        cell_tile=np.array(cell_tile, np.int64),
        bounds=tuple(float(b) for b in bounds),
    )


def _cut(pts: np.ndarray, rect: tuple) -> tuple[int, float] | None:
    """The axis (the rectangle's longer side first) and value splitting ``pts`` near its median
    into two non-empty halves (``< value`` and ``>= value``); None when no axis can."""
    first = 0 if rect[2] - rect[0] >= rect[3] - rect[1] else 1
    for axis in (first, 1 - first):
        coord = np.sort(pts[:, axis])
        value = coord[len(coord) // 2]
        if value == coord[0]:  # many equal values at the bottom: cut just above them
            above = coord[coord > value]
            if len(above) == 0:
                continue
            value = above[0]
        return axis, float(value)
    return None


@njit(cache=True, inline="always")
def _descend(axis, split, left, right, leaf_cell, x, y):
    """The cell of the point (x, y): left where its coordinate is below the split, else right."""
    node = 0
    while axis[node] >= 0:
        node = left[node] if (x if axis[node] == 0 else y) < split[node] else right[node]
    return leaf_cell[node]


@njit(cache=True)
def _leaf_boxes(axis, split, left, right, leaf_cell, boxes):
    """``boxes[c] = x0, y0, x1, y1``: the points the descent sends to cell ``c`` are those of
    ``[x0, x1) x [y0, y1)`` (infinite at the survey's edges)."""
    lo = np.full((len(axis), 2), -np.inf)
    hi = np.full((len(axis), 2), np.inf)
    stack = np.empty(len(axis), np.int64)
    stack[0], top = 0, 1
    while top > 0:
        top -= 1
        v = stack[top]
        a = axis[v]
        if a < 0:
            c = leaf_cell[v]
            boxes[c, 0], boxes[c, 1], boxes[c, 2], boxes[c, 3] = lo[v, 0], lo[v, 1], hi[v, 0], hi[v, 1]
            continue
        lo[left[v]], hi[left[v]], lo[right[v]], hi[right[v]] = lo[v], hi[v], lo[v], hi[v]
        hi[left[v], a] = min(hi[v, a], split[v])
        lo[right[v], a] = max(lo[v, a], split[v])
        stack[top], stack[top + 1] = left[v], right[v]
        top += 2


@njit(cache=True)
def _cells(xy, axis, split, left, right, leaf_cell, boxes, out):
    """``out[i]``: the cell of point ``xy[i]`` (see :meth:`Layout.cells_of`)."""
    last = -1
    for i in range(xy.shape[0]):
        x, y = xy[i, 0], xy[i, 1]
        if last < 0 or not (boxes[last, 0] <= x < boxes[last, 2] and boxes[last, 1] <= y < boxes[last, 3]):
            last = _descend(axis, split, left, right, leaf_cell, x, y)
        out[i] = last


@njit(cache=True)
def _box_query(axis, left, right, leaf_cell, rect, box, found):
    stack = np.empty(256, np.int64)
    top = 0
    stack[0] = 0
    top = 1
    k = 0
    while top > 0:
        top -= 1
        node = stack[top]
        if rect[node, 0] > box[2] or rect[node, 2] < box[0] or rect[node, 1] > box[3] or rect[node, 3] < box[1]:
            continue
        if axis[node] < 0:
            found[k] = leaf_cell[node]
            k += 1
        else:
            stack[top] = left[node]
            stack[top + 1] = right[node]
            top += 2
    return k

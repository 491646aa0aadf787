"""Mesh smoothing: uniform and cotangent Laplacian, Taubin lambda/mu (no shrinkage).

One step moves every free vertex by ``x_i += f * (sum_j w_ij x_j - x_i)`` with weights
``w_ij`` over the vertex's edge neighbours normalised to sum 1 (so ``f`` is a fraction of
the way to the weighted neighbour average; the operator is the negative semi-definite
"umbrella" ``L = W - I``). Laplacian smoothing repeats the step with ``f = lam``; Taubin
(1995) alternates ``f = lam`` and ``f = mu`` with ``mu <= -lam < 0``: a frequency ``k``
(eigenvalue of ``-L``) is scaled by ``(1 - lam k)(1 - mu k)`` per iteration, which damps
high frequencies and keeps the low ones, so the surface does not shrink. ``mu = -lam``
(the default, ``(1 - lam^2 k^2)``) never amplifies a frequency; ``mu < -lam`` (Taubin's
and Open3D's ``-0.53``) amplifies those below ``1/lam + 1/mu`` and inflates: on the bunny
(its signed volume about the centroid), 100 iterations change it by +0.50% with ``mu = -0.53``
and by -0.08% with ``mu = -0.5`` (boundary fixed).

The operator is built once from the input faces (each vertex's neighbours, and whether an
edge of it lies in one face only) and all the steps run in one numba kernel over flat
coordinates, the rows stored in breadth-first order for cache locality. Each row sums its
neighbours in ascending vertex order, so results are the same to the bit from run to run,
and as a CSR matrix product with sorted columns.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .geometry import Mesh
from .interop import coerce
from .working_scale import to_working, unscaled

MAX_ITERATIONS = 1_000_000  # the step factors are an array: refuse before allocating it
METHODS = ("taubin", "laplacian", "cotangent")


def smooth(
    mesh: Mesh,
    *,
    method: str = "taubin",
    iterations: int = 10,
    lam: float = 0.5,
    mu: float = -0.5,
    fixed_boundary: bool = True,
) -> Mesh:
    """Smooth a triangle mesh; returns a new :class:`~scanmesh.geometry.Mesh` (the input is not modified).

    ``mesh``: a Mesh, or a trimesh, Open3D or PyVista mesh (:func:`scanmesh.interop.coerce`).

    method :
        ``"taubin"``: uniform weights, each iteration one ``lam`` step then one ``mu`` step
        (Taubin's definition, as Open3D's ``filter_smooth_taubin``; trimesh's
        ``filter_taubin`` counts single steps instead).
        ``"laplacian"``: uniform weights, one ``lam`` step per iteration (shrinks).
        ``"cotangent"``: weights ``(cot a + cot b) / 2`` of the two angles opposite each edge,
        one ``lam`` step per iteration. Negative weights (an opposite-angle sum over 180
        degrees) are clamped to 0; a vertex whose weights are then all 0 uses uniform
        weights. The weights are those of the input mesh, kept for all iterations (a
        linear filter). Without clamping, the cotangent step does not move the interior
        vertices of a flat mesh (linear precision).
    iterations : number of iterations (>= 0).
    lam : step factor, ``0 < lam <= 1``.
    mu : Taubin's second factor, ``mu <= -lam`` (ignored by the other methods).
    fixed_boundary : keep the vertices on boundary edges where they are (default).
        Otherwise they move like the others (towards all their neighbours).

    Vertices in no face do not move. The result keeps faces, colors and attributes; its
    ``normals`` are ``None`` (the input's are stale). ``metadata["smoothing"]`` holds the
    method, iterations, ``lam``, ``mu`` (taubin), ``fixed_boundary``, the number of fixed
    vertices, and for closed meshes (every edge in exactly two faces) the signed volumes ``volume_before``,
    ``volume_after`` (mesh units cubed) and ``volume_change`` (relative, ``after / before - 1``).
    """
    mesh = coerce(mesh)
    if not isinstance(mesh, Mesh):
        raise TypeError(f"smooth expects a scanmesh Mesh, got {type(mesh).__name__}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or not 0 <= iterations <= MAX_ITERATIONS:
        raise ValueError(f"iterations must be an integer in 0..{MAX_ITERATIONS:,}, got {iterations!r}")
    if not 0.0 < lam <= 1.0:
        raise ValueError(f"lam must lie in (0, 1], got {lam!r}")
    if method == "taubin" and not mu <= -lam:
        raise ValueError(f"taubin needs mu <= -lam (here -{lam}) so the surface does not shrink, got mu={mu!r}")

    from .geometry import check_finite

    vertices, faces = mesh.vertices, mesh.faces
    n = len(vertices)
    check_finite(vertices, "smooth")
    # far-out units (cotangents and volumes multiply coordinates): every step commutes
    # exactly with this power-of-two scale
    vertices, scale = to_working(vertices)
    indptr, neighbours, on_boundary, closed = _vertex_neighbours(faces, n)
    degree = np.diff(indptr)
    if method == "cotangent":
        weights = _cotangent_weights(vertices, faces, indptr, neighbours)
    else:
        weights = np.empty(0)  # uniform: the kernel uses 1 / degree
    movable = degree > 0
    fixed = 0
    if fixed_boundary:
        fixed = int(np.count_nonzero(on_boundary))
        movable &= ~on_boundary
    if method == "taubin":
        factors = np.tile(np.array([lam, mu], dtype=np.float64), int(iterations))
    else:
        factors = np.full(int(iterations), float(lam))
    # the kernel indexes flat coordinates by 3 j, unsigned and 32-bit where it fits: numba then
    # skips the negative-index wrap-around test (measured ~30% faster than int64)
    index = np.uint32 if 3 * (n + 1) < 2**32 else np.uint64
    out = _smooth_steps(vertices, indptr, neighbours.astype(index), weights, movable, factors)

    info: dict[str, object] = {
        "method": method,
        "iterations": int(iterations),
        "lam": float(lam),
        "fixed_boundary": bool(fixed_boundary),
        "fixed_vertices": fixed,
    }
    if method == "taubin":
        info["mu"] = float(mu)
    if len(faces) and closed:
        from .metrics.measures import signed_volume

        before, after = signed_volume(vertices, faces), signed_volume(out, faces)
        info.update(
            volume_before=unscaled(before, scale, 3),
            volume_after=unscaled(after, scale, 3),
            volume_change=after / before - 1.0 if before else float("nan"),
        )
    if scale != 1.0:
        out /= scale
    return mesh.with_(vertices=out, normals=None, metadata={**mesh.metadata, "smoothing": info})


# measured 2.9x faster on the bunny than the same rows and boundary from
# mesh_topology.edge_faces + csr_from_edges + boundary_edges (a general edge table, with the
# faces of each edge), which took a sixth of a 100-iteration call
@njit(cache=True)
def _vertex_neighbours(faces, n):
    """The edge neighbours of each vertex from ``faces (m, 3)`` int over ``n`` vertices,
    skipping faces that repeat a vertex.

    Returns ``(indptr (n+1,) int64, neighbours (indptr[n],), on_boundary (n,) bool,
    closed)``: vertex ``i``'s neighbours are ``neighbours[indptr[i]:indptr[i+1]]``,
    ascending, in the faces' integer dtype; ``on_boundary`` marks the vertices of edges in
    exactly one face; ``closed`` is True when every edge lies in exactly two faces.
    """
    m = faces.shape[0]
    start = np.zeros(n + 1, np.int64)
    for f in range(m):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        if a != b and b != c and a != c:
            start[a + 1] += 2
            start[b + 1] += 2
            start[c + 1] += 2
    for i in range(n):
        start[i + 1] += start[i]
    # each face gives each corner its two other corners: a symmetric list of (vertex,
    # neighbour) pairs, one per face on the edge. Bucketed by vertex, then re-bucketed by
    # walking the buckets in vertex order, every row comes out ascending (a two-pass
    # counting sort: no comparisons)
    unsorted = np.empty(start[n], faces.dtype)
    fill = start[:-1].copy()
    for f in range(m):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        if a == b or b == c or a == c:
            continue
        for u, v, w in ((a, b, c), (b, c, a), (c, a, b)):
            unsorted[fill[u]] = v
            unsorted[fill[u] + 1] = w
            fill[u] += 2
    rows = np.empty(start[n], faces.dtype)
    fill[:] = start[:-1]
    for v in range(n):
        for p in range(start[v], start[v + 1]):
            u = unsorted[p]
            rows[fill[u]] = v
            fill[u] += 1
    indptr = np.empty(n + 1, np.int64)
    on_boundary = np.zeros(n, np.bool_)
    closed = True
    out = 0  # the unique neighbours are compacted in place: out never passes p
    for i in range(n):
        indptr[i] = out
        p, e = start[i], start[i + 1]
        while p < e:
            q = p + 1
            while q < e and rows[q] == rows[p]:
                q += 1
            if q - p == 1:
                on_boundary[i] = True
            if q - p != 2:
                closed = False
            rows[out] = rows[p]
            out += 1
            p = q
    indptr[n] = out
    return indptr, rows[:out].copy(), on_boundary, closed


def _cotangent_weights(vertices: np.ndarray, faces: np.ndarray, indptr: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Per neighbour entry, ``(cot a + cot b) / 2`` clamped at 0 and normalised per row (uniform where a row sums to 0)."""
    from .mesh_topology import edge_faces
    from .metrics.measures import edge_cotangents

    n = len(indptr) - 1
    table = edge_faces(faces, n)
    per_edge, _, _ = edge_cotangents(vertices, np.asarray(faces, dtype=np.int64), table.face_edges, len(table.edges))
    degree = np.diff(indptr)
    rows = np.repeat(np.arange(n), degree)
    # table.edges (i < j) are sorted, so their keys i n + j are too
    edge_id = np.searchsorted(table.edges[:, 0] * n + table.edges[:, 1], np.minimum(rows, neighbours) * n + np.maximum(rows, neighbours))
    w = np.maximum(per_edge, 0.0)[edge_id]
    row_sum = np.bincount(rows, weights=w, minlength=n)[rows]
    uniform = 1.0 / np.maximum(degree, 1)[rows]
    return np.where(row_sum > 0.0, w / np.where(row_sum > 0.0, row_sum, 1.0), uniform)


ROW_WIDTH = 7  # rows of up to this many neighbours (99% of the bunny's) take a fixed-length loop


# serial: a prange version (one parallel region per step, bitwise the same) measured 1.3x
# faster on 2 cores with one idle, but 15-25x slower with them oversubscribed (load 4-6):
# every step ends at a barrier that waits for a descheduled thread. Two threads each
# smoothing half the mesh plus a halo of k rings, meeting every k steps (k = 16, 32), still
# measured 2.4-4x slower than serial at load 4 (not measured idle). The fixed-length loop
# over rows padded to ROW_WIDTH (pads read a zero) measured 1.25x faster than a loop over
# CSR rows, whose trip count the branch predictor misses; ROW_WIDTH 6 or 8, per-degree row
# classes, a (n, 4) layout and one coordinate per pass were all slower, and fusing each
# lam/mu pair into one pass (the second step a band of rows behind the first) no faster.
@njit(cache=True)
def _step(src, dst, padded, padded_weights, scale, short, long_rows, long_ptr, long_slots, long_weights, f):
    """One step ``dst_i = src_i + f (avg_i - src_i)`` over flat coordinates ``(3 (n+1),)``
    (the last three zero) for the rows marked in ``short (n,) bool``, summed from ``padded
    (n, ROW_WIDTH)``, and the rows ``long_rows[r]``, summed from ``long_slots[long_ptr[r]:
    long_ptr[r+1]]``. Slots are offsets ``3 j`` of the neighbours ``j``; ``avg_i`` is the
    weighted neighbour sum (``padded_weights``, ``long_weights``), or ``scale[i]`` times the
    plain sum when the weights are empty."""
    uniform = len(padded_weights) == 0
    for i in range(len(short)):
        if not short[i]:
            continue
        sx = 0.0
        sy = 0.0
        sz = 0.0
        if uniform:
            for k in range(ROW_WIDTH):
                j = padded[i, k]
                sx += src[j]
                sy += src[j + 1]
                sz += src[j + 2]
        else:
            for k in range(ROW_WIDTH):
                j = padded[i, k]
                w = padded_weights[i, k]
                sx += w * src[j]
                sy += w * src[j + 1]
                sz += w * src[j + 2]
        _move(src, dst, i, sx, sy, sz, scale[i] if uniform else 1.0, f)
    for r in range(len(long_rows)):
        i = long_rows[r]
        sx = 0.0
        sy = 0.0
        sz = 0.0
        for k in range(long_ptr[r], long_ptr[r + 1]):
            j = long_slots[k]
            w = 1.0 if uniform else long_weights[k]
            sx += w * src[j]
            sy += w * src[j + 1]
            sz += w * src[j + 2]
        _move(src, dst, i, sx, sy, sz, scale[i] if uniform else 1.0, f)


@njit(cache=True)
def _move(src, dst, i, sx, sy, sz, c, f):
    """``dst`` of row ``i`` = ``src + f (c s - src)`` for the neighbour sum ``s``."""
    p = 3 * i
    dst[p] = src[p] + f * (c * sx - src[p])
    dst[p + 1] = src[p + 1] + f * (c * sy - src[p + 1])
    dst[p + 2] = src[p + 2] + f * (c * sz - src[p + 2])


@njit(cache=True)
def _breadth_first_order(indptr, neighbours):
    """``(n,) int64``: the vertices in breadth-first order (from the lowest unvisited one,
    neighbours in row order), so that most neighbours of a row lie a few rows away."""
    n = len(indptr) - 1
    order = np.empty(n, np.int64)
    seen = np.zeros(n, np.bool_)
    tail = 0
    for root in range(n):
        if seen[root]:
            continue
        seen[root] = True
        order[tail] = root
        tail += 1
        head = tail - 1
        while head < tail:
            v = order[head]
            head += 1
            for k in range(indptr[v], indptr[v + 1]):
                u = neighbours[k]
                if not seen[u]:
                    seen[u] = True
                    order[tail] = u
                    tail += 1
    return order


# the rows are stored in breadth-first order (measured 1.25x faster steps on the bunny than
# its own vertex order: its neighbours' coordinates are more often in cache); each row keeps
# its neighbours in ascending vertex order, so the sums and the result are unchanged
@njit(cache=True)
def _smooth_steps(vertices, indptr, neighbours, weights, movable, factors):
    """Apply one :func:`_step` per factor to ``vertices (n, 3)``; returns the result ``(n, 3)``.

    ``indptr``, ``neighbours`` (unsigned; ``3 (n+1)`` must fit their dtype), ``weights`` (per
    neighbour, or empty for the plain average): the neighbour rows, ascending; only the
    ``movable (n,) bool`` vertices move.
    """
    n = vertices.shape[0]
    order = _breadth_first_order(indptr, neighbours)
    row = np.empty(n, np.int64)
    row[order] = np.arange(n)
    weighted = len(weights) > 0
    padded = np.full((n, ROW_WIDTH), 3 * n, neighbours.dtype)  # 3 n: a zero after the last vertex
    padded_weights = np.zeros((n, ROW_WIDTH) if weighted else (0, ROW_WIDTH))
    scale = np.empty(n)
    short = np.zeros(n, np.bool_)
    long_rows = np.empty(n, neighbours.dtype)
    long_ptr = np.zeros(n + 1, np.int64)
    n_long = 0
    for i in range(n):
        v = order[i]
        lo, d = indptr[v], indptr[v + 1] - indptr[v]
        scale[i] = 1.0 / max(d, 1)
        if movable[v] and d <= ROW_WIDTH:
            short[i] = True
            for k in range(d):
                padded[i, k] = 3 * row[neighbours[lo + k]]
                if weighted:
                    padded_weights[i, k] = weights[lo + k]
        elif movable[v]:
            long_rows[n_long] = i
            long_ptr[n_long + 1] = long_ptr[n_long] + d
            n_long += 1
    long_slots = np.empty(long_ptr[n_long], neighbours.dtype)
    long_weights = np.empty(long_ptr[n_long] if weighted else 0)
    for r in range(n_long):
        v = order[long_rows[r]]
        for k in range(indptr[v + 1] - indptr[v]):
            long_slots[long_ptr[r] + k] = 3 * row[neighbours[indptr[v] + k]]
            if weighted:
                long_weights[long_ptr[r] + k] = weights[indptr[v] + k]
    x = np.zeros(3 * n + 3)
    for i in range(n):
        for c in range(3):
            x[3 * i + c] = vertices[order[i], c]
    y = x.copy()
    for s in range(len(factors)):
        if s % 2 == 0:
            _step(x, y, padded, padded_weights, scale, short, long_rows[:n_long], long_ptr, long_slots, long_weights, factors[s])
        else:
            _step(y, x, padded, padded_weights, scale, short, long_rows[:n_long], long_ptr, long_slots, long_weights, factors[s])
    last = y if len(factors) % 2 else x
    out = np.empty((n, 3))
    for i in range(n):
        for c in range(3):
            out[order[i], c] = last[3 * i + c]
    return out

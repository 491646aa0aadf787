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

The operator is built once from the input mesh (CSR over the unique edges) and the steps
run in one numba kernel.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .geometry import Mesh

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
    from .graph_kernels import csr_from_edges
    from .mesh_topology import boundary_edges, edge_faces

    vertices, faces = mesh.vertices, mesh.faces
    n = len(vertices)
    check_finite(vertices, "smooth")
    table = edge_faces(faces, n)
    # unsigned indices, 32-bit where they fit: numba then skips the negative-index wrap-around
    # test (measured ~30% faster than int64), and a uint32 indptr ~10% faster than uint64
    index = np.uint32 if max(n, 2 * len(table.edges)) < 2**32 else np.uint64
    indptr, indices, edge_id = csr_from_edges(n, table.edges[:, 0].astype(index), table.edges[:, 1].astype(index))
    degree = np.diff(indptr)
    inv_degree = 1.0 / np.maximum(degree, 1)
    if method == "cotangent":
        weights = _cotangent_weights(vertices, faces, table, edge_id, degree)
    else:
        weights = np.empty(0)  # uniform: the kernel uses inv_degree
    movable = degree > 0
    fixed = 0
    boundary = boundary_edges(faces, edges=table)
    if fixed_boundary and len(boundary):
        on_boundary = np.zeros(n, dtype=np.bool_)
        on_boundary[boundary.ravel()] = True
        fixed = int(np.count_nonzero(on_boundary))
        movable &= ~on_boundary
    if method == "taubin":
        factors = np.tile(np.array([lam, mu], dtype=np.float64), int(iterations))
    else:
        factors = np.full(int(iterations), float(lam))

    out = _smooth_steps(vertices, indptr.astype(index), indices, weights, inv_degree, movable, factors)

    info: dict[str, object] = {
        "method": method,
        "iterations": int(iterations),
        "lam": float(lam),
        "fixed_boundary": bool(fixed_boundary),
        "fixed_vertices": fixed,
    }
    if method == "taubin":
        info["mu"] = float(mu)
    if len(faces) and np.all(table.counts == 2):
        from .metrics.measures import signed_volume

        before, after = signed_volume(vertices, faces), signed_volume(out, faces)
        info.update(volume_before=before, volume_after=after, volume_change=after / before - 1.0 if before else float("nan"))
    return mesh.with_(vertices=out, normals=None, metadata={**mesh.metadata, "smoothing": info})


def _cotangent_weights(vertices: np.ndarray, faces: np.ndarray, table, edge_id: np.ndarray, degree: np.ndarray) -> np.ndarray:
    """Per CSR entry, ``(cot a + cot b) / 2`` clamped at 0 and normalised per row (uniform where a row sums to 0)."""
    from .metrics.measures import edge_cotangents

    per_edge, _, _ = edge_cotangents(vertices, np.asarray(faces, dtype=np.int64), table.face_edges, len(table.edges))
    w = np.maximum(per_edge, 0.0)[edge_id]
    rows = np.repeat(np.arange(len(degree)), degree)
    row_sum = np.bincount(rows, weights=w, minlength=len(degree))[rows]
    uniform = 1.0 / np.maximum(degree, 1)[rows]
    return np.where(row_sum > 0.0, w / np.where(row_sum > 0.0, row_sum, 1.0), uniform)


# serial: a prange version (one parallel region per step, bitwise the same) measured 1.3x
# faster on 2 cores with one idle, but 15-25x slower with them oversubscribed (load 4-6):
# every step ends at a barrier that waits for a descheduled thread. Walking all rows with a
# bool mask measured ~15% faster than an index list of the movable rows.
@njit(cache=True)
def _step(src, dst, indptr, indices, weights, inv_degree, movable, f):
    """One step ``dst_i = src_i + f (avg_i - src_i)`` for the vertices where ``movable (n,) bool``
    is set; ``avg_i`` is the ``weights``-weighted neighbour average, or the plain one when
    ``weights`` is empty."""
    uniform = len(weights) == 0
    for i in range(len(movable)):
        if not movable[i]:
            continue
        sx = 0.0
        sy = 0.0
        sz = 0.0
        if uniform:
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                sx += src[j, 0]
                sy += src[j, 1]
                sz += src[j, 2]
            c = inv_degree[i]
            sx *= c
            sy *= c
            sz *= c
        else:
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                w = weights[k]
                sx += w * src[j, 0]
                sy += w * src[j, 1]
                sz += w * src[j, 2]
        dst[i, 0] = src[i, 0] + f * (sx - src[i, 0])
        dst[i, 1] = src[i, 1] + f * (sy - src[i, 1])
        dst[i, 2] = src[i, 2] + f * (sz - src[i, 2])


@njit(cache=True)
def _smooth_steps(vertices, indptr, indices, weights, inv_degree, movable, factors):
    """Apply one :func:`_step` per factor, alternating two buffers; returns the last."""
    x = vertices.copy()
    y = vertices.copy()
    for s in range(len(factors)):
        if s % 2 == 0:
            _step(x, y, indptr, indices, weights, inv_degree, movable, factors[s])
        else:
            _step(y, x, indptr, indices, weights, inv_degree, movable, factors[s])
    return y if len(factors) % 2 else x

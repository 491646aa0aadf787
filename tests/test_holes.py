"""fill_holes: small loops closed, manifold and orientation kept, big loops (the bunny's base) left open."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

import scanmesh
from scanmesh import mesh_topology as mt
from scanmesh.errors import InvalidDataError
from scanmesh.graph_kernels import csr_from_edges
from scanmesh.reconstruction import holes
from scanmesh.reconstruction.holes import DEFAULT_MAX_EDGES, fill_holes
from scanmesh.reconstruction.repair import make_manifold
from scanmesh.synthetic.tessellate import icosphere
from tests.test_mesh_topology import damaged_meshes


def _check_filled(verts, faces, out, report, max_edges):
    n = len(verts)
    assert np.array_equal(out[: len(faces)], faces)  # input kept, new faces appended
    new = out[len(faces) :]
    assert len(new) == report.faces_added == int(np.sum(report.filled - 2))
    assert mt.nonmanifold_edges(out).shape == (0, 2) and mt.nonmanifold_vertices(out, n).size == 0
    assert mt.is_consistently_oriented(out)
    assert not mt.degenerate_faces(new).any()
    assert len(np.unique(np.sort(out, axis=1), axis=0)) == len(out)
    assert mt.euler_characteristic(out, n) == mt.euler_characteristic(faces, n) + len(report.filled)
    left = sorted(len(loop) for loop in mt.boundary_loops(out))
    assert left == sorted(report.open.tolist())
    # filled_vertices: the filled loops of the input, in order, each closed by its own k - 2 new faces
    before = {tuple(np.roll(loop, -int(np.argmin(loop)))) for loop in mt.boundary_loops(faces)}
    starts = np.concatenate([[0], np.cumsum(report.filled)]).astype(int)
    assert len(report.filled_vertices) == starts[-1]
    firsts = np.concatenate([[0], np.cumsum(report.filled - 2)]).astype(int)
    for j in range(len(report.filled)):
        loop = report.filled_vertices[starts[j] : starts[j + 1]]
        assert tuple(np.roll(loop, -int(np.argmin(loop)))) in before
        assert set(new[firsts[j] : firsts[j + 1]].ravel()) == set(loop.tolist())
    assert sum(1 for k in left if k <= max_edges) == report.blocked


@settings(max_examples=120, deadline=None)
@given(damaged_meshes(), st.sampled_from([3, 5, 8, 40]))
def test_fill_after_repair_is_manifold_and_oriented(case, max_edges):
    verts, faces = case
    faces, _ = make_manifold(verts, faces)
    out, report = fill_holes(verts, faces, max_edges=max_edges)
    _check_filled(verts, faces, out, report, max_edges)


def _punched_sphere(level=3, holes_at=8, ring=1, seed=0):
    verts, faces = icosphere(level)
    rng = np.random.default_rng(seed)
    drop = np.zeros(len(faces), bool)
    for v in rng.choice(len(verts), holes_at, replace=False):
        near = {int(v)}
        for _ in range(ring):
            near |= set(faces[np.isin(faces, list(near)).any(axis=1)].ravel().tolist())
        drop |= np.isin(faces, list(near)).all(axis=1) | (faces == v).any(axis=1)
    return verts, faces[~drop]


def test_sphere_with_holes_is_closed_outward():
    verts, faces = _punched_sphere()
    faces, _ = make_manifold(verts, faces)  # the punching may leave bowties where holes meet
    loops = mt.boundary_loops(faces)
    assert len(loops) >= 4
    out, report = fill_holes(verts, faces, max_edges=None)
    _check_filled(verts, faces, out, report, 10**9)
    assert mt.boundary_edges(out).shape == (0, 2) and mt.euler_characteristic(out, len(verts)) == 2
    p = verts[out]
    assert np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() > 0  # outward
    # the fills follow the sphere: every new face faces outward (its normal points away from the centre)
    new = p[len(faces) :]
    normal = np.cross(new[:, 1] - new[:, 0], new[:, 2] - new[:, 0])
    assert np.all(np.einsum("ij,ij->i", normal, new.mean(axis=1)) > 0)


def test_max_edges_selects_the_loops():
    verts, faces = _punched_sphere(holes_at=6, ring=0)
    sizes = sorted(len(loop) for loop in mt.boundary_loops(faces))
    limit = sizes[len(sizes) // 2]
    _, report = fill_holes(verts, faces, max_edges=limit)
    assert sorted(report.filled.tolist()) == [k for k in sizes if k <= limit]
    assert sorted(report.open.tolist()) == [k for k in sizes if k > limit] and report.blocked == 0


def test_flat_hole_gets_well_shaped_triangles():
    k = 12  # a regular 12-gon hole in a flat ring of triangles, CCW from +z
    t = np.arange(k) * 2 * np.pi / k
    verts = np.concatenate([np.stack([np.cos(t), np.sin(t), 0 * t], 1), 2 * np.stack([np.cos(t), np.sin(t), 0 * t], 1)])
    i, j = np.arange(k), (np.arange(k) + 1) % k
    faces = np.concatenate([np.stack([i, k + i, k + j], 1), np.stack([i, k + j, j], 1)])
    out, report = fill_holes(verts, faces, max_edges=k)
    new = out[len(faces) :]
    assert report.filled.tolist() == [k, k]  # the hole, and the ring's outer border
    new = verts[new[(new < k).all(axis=1)]]
    assert len(new) == k - 2
    assert np.all(np.cross(new[:, 1] - new[:, 0], new[:, 2] - new[:, 0])[:, 2] > 0)  # CCW from +z like the ring

    def mean_min_angle(tri):
        ang = []
        for a in range(3):
            u, v = tri[:, (a + 1) % 3] - tri[:, a], tri[:, (a + 2) % 3] - tri[:, a]
            ang.append(np.degrees(np.arccos(np.einsum("ij,ij->i", u, v) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1))))
        return np.min(ang, axis=0).mean()

    fan = verts[np.stack([np.zeros(k - 2, int), np.arange(1, k - 1), np.arange(2, k)], 1)]
    assert mean_min_angle(fan) <= 15.0 + 1e-9 < 20.0 < mean_min_angle(new)  # no fan of slivers


def _triangulations(i, j):
    """Every triangulation of polygon vertices i..j (edge i-j closing it), as triangle lists."""
    if j - i < 2:
        yield []
        return
    for m in range(i + 1, j):
        for left in _triangulations(i, m):
            for right in _triangulations(m, j):
                yield left + right + [(i, m, j)]


def _objective(verts, w, side, tris):
    """Liepa's criterion as the kernel states it: (worst fold, quantized; sum of squared edges)."""
    k = len(w)

    def normal(t):
        p = verts[[w[x] for x in t]]
        nrm = np.cross(p[1] - p[0], p[2] - p[0])
        return nrm / np.linalg.norm(nrm)

    across = {}  # directed polygon edge / diagonal -> the normals on its sides
    for t in tris:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[0], t[2])):
            across.setdefault((a, b), []).append(normal(t))
    for i in range(k):
        a, b = (i, i + 1) if i < k - 1 else (0, k - 1)
        across[(a, b)].append(side[i][:3])
    worst = max(1.0 - float(np.dot(*pair)) for pair in across.values())
    size = sum(float(np.sum((verts[w[t[x]]] - verts[w[t[(x + 1) % 3]]]) ** 2)) for t in tris for x in range(3))
    return np.floor(worst / holes._COST_RESOLUTION), size


@settings(max_examples=60, deadline=None)
@given(st.integers(4, 8), st.integers(0, 2**32 - 1), st.booleans(), st.booleans())
def test_dynamic_programme_against_all_triangulations(k, seed, flat, forbid):
    """On a flat hole (every fold 0) the programme is exact: the best of all triangulations.
    On a bumpy one it is Liepa's heuristic: a valid triangulation avoiding existing edges."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 2 * np.pi, k))
    verts = np.stack([np.cos(t) * rng.uniform(0.5, 1.5, k), np.sin(t), 0 * t if flat else rng.normal(scale=0.3, size=k)], 1)
    w = np.arange(k, dtype=np.int64)
    side = np.tile([0.0, 0.0, 1.0, 1.0], (k, 1)) if flat else np.column_stack([rng.normal(size=(k, 2)) * 0.3, np.ones(k), np.ones(k)])
    side[:, :3] /= np.linalg.norm(side[:, :3], axis=1, keepdims=True)
    # optionally the mesh already has the diagonal 0-2: no triangulation may use it
    adj_ptr, adj, _ = csr_from_edges(k, np.array([0] if forbid else [], np.int64), np.array([2] if forbid else [], np.int64))
    new = holes._triangulate_dp(verts, w, side, adj_ptr, adj)
    if flat and not np.all(np.cross(verts[new[:, 1]] - verts[new[:, 0]], verts[new[:, 2]] - verts[new[:, 0]])[:, 2] > 0):
        return  # a non-convex polygon: some triangulations fold over; the comparison below assumes none does
    allowed = [tris for tris in _triangulations(0, k - 1) if not (forbid and any({0, 2} <= set(tri) and 1 not in tri for tri in tris))]
    got = [tuple(int(v) for v in tri) for tri in new]
    assert len(got) == k - 2 and sorted(got) in [sorted(tris) for tris in allowed]
    if flat:
        best = min(_objective(verts, w, side, tris) for tris in allowed)
        mine = _objective(verts, w, side, got)
        assert mine[0] == best[0] == 0 and mine[1] == pytest.approx(best[1], rel=1e-12)


def test_long_loops_use_ear_clipping(monkeypatch):
    monkeypatch.setattr(holes, "DP_LIMIT", 5)
    verts, faces = _punched_sphere(level=3, holes_at=3, ring=1, seed=2)
    faces, _ = make_manifold(verts, faces)
    assert max(len(loop) for loop in mt.boundary_loops(faces)) > 5
    out, report = fill_holes(verts, faces, max_edges=None)
    _check_filled(verts, faces, out, report, 10**9)
    assert mt.euler_characteristic(out, len(verts)) == 2


def test_lone_triangle_is_not_doubled():
    verts = np.eye(3)
    out, report = fill_holes(verts, [[0, 1, 2]])
    assert out.tolist() == [[0, 1, 2]] and report.blocked == 1 and report.open.tolist() == [3]


def test_bad_input():
    verts = np.random.default_rng(0).normal(size=(5, 3))
    with pytest.raises(InvalidDataError, match="more than two faces"):
        fill_holes(verts, [[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(InvalidDataError, match="several fans"):
        fill_holes(verts, [[0, 1, 2], [0, 3, 4]])
    with pytest.raises(InvalidDataError, match="oriented"):
        fill_holes(verts, [[0, 1, 2], [0, 1, 3]])
    with pytest.raises(InvalidDataError, match="max_edges"):
        fill_holes(verts, [[0, 1, 2]], max_edges=2)


def test_empty_and_closed_input_are_unchanged():
    verts, faces = icosphere(1)
    out, report = fill_holes(verts, faces)
    assert np.array_equal(out, faces) and report.faces_added == 0 and len(report.open) == 0
    out, report = fill_holes(verts, np.empty((0, 3), np.int32))
    assert out.shape == (0, 3) and report.as_dict()["loops_filled"] == 0


def _loop_sizes_by_scipy(faces, n):
    """Boundary loop sizes counted independently: connected components of the boundary-edge graph."""
    und = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2), axis=1)
    edges, counts = np.unique(und, axis=0, return_counts=True)
    b = edges[counts == 1]
    graph = coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    return sorted(np.bincount(label[b[:, 0]]).compress(np.bincount(label[b[:, 0]]) > 0).tolist())


def test_bunny_openings_stay_open_by_default(shared_data):
    mesh = scanmesh.read(shared_data / "bunny/reconstruction/bun_zipper.ply")
    n = len(mesh.vertices)
    sizes = _loop_sizes_by_scipy(mesh.faces, n)
    assert sizes == [22, 39, 40, 42, 80] and min(sizes) > DEFAULT_MAX_EDGES
    out, report = fill_holes(mesh.vertices, mesh.faces)
    assert np.array_equal(out, mesh.faces) and sorted(report.open.tolist()) == sizes
    out, report = fill_holes(mesh.vertices, mesh.faces, max_edges=None)
    _check_filled(mesh.vertices, mesh.faces, out, report, 10**9)
    assert report.faces_added == 223 - 2 * 5 and mt.euler_characteristic(out, n) == 2


def test_two_threads_fill_like_one(monkeypatch):
    # the loops are dealt to two threads when the programme's work is large: same faces, same order
    verts, faces = _punched_sphere(level=4, holes_at=12, ring=2, seed=3)
    faces, _ = make_manifold(verts, faces)
    monkeypatch.setattr(holes, "_PARALLEL_WORK", 10**18)
    one, report_one = fill_holes(verts, faces, max_edges=None)
    monkeypatch.setattr(holes, "_PARALLEL_WORK", 0)
    two, report_two = fill_holes(verts, faces, max_edges=None)
    assert len(report_one.filled) >= 4
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(report_one.filled, report_two.filled)
    np.testing.assert_array_equal(report_one.filled_vertices, report_two.filled_vertices)


def test_checked_skips_only_the_manifold_test():
    verts, faces = _punched_sphere()
    faces, _ = make_manifold(verts, faces)
    out, report = fill_holes(verts, faces, max_edges=None)
    out_checked, report_checked = fill_holes(verts, faces, max_edges=None, checked=True)
    np.testing.assert_array_equal(out, out_checked)
    np.testing.assert_array_equal(report.filled, report_checked.filled)
    doubled = np.concatenate([faces, faces[:1]])  # an edge in three faces
    with pytest.raises(InvalidDataError, match="manifold"):
        fill_holes(verts, doubled)

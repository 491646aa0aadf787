"""Mesh metrics: exact point-to-triangle distance (against brute force), quality figures,
comparison against a reference, Delaunay-recoverable and recovered faces."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scanmesh
from scanmesh.geometry import Mesh
from scanmesh.metrics import (
    compare,
    delaunay_recoverable_faces,
    point_to_mesh_distance,
    quality,
    recovered_faces,
)
from scanmesh.metrics.recovery import _exactly_delaunay, delaunay_edges
from scanmesh.metrics.sampling import sample_surface
from scanmesh.synthetic.tessellate import holed_square, icosphere
from tests.strategies import hard_point_sets


def _brute_distance(P, V, F):
    """Oracle: per triangle, the in-plane projection when it falls inside, else the nearest
    of the three edges (an independent construction from the region tests under test);
    vectorised over the faces, one point at a time."""
    A, B, C = (V[F[:, k]] for k in range(3))
    N = np.cross(B - A, C - A)
    NN = np.einsum("ij,ij->i", N, N)
    out = np.empty(len(P))
    for i, p in enumerate(P):
        d = np.full(len(F), np.inf)
        for U, W in ((A, B), (B, C), (C, A)):
            E = W - U
            length2 = np.einsum("ij,ij->i", E, E)
            t = np.clip(np.einsum("ij,ij->i", p - U, E) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
            d = np.minimum(d, np.linalg.norm(p - (U + t[:, None] * E), axis=1))
        flat = NN > 0
        s = np.einsum("ij,ij->i", p - A, N) / np.where(flat, NN, 1.0)
        Q = p - s[:, None] * N
        inside = flat.copy()
        for U, W in ((A, B), (B, C), (C, A)):
            inside &= np.einsum("ij,ij->i", np.cross(W - U, Q - U), N) >= 0
        d = np.where(inside, np.minimum(d, np.abs(s) * np.sqrt(NN)), d)
        out[i] = d.min()
    return out


def _random_mesh(seed, n_vertices=40, n_faces=70):
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(n_vertices, 3))
    F = rng.integers(0, n_vertices, size=(n_faces, 3))
    F[:3, 2] = F[:3, 1]  # a few faces that repeat a vertex: segments
    V[1] = V[0] + 1e-12  # and a near-degenerate sliver
    return V, F


# ----------------------------------------------------------------------------- distance


@settings(max_examples=20, deadline=None, suppress_health_check=list(HealthCheck))
@given(seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([1e-6, 1.0, 1e4]), shift=st.sampled_from([0.0, 1e3]))
def test_distance_equals_brute_force_on_random_meshes(seed, scale, shift):
    V, F = _random_mesh(seed)
    offset = shift * scale  # far from the origin, relative to the mesh size
    rng = np.random.default_rng(seed + 1)
    P = np.concatenate([rng.normal(size=(150, 3)) * 1.5, V[:10], rng.normal(size=(5, 3)) * 50])
    V, P = V * scale + offset, P * scale + offset
    d, face, closest = point_to_mesh_distance(P, Mesh(V, F))
    oracle = _brute_distance(P - offset, V - offset, F)
    assert np.allclose(d, oracle, rtol=1e-9, atol=1e-12 * scale)
    assert np.allclose(np.linalg.norm(P - closest, axis=1), d, rtol=1e-9, atol=1e-9 * scale)
    # the reported face is a nearest one
    own = np.array([_brute_distance(P[i : i + 1] - offset, V - offset, F[face[i] : face[i] + 1])[0] for i in range(len(P))])
    assert np.allclose(own, oracle, rtol=1e-9, atol=1e-12 * scale)


def test_distance_to_flat_square_is_height():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    P = np.array([[0.25, 0.5, 2.0], [2.0, 0.5, 0.0], [-1.0, -1.0, 1.0], [0.5, 0.5, 0.0]])
    d, face, closest = point_to_mesh_distance(P, Mesh(V, F))
    assert np.allclose(d, [2.0, 1.0, np.sqrt(3.0), 0.0])
    assert np.allclose(closest, [[0.25, 0.5, 0], [1, 0.5, 0], [0, 0, 0], [0.5, 0.5, 0]])
    assert face[0] == 1


def test_distance_on_the_bunny_matches_brute_force(shared_data):
    bunny = scanmesh.read(shared_data / "bunny" / "reconstruction" / "bun_zipper.ply")
    rng = np.random.default_rng(5)
    P = bunny.vertices[rng.integers(0, len(bunny.vertices), 60)] + rng.normal(scale=0.003, size=(60, 3))
    d, _, _ = point_to_mesh_distance(P, bunny)
    assert np.allclose(d, _brute_distance(P, bunny.vertices, bunny.faces), rtol=1e-9, atol=1e-15)


def test_distance_input_checks():
    V, F = icosphere(1)
    with pytest.raises(scanmesh.InvalidDataError, match="no faces"):
        point_to_mesh_distance(np.zeros((1, 3)), Mesh(V, np.zeros((0, 3), int)))
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        point_to_mesh_distance(np.zeros((4, 2)), Mesh(V, F))
    with pytest.raises(scanmesh.InvalidDataError, match="point 1"):
        point_to_mesh_distance(np.array([[0, 0, 0], [np.inf, 0, 0]]), Mesh(V, F))


# ----------------------------------------------------------------------------- quality


def test_quality_of_an_icosphere():
    V, F = icosphere(3)
    q = quality(Mesh(V, F))
    assert (q.vertices, q.faces, q.used_vertices) == (len(V), len(F), len(V))
    assert q.closed and q.consistently_oriented
    assert (q.boundary_edges, q.boundary_loops, q.nonmanifold_edges, q.nonmanifold_vertices) == (0, 0, 0, 0)
    assert q.components == 1 and q.euler_characteristic == 2 and q.degenerate_faces == 0
    assert 0.98 * 4 / 3 * np.pi < q.volume < 4 / 3 * np.pi
    assert 0.98 * 4 * np.pi < q.area < 4 * np.pi
    assert 40 < q.min_angle <= 60 <= q.max_angle < 80
    assert 1.0 <= q.aspect_median <= q.aspect_p90 <= q.aspect_p99 <= q.aspect_max < 1.3
    json.dumps(q.as_dict(), allow_nan=False)
    assert any("Euler characteristic 2" in line for line in q.summary_lines())


def test_quality_of_open_and_broken_meshes():
    P, F = holed_square(1.0, (0.0, 0.0), 0.4, 8)
    V = np.column_stack([P, np.zeros(len(P))])
    q = quality(Mesh(V, F))
    assert not q.closed and q.volume is None
    assert q.boundary_loops == 2 and q.euler_characteristic == 0 and q.components == 1
    # three faces on one edge, a bowtie vertex, a degenerate face, an isolated vertex
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [2, 1, 0], [2, -1, 0], [5, 5, 5]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 5, 6], [2, 2, 4]])
    q = quality(Mesh(V, F))
    assert q.nonmanifold_edges == 1 and q.nonmanifold_vertices == 2  # 0 and 1 (1 is a bowtie too)
    assert q.degenerate_faces == 1 and q.used_vertices == 7 and q.vertices == 8
    assert q.components == 2
    bowtie = quality(Mesh(V, F[[0, 3]]))
    assert bowtie.nonmanifold_edges == 0 and bowtie.nonmanifold_vertices == 1 and bowtie.components == 2


def test_quality_of_equilateral_triangle_and_two_spheres():
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0]])
    q = quality(Mesh(V, [[0, 1, 2]]))
    assert q.min_angle == pytest.approx(60) and q.max_angle == pytest.approx(60)
    assert q.aspect_max == pytest.approx(1.0)
    S, F = icosphere(1)
    two = Mesh(np.vstack([S, S + 3]), np.vstack([F, F + len(S)]))
    q = quality(two)
    assert q.components == 2 and q.euler_characteristic == 4 and q.closed
    empty = quality(Mesh(V, np.zeros((0, 3), int)))
    assert empty.min_angle is None and empty.faces == 0
    json.dumps(empty.as_dict(), allow_nan=False)


# ----------------------------------------------------------------------------- recovery


def test_planar_delaunay_triangulation_is_all_recoverable():
    rng = np.random.default_rng(0)
    P = rng.random((300, 2))
    tri = scanmesh.delaunay(P)
    V = np.column_stack([P, np.zeros(len(P))]) @ np.linalg.qr(rng.normal(size=(3, 3)))[0].T
    assert delaunay_recoverable_faces(Mesh(V, tri.triangles)).all()


def test_square_grid_ties_are_decided_exactly():
    # every interior edge of a grid split along diagonals has opposite angles 90 + 90
    x, y = np.meshgrid(np.arange(6.0) * 0.1, np.arange(6.0) * 0.1)
    V = np.column_stack([x.ravel(), y.ravel(), np.zeros(36)])
    idx = np.arange(36).reshape(6, 6)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    assert delaunay_recoverable_faces(Mesh(V, F)).all()
    # lift one vertex: the two faces around the now non-Delaunay diagonal... are flagged
    W = V.copy()
    W[idx[2, 2], :2] += [0.03, -0.03]  # pull a corner towards a diagonal: an obtuse pair
    mask = delaunay_recoverable_faces(Mesh(W, F))
    assert 0 < (~mask).sum() < len(F)


def test_exact_delaunay_decision():
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.5, 0], [0.5, -0.5, 0], [0.5, -0.49, 0], [0.5, -0.51, 0], [0.5, 0, 0]])
    assert _exactly_delaunay(V, 0, 1, 2, 3)  # cocircular: 90 + 90
    assert not _exactly_delaunay(V, 0, 1, 2, 4)  # inside the circle
    assert _exactly_delaunay(V, 0, 1, 2, 5)
    assert not _exactly_delaunay(V, 0, 1, 2, 6)  # zero area


def test_non_manifold_and_boundary_edges_count_as_delaunay():
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.1, 0], [0.5, -0.1, 0], [0.5, 0, 0.1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    from scanmesh.mesh_topology import edge_faces

    table = edge_faces(F)
    assert delaunay_edges(Mesh(V, F), table).all()
    assert not delaunay_edges(Mesh(V, F[:2]), edge_faces(F[:2]))[0]  # (0, 1) opposite 157 + 157 degrees


def test_recovered_faces_matches_subsets_permutations_and_orientation():
    V, F = icosphere(2)
    ref = Mesh(V, F)
    assert recovered_faces(ref, ref).all()
    rng = np.random.default_rng(1)
    keep = rng.random(len(F)) < 0.6
    perm = rng.permutation(len(V))
    inverse = np.argsort(perm)
    sub = Mesh(V[perm], inverse[F[keep]][:, ::-1])  # renumbered and flipped
    assert np.array_equal(recovered_faces(sub, ref), keep)
    moved = Mesh(V + 1e-9, F)
    with pytest.raises(scanmesh.InvalidDataError, match="not reference vertices"):
        recovered_faces(moved, ref)


def test_recoverable_shares_of_the_issue(shared_data):
    for path, share in [
        ("bunny/reconstruction/bun_zipper.ply", 0.939),
        ("horse/horse.ply", 0.935),
        ("dragon/dragon_vrip_res4.obj", 0.58),
    ]:
        mask = delaunay_recoverable_faces(scanmesh.read(shared_data / path))
        assert abs(mask.mean() - share) < 0.0015, path


# ----------------------------------------------------------------------------- compare


def test_reference_against_itself_scores_zero_and_full_recovery():
    V, F = icosphere(3)
    ref = Mesh(V, F)
    c = compare(ref, ref, samples=5000)
    assert c.hausdorff < 1e-12 * c.diagonal and c.chamfer < 1e-13 * c.diagonal
    assert c.fscore == 1.0 and c.recovered_share == 1.0 and c.recovered_delaunay_share == 1.0
    assert c.face_ratio == 1.0 and c.vertex_ratio == 1.0
    d = c.as_dict()
    json.dumps(d, allow_nan=False)
    assert d["hausdorff_pct"] == pytest.approx(100 * c.hausdorff / c.diagonal)


def test_compare_concentric_spheres():
    V, F = icosphere(3)
    ref, big = Mesh(V, F), Mesh(1.01 * V, F)
    c = compare(big, ref, samples=20000, fscore_fraction=0.001)
    # big's vertices lie 0.01 outside the inscribed polytope's vertices: distances ~0.01
    assert 0.0095 < c.mean_to_reference < 0.0101 and 0.0095 < c.mean_from_reference < 0.0101
    assert 0.0099 < c.hausdorff < 0.0102
    assert c.fscore == 0.0 and c.recovered_faces is None
    assert any("not applicable" in line for line in c.summary_lines())


def test_compare_half_a_mesh_has_full_precision_low_recall():
    V, F = icosphere(3)
    keep = V[F].mean(axis=1)[:, 2] > 0
    c = compare(Mesh(V, F[keep]), Mesh(V, F), samples=20000)
    assert c.precision == 1.0 and 0.4 < c.recall < 0.6
    assert c.recovered_share == pytest.approx(keep.mean())
    assert c.hausdorff == pytest.approx(np.sqrt(2.0), abs=0.02)  # the south pole to the equator


def test_compare_is_deterministic_and_checks_input():
    V, F = icosphere(2)
    a = compare(Mesh(1.02 * V, F), Mesh(V, F), samples=1000, seed=4)
    b = compare(Mesh(1.02 * V, F), Mesh(V, F), samples=1000, seed=4)
    assert a == b
    with pytest.raises(scanmesh.InvalidDataError, match="no faces"):
        compare(Mesh(V, np.zeros((0, 3), int)), Mesh(V, F))
    with pytest.raises(ValueError, match="samples"):
        compare(Mesh(V, F), Mesh(V, F), samples=-1)
    W = V.copy()
    W[F[0, 0]] = np.nan
    with pytest.raises(scanmesh.InvalidDataError, match="non-finite"):
        compare(Mesh(W, F), Mesh(V, F))


def test_sampling_is_area_weighted():
    # two triangles, one with 9x the area of the other
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [10, 0, 0], [13, 0, 0], [10, 3, 0]], float)
    S = sample_surface(V, np.array([[0, 1, 2], [3, 4, 5]]), 20000, seed=0)
    big = (S[:, 0] >= 10).mean()
    assert abs(big - 0.9) < 0.01
    inside = S[S[:, 0] < 10]
    assert (inside[:, 0] >= 0).all() and (inside[:, 1] >= 0).all() and (inside[:, :2].sum(axis=1) <= 1 + 1e-12).all()


def test_unused_vertices_are_ignored():
    V, F = icosphere(2)
    W = np.vstack([V, [[np.nan, 0.0, 0.0], [1e9, 1e9, 1e9]]])
    c = compare(Mesh(W, F), Mesh(V, F), samples=1000)
    assert c.hausdorff < 1e-12 and c.recovered_share == 1.0
    d, _, _ = point_to_mesh_distance(np.zeros((1, 3)), Mesh(W, F))
    assert 0.9 < d[0] < 1.0


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(points=hard_point_sets(min_size=4, max_size=60))
def test_planar_delaunay_of_hard_point_sets_is_all_recoverable(points):
    # in the plane, "opposite angles sum to at most 180 degrees" is the empty-circle test,
    # so the exact Delaunay triangulation must pass on grids, circles, collinear runs ...
    try:
        tri = scanmesh.delaunay(points)
    except scanmesh.DegenerateInputError:
        return
    V = np.column_stack([points, np.zeros(len(points))])
    mesh = Mesh(V, tri.triangles)
    from scanmesh.mesh_topology import edge_faces

    table = edge_faces(mesh.faces, len(V))
    fast = delaunay_edges(mesh, table)
    faces = np.asarray(mesh.faces)
    for t in np.flatnonzero(table.counts == 2).tolist():
        p = table.indptr[t]
        c = faces[table.faces[p], (table.corners[p] + 2) % 3]
        d = faces[table.faces[p + 1], (table.corners[p + 1] + 2) % 3]
        assert fast[t] == _exactly_delaunay(V, *table.edges[t].tolist(), int(c), int(d))
    assert fast[table.counts == 2].all()

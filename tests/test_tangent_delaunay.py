"""Localized tangent-plane Delaunay: rings, votes, manifold acceptance, refinement helpers.

The exact ring oracle lives in ``test_surface.py``; here the kernels are checked against
plain-Python references (the definitions they implement) and the driver for what it
promises: unique directed edges, CCW faces about the normals, determinism, independence
from the order neighbours are listed in.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from strategies import hard_point_sets

import scanmesh
from scanmesh import mesh_topology
from scanmesh.reconstruction.tangent_delaunay import (
    Rings,
    _accept_manifold,
    _collect_votes,
    _face_normals_at_vertices,
    _gap_vertices,
    _pair_votes,
    _vote,
    delaunay_rings,
    tangent_delaunay,
)
from scanmesh.synthetic import Sphere, Torus


def _planar(q2):
    """``q2 (m, 2)`` as 3-D points in z = 0 with +z normals."""
    pts = np.c_[q2, np.zeros(len(q2))]
    return pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1))


def _ring(rings, r):
    return rings.members[r, : rings.length[r]].tolist()


def _every_pair_vote(rings):
    return _pair_votes(rings, np.arange(len(rings.length)))


def _noisy_sphere(n, seed, noise=0.01):
    pts, normals = Sphere().sample_surface(n, seed=seed)
    pts = pts + noise * np.random.default_rng(seed).normal(size=pts.shape) / np.sqrt(n)
    return pts, normals


# ------------------------------------------------------------------ rings


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hard_point_sets(min_size=3, max_size=30), st.integers(0, 2**32 - 1))
def test_ring_does_not_depend_on_the_order_of_the_neighbours(q2, seed):
    # coincident points are left out: of those the ring keeps the first listed, by design
    q2 = np.unique(q2, axis=0)
    pts, normals = _planar(q2)
    rng = np.random.default_rng(seed)
    rows = np.arange(len(pts))
    nbr = np.tile(np.arange(len(pts)), (len(pts), 1))
    shuffled = np.array([rng.permutation(len(pts)) for _ in rows])
    a, b = delaunay_rings(pts, normals, rows, nbr), delaunay_rings(pts, normals, rows, shuffled)
    for name in ("members", "length", "closed", "certified"):
        assert np.array_equal(getattr(a, name), getattr(b, name))


def test_coincident_projections_keep_the_first_listed():
    # 1 and 2 project onto the same tangent-plane point (2 lies above it)
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0.2], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], np.float64)
    normals = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    for order, kept in (([0, 1, 2, 3, 4, 5], 1), ([0, 2, 1, 3, 4, 5], 2)):
        rings = delaunay_rings(pts, normals, np.array([0]), np.array([order]))
        ring = _ring(rings, 0)
        assert kept in ring and (3 - kept) not in ring and len(ring) == 4


def test_centre_of_a_circle_gets_every_point_however_many_neighbours_it_takes():
    # the centre's ring is the whole circle (40 cocircular points, ties broken symbolically):
    # not certified with 16 neighbours, so it is recomputed with 32 and 64, and grows
    # wider than the first table
    t = np.linspace(0.0, 2 * np.pi, 40, endpoint=False)
    ring_pts = np.c_[np.cos(t), np.sin(t)]
    outer = 2.5 * np.c_[np.cos(t + 0.05), np.sin(t + 0.05)]
    pts, normals = _planar(np.vstack([[0.0, 0.0], ring_pts, outer]))
    td = tangent_delaunay(pts, normals, max_edge_ratio=100.0, refine=False)
    assert sorted(_ring(td.rings, 0)) == list(range(1, 41))
    assert td.rings.members.shape[1] >= 40 and td.rings.certified[0] and td.rings.closed[0]
    assert td.n_recomputed >= 1


# ------------------------------------------------------------------ votes and acceptance


def _vote_oracle(members, length, closed):
    """Every triangle some ring proposes, once, as ``(lowest proposer, next, next)``, with the
    number of its vertices proposing it; those with at least two votes, ordered by proposer
    and ring position."""

    def pairs(x):
        ring = members[x, : length[x]].tolist()
        out = list(pairwise(ring))
        if closed[x] and len(ring) >= 3:
            out.append((ring[-1], ring[0]))
        return out

    proposed = {(x, a, b) for x in range(len(length)) for a, b in pairs(x)}
    faces, votes = [], []
    for i in range(len(length)):
        for a, b in pairs(i):
            by = [x for x, tri in ((i, (i, a, b)), (a, (a, b, i)), (b, (b, i, a))) if tri in proposed]
            if len(by) >= 2 and min(by) == i:
                faces.append((i, a, b))
                votes.append(len(by))
    return np.array(faces, np.int64).reshape(-1, 3), np.array(votes, np.int8)


@pytest.mark.parametrize("seed", [0, 1])
def test_vote_kernel_matches_the_definition(seed):
    pts, normals = _noisy_sphere(1500, seed, noise=0.5)  # noise: rings disagree, two-vote triangles
    rings = tangent_delaunay(pts, normals, refine=False).rings
    faces, votes, n_two = _collect_votes(rings.members, rings.length, _every_pair_vote(rings))
    want_faces, want_votes = _vote_oracle(rings.members, rings.length, rings.closed)
    assert np.array_equal(faces, want_faces) and np.array_equal(votes, want_votes)
    assert n_two == (want_votes == 2).sum() > 0


def test_accepted_faces_use_each_directed_edge_once():
    pts, normals = _noisy_sphere(1500, 3, noise=0.5)
    rings = tangent_delaunay(pts, normals, refine=False).rings
    n = len(pts)
    faces, votes, n_two, edges = _vote(pts, rings, _every_pair_vote(rings), True)
    assert (votes == 3).sum() + (votes == 2).sum() == len(faces) and n_two >= (votes == 2).sum() > 0
    # greedy reference: every three-vote face, then the two-vote ones, shortest longest edge first, if free
    all_faces, all_votes, _ = _collect_votes(rings.members, rings.length, _every_pair_vote(rings))
    used, want = set(), []
    cand = np.flatnonzero(all_votes == 2)
    longest = np.max([np.sum((pts[all_faces[cand, a]] - pts[all_faces[cand, b]]) ** 2, axis=1) for a, b in ((0, 1), (1, 2), (2, 0))], axis=0)
    for f in np.r_[np.flatnonzero(all_votes == 3), cand[np.argsort(longest, kind="stable")]]:
        directed = {(all_faces[f, e], all_faces[f, (e + 1) % 3]) for e in range(3)}
        if all_votes[f] == 3 or not directed & used:
            used |= directed
            want.append(f)
    assert np.array_equal(faces, all_faces[want])
    assert len(used) == 3 * len(faces)  # no directed edge twice
    table = np.sort(edges[edges >= 0])
    assert np.array_equal(table, np.sort([u * n + v for u, v in used]))


def test_accept_keeps_forced_faces_and_refuses_used_edges():
    faces = np.array([[0, 1, 2], [0, 1, 3], [1, 0, 3], [2, 1, 0]], np.int64)
    accepted, edges = _accept_manifold(faces, np.arange(4), 1, 4)
    assert accepted.tolist() == [True, False, True, False]
    keys = set(edges[edges >= 0].tolist())
    assert keys == {0 * 4 + 1, 1 * 4 + 2, 2 * 4 + 0, 1 * 4 + 0, 0 * 4 + 3, 3 * 4 + 1}
    # forced faces are kept whatever their edges
    accepted, _ = _accept_manifold(faces, np.arange(4), 4, 4)
    assert accepted.all()


# ------------------------------------------------------------------ refinement helpers


def test_gap_vertices_are_the_boundary_and_unused_ones():
    pts, normals = _noisy_sphere(1500, 4, noise=0.5)
    n = len(pts)
    rings = tangent_delaunay(pts, normals, refine=False).rings
    faces = _vote(pts, rings, _every_pair_vote(rings), True)[0]
    keep = np.random.default_rng(0).random(len(faces)) < 0.9  # open some holes
    faces = faces[keep]
    _, table = _accept_manifold(faces, np.arange(len(faces)), len(faces), n)
    want = np.zeros(n, bool)
    want[mesh_topology.boundary_edges(faces).reshape(-1)] = True
    want[np.setdiff1d(np.arange(n), faces.reshape(-1))] = True
    got = _gap_vertices(faces, table, n)
    assert np.array_equal(got, np.flatnonzero(want)) and len(got) > 0


def test_face_normals_at_vertices_match_numpy_bit_for_bit():
    pts, normals = _noisy_sphere(1500, 5)
    faces = tangent_delaunay(pts, normals, refine=False).faces.astype(np.int64)
    faces = faces[np.random.default_rng(1).random(len(faces)) < 0.8]
    fallback = normals.copy()
    fallback[::7] *= -1.0  # disagree with the faces: kept
    fn = np.cross(pts[faces[:, 1]] - pts[faces[:, 0]], pts[faces[:, 2]] - pts[faces[:, 0]])
    acc = np.stack([sum(np.bincount(faces[:, c], fn[:, d], len(pts)) for c in range(3)) for d in range(3)], axis=1)
    length = np.linalg.norm(acc, axis=1)
    ok = (length > 0) & (np.einsum("ij,ij->i", acc, fallback) > 0)
    want = fallback.copy()
    want[ok] = acc[ok] / length[ok, None]
    got = _face_normals_at_vertices(pts, faces, fallback)
    assert np.array_equal(got, want)
    assert np.array_equal(got[~ok], fallback[~ok]) and (~ok).sum() >= len(pts) // 7 - 5


# ------------------------------------------------------------------ the driver


def _directed_edges_unique(faces):
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    return len(np.unique(e, axis=0)) == len(e)


@pytest.mark.parametrize("shape", [Sphere(), Torus()], ids=["sphere", "torus"])
def test_faces_turn_counter_clockwise_about_the_normals(shape):
    pts, normals = shape.sample_surface(3000, seed=7)
    td = tangent_delaunay(pts, normals)
    f = td.faces.astype(np.int64)
    assert _directed_edges_unique(f) and set(np.unique(td.votes).tolist()) <= {2, 3}
    area = np.cross(pts[f[:, 1]] - pts[f[:, 0]], pts[f[:, 2]] - pts[f[:, 0]])
    assert (np.einsum("ij,ij->i", area, normals[f].sum(axis=1)) > 0).all()
    # a clean sample is nearly closed: few boundary edges
    assert len(mesh_topology.boundary_edges(f)) < 0.01 * len(f)


def test_results_are_deterministic_and_ignore_a_given_tree():
    pts, normals = _noisy_sphere(2000, 8, noise=0.3)
    a = tangent_delaunay(pts, normals)
    tree = cKDTree(pts)
    _, nbr = tree.query(pts, k=30)
    b = tangent_delaunay(pts, normals, tree=tree, nbr=nbr)
    c = tangent_delaunay(pts.copy(), normals.copy())
    for other in (b, c):
        assert np.array_equal(a.faces, other.faces) and np.array_equal(a.votes, other.votes)
        assert a.n_recomputed == other.n_recomputed and a.n_two_vote_candidates == other.n_two_vote_candidates


@pytest.mark.parametrize("noise", [0.3, 1.0])
def test_refinement_votes_again_only_where_rings_changed(noise):
    # the second vote recomputes the rows next to changed rings: the same as from scratch
    pts, normals = _noisy_sphere(2000, 11, noise=noise)
    td = tangent_delaunay(pts, normals)
    assert td.n_recomputed > 0
    faces, votes, n_two, _ = _vote(pts, td.rings, _every_pair_vote(td.rings), True)
    assert np.array_equal(td.faces, faces) and np.array_equal(td.votes, votes) and td.n_two_vote_candidates == n_two


def test_inputs_are_not_modified():
    pts, normals = _noisy_sphere(800, 9)
    keep = pts.copy(), normals.copy()
    pts.flags.writeable = normals.flags.writeable = False
    tangent_delaunay(pts, normals)
    assert np.array_equal(pts, keep[0]) and np.array_equal(normals, keep[1])


def test_bad_arguments():
    pts, normals = _noisy_sphere(100, 10)
    with pytest.raises(ValueError, match="normals"):
        tangent_delaunay(pts, normals[:-1])
    with pytest.raises(ValueError, match="k_max"):
        tangent_delaunay(pts, normals, k=20, k_max=10)


def test_bunny_vertices_give_a_near_manifold_with_the_reference_face_count(shared_data):
    ref = scanmesh.read(shared_data / "bunny/reconstruction/bun_zipper.ply")
    pts = ref.vertices[np.unique(ref.faces)]
    normals = scanmesh.orient_normals(pts, scanmesh.estimate_normals(pts))
    td = tangent_delaunay(pts, normals)
    assert _directed_edges_unique(td.faces.astype(np.int64))
    assert abs(len(td.faces) / len(ref.faces) - 1) < 0.02
    assert (td.votes == 3).mean() > 0.95
    assert isinstance(td.rings, Rings) and td.rings.closed.mean() > 0.97


@pytest.mark.parametrize("n", [500, 40])
def test_wide_neighbours_are_the_nearest_whatever_the_order_of_requests(n):
    from scanmesh.grid_neighbours import PointIndex
    from scanmesh.reconstruction.tangent_delaunay import _WideNeighbours

    p = np.random.default_rng(3).normal(size=(n, 3))
    tree = PointIndex(p)
    wide = _WideNeighbours(tree, p, min(65, n))
    rng = np.random.default_rng(4)
    a = rng.choice(n, n // 3, replace=False)
    b = np.concatenate([a[: n // 6], rng.choice(n, n // 4, replace=False)])
    for rows, kk in ((a, 17), (b, 33), (a, 65), (b, 9)):
        kk = min(kk, wide.k)
        got = wide.of(rows, kk)
        assert got.shape == (len(rows), kk)
        np.testing.assert_array_equal(got, tree.query(p[rows], k=wide.k)[1][:, :kk])
        np.testing.assert_array_equal(tree.query(p[rows], k=kk)[1], got)

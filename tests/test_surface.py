"""Closed-object reconstruction: the exact Delaunay ring kernel and ``reconstruct_surface``."""

from __future__ import annotations

from fractions import Fraction
from itertools import combinations, pairwise

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from strategies import hard_point_sets

from scanmesh import compare, delaunay, mesh_topology
from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.geometry import Mesh, PointCloud
from scanmesh.predicates import incircle, orient2d
from scanmesh.reconstruction.merge import merge_scans
from scanmesh.reconstruction.surface import (
    _without_tiny_components,
    consolidated,
    reconstruct_surface,
)
from scanmesh.reconstruction.tangent_delaunay import delaunay_rings
from scanmesh.synthetic import Blob, Sphere, Torus, iter_scans


def _ring_of_origin(q2):
    """Ring of the origin among the 2-D points ``q2`` (all in the plane z = 0, normals +z)."""
    pts = np.vstack([[0.0, 0.0, 0.0], np.c_[q2, np.zeros(len(q2))]])
    normals = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    nbr = np.arange(len(pts), dtype=np.int64)[None, :]
    rings = delaunay_rings(pts, normals, np.array([0]), nbr)
    ids = rings.members[0, : rings.length[0]]
    return pts[ids, :2], bool(rings.closed[0])


def _inverted(q):
    x, y = Fraction(float(q[0])), Fraction(float(q[1]))
    r = x * x + y * y
    return x / r, y / r


def _neighbour_kind(qs):
    """For each distinct nonzero point (tuples), 'strict', 'weak' or None: whether an empty
    circle through the origin and it exists with every other point strictly outside
    (strict), or outside or on it (weak). Exact, through inversion about the origin."""
    inv = {q: _inverted(q) for q in qs}
    out = {}
    for q in qs:
        a = inv[q]
        d = [(b[0] - a[0], b[1] - a[1]) for r, b in inv.items() if r != q]
        rays = [a] + [s for dx, dy in d for s in ((-dy, dx), (dy, -dx))]
        closed = [w for w in rays if w[0] * a[0] + w[1] * a[1] >= 0 and all(w[0] * x + w[1] * y <= 0 for x, y in d)]
        cands = closed + [(u[0] + v[0], u[1] + v[1]) for u, v in combinations(closed, 2)]
        kind = None
        for w in cands:
            if w[0] * a[0] + w[1] * a[1] <= 0:
                continue
            side = [w[0] * x + w[1] * y for x, y in d]
            if all(s < 0 for s in side):
                kind = "strict"
                break
            if all(s <= 0 for s in side):
                kind = "weak"
        out[q] = kind
    return out


def _check_ring(q2):
    ring, closed = _ring_of_origin(q2)
    qs = sorted({(float(x), float(y)) for x, y in q2 if (x, y) != (0.0, 0.0)})
    if not qs:
        assert len(ring) == 0
        return
    kind = _neighbour_kind(qs)
    got = [tuple(map(float, r)) for r in ring]
    assert len(set(got)) == len(got)
    assert {q for q in qs if kind[q] == "strict"} <= set(got) <= {q for q in qs if kind[q]}
    # consecutive members make empty triangles with the origin, turning counter-clockwise;
    # in an open ring two members may lie exactly opposite (all points on one line through
    # the origin): that wedge of 180 degrees bounds no triangle
    pairs = list(pairwise(got + got[:1] if closed else got))
    for a, c in pairs:
        turn = orient2d((0.0, 0.0), a, c)
        if not closed and turn == 0:
            assert a[0] * c[0] + a[1] * c[1] < 0
            continue
        assert turn > 0
        assert all(incircle((0.0, 0.0), a, c, q) <= 0 for q in qs)
    return got, closed


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hard_point_sets(min_size=3, max_size=12), st.integers(0, 10**6))
@example(pts=np.array([[1e9, 1e9]] * 3 + [[1e9 + 1.1920928955078125e-07, 1e9], [1e9 - 1.1920928955078125e-07, 1e9]]), pick=0)
def test_ring_is_the_delaunay_neighbourhood(pts, pick):
    centre = pts[pick % len(pts)]
    _check_ring(pts - centre)


@settings(max_examples=15, deadline=None)
@given(st.integers(4, 20), st.integers(0, 2**32 - 1))
def test_ring_matches_full_delaunay_in_general_position(m, seed):
    rng = np.random.default_rng(seed)
    q2 = rng.normal(size=(m, 2))
    got, closed = _check_ring(q2)
    tri = delaunay(np.vstack([[0.0, 0.0], q2]))
    indptr, idx = tri.vertex_neighbors
    want = {tuple(map(float, q2[j - 1])) for j in idx[indptr[0] : indptr[1]]}
    assert set(got) == want
    assert closed == (0 not in set(tri.hull.tolist()))


def test_grid_ring_breaks_ties_consistently():
    x, y = np.meshgrid(np.arange(-2.0, 3.0), np.arange(-2.0, 3.0))
    q2 = np.c_[x.ravel(), y.ravel()]
    got, closed = _check_ring(q2)
    assert closed and 4 <= len(got) <= 8


# ------------------------------------------------------------------ reconstruct_surface

def _signed_volume(mesh):
    v, f = mesh.vertices, mesh.faces.astype(np.int64)
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)


def _assert_closed_oriented(mesh, chi):
    f, n = mesh.faces, len(mesh.vertices)
    assert len(mesh_topology.boundary_edges(f)) == 0
    assert len(mesh_topology.nonmanifold_edges(f)) == 0
    assert len(mesh_topology.nonmanifold_vertices(f, n)) == 0
    assert mesh_topology.is_consistently_oriented(f)
    assert mesh_topology.euler_characteristic(f, n) == chi
    assert len(np.unique(f)) == n  # every vertex used


@pytest.mark.parametrize(
    "shape, chi, volume",
    [(Sphere(), 2, 4 / 3 * np.pi), (Torus(), 0, 2 * np.pi**2 * 1.0 * 0.35**2), (Blob(), 2, None)],
    ids=["sphere", "torus", "blob"],
)
def test_closed_shapes_give_closed_outward_manifolds(shape, chi, volume):
    pts, _ = shape.sample_surface(8000, seed=11)
    mesh = reconstruct_surface(pts, quiet=True)
    _assert_closed_oriented(mesh, chi)
    vol = _signed_volume(mesh)
    assert vol > 0
    if volume is not None:
        assert abs(vol - volume) < 0.02 * volume
    assert mesh.metadata["faces_3_votes"] > 0.98 * len(mesh.faces)
    assert np.array_equal(mesh.vertices, pts)
    # normals point outward: agree with the analytic ones
    assert (np.einsum("ij,ij->i", mesh.normals, shape.normals_at(pts)) > 0).all()


def test_given_normals_are_used_and_scrambled_ones_reoriented():
    pts, normals = Sphere().sample_surface(4000, seed=2)
    mesh = reconstruct_surface(PointCloud(pts, normals=normals), quiet=True)
    assert mesh.metadata["normals"] == "given"
    _assert_closed_oriented(mesh, 2)
    signs = np.where(np.random.default_rng(0).random(len(pts)) < 0.5, -1.0, 1.0)
    mesh = reconstruct_surface(PointCloud(pts, normals=normals * signs[:, None]), quiet=True)
    assert mesh.metadata["normals"].startswith("given, re-oriented")
    _assert_closed_oriented(mesh, 2)
    assert _signed_volume(mesh) > 0


@pytest.mark.parametrize("flipped", [False, True])
def test_zero_length_normals_are_estimated_and_signed_like_the_given_ones(flipped):
    # OBJ and PLY writers put (0, 0, 0) where a point has no normal (dragon_small.obj: 82)
    pts, truth = Sphere().sample_surface(4000, seed=5)
    expected = -truth if flipped else truth  # a sign the given ones hold, not outward
    given = expected.copy()
    unknown = np.random.default_rng(1).random(len(pts)) < 0.1
    given[unknown] = 0.0
    mesh = reconstruct_surface(PointCloud(pts, normals=given), quiet=True)
    assert mesh.metadata["normals"] == f"given, {int(unknown.sum())} of zero length estimated"
    np.testing.assert_allclose(mesh.normals[~unknown], given[~unknown], atol=1e-12)  # only normalised
    assert (np.einsum("ij,ij->i", mesh.normals[unknown], expected[unknown]) > 0.99).all()


def _bowl(rng, n, x0):
    """Points of a cap of the radius-5 sphere centred 5 above ``(x0, 0)``, and its normals
    towards that centre (up, towards a scanner above)."""
    xy = rng.uniform(-1, 1, (n, 2))
    z = 5 - np.sqrt(25 - (xy**2).sum(1))
    normals = np.c_[-xy, 5 - z]
    return np.c_[xy[:, 0] + x0, xy[:, 1], z], normals / np.linalg.norm(normals, axis=1, keepdims=True)


def test_a_component_without_given_normals_faces_its_scanner():
    rng = np.random.default_rng(3)
    (p1, n1), (p2, n2) = _bowl(rng, 3000, 0.0), _bowl(rng, 3000, 4.0)
    given = np.r_[n1, np.zeros_like(n2)]  # the second bowl's normals unknown
    pose = np.eye(4)
    pose[:3, 3] = [2.0, 0.0, 10.0]
    mesh = reconstruct_surface(PointCloud(np.r_[p1, p2], normals=given, viewpoint=pose), quiet=True)
    assert mesh.metadata["normals"] == "given, 3000 of zero length estimated"
    assert (np.einsum("ij,ij->i", mesh.normals[3000:], n2) > 0).all()  # outward would be down


def test_a_component_without_given_normals_faces_outward():
    a, na = Sphere(1.0).sample_surface(3000, seed=1)
    b, nb = Sphere(0.5).sample_surface(2000, seed=2)
    pts = np.r_[a, b + [5.0, 0.0, 0.0]]
    mesh = reconstruct_surface(PointCloud(pts, normals=np.r_[-na, np.zeros_like(nb)]), quiet=True)
    assert (np.einsum("ij,ij->i", mesh.normals[3000:], nb) > 0).all()
    np.testing.assert_allclose(mesh.normals[:3000], -na, atol=1e-12)  # the given ones keep their sign


def test_all_zero_normals_count_as_none():
    pts, truth = Sphere().sample_surface(4000, seed=5)
    mesh = reconstruct_surface(PointCloud(pts, normals=np.zeros_like(pts)), quiet=True)
    assert mesh.metadata["normals"].startswith("estimated")
    assert (np.einsum("ij,ij->i", mesh.normals, truth) > 0).all()


def test_scan_viewpoints_orient_the_normals():
    pts, truth = Sphere().sample_surface(4000, seed=6)
    axis = np.argmax(np.abs(pts), axis=1)
    scan = 2 * axis + (pts[np.arange(len(pts)), axis] < 0)
    poses = np.tile(np.eye(4), (6, 1, 1))
    for s in range(6):
        poses[s, s // 2, 3] = -3.0 if s % 2 else 3.0
    cloud = PointCloud(pts, attributes={"scan": scan}, metadata={"viewpoints": poses})
    mesh = reconstruct_surface(cloud, quiet=True)
    assert mesh.metadata["normals"] == "estimated, towards the scanners"
    assert (np.einsum("ij,ij->i", mesh.normals, truth) > 0).all()
    _assert_closed_oriented(mesh, 2)


def test_merged_scans_viewpoints_as_positions_orient_the_normals():
    # regression: merge_scans writes one [x, y, z] per scan, not a 4x4 pose
    pts, truth = Sphere().sample_surface(4000, seed=6)
    axis = np.argmax(np.abs(pts), axis=1)
    scan = 2 * axis + (pts[np.arange(len(pts)), axis] < 0)
    centres = np.zeros((6, 3))
    for s in range(6):
        centres[s, s // 2] = -3.0 if s % 2 else 3.0
    cloud = PointCloud(pts, attributes={"scan": scan}, metadata={"viewpoints": centres.tolist()})
    mesh = reconstruct_surface(cloud, quiet=True)
    assert mesh.metadata["normals"] == "estimated, towards the scanners"
    assert (np.einsum("ij,ij->i", mesh.normals, truth) > 0).all()
    with pytest.raises(InvalidDataError, match="viewpoints"):
        reconstruct_surface(PointCloud(pts, attributes={"scan": scan}, metadata={"viewpoints": np.zeros((6, 2))}), quiet=True)


def test_duplicates_are_kept_unreferenced_and_input_untouched():
    pts, _ = Sphere().sample_surface(3000, seed=4)
    both = np.concatenate([pts, pts[:50]])
    both.flags.writeable = False
    mesh = reconstruct_surface(both, quiet=True)
    assert mesh.metadata["duplicates"] == 50
    assert mesh.faces.max() < 3000 and len(np.unique(mesh.faces)) == 3000
    assert np.array_equal(mesh.vertices, both)


def test_bad_input():
    with pytest.raises(DegenerateInputError, match="at least 4 distinct points"):
        reconstruct_surface(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="shape"):
        reconstruct_surface(np.zeros((10, 2)))


def test_bunny_meets_the_goals_with_measured_margins(shared_data):
    """bun_zipper's used vertices: figures measured 2026-12-14 (faces +0.3%, 0 non-manifold,
    boundary well under the reference's 223, 98.5% of Delaunay-recoverable faces exact)."""
    from scanmesh import read
    from scanmesh.metrics import delaunay_recoverable_faces, recovered_faces

    ref = read(shared_data / "bunny" / "reconstruction" / "bun_zipper.ply")
    used = np.unique(ref.faces)
    remap = np.full(len(ref.vertices), -1)
    remap[used] = np.arange(len(used))
    ref = Mesh(ref.vertices[used], remap[ref.faces])
    mesh = reconstruct_surface(ref.vertices, quiet=True)
    f, n = mesh.faces, len(mesh.vertices)
    assert len(mesh_topology.nonmanifold_edges(f)) == 0
    assert len(mesh_topology.nonmanifold_vertices(f, n)) == 0
    assert mesh_topology.is_consistently_oriented(f)
    assert len(mesh_topology.boundary_edges(f)) <= 1.2 * len(mesh_topology.boundary_edges(ref.faces))
    assert abs(len(f) / len(ref.faces) - 1) < 0.01
    recoverable = delaunay_recoverable_faces(ref)
    assert recovered_faces(mesh, ref)[recoverable].mean() >= 0.98
    # the base openings the tangent Delaunay does not bridge stay open (measured: loops of 15
    # and 11 edges, Hausdorff 1.40% of the diagonal, 3.48% when capped)
    assert len(mesh.metadata["unscanned_loops_open"]) >= 2
    assert mesh.vertices[np.unique(np.concatenate(mesh_topology.boundary_loops(f))), 1].max() < ref.vertices[:, 1].min() + 0.01
    result = compare(mesh, ref, samples=20_000)
    assert result.hausdorff < 0.02 * result.diagonal and result.mean_to_reference < 0.00005 * result.diagonal
    capped = reconstruct_surface(ref.vertices, quiet=True, max_cap_gap=None)
    assert compare(capped, ref, samples=20_000).hausdorff > 0.03 * result.diagonal


def _used_vertices(mesh: Mesh) -> Mesh:
    used = np.unique(mesh.faces)
    remap = np.full(len(mesh.vertices), -1)
    remap[used] = np.arange(len(used))
    return Mesh(mesh.vertices[used], remap[mesh.faces])


def test_horse_and_dragon_close_like_their_references(shared_data):
    """Both references are closed; measured 2026-12-15: the horse's Hausdorff 0.54% of the
    diagonal (0.84% with a 60-degree normal filter), the dragon 0 boundary edges and 8% fewer
    faces than its reference (114 boundary edges with 50-edge hole filling, 104 at 60 degrees).
    2026-12-25, with the left-out points put back: the horse 0.500%, the dragon 6.5% fewer
    faces (its reference repeats faces and is not a manifold)."""
    from scanmesh import read

    horse = _used_vertices(read(shared_data / "horse" / "horse.ply"))
    mesh = reconstruct_surface(horse.vertices, quiet=True)
    assert len(mesh_topology.boundary_edges(mesh.faces)) == 0 and len(mesh_topology.nonmanifold_edges(mesh.faces)) == 0
    result = compare(mesh, horse, samples=20_000)
    assert result.hausdorff < 0.0065 * result.diagonal and result.chamfer < 0.00002 * result.diagonal
    dragon = _used_vertices(read(shared_data / "dragon" / "dragon_vrip_res4.obj"))
    mesh = reconstruct_surface(dragon.vertices, quiet=True)
    assert len(mesh_topology.boundary_edges(mesh.faces)) == 0 and len(mesh_topology.nonmanifold_edges(mesh.faces)) == 0
    assert abs(len(mesh.faces) / len(dragon.faces) - 0.935) < 0.01


def _sphere_without_cap(radius: float, n: int = 6000, seed: int = 4) -> np.ndarray:
    pts, _ = Sphere().sample_surface(n, seed=seed)
    return pts[np.linalg.norm(pts[:, :2], axis=1) > radius]  # the unit sphere minus both polar caps


def test_a_missing_cap_stays_open_and_a_few_missing_points_are_filled():
    # 6000 points on the unit sphere: spacing about 0.045. Caps of radius 0.25 (loops of 8
    # and 9 edges, their fills 4.67 and 4.78 spacings from every point) are missing data;
    # caps of radius 0.05 are a sparse spot to close.
    opened = reconstruct_surface(_sphere_without_cap(0.25), quiet=True)
    loops = mesh_topology.boundary_loops(opened.faces)
    assert len(loops) == 2 and sorted(map(len, loops), reverse=True) == opened.metadata["unscanned_loops_open"]
    assert mesh_topology.euler_characteristic(opened.faces, len(opened.vertices)) == 0  # a sphere with two holes
    capped = reconstruct_surface(_sphere_without_cap(0.25), quiet=True, max_cap_gap=None)
    assert len(mesh_topology.boundary_edges(capped.faces)) == 0
    closed = reconstruct_surface(_sphere_without_cap(0.05), quiet=True)
    assert closed.metadata["unscanned_loops_open"] == [] and len(mesh_topology.boundary_edges(closed.faces)) == 0


# ------------------------------------------------------------------ merged scans

def test_consolidation_merges_two_offset_sheets_and_keeps_a_slab():
    rng = np.random.default_rng(3)
    xy = rng.uniform(0.0, 10.0, (2000, 2))
    inner = (xy > 2.0).all(axis=1) & (xy < 8.0).all(axis=1)
    sheets = np.c_[xy, np.where(np.arange(2000) % 2, 0.15, -0.15)]  # two sheets 0.3 apart, spacing ~0.3 each
    flat = consolidated(sheets, 24)
    assert np.abs(flat[inner, :2] - xy[inner]).max() < 0.1  # moved mostly along z
    assert np.abs(flat[inner, 2]).mean() < 0.3 * 0.15  # measured 0.04
    # a slab's faces 1.2 apart (4x the spacing) stay apart
    slab = np.c_[xy, np.where(np.arange(2000) % 2, 0.6, -0.6)]
    assert np.abs(consolidated(slab, 24)[:, 2]).mean() > 0.9 * 0.6


@pytest.mark.parametrize("exponent", [-300, -70, 70, 300, 1000])
def test_huge_and_tiny_coordinates_give_the_same_mesh(exponent):
    # the predicates multiply up to four coordinate differences: 1e140 overflowed them
    pts, _ = Blob().sample_surface(3000, seed=1)
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, 5.0]
    s = 2.0**exponent
    for kw in ({}, {"consolidate": 8}):
        base = reconstruct_surface(PointCloud(pts, viewpoint=pose), quiet=True, **kw)
        big_pose = pose.copy()
        big_pose[:3, 3] *= s
        scaled = reconstruct_surface(PointCloud(pts * s, viewpoint=big_pose), quiet=True, **kw)
        np.testing.assert_array_equal(scaled.faces, base.faces)
        np.testing.assert_array_equal(scaled.vertices, base.vertices * s)
        np.testing.assert_array_equal(scaled.normals, base.normals)
        assert scaled.metadata["displacement_max"] == base.metadata["displacement_max"] * s


def test_tiny_components_are_dropped_and_reported():
    pts, _ = Sphere().sample_surface(4000, seed=5)
    mesh = reconstruct_surface(pts, quiet=True)
    assert mesh.metadata["components_dropped"] == []
    tetra = 4000 + np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    faces = np.vstack([mesh.faces, tetra])
    kept, dropped, label = _without_tiny_components(faces, 1e-3)
    assert np.array_equal(kept, mesh.faces) and dropped == [4] and len(label) == len(kept) and len(np.unique(label)) == 1
    assert np.array_equal(_without_tiny_components(faces, 0)[0], faces)


def test_merged_blob_scans_close_across_the_seams():
    # regression: normals turned towards each point's own scanner got random sides where the
    # scanner saw the surface edge-on, leaving 57-154 edge loops along the seams
    scans = list(iter_scans(Blob(), 5, resolution=(160, 160), noise=0.002, seed=0))
    merged = merge_scans([s.cloud for s in scans], [s.pose for s in scans])
    mesh = reconstruct_surface(merged, quiet=True)
    assert mesh.metadata["consolidated"] > 0 and mesh.metadata["normals"] == "estimated, towards the scanners"
    f = mesh.faces
    assert len(mesh_topology.nonmanifold_edges(f)) == 0 and mesh_topology.face_components(f)[1] == 1
    # only the unscanned bottom stays open (measured: loops of 16, 7 and 4 edges whose fills
    # lie 11.8, 8.8 and 6.1 median spacings from every point, all in the lowest quarter)
    loops = mesh_topology.boundary_loops(f)
    assert len(loops) <= 3 and sorted(map(len, loops), reverse=True) == mesh.metadata["unscanned_loops_open"]
    z = mesh.vertices[:, 2]
    assert all(z[loop].max() < z.min() + 0.3 * np.ptp(z) for loop in loops)
    assert mesh_topology.euler_characteristic(f, len(mesh.vertices)) == 2 - len(loops)
    assert _signed_volume(mesh) > 0
    assert np.abs(Blob().distance(mesh.vertices[np.unique(f)])).max() < 0.02


def test_a_wide_unscanned_part_stays_open():
    # the blob's unscanned bottom: a loop of 21 edges, 39 median edges across, whose fill
    # lies 8.2 of the cloud's median spacings from every point (2.7 of the rim's own: the
    # scans graze it)
    scans = list(iter_scans(Blob(), 5, resolution=(120, 120), noise=0.002, seed=1))
    merged = merge_scans([s.cloud for s in scans], [s.pose for s in scans])
    mesh = reconstruct_surface(merged, quiet=True)
    wide = mesh.metadata["unscanned_loops_open"]
    assert len(wide) == 1 and wide[0] <= 50
    loops = mesh_topology.boundary_loops(mesh.faces)
    assert sorted(map(len, loops), reverse=True) == mesh.metadata["open_loops"]
    capped = reconstruct_surface(merged, quiet=True, max_cap_gap=None)
    assert capped.metadata["unscanned_loops_open"] == [] and len(capped.faces) == len(mesh.faces) + wide[0] - 2


def test_ten_bunny_scans_make_one_closed_surface(shared_data):
    """bun.conf's ten scans merged: 77 loops (1,396 boundary edges) and 133 components before
    consolidation and the spanning-tree orientation; one surface open only at the base after
    (2026-12-15)."""
    import scanmesh

    folder = shared_data / "bunny" / "scans"
    conf = scanmesh.read_conf(folder / "bun.conf")
    merged = merge_scans([scanmesh.read(folder / name) for name in conf.scans], list(conf.scans.values()))
    mesh = reconstruct_surface(merged, quiet=True)
    f = mesh.faces
    assert len(mesh_topology.nonmanifold_edges(f)) == 0
    assert len(mesh_topology.nonmanifold_vertices(f, len(mesh.vertices))) == 0
    loops = mesh_topology.boundary_loops(f)
    # the open bottom, measured loops of 34, 23, 22 and 20 edges (2026-12-15)
    assert sum(map(len, loops)) == sum(mesh.metadata["unscanned_loops_open"]) <= 200
    assert len(loops) <= 5 and mesh.vertices[np.concatenate(loops), 1].max() < 0.07  # y is up: near the base
    assert mesh_topology.face_components(f)[1] <= 3  # measured 1
    assert mesh.metadata["displacement_mean"] < 0.2e-3  # measured 0.095 mm
    reference = scanmesh.read(shared_data / "bunny" / "reconstruction" / "bun_zipper.ply")
    result = scanmesh.compare(mesh, reference, samples=20_000)
    assert result.mean_to_reference < 0.15e-3 and result.mean_from_reference < 0.15e-3  # measured 0.070, 0.060 mm


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=9), min_size=1, max_size=12))
def test_segment_medians_are_numpys(segments):
    from scanmesh.reconstruction.surface import _segment_medians

    values = np.concatenate([np.array(s, dtype=np.float64) for s in segments])
    sizes = np.array([len(s) for s in segments])
    np.testing.assert_array_equal(_segment_medians(values, sizes), [np.median(s) for s in segments])

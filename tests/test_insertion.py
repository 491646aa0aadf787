"""Putting left-out points back into a reconstruction (scanmesh.reconstruction.insertion)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import Delaunay, cKDTree

from scanmesh import mesh_topology
from scanmesh.metrics import quality
from scanmesh.reconstruction.holes import fill_holes
from scanmesh.reconstruction.insertion import insert_points
from scanmesh.reconstruction.surface import reconstruct_surface


def _spacing(points) -> np.ndarray:
    """Each point's mean distance to its 6 nearest (or all, when fewer)."""
    k = min(7, len(points))
    return cKDTree(points).query(points, k=k)[0][:, 1:].mean(axis=1)


def _keys(faces) -> set:
    """Faces as rotation-free keys (lowest vertex first), orientation kept."""
    out = set()
    for a, b, c in np.asarray(faces).tolist():
        i = min(range(3), key=lambda j: (a, b, c)[j])
        out.add(((a, b, c)[i], (a, b, c)[(i + 1) % 3], (a, b, c)[(i + 2) % 3]))
    return out


def _planar_case(seed: int, n: int, removed: int):
    """Random points in the unit disc and a ring of 200 around it (z = 0), their Delaunay
    faces (CCW seen from +z), and the mesh without ``removed`` inner points whose stars do
    not touch: the stars cut out, the holes filled from the loops' own vertices (the ring's
    border stays open)."""
    rng = np.random.default_rng(seed)
    r, t = np.sqrt(rng.random(n)), rng.random(n) * 2 * np.pi
    ring = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    xy = np.concatenate([np.column_stack([r * np.cos(t), r * np.sin(t)]),
                         (1.05 + 0.002 * rng.random(200))[:, None] * np.column_stack([np.cos(ring), np.sin(ring)])])
    points = np.column_stack([xy, np.zeros(len(xy))])
    tri = Delaunay(xy).simplices
    u, v = xy[tri[:, 1]] - xy[tri[:, 0]], xy[tri[:, 2]] - xy[tri[:, 0]]
    area = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    faces = np.where((area > 0)[:, None], tri, tri[:, ::-1])
    gone, blocked = [], set(range(n, len(xy)))
    for p in rng.permutation(n).tolist():
        star = {v for f in faces[(faces == p).any(axis=1)].tolist() for v in f}
        if len(gone) < removed and not (star | {v for f in faces[np.isin(faces, list(star)).any(axis=1)].tolist() for v in f}) & blocked:
            gone.append(p)
            blocked |= {v for f in faces[np.isin(faces, list(star)).any(axis=1)].tolist() for v in f}
    gone = np.sort(gone)
    kept = faces[~np.isin(faces, gone).any(axis=1)]
    filled, _ = fill_holes(points, kept, max_edges=50)
    return points, faces, filled, len(kept), gone


@settings(max_examples=25)
@given(seed=st.integers(0, 2**32 - 1), removed=st.integers(1, 40))
def test_points_put_back_into_a_plane_give_its_delaunay_triangulation(seed, removed):
    # the flips make every edge Delaunay again: the oracle is scipy's (Qhull) triangulation
    # of points in general position
    points, delaunay, filled, n_kept, gone = _planar_case(seed, 300, removed)
    nbr = cKDTree(points).query(points, k=12)[1]
    out, report = insert_points(points, filled, nbr, gone, _spacing(points), np.arange(n_kept, len(filled)))
    assert report.inserted == len(gone) and not report.left_out
    assert _keys(out) == _keys(delaunay)


def test_a_cluster_of_points_grows_in_from_its_rim():
    # 30 neighbouring points out at once: those with no face among their neighbours wait
    points, delaunay, _, _, _ = _planar_case(7, 400, 1)
    centre = np.zeros(3)
    gone = np.sort(np.argsort(np.linalg.norm(points - centre, axis=1))[:30])
    kept = delaunay[~np.isin(delaunay, gone).any(axis=1)]
    filled, _ = fill_holes(points, kept, max_edges=50)
    nbr = cKDTree(points).query(points, k=8)[1]
    out, report = insert_points(points, filled, nbr, gone, _spacing(points), np.arange(len(kept), len(filled)))
    assert report.inserted == 30
    assert _keys(out) == _keys(delaunay)


def test_a_point_off_the_surface_joins_it_and_the_mesh_stays_a_closed_oriented_manifold():
    # a point below a tetrahedron's base: the base splits in three (one flip follows: the
    # angles facing edge 1-2 sum to 188 degrees)
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.3, 0.3, -0.2]], dtype=np.float64)
    faces = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    nbr = cKDTree(points).query(points, k=5)[1]
    out, report = insert_points(points, faces, nbr, np.array([4]), _spacing(points))
    assert report.inserted == 1
    assert len(out) == 6 and mesh_topology.is_consistently_oriented(out)
    assert len(mesh_topology.boundary_edges(out)) == 0
    assert report.flips == 1 and {(0, 1, 3), (0, 3, 2)} <= _keys(out)
    assert sum(4 in f for f in out.tolist()) == 4


def test_points_whose_neighbours_have_no_face_are_placed_by_the_mesh_points_nearest():
    # 3 and 4 list only each other as neighbours: the mesh's nearest points stand in
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 0.5], [0.2, 0.3, 0.6]], dtype=np.float64)
    faces = np.array([[0, 1, 2], [0, 2, 1]])
    nbr = np.array([[0, 1], [1, 0], [2, 0], [3, 4], [4, 3]])
    out, report = insert_points(points, faces, nbr, np.array([3, 4]), _spacing(points))
    assert report.inserted == 2 and not report.left_out
    assert set(np.unique(out).tolist()) == {0, 1, 2, 3, 4} and mesh_topology.is_consistently_oriented(out)
    assert len(mesh_topology.boundary_edges(out)) == 0


def test_points_and_no_mesh_are_reported_isolated():
    points = np.eye(3)
    out, report = insert_points(points, np.empty((0, 3), np.int64), np.array([[0, 1], [1, 0], [2, 0]]), np.array([0, 1, 2]), np.ones(3))
    assert len(out) == 0 and report.inserted == 0 and report.left_out == {"isolated": 3}


def _thin_ellipsoid(n: int, axes, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1)[:, None] * np.asarray(axes)


def test_a_disc_thinner_than_its_sampling_keeps_every_point():
    # 4000 points on an ellipsoid 0.05 thick and 2 wide (spacing ~0.04): the tangent rings
    # fail along the rim (964 faces dropped by repair, 9 components and 1,618 boundary edges
    # left before the points were put back and the pieces dropped); every point is in a face
    # of one closed surface afterwards (measured: 464 points put back; genus 7, handles
    # across the rim)
    pts = _thin_ellipsoid(4000, (1.0, 1.0, 0.05), 1)
    mesh = reconstruct_surface(pts, quiet=True)
    q = quality(mesh)
    assert mesh.metadata["unused_vertices"] == 0 and mesh.metadata["points_inserted"] > 100
    assert q.nonmanifold_edges == 0 and q.nonmanifold_vertices == 0
    assert q.components == 1 and q.boundary_edges == 0
    assert mesh_topology.is_consistently_oriented(mesh.faces)


@pytest.mark.parametrize("path", ["horse/horse.ply", "dragon/dragon_small.obj", "dragon/dragon_vrip_res4.obj"])
def test_shared_models_use_every_point(shared_data, path):
    """Measured 2026-12-25: the horse left 36 points out, dragon_small 125, dragon_res4 85
    (thin parts, creases, a hoof's flat sole with its normals wrong); now none."""
    from scanmesh import read

    ref = read(shared_data / path)
    pts = ref.vertices[np.unique(ref.faces)]
    mesh = reconstruct_surface(pts, quiet=True)
    q = quality(mesh)
    assert mesh.metadata["unused_vertices"] == 0
    assert mesh.metadata["points_inserted"] > 0 and mesh.metadata["points_left_out"] == {}
    assert q.boundary_edges == 0 and q.nonmanifold_edges == 0 and q.nonmanifold_vertices == 0


def test_a_piece_across_a_band_is_found_and_a_part_of_its_own_is_not():
    # an icosphere cut across z = -0.95: the cap below (0.6% of the faces) is a piece a band
    # away from the rest; the same cap far away is a part of its own
    from scanmesh.mesh_topology import face_components
    from scanmesh.reconstruction.pieces import broken_pieces
    from scanmesh.synthetic import Sphere

    mesh = Sphere().truth_mesh(128)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64)
    z = v[f, 2]
    top, cap = (z > -0.95).all(axis=1), (z < -0.98).all(axis=1)
    spacing = np.full(len(v), np.median(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1)))
    faces = np.concatenate([f[top], f[cap]])
    labels, count = face_components(faces)
    assert count == 2 and cap.sum() < 0.01 * len(faces)
    piece = broken_pieces(faces, labels, v, spacing)
    assert piece[top.sum():].all() and not piece[:top.sum()].any()
    both = np.concatenate([v, v + np.array([10.0, 0, 0])])
    apart = np.concatenate([f[top], f[cap] + len(v)])
    assert not broken_pieces(apart, face_components(apart)[0], both, np.concatenate([spacing, spacing])).any()


def test_dragon_pieces_come_back_into_one_surface(shared_data):
    """dragon_small: repair left a 47-face piece of a thin part 1.5 spacings from the surface
    it broke from; measured 2026-12-25: one closed component after (its reference has a
    second one, a 6-face shell on 4 vertices)."""
    from scanmesh import read

    ref = read(shared_data / "dragon" / "dragon_small.obj")
    mesh = reconstruct_surface(ref.vertices[np.unique(ref.faces)], quiet=True)
    q = quality(mesh)
    assert mesh.metadata["pieces_dropped"] and q.components == 1 and q.boundary_edges == 0


@pytest.mark.parametrize("shape", ["disc", "height field"])
def test_an_open_sheet_keeps_its_rim(shape):
    # regression: with no edge limit on holes, the rim of a flat sheet was capped by a fill
    # lying on the sheet's own points (a closed double cover)
    rng = np.random.default_rng(0)
    if shape == "disc":
        r, t = np.sqrt(rng.random(3000)), rng.random(3000) * 2 * np.pi
        pts = np.column_stack([r * np.cos(t), r * np.sin(t), np.zeros(3000)])
    else:
        x, y = (a.ravel() for a in np.meshgrid(np.linspace(-1, 1, 60), np.linspace(-1, 1, 60)))
        pts = np.column_stack([x, y, 0.05 * np.sin(3 * x)]) + rng.normal(scale=1e-4, size=(3600, 3))
    mesh = reconstruct_surface(pts, quiet=True)
    q = quality(mesh)
    assert q.components == 1 and q.boundary_loops == 1 and q.boundary_edges > 40
    assert mesh.metadata["unscanned_loops_open"] == [q.boundary_edges]


def _degenerate(points, faces) -> int:
    f = np.asarray(faces)
    return int((np.linalg.norm(np.cross(points[f[:, 1]] - points[f[:, 0]], points[f[:, 2]] - points[f[:, 0]]), axis=1) == 0).sum())


@pytest.mark.parametrize("on", ["inner edge", "border edge"])
def test_a_point_on_an_edge_splits_the_edge(on):
    # a square of two triangles; the point at the middle of the diagonal (inner) or of a side
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0] if on == "inner edge" else [0.5, 0, 0]], dtype=np.float64)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    nbr = cKDTree(points).query(points, k=5)[1]
    out, report = insert_points(points, faces, nbr, np.array([4]), _spacing(points))
    assert report.inserted == 1 and _degenerate(points, out) == 0
    assert len(out) == (4 if on == "inner edge" else 3) and mesh_topology.is_consistently_oriented(out)
    assert np.isclose(np.abs(np.cross(points[out[:, 1]] - points[out[:, 0]], points[out[:, 2]] - points[out[:, 0]])[:, 2]).sum(), 2.0)


def test_a_point_far_from_the_mesh_is_an_outlier_and_stays_out():
    points, delaunay, _, _, _ = _planar_case(3, 200, 1)
    points = np.concatenate([points, [[0.0, 0.0, 5.0]]])  # ~50 spacings above the disc
    nbr = cKDTree(points).query(points, k=8)[1]
    out, report = insert_points(points, delaunay, nbr, np.array([len(points) - 1]), _spacing(points))
    assert report.inserted == 0 and report.left_out == {"outlier": 1} and _keys(out) == _keys(delaunay)


def test_bad_tables_are_refused():
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 0.1]], dtype=np.float64)
    faces = np.array([[0, 1, 2]])
    with pytest.raises(ValueError, match="neighbour indices"):
        insert_points(points, faces, np.array([[0, 4], [1, 0], [2, 0], [3, 0]]), np.array([3]), np.ones(4))
    with pytest.raises(ValueError, match="in no face"):
        insert_points(points, faces, np.array([[0, 1], [1, 0], [2, 0], [3, 0]]), np.array([0]), np.ones(4))


def test_inside_out_closed_parts_are_turned_and_a_cavity_wall_is_not():
    from scanmesh.metrics.measures import signed_volume
    from scanmesh.reconstruction.outward import turned_outward
    from scanmesh.synthetic import Sphere

    ball = Sphere().truth_mesh(16)
    v, f = np.asarray(ball.vertices), np.asarray(ball.faces, dtype=np.int64)
    n = len(v)
    # a ball facing out, a second one inside out beside it, a cavity's wall (facing in) inside the first
    points = np.concatenate([v, v + [3.0, 0, 0], 0.5 * v])
    faces = np.concatenate([f, f[:, ::-1] + n, f[:, ::-1] + 2 * n])
    out, turned = turned_outward(points, faces)
    assert turned == [len(f)]
    assert signed_volume(points, out[len(f):2 * len(f)]) > 0 and np.array_equal(out[2 * len(f):], faces[2 * len(f):])
    assert np.array_equal(out[:len(f)], f)
    whole, turned = turned_outward(v, f[:, ::-1].copy(), single_closed=True)
    assert turned == [len(f)] and signed_volume(v, whole) > 0


def test_stray_returns_stay_out_and_are_counted():
    # a sphere's 3000 points and three strays (two outside, one at the centre): the surface
    # keeps every sphere point and reports the strays as outliers
    rng = np.random.default_rng(7)
    p = rng.normal(size=(3000, 3))
    p /= np.linalg.norm(p, axis=1)[:, None]
    p = np.concatenate([p, [[2.5, 0, 0], [0, -2.8, 1], [0.0, 0.0, 0.0]]])
    mesh = reconstruct_surface(p, quiet=True)
    used = np.unique(mesh.faces)
    assert mesh.metadata["points_left_out"] == {"outlier": 3} and mesh.metadata["unused_vertices"] == 3
    assert len(used) == 3000 and used.max() == 2999
    assert quality(mesh).boundary_edges == 0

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
    out, report = insert_points(points, filled, nbr, gone, np.arange(n_kept, len(filled)))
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
    out, report = insert_points(points, filled, nbr, gone, np.arange(len(kept), len(filled)))
    assert report.inserted == 30
    assert _keys(out) == _keys(delaunay)


def test_a_point_off_the_surface_joins_it_and_the_mesh_stays_a_closed_oriented_manifold():
    # a point below a tetrahedron's base: the base splits in three (one flip follows: the
    # angles facing edge 1-2 sum to 188 degrees)
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.3, 0.3, -0.2]], dtype=np.float64)
    faces = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    nbr = cKDTree(points).query(points, k=5)[1]
    out, report = insert_points(points, faces, nbr, np.array([4]))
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
    out, report = insert_points(points, faces, nbr, np.array([3, 4]))
    assert report.inserted == 2 and not report.left_out
    assert set(np.unique(out).tolist()) == {0, 1, 2, 3, 4} and mesh_topology.is_consistently_oriented(out)
    assert len(mesh_topology.boundary_edges(out)) == 0


def test_points_and_no_mesh_are_reported_isolated():
    points = np.eye(3)
    out, report = insert_points(points, np.empty((0, 3), np.int64), np.array([[0, 1], [1, 0], [2, 0]]), np.array([0, 1, 2]))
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


def _sphere_cut(band: float):
    """An icosphere (radius 1) without the faces touching the band |z| < ``band``: a cap
    above and one below, each a component bounded by a loop, 2 band widths apart."""
    from scanmesh.synthetic import Sphere

    mesh = Sphere().truth_mesh(32)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64)
    keep = ~(np.abs(v[f, 2]) < band).any(axis=1)
    return v, f[keep], v[f[keep]].mean(axis=1)[:, 2] > 0


def test_a_piece_across_a_band_is_found_and_a_part_of_its_own_is_not():
    from scanmesh.mesh_topology import face_components
    from scanmesh.reconstruction.pieces import broken_pieces

    v, f, upper = _sphere_cut(0.1)
    spacing = np.full(len(v), np.median(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1)))
    f = np.concatenate([f[upper], f[~upper][: (~upper).sum() // 2 * 2]])  # the lower cap is the smaller
    labels, count = face_components(f)
    assert count == 2
    piece = broken_pieces(f, labels, v, spacing)
    lower = v[f].mean(axis=1)[:, 2] < 0
    assert piece[lower].all() and not piece[~lower].any()
    # the same lower cap far away is a part of its own
    far = v + np.array([10.0, 0, 0])
    both = np.concatenate([v, far])
    f2 = np.concatenate([f[~lower], f[lower] + len(v)])
    labels2, _ = face_components(f2)
    assert not broken_pieces(f2, labels2, both, np.concatenate([spacing, spacing])).any()


def test_a_surface_broken_across_a_band_comes_back_in_one_piece():
    # the cut icosphere's vertices, less a few: the reconstruction of points all around a
    # sphere is one closed component with every point in it
    v, _, _ = _sphere_cut(0.1)
    mesh = reconstruct_surface(v, quiet=True)
    q = quality(mesh)
    assert q.components == 1 and q.boundary_edges == 0 and mesh.metadata["unused_vertices"] == 0

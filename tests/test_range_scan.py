"""Single range scans: view frames, projection + Delaunay or grid, carving, orientation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scanmesh import delaunay
from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.geometry import PointCloud
from scanmesh.predicates import orient2d
from scanmesh.reconstruction.range_scan import (
    MAX_VIEW_ANGLE_DEG,
    _depth_steps,
    _steep,
    reconstruct_range,
    uncovered_by_grid,
    view_frame,
)


def _height_field(rng, w=30, h=24, hole=None, jitter=0.2):
    """Jittered grid points (x, y, z = smooth height) with an optional rectangular hole (x0, x1, y0, y1)."""
    x, y = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    xy = np.column_stack([x.ravel(), y.ravel()]) + rng.uniform(-jitter, jitter, (w * h, 2))
    if hole is not None:
        x0, x1, y0, y1 = hole
        inside = (xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1)
        xy = xy[~inside]
    z = 2.0 * np.sin(xy[:, 0] / 7.0) + np.cos(xy[:, 1] / 5.0)
    return np.column_stack([xy, z])


def _grid_cloud(w, h, z, holes=()):
    """An organized cloud: point (c, r, z(c, r)) in cell (r, c); ``holes`` are empty cells."""
    grid = np.full((h, w), -1, np.int32)
    cells = [(r, c) for r in range(h) for c in range(w) if (r, c) not in set(holes)]
    for i, (r, c) in enumerate(cells):
        grid[r, c] = i
    pts = np.array([[c, r, z(c, r)] for r, c in cells], dtype=np.float64)
    return PointCloud(pts, grid=grid)


def _spurious(cloud, faces):
    return uncovered_by_grid(cloud.grid, faces)


def _face_set(faces):
    """Faces as a set of vertex triples, each rotated to start at its smallest index (winding kept)."""
    return {tuple(np.roll(f, -int(np.argmin(f)))) for f in np.asarray(faces).tolist()}


def _check_common(mesh, points):
    md = mesh.metadata
    assert np.array_equal(mesh.vertices, points)  # vertices are the scan's points, in order
    assert md["faces_before"] - md["faces_after"] == sum(md["carved"].values())
    assert md["faces_after"] == len(mesh.faces)
    used = np.zeros(len(points), bool)
    used[mesh.faces.ravel()] = True
    assert md["unreferenced_vertices"] == np.count_nonzero(~used)


# ------------------------------------------------------------------ synthetic scans


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 6))
def test_kth_ring_distance_against_knn(seed, k):
    from scipy.spatial import cKDTree

    from scanmesh.reconstruction.range_kernels import kth_ring_distance

    X = np.random.default_rng(seed).random((300, 2))
    tri = delaunay(X)
    out = np.empty(len(X))
    kth_ring_distance(X, *tri.vertex_neighbors, k, out)
    true = cKDTree(X).query(X, k=k + 1)[0][:, k]
    same = np.isclose(out, true, rtol=1e-12, atol=0)  # hypot and cKDTree round differently
    assert np.all(same | (out > true))  # a 2-ring is a subset of all points
    assert np.mean(same) > 0.9  # and mostly holds the k nearest (k = 6: 96% on uniform points)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_uncovered_by_grid_against_edge_oracle(seed):
    # oracle: covered iff every edge joins cells of one 2x2 block of filled cells (grid
    # edges and both diagonals), found by brute force over all blocks
    rng = np.random.default_rng(seed)
    h, w = rng.integers(2, 6, size=2)
    grid = np.full((h, w), -1, np.int32)
    filled = rng.random((h, w)) < 0.8
    grid[filled] = np.arange(np.count_nonzero(filled))
    n = int(np.count_nonzero(filled))
    if n < 3:
        return
    faces = np.array([rng.choice(n, 3, replace=False) for _ in range(40)])
    blocks = [set(grid[r:r + 2, c:c + 2][grid[r:r + 2, c:c + 2] >= 0].tolist()) for r in range(h - 1) for c in range(w - 1)]
    expect = np.array([not any(set(f.tolist()) <= b for b in blocks) for f in faces])
    assert np.array_equal(uncovered_by_grid(grid, faces), expect)
    assert not uncovered_by_grid(grid, PointCloud(np.zeros((n, 3)), grid=grid).grid_faces()).any()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), flip=st.booleans())
def test_hole_is_carved_and_faces_face_the_scanner(seed, flip):
    rng = np.random.default_rng(seed)
    P = _height_field(rng, hole=(9.5, 16.5, 8.5, 14.5))
    if flip:  # scanner below, looking up: the winding must follow
        P = P * [1.0, 1.0, -1.0]
    d = np.array([0.0, 0.0, 1.0 if flip else -1.0])
    mesh = reconstruct_range(P, view_direction=d, quiet=True)
    _check_common(mesh, P)
    F = mesh.faces
    assert mesh.metadata["carved"]["long_edge"] > 0
    # no kept face covers the hole's centre region (plain Delaunay must fill it)
    centre = np.array([13.0, 11.5])
    tri = delaunay(P[:, :2])
    assert tri.find_triangle(centre) >= 0
    a, b, c = (P[F[:, k], :2] for k in range(3))
    inside = (orient2d(a, b, centre) >= 0) & (orient2d(b, c, centre) >= 0) & (orient2d(c, a, centre) >= 0)
    inside &= (orient2d(a, b, c) != 0)
    assert not inside.any()
    # counter-clockwise seen from the scanner: normal against the view direction
    normal = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    assert np.all(normal @ d < 0)
    # every point of the smooth field is used (nothing but the hole is carved)
    assert mesh.metadata["unreferenced_vertices"] == 0


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_independent_of_input_order(seed):
    rng = np.random.default_rng(seed)
    P = _height_field(rng, w=16, h=14, hole=(4.5, 9.5, 4.5, 8.5))
    perm = rng.permutation(len(P))
    a = reconstruct_range(P, view_direction=[0, 0, -1], quiet=True).faces
    b = reconstruct_range(P[perm], view_direction=[0, 0, -1], quiet=True).faces
    assert _face_set(a) == _face_set(perm[b])


def test_depth_jump_is_carved():
    # a step: z = 0 for x < 10, z = -30 beyond; seen from above, the faces joining the two
    # levels are almost edge-on to the scanner
    rng = np.random.default_rng(1)
    P = _height_field(rng, jitter=0.1)
    P[:, 2] = np.where(P[:, 0] < 10.0, 0.0, -30.0)
    mesh = reconstruct_range(P, view_direction=[0, 0, -1], quiet=True)
    z = P[mesh.faces, 2]
    assert np.all(np.ptp(z, axis=1) == 0)  # no face joins the levels
    assert mesh.metadata["carved"]["view_angle"] > 0
    kept = reconstruct_range(P, view_direction=[0, 0, -1], max_view_angle_deg=90, quiet=True)
    assert np.any(np.ptp(P[kept.faces, 2], axis=1) > 0)  # the threshold is what carves them


def test_view_plane_duplicates_use_the_point_nearest_the_scanner():
    rng = np.random.default_rng(2)
    P = _height_field(rng, w=10, h=10)
    below = P[37] - [0.0, 0.0, 5.0]  # same (x, y), farther from a scanner looking down -z
    above = P[52] + [0.0, 0.0, 0.25]  # same (x, y), nearer
    Q = np.vstack([P, below, above])
    mesh = reconstruct_range(Q, view_direction=[0, 0, -1], max_view_angle_deg=90, quiet=True)
    used = np.zeros(len(Q), bool)
    used[mesh.faces.ravel()] = True
    assert mesh.metadata["view_plane_duplicates"] == 2
    assert used[37] and not used[len(P)]  # the original stays, the one below is hidden
    assert used[len(P) + 1] and not used[52]  # the nearer duplicate replaces the original


def test_grid_connectivity_matches_delaunay_on_a_clean_grid():
    def z(c, r):
        return 0.3 * np.sin(c / 3.0) + 0.2 * r

    cloud = _grid_cloud(12, 9, z, holes=[(4, 5), (4, 6), (5, 5)])
    d = [0.0, 0.0, -1.0]
    # below 2, so that edges over one missing cell (length 2) are bridges too
    g = reconstruct_range(cloud, view_direction=d, max_edge_factor=1.9, quiet=True)
    t = reconstruct_range(cloud, view_direction=d, max_edge_factor=1.9, use_grid=False, quiet=True)
    assert g.metadata["connectivity"] == "grid" and t.metadata["connectivity"] == "delaunay"
    assert not _spurious(cloud, g.faces).any() and not _spurious(cloud, t.faces).any()
    assert len(g.faces) == len(t.faces)  # the same surface, up to the diagonals' choice
    for mesh in (g, t):
        _check_common(mesh, cloud.points)
        F = mesh.faces
        assert np.all(orient2d(cloud.points[F[:, 0], :2], cloud.points[F[:, 1], :2], cloud.points[F[:, 2], :2]) > 0)


def test_grid_frame_is_fitted_and_folded_faces_are_back_facing():
    # Stanford convention: grid CCW in (col, row) seen from the scanner, no pose given
    cloud = _grid_cloud(10, 8, lambda c, r: 0.1 * c * r / 10.0)
    frame = view_frame(cloud)
    assert frame.source == "grid" and frame.projection == "orthographic"
    assert frame.axes[2] @ [0, 0, -1] > 0.99
    # a grid whose (col, row) winding is the other way round gets flipped as a whole
    mirrored = cloud.with_(grid=cloud.grid[:, ::-1].copy())
    mesh = reconstruct_range(mirrored, view_direction=[0, 0, -1], quiet=True)
    F = mesh.faces
    P = mirrored.points
    assert len(F) == len(cloud.grid_faces())
    assert np.all(orient2d(P[F[:, 0], :2], P[F[:, 1], :2], P[F[:, 2], :2]) > 0)
    # fold one point over its neighbours: its faces turn clockwise in the view plane
    pts = cloud.points.copy()
    i = cloud.grid[4, 4]
    pts[i, 0] += 2.5
    folded = reconstruct_range(cloud.with_(points=pts), view_direction=[0, 0, -1], quiet=True)
    assert folded.metadata["carved"]["back_facing"] > 0


def _depth_camera(depth_of, w=80, h=60, f=525.0, step=None):
    """An organized frame of a pinhole camera at 0 looking along +z (a crop of a Kinect
    image): pixel (row, col) sees depth ``depth_of(x, y)`` at image-plane position ``(x, y)``,
    rounded to multiples of ``step`` and back-projected as a Kinect does."""
    rows, cols = np.mgrid[0:h, 0:w]
    x, y = (cols - w / 2 + 0.5) / f, (rows - h / 2 + 0.5) / f
    z = depth_of(x, y)
    if step is not None:
        z = np.round(z / step) * step
    P = np.column_stack([(x * z).ravel(), (y * z).ravel(), z.ravel()])
    return PointCloud(P, grid=np.arange(w * h).reshape(h, w), viewpoint=np.eye(4))


def _scene(x, y):
    # a floor 74-78 degrees from the rays at 2-3 m, about a 2.5 cm depth step per pixel
    # row, slightly tilted sideways too, and a box 1 m away over one corner
    return np.where((x < -0.02) & (y < -0.02), 1.0, 0.6 / (0.25 + y + 0.02 * x))


@pytest.mark.parametrize("step", [0.025, None], ids=["quantized", "smooth"])
def test_a_quantized_grazing_floor_is_kept_and_an_occlusion_carved(step):
    cloud = _depth_camera(_scene, step=step)
    mesh = reconstruct_range(cloud, quiet=True)
    on_box = cloud.points[:, 2] < 1.5
    grid = np.asarray(cloud.grid_faces())
    one_surface = on_box[grid].all(axis=1) | ~on_box[grid].any(axis=1)
    F = mesh.faces
    assert not np.any(on_box[F].any(axis=1) & ~on_box[F].all(axis=1))  # no face joins the box and the floor
    assert len(F) == one_surface.sum()  # and all of both are kept
    frame = view_frame(cloud)
    plain = _steep(grid[one_surface], cloud.points - frame.origin, frame, MAX_VIEW_ANGLE_DEG, None)
    assert (_depth_steps(cloud.points, frame, grid) is None) == (step is None)
    if step is None:
        assert not plain.any()
    else:  # the staircase: faces the view angle alone would carve (measured 26%)
        assert plain.mean() > 0.2


def test_kinect_depth_steps_are_found(shared_data):
    import scanmesh

    cloud = scanmesh.read(shared_data / "kinect_pairwise/capture0001.pcd")
    depth, step = _depth_steps(cloud.points, view_frame(cloud), np.asarray(cloud.grid_faces()))
    near, far = step[depth < 1.8], step[depth > 2.8]
    assert 0.005 < np.median(near) < 0.012 and 0.02 < np.median(far) < 0.03  # measured 9 mm at 1.7 m, 25 mm at 2.9 m
    bun000 = scanmesh.read(shared_data / "bunny/scans/bun000.ply")
    assert _depth_steps(bun000.points, view_frame(bun000), np.asarray(bun000.grid_faces())) is None


def test_a_ramp_whose_depth_changes_every_row_is_not_quantized():
    # few distinct depths (one per row) but no face flat on one: the plain view-angle rule
    ramp = _depth_camera(lambda x, y: 0.6 / (0.25 + y + 0 * x))
    frame = view_frame(ramp)
    grid = np.asarray(ramp.grid_faces())
    assert len(np.unique(ramp.points[:, 2])) < 0.05 * len(ramp.points)
    assert _depth_steps(ramp.points, frame, grid) is None


def test_perspective_viewpoint_faces_face_the_sensor():
    rng = np.random.default_rng(3)
    P = _height_field(rng)
    P = np.column_stack([P[:, 0] - 15.0, P[:, 1] - 12.0, 40.0 + P[:, 2]])  # in front of a sensor at 0, looking +z
    vp = np.diag([1.0, -1.0, -1.0, 1.0])  # the Kinect frames' VIEWPOINT (rotation ignored, position used)
    cloud = PointCloud(P, viewpoint=vp)
    mesh = reconstruct_range(cloud, quiet=True)
    assert mesh.metadata["projection"] == "perspective" and mesh.metadata["view_source"] == "viewpoint"
    F = mesh.faces
    normal = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    assert np.all(np.einsum("ij,ij->i", normal, P[F].mean(axis=1)) < 0)
    assert len(F) > 0.95 * len(delaunay(P[:, :2] / P[:, 2:]).triangles)


def test_far_identity_viewpoint_means_top_down():
    rng = np.random.default_rng(4)
    P = _height_field(rng) + [512_700.0, 5_403_550.0, 300.0]  # UTM-like
    frame = view_frame(PointCloud(P, viewpoint=np.eye(4)))
    assert frame.source == "georeferenced" and np.array_equal(frame.axes[2], [0.0, 0.0, -1.0])
    near = view_frame(PointCloud(P - [512_700.0, 5_403_550.0, 400.0], viewpoint=np.eye(4)))
    assert near.source == "viewpoint"


@pytest.mark.parametrize("exponent", [-300, 300, 900])
def test_huge_and_tiny_coordinates_give_the_same_mesh(exponent):
    # squared in-circle terms overflowed at 1e150: 0 faces, silently
    rng = np.random.default_rng(6)
    P = _height_field(rng, hole=(8, 14, 6, 11))
    s = 2.0**exponent
    vp = np.diag([1.0, -1.0, -1.0, 1.0])
    vp[:3, 3] = [15.0, 12.0, -40.0]
    grid = _grid_cloud(12, 10, lambda c, r: 0.1 * c * r)
    for cloud in (PointCloud(P), PointCloud(P, viewpoint=vp), grid):
        base = reconstruct_range(cloud, quiet=True)
        big_vp = None if cloud.viewpoint is None else cloud.viewpoint.copy()
        if big_vp is not None:
            big_vp[:3, 3] *= s
        scaled = reconstruct_range(cloud.with_(points=cloud.points * s, viewpoint=big_vp), quiet=True)
        assert len(base.faces) > 0
        np.testing.assert_array_equal(scaled.faces, base.faces)
        _check_common(scaled, cloud.points * s)
        unit = 1.0 if base.metadata["projection"] == "perspective" else s  # image coordinates have none
        assert scaled.metadata["median_spacing"] == base.metadata["median_spacing"] * unit
        if base.metadata["sensor"] is not None:
            np.testing.assert_array_equal(scaled.metadata["sensor"], np.asarray(base.metadata["sensor"]) * s)


def test_pca_frame_for_a_bare_array():
    rng = np.random.default_rng(5)
    P = _height_field(rng)
    frame = view_frame(PointCloud(P))
    assert frame.source == "pca" and frame.axes[2][2] < -0.9


def test_bad_input():
    P = _height_field(np.random.default_rng(6), w=5, h=5)
    with pytest.raises(ValueError):
        reconstruct_range(P, max_edge_factor=0)
    with pytest.raises(ValueError):
        reconstruct_range(P, max_view_angle_deg=95)
    with pytest.raises(ValueError):
        reconstruct_range(P, view_direction=[0, 0, 0])
    bad = P.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InvalidDataError):
        reconstruct_range(bad)
    with pytest.raises(DegenerateInputError):
        reconstruct_range(np.column_stack([np.arange(5.0), np.zeros(5), np.arange(5.0)]), view_direction=[0, 0, -1])
    ro = P.copy()
    ro.flags.writeable = False
    before = ro.copy()
    reconstruct_range(ro, view_direction=[0, 0, -1], quiet=True)
    assert np.array_equal(ro, before)


# ------------------------------------------------------------------ real scans


@pytest.fixture(scope="module")
def bun000(shared_data):
    import scanmesh

    return scanmesh.read(shared_data / "bunny/scans/bun000.ply")


def test_bun000_spurious_faces_under_half_a_percent(bun000):
    mesh = reconstruct_range(bun000, use_grid=False, quiet=True)
    frame = view_frame(bun000)
    assert frame.source == "grid" and frame.axes[2] @ [0, 0, -1] > np.cos(np.radians(5))
    plain = delaunay(frame.project(bun000.points - frame.origin)).triangles
    spurious = _spurious(bun000, mesh.faces).mean()
    assert spurious < 0.005, spurious
    assert _spurious(bun000, plain).mean() > 0.01  # where plain Delaunay has many
    assert len(mesh.faces) > 0.97 * len(bun000.grid_faces())  # and the surface is kept
    _check_common(mesh, bun000.points)


def test_bun000_grid_connectivity(bun000):
    mesh = reconstruct_range(bun000, quiet=True)
    assert mesh.metadata["connectivity"] == "grid"
    assert not _spurious(bun000, mesh.faces).any()
    grid = bun000.grid_faces()
    assert len(mesh.faces) > 0.97 * len(grid)
    # oriented like the grid (counter-clockwise seen from the scanner): same winding per face
    assert _face_set(mesh.faces) <= _face_set(grid)


def test_lidar_ground_duplicates(shared_data):
    import scanmesh

    cloud = scanmesh.read(shared_data / "lidar_terrain/samp11-utm-ground.pcd")
    mesh = reconstruct_range(cloud, quiet=True)
    md = mesh.metadata
    assert md["view_source"] == "georeferenced" and md["view_plane_duplicates"] == 1738
    assert md["unreferenced_vertices"] - md["view_plane_duplicates"] < 0.05 * len(cloud)
    P = cloud.points - cloud.points.mean(axis=0)
    F = mesh.faces
    assert np.all(orient2d(P[F[:, 0], :2], P[F[:, 1], :2], P[F[:, 2], :2]) > 0)  # CCW seen from above


def test_kinect_frame_perspective(shared_data):
    import scanmesh

    cloud = scanmesh.read(shared_data / "kinect_pairwise/capture0001.pcd")
    for use_grid in (False, True):
        mesh = reconstruct_range(cloud, use_grid=use_grid, quiet=True)
        md = mesh.metadata
        assert md["projection"] == "perspective" and np.allclose(md["sensor"], 0.0)
        assert uncovered_by_grid(cloud.grid, mesh.faces).mean() < 0.005
        assert len(mesh.faces) > 0.95 * len(cloud.grid_faces())  # measured 0.960; 0.904 without the staircase rule
        P, F = cloud.points, mesh.faces
        normal = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
        assert np.all(np.einsum("ij,ij->i", normal, P[F].mean(axis=1)) < 0)  # facing the sensor at 0


def test_orthographic_synthetic_scans_are_projected_along_their_rays():
    # regression: the orthographic scanner's identity viewpoint was taken for a point sensor
    from scanmesh.synthetic import Blob, iter_scans

    scan = next(iter_scans(Blob(), 5, resolution=(80, 80), noise=0.0, seed=0))
    mesh = reconstruct_range(scan.cloud, use_grid=False, quiet=True)
    assert mesh.metadata["view_source"] == "orthographic"
    grid_faces = len(scan.cloud.grid_faces())
    assert len(mesh.faces) >= 0.95 * grid_faces


def test_auto_does_not_take_a_pcd_viewpoint_for_a_range_scan(tmp_path):
    # regression: every PCD carries a VIEWPOINT, so "auto" made a range mesh of a closed object
    import scanmesh
    from scanmesh.synthetic import Sphere

    pts, _ = Sphere().sample_surface(3000, seed=2)
    scanmesh.write(tmp_path / "ball.pcd", pts + [3.0, 0.0, 0.0])  # the default VIEWPOINT (the origin) outside it
    cloud = scanmesh.read(tmp_path / "ball.pcd")
    assert cloud.viewpoint is not None
    assert scanmesh.reconstruct(cloud, quiet=True).metadata["method"] == "surface"
    # around the viewpoint the ball is a range image of it (nothing hides): the spherical path
    # takes it (its random samples are no scanner's regular steps: 1% of them are cut off)
    scanmesh.write(tmp_path / "around.pcd", pts)
    mesh = scanmesh.reconstruct(scanmesh.read(tmp_path / "around.pcd"), quiet=True)
    assert mesh.metadata["method"] == "spherical" and mesh.metadata["unreferenced_vertices"] <= 0.01 * len(pts)
    assert scanmesh.quality(mesh).nonmanifold_edges == 0

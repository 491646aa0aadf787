"""Scenes seen from inside, the 360-degree sensors and the truth metrics (scanmesh.synthetic)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scanmesh.geometry import Mesh
from scanmesh.organized import grid_triangles
from scanmesh.synthetic import LineScanner, RayGrid, ScanTruth, SphericalScanner, room, scan_scene, street, tunnel

SCENES = [room(), street(), tunnel()]
IDS = [s.name for s in SCENES]


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _surface_samples(scene, h):
    """Oracle: points on every box face and tube ``h`` apart or closer, from the parameters."""
    out = []
    for lo, hi in scene.boxes:
        for axis in range(3):
            u, v = [a for a in range(3) if a != axis]
            su = np.linspace(lo[u], hi[u], max(2, math.ceil((hi[u] - lo[u]) / h) + 1))
            sv = np.linspace(lo[v], hi[v], max(2, math.ceil((hi[v] - lo[v]) / h) + 1))
            gu, gv = (g.ravel() for g in np.meshgrid(su, sv))
            for level in (lo[axis], hi[axis]):
                p = np.empty((gu.size, 3))
                p[:, u], p[:, v], p[:, axis] = gu, gv, level
                out.append(p)
    for x0, x1, yc, zc, r, z_min in scene.tubes:
        s0 = max(-1.0, (z_min - zc) / r)
        theta = np.linspace(math.asin(s0), math.pi - math.asin(s0), math.ceil(math.pi * r / h) + 1)
        xs = np.linspace(x0, x1, math.ceil((x1 - x0) / h) + 1)
        gx, gt = (g.ravel() for g in np.meshgrid(xs, theta))
        out.append(np.column_stack([gx, yc + r * np.cos(gt), zc + r * np.sin(gt)]))
    return np.concatenate(out)


# ---------------------------------------------------------------- ray casting


def test_axis_rays_from_the_room_sensor_hit_the_walls_in_closed_form():
    scene = room()
    o = scene.sensor_pose[:3, 3]  # (3.3, 1.9, 1.4): no furniture straight along the axes
    d = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], dtype=np.float64)
    t, part = scene.cast(np.tile(o, (6, 1)), d)
    np.testing.assert_allclose(t, [o[0], 6 - o[0], o[1], 4 - o[1], o[2], 3 - o[2]], rtol=0, atol=1e-12)
    assert part.tolist() == [0, 1, 2, 3, 4, 5]
    assert [scene.part_names[k] for k in part] == ["room x-", "room x+", "room y-", "room y+", "room z-", "room z+"]


def test_rays_from_outside_a_box_enter_through_the_face_they_meet():
    scene = room()
    o = np.array([[1.8, 1.0, 0.4], [1.7, 3.15, 2.0], [3.0, 0.25, 1.0]])
    d = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    t, part = scene.cast(o, d)
    np.testing.assert_allclose(t, [2.8 - 1.0, 2.0 - 1.05, 4.6 - 3.0], atol=1e-12)
    assert [scene.part_names[k] for k in part] == ["table y-", "box z+", "cabinet x-"]


def test_tube_rays_from_the_axis_reach_the_radius_or_the_floor():
    scene = tunnel(radius=3.0, length=60.0, axis_height=1.0)
    o = np.array([10.0, 0.0, 1.0])
    up = np.radians([0.0, 30.0, 90.0, 150.0, 180.0])
    d = np.column_stack([np.zeros(5), np.cos(up), np.sin(up)])
    t, part = scene.cast(np.tile(o, (5, 1)), d)
    np.testing.assert_allclose(t, 3.0, atol=1e-12)
    assert set(part.tolist()) == {scene.part_names.index("vault")}
    down = math.radians(20.0)  # the vault would be met below the floor: the floor is met first
    t, part = scene.cast(np.array([o, o, o]), np.array([[0, 0, -1.0], [0, math.cos(down), -math.sin(down)], [1.0, 0, 0]]))
    np.testing.assert_allclose(t[:2], [1.0, 1.0 / math.sin(down)], atol=1e-12)
    assert [scene.part_names[k] for k in part[:2]] == ["floor z+", "floor z+"]
    assert t[2] == math.inf and part[2] == -1  # out through the portal


def test_street_sky_and_ends_hit_nothing():
    scene = street()
    o = np.tile(scene.sensor_pose[:3, 3], (3, 1))
    t, part = scene.cast(o, np.array([[0, 0, 1.0], [1.0, 0, 0.01], [-1.0, 0, 0.01]]))
    assert np.all(np.isinf(t)) and np.all(part == -1)


@pytest.mark.parametrize("scene", SCENES, ids=IDS)
def test_points_from_the_ranges_lie_on_the_surface_and_are_the_first_hits(scene):
    """Against sphere tracing with the exact distance (steps never pass a surface)."""
    rng = np.random.default_rng(7)
    d = _unit(rng.normal(size=(400, 3)))
    o = np.tile(scene.sensor_pose[:3, 3], (len(d), 1))
    t, part = scene.cast(o, d)
    hit = np.isfinite(t)
    assert hit.sum() > 100 and np.all(part[hit] >= 0) and np.all(part[~hit] == -1)
    assert scene.distance(o[hit] + t[hit, None] * d[hit]).max() < 1e-9
    march = np.zeros(len(d))
    for _ in range(3000):
        step = scene.distance(o + march[:, None] * d)
        march = np.where((step > 1e-11) & (march < 500), march + step, march)
    done = (march >= 500) | (scene.distance(o + march[:, None] * d) <= 1e-11)
    assert done.mean() > 0.95
    np.testing.assert_allclose(march[done & hit], t[done & hit], rtol=1e-8, atol=1e-8)
    assert np.all(march[done & ~hit] >= 500)


# ---------------------------------------------------------------- distance


def test_distance_on_known_points():
    r = room()
    assert r.distance([[3.0, 2.0, 1.5], [-1.0, 2.0, 1.5], [0.55, 0.9, 0.4], [3.0, 2.0, 0.0]]).tolist() == pytest.approx(
        [1.25, 1.0, 0.35, 0.0], abs=1e-12)  # the table's corner, the wall, the sofa's back, the floor
    t = tunnel(radius=3.0, length=60.0, axis_height=1.0)
    far = math.hypot(5.0 - math.sqrt(8.0), 3.0)  # to the floor's edge, where the vault ends
    assert t.distance([[10, 0, 1], [10, 0, 3.5], [10, 0, -2], [-4, 0, 4], [10, 5, -3]]).tolist() == pytest.approx(
        [1.0, 0.5, 2.0, 4.0, far], abs=1e-12)


@pytest.mark.parametrize("scene", SCENES, ids=IDS)
def test_distance_against_dense_surface_samples(scene):
    """The exact distance is at most the nearest sample's and within a sample spacing of it."""
    from scipy.spatial import cKDTree

    h = 0.05
    samples = _surface_samples(scene, h)
    lo, hi = samples.min(axis=0), samples.max(axis=0)
    q = np.random.default_rng(3).uniform(lo - 1, hi + 1, size=(2000, 3))
    exact = scene.distance(q)
    brute = cKDTree(samples).query(q)[0]
    assert np.all(exact <= brute + 1e-12)
    assert np.all(brute - exact <= h)


# ---------------------------------------------------------------- sensors


def test_sensor_grids_counts_steps_and_anisotropy():
    tls = SphericalScanner(az_step_deg=1.0, el_step_deg=0.5)
    assert tls.rays().shape == (300, 360)
    meta = tls.metadata()
    assert (meta["sensor"], meta["az_step_deg"], meta["el_step_deg"], meta["anisotropy"]) == ("spherical", 1.0, 0.5, 2.0)
    line = LineScanner(line_step_deg=1.5, point_step_deg=0.1)
    assert line.rays().shape == (1500, 240) and line.metadata()["anisotropy"] == pytest.approx(15.0)
    assert SphericalScanner(2.0, 0.1).metadata()["anisotropy"] == pytest.approx(20.0)
    odd = SphericalScanner(0.7, 0.7)  # 360 / 0.7 is not whole: 514 columns
    assert odd.rays().shape[1] == 514 and odd.metadata()["az_step_deg"] == pytest.approx(360 / 514)
    with pytest.raises(ValueError):
        SphericalScanner(1.0, 1.0, el_min_deg=10.0, el_max_deg=0.0).rays()


def test_organized_grid_rows_are_elevations_and_columns_azimuths():
    scene = street()
    sensor = SphericalScanner(3.0, 2.0)
    cloud = scan_scene(scene, sensor)
    grid, pose = cloud.grid, cloud.viewpoint
    assert grid.shape == (75, 120) and np.array_equal(pose, scene.sensor_pose)
    rows, cols = np.nonzero(grid >= 0)
    assert np.array_equal(grid[rows, cols], np.arange(len(cloud)))  # row-major
    local = (cloud.points[grid[rows, cols]] - pose[:3, 3]) @ pose[:3, :3]
    az = np.degrees(np.arctan2(local[:, 1], local[:, 0]))
    el = np.degrees(np.arcsin(local[:, 2] / np.linalg.norm(local, axis=1)))
    np.testing.assert_allclose(az, -180 + 3.0 * (cols + 0.5), atol=1e-9)
    np.testing.assert_allclose(el, -60 + 2.0 * (rows + 0.5), atol=1e-9)
    assert not np.all(grid >= 0)  # the sky


def test_noise_dropouts_and_range_limit_are_seeded():
    scene, sensor = room(), SphericalScanner(2.0, 2.0)
    clean = scan_scene(scene, sensor)
    a = scan_scene(scene, sensor, noise=0.005, dropout=0.1, seed=4)
    b = scan_scene(scene, sensor, noise=0.005, dropout=0.1, seed=4)
    c = scan_scene(scene, sensor, noise=0.005, dropout=0.1, seed=5)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.grid, b.grid)
    assert not np.array_equal(a.grid, c.grid)
    assert abs(1 - len(a) / len(clean) - 0.1) < 0.02
    both = (a.grid >= 0) & (clean.grid >= 0)
    o = scene.sensor_pose[:3, 3]
    residual = np.linalg.norm(a.points[a.grid[both]] - o, axis=1) - np.linalg.norm(clean.points[clean.grid[both]] - o, axis=1)
    assert abs(residual.std() - 0.005) < 0.0005 and abs(residual.mean()) < 0.0005
    near = scan_scene(scene, sensor, max_range=3.0)
    assert np.linalg.norm(near.points - o, axis=1).max() <= 3.0 and len(near) < len(clean)
    assert a.metadata["noise"] == 0.005 and a.metadata["dropout"] == 0.1 and a.metadata["scene"] == "room"


def test_unorganized_scan_is_the_organized_one_shuffled():
    scene, sensor = tunnel(), LineScanner(6.0, 1.0)
    org = scan_scene(scene, sensor, noise=0.01, dropout=0.05, seed=2)
    flat = scan_scene(scene, sensor, noise=0.01, dropout=0.05, seed=2, organized=False)
    assert flat.grid is None and not flat.metadata["organized"] and np.array_equal(flat.viewpoint, org.viewpoint)
    assert not np.array_equal(flat.points, org.points)
    assert np.array_equal(np.unique(flat.points, axis=0), np.unique(org.points, axis=0))
    again = scan_scene(scene, sensor, noise=0.01, dropout=0.05, seed=2, organized=False)
    assert np.array_equal(flat.points, again.points)


def test_densified_grid_holds_the_scan_rays_and_its_span():
    grid = SphericalScanner(2.0, 1.0).rays()
    dense = grid.densified(3)
    assert dense.shape == (3 * (grid.shape[0] - 1) + 1, 3 * grid.shape[1])
    assert np.all(np.isin(np.round(grid.azimuths_deg, 9), np.round(dense.azimuths_deg, 9)))
    assert dense.elevations_deg[0] == grid.elevations_deg[0] and dense.elevations_deg[-1] == grid.elevations_deg[-1]
    capped = grid.densified(3, max_rays=100_000)
    assert capped.shape[0] * capped.shape[1] <= 101_000


# ---------------------------------------------------------------- metrics


def _perfect_mesh(visible, *, wrap=True):
    """Oracle: the dense samples triangulated through their grid (across the seam when
    ``wrap``), faces spanning two parts (depth jumps, corners) left out."""
    grid = np.asarray(visible.grid)
    faces = grid_triangles(np.hstack([grid, grid[:, :1]]) if wrap else grid)
    part = visible.attributes["part"]
    same = (part[faces[:, 0]] == part[faces[:, 1]]) & (part[faces[:, 1]] == part[faces[:, 2]])
    return Mesh(visible.points, faces[same])


@pytest.fixture(scope="module")
def room_truth():
    return ScanTruth(room(), SphericalScanner(3.0, 3.0))


@pytest.fixture(scope="module")
def vault_truth():
    """The tunnel seen from above -10 degrees: the seam's columns see the vault alone."""
    return ScanTruth(tunnel(), SphericalScanner(3.0, 3.0, el_min_deg=-10.0))


def test_a_perfect_mesh_scores_perfectly(room_truth, vault_truth):
    for truth in (room_truth, vault_truth):
        mesh = _perfect_mesh(truth.visible)
        s = truth.score(mesh)
        assert s.off_truth == 0.0 and s.off_truth_faces == 0 and s.nonmanifold_edges == 0 and s.faces == len(mesh.faces)
        # every sample some face uses is covered: only the lone samples of a part are not
        assert s.coverage >= 1 - s.unreferenced / len(truth.visible) and s.unreferenced < 1e-3 * len(truth.visible)
    assert s.seam_boundary_edges == 0


def test_a_crack_along_the_seam_is_counted(vault_truth):
    visible = vault_truth.visible
    s = vault_truth.score(_perfect_mesh(visible, wrap=False))
    assert s.seam_boundary_edges == 2 * (visible.grid.shape[0] - 1)


def test_a_missing_wall_loses_its_share(room_truth):
    visible = room_truth.visible
    wall = room_truth.scene.part_names.index("room x-")
    mesh = _perfect_mesh(visible)
    part = visible.attributes["part"]
    kept = mesh.faces[part[mesh.faces[:, 0]] != wall]
    used = np.unique(kept)
    remap = np.full(len(mesh.vertices), -1)
    remap[used] = np.arange(len(used))
    s = room_truth.score(Mesh(mesh.vertices[used], remap[kept]))
    share = np.mean(part == wall)
    assert share > 0.03
    assert 1 - s.coverage == pytest.approx(share, abs=0.01)


def test_misses_along_a_silhouette_are_told_from_a_hole_in_a_wall(room_truth):
    """The wall x- of the perfect mesh loses either its faces within 1.4 degrees of another
    part (half the 3-degree step: its rim) or those within 6 degrees of its middle and 4
    degrees from any other part (a hole): the rim's misses all lie at a silhouette, the
    hole's only the perfect mesh's own few (lone samples at part boundaries)."""
    from scipy.spatial import cKDTree

    visible = room_truth.visible
    mesh = _perfect_mesh(visible)
    on = visible.attributes["part"] == room_truth.scene.part_names.index("room x-")
    u = visible.points - visible.viewpoint[:3, 3]
    u /= np.linalg.norm(u, axis=1)[:, None]
    apart = np.degrees(2 * np.arcsin(cKDTree(u[~on]).query(u)[0] / 2))  # to the nearest sample elsewhere
    f = mesh.faces
    middle = u[on].mean(axis=0)
    centre = u[f].mean(axis=1)
    centre /= np.linalg.norm(centre, axis=1)[:, None]
    rim = on[f].all(axis=1) & (apart[f] < 1.4).any(axis=1)
    hole = on[f].all(axis=1) & (np.degrees(np.arccos(np.clip(centre @ (middle / np.linalg.norm(middle)), -1, 1))) < 6) & (apart[f] > 4).all(axis=1)
    assert rim.sum() > 300 and hole.sum() > 200
    at_rim, at_hole = (room_truth.score(Mesh(mesh.vertices, f[~drop])) for drop in (rim, hole))
    assert at_rim.coverage < 0.997 and at_hole.coverage < 0.999
    assert at_rim.misses_at_silhouettes > 0.95 and at_hole.misses_at_silhouettes < 0.4


def test_faces_off_the_truth(room_truth):
    mesh = _perfect_mesh(room_truth.visible)
    o = room_truth.visible.viewpoint[:3, 3]
    pushed = Mesh(o + 1.05 * (mesh.vertices - o), mesh.faces)  # 5% beyond: every face off
    s = room_truth.score(pushed)
    assert s.off_truth > 0.95 and s.coverage < 0.01  # a few pushed towards another surface
    nudged = Mesh(o + 1.01 * (mesh.vertices - o), mesh.faces)  # 1%: within 2% of the range
    assert room_truth.score(nudged).off_truth == 0.0


def test_ray_grid_scans_too():
    grid = RayGrid(np.array([-90.0, 0.0, 90.0, 180.0]), np.array([0.0]))
    cloud = scan_scene(room(), grid, parts=True)
    o = room().sensor_pose[:3, 3]
    np.testing.assert_allclose(np.linalg.norm(cloud.points - o, axis=1), [o[1], 6 - o[0], 4 - o[1], o[0]], atol=1e-12)
    assert cloud.metadata["sensor"] == "ray grid"

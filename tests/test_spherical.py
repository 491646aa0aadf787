"""The 360-degree range path (``reconstruct(method="spherical")``): a box room scanned from
inside (exact truth: ray-box intersections), unorganized and through its grid, isotropic
and anisotropic, with range noise; the seam; auto's choice; hidden points; bad input;
the CLI; the shared E57 pump scan both ways."""

from __future__ import annotations

import numpy as np
import pytest

import scanmesh
from scanmesh.errors import DegenerateInputError
from scanmesh.mesh_topology import boundary_loops
from scanmesh.reconstruction.spherical import surrounds_sensor
from tests.conftest import SHARED_DATA

ROOM = (np.array([-2.0, -1.5, 0.0]), np.array([4.0, 2.5, 3.0]))
CRATE = (np.array([2.0, -0.5, 0.0]), np.array([2.8, 0.5, 0.8]))  # an occluder on the floor
SENSOR = np.array([1.0, 1.2, 1.5])


def _box_exit(origin, directions, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.maximum((lo - origin) / directions, (hi - origin) / directions)
    return np.nanmin(t, axis=1)


def _box_entry(origin, directions, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (lo - origin) / directions, (hi - origin) / directions
    near, far = np.nanmax(np.minimum(a, b), axis=1), np.nanmin(np.maximum(a, b), axis=1)
    return np.where((near <= far) & (near > 0), near, np.inf)


def room_scan(*, az_step=0.5, el_step=0.5, noise=0.002, organized=False, seed=0):
    """A spherical scanner at SENSOR in the box room with the crate: rows = elevation
    -60..+80 degrees (a blind cone below, an open cone above), columns = azimuth over the full turn."""
    az = np.radians(np.arange(-180.0, 180.0, az_step))
    el = np.radians(np.arange(-60.0, 80.0 + el_step / 2, el_step))
    A, E = np.meshgrid(az, el)
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)
    t = np.minimum(_box_exit(SENSOR, d, *ROOM), _box_entry(SENSOR, d, *CRATE))
    rng = np.random.default_rng(seed)
    points = SENSOR + d * (t + rng.normal(0.0, noise, len(t)))[:, None]
    viewpoint = np.eye(4)
    viewpoint[:3, 3] = SENSOR
    if organized:
        return scanmesh.PointCloud(points, grid=np.arange(len(points), dtype=np.int32).reshape(A.shape), viewpoint=viewpoint)
    return scanmesh.PointCloud(points[rng.permutation(len(points))], viewpoint=viewpoint)


def distance_to_room(points):
    """Exact distance to the room's walls or the crate's faces (whichever is nearer)."""
    inside = np.clip(points, *ROOM)
    to_walls = np.min(np.abs(np.concatenate([inside - ROOM[0], ROOM[1] - inside], axis=1)), axis=1)
    outside = np.linalg.norm(points - np.clip(points, *CRATE), axis=1)
    in_crate = np.all((points >= CRATE[0]) & (points <= CRATE[1]), axis=1)
    crate_faces = np.min(np.abs(np.concatenate([points - CRATE[0], CRATE[1] - points], axis=1)), axis=1)
    return np.minimum(to_walls, np.where(in_crate, crate_faces, outside))


def seam_boundary_edges(mesh) -> int:
    """Boundary edges crossing the azimuth seam (+-180 degrees about the sensor), beyond the
    one crossing of each loop that goes round the sensor (the blind cone's, the zenith's)."""
    az = np.degrees(np.arctan2(*(mesh.vertices - SENSOR)[:, [1, 0]].T))
    crossing = 0
    for loop in boundary_loops(mesh.faces):
        step = az[np.roll(loop, -1)] - az[loop]
        winding = round(float(np.sum((step + 180.0) % 360.0 - 180.0)) / 360.0)
        crossing += int(np.count_nonzero(np.abs(step) > 180.0)) - abs(winding)
    return crossing


@pytest.mark.parametrize("organized", [False, True], ids=["unorganized", "grid"])
@pytest.mark.parametrize("steps", [(0.5, 0.5), (2.0, 0.2)], ids=["1:1", "1:10"])
def test_room_from_inside(organized, steps):
    cloud = room_scan(az_step=steps[0], el_step=steps[1], organized=organized)
    mesh = scanmesh.reconstruct(cloud, quiet=True)  # auto
    assert mesh.metadata["method"] == "spherical"
    assert mesh.metadata["connectivity"] == ("grid" if organized else "sphere")
    q = scanmesh.quality(mesh)
    assert q.nonmanifold_edges == 0 and q.nonmanifold_vertices <= 3
    assert seam_boundary_edges(mesh) == 0
    # the open loops: the blind cone below the sensor, the crate's shadow on the floor and
    # wall, the open cone above; no pinholes in the walls
    assert q.boundary_loops <= 12
    assert mesh.metadata["unreferenced_vertices"] <= 0.001 * len(cloud.points)
    tri = mesh.vertices[mesh.faces]
    centroid = tri.mean(axis=1)
    off = distance_to_room(centroid) > 0.02 * np.linalg.norm(centroid - SENSOR, axis=1)
    assert off.mean() < 0.005
    if organized:
        assert mesh.metadata["wrapped"]


def test_a_random_sampling_keeps_its_points_and_its_walls():
    # 60k directions drawn at random (no scan lines): close pairs used to shrink their points'
    # steps; measured 0.98% of the points carved off and 77.3% of the room covered within
    # 1 cm before the ring median, 0.02% and 87.7% after (200k points: 0.93% / 88.6%, then
    # 0.02% / 94.3%); 0.19% and 84.5% once the fans hanging by one point are dropped (2,564
    # faces: the long-edge rule, made for scanners' lines, leaves this sampling ragged); 85.0%
    # with the faces it alone cut, no longer than a line step, put back where they join fans
    # meeting at a point (62 faces; 90.4% at 2.5 line steps, which the tunnel does not allow)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(60_000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    d = d[np.degrees(np.arcsin(d[:, 2])) > -60.0]  # the tripod's blind cone
    t = np.minimum(_box_exit(SENSOR, d, *ROOM), _box_entry(SENSOR, d, *CRATE))
    points = SENSOR + d * (t + rng.normal(0.0, 0.002, len(t)))[:, None]
    mesh = scanmesh.reconstruct(points, method="spherical", sensor=SENSOR, quiet=True)
    assert mesh.metadata["unreferenced_vertices"] <= 0.0025 * len(points)
    truth_dirs = rng.normal(size=(200_000, 3))
    truth_dirs /= np.linalg.norm(truth_dirs, axis=1)[:, None]
    truth_dirs = truth_dirs[np.degrees(np.arcsin(truth_dirs[:, 2])) > -58.0]
    truth = SENSOR + truth_dirs * np.minimum(_box_exit(SENSOR, truth_dirs, *ROOM), _box_entry(SENSOR, truth_dirs, *CRATE))[:, None]
    from scanmesh.synthetic.truth import coverage

    assert coverage(mesh, truth, tolerance=0.01) > 0.83


def test_noise_estimate_and_noisy_grazing_walls():
    """Range noise of the order of the step times the range (5 mm at 0.2 degrees, 1.5-4 m)
    would tip grazing faces past 80 degrees; the depth-jump rule knows the noise."""
    cloud = room_scan(az_step=1.0, el_step=0.2, noise=0.005)
    mesh = scanmesh.reconstruct(cloud, method="spherical", quiet=True)
    assert mesh.metadata["range_noise"] == pytest.approx(0.005, rel=0.1)
    assert mesh.metadata["unreferenced_vertices"] <= 0.001 * len(cloud.points)
    assert scanmesh.quality(mesh).boundary_loops <= 12


def test_the_crate_is_cut_from_the_wall_behind_it():
    """The occlusion edges: no face joins the crate's top to the floor or wall behind it."""
    cloud = room_scan(az_step=0.5, el_step=0.5, noise=0.0)
    mesh = scanmesh.reconstruct(cloud, method="spherical", quiet=True)
    assert mesh.metadata["carved"]["depth_jump"] > 0
    r = np.linalg.norm(mesh.vertices - SENSOR, axis=1)[mesh.faces]
    assert (np.ptp(r, axis=1) / r.min(axis=1)).max() < 0.1


@pytest.mark.parametrize("organized", [False, True], ids=["unorganized", "grid"])
def test_a_facade_is_cut_from_the_wall_seen_through_a_gap(organized):
    """A line scanner (lines 2.25 degrees apart) in the synthetic street: a facade and the
    side wall seen through the gap beside it differ in range by a ratio of about 1.17 over
    one line step, which the depth-jump rule reads as an 81-degree surface; the range-step
    rule cuts them (0.56% / 0.61% of the faces off the truth before it, 0.00% / 0.03% after)."""
    from scanmesh.synthetic import LineScanner, scan_scene, street
    from scanmesh.synthetic.truth import off_truth_faces

    scene = street()
    cloud = scan_scene(scene, LineScanner(2.25, 0.15), noise=0.005, dropout=0.01, max_range=30.0, organized=organized, seed=0)
    mesh = scanmesh.reconstruct(cloud, method="spherical", quiet=True)
    assert mesh.metadata["carved"]["range_step"] > 0
    assert off_truth_faces(mesh, scene, cloud.viewpoint[:3, 3]).mean() < 0.001
    assert mesh.metadata["unreferenced_vertices"] <= 0.001 * len(cloud.points)
    assert scanmesh.quality(mesh).nonmanifold_edges == 0


@pytest.mark.parametrize("grid", [False, True], ids=["unorganized", "grid"])
def test_nothing_is_hidden_in_a_tunnel_and_the_range_step_rule_cuts_next_to_nothing(grid):
    """Seen from inside, the tunnel's floor and vault hide nothing: every range_step carve
    there is a false one (the line scan lost 111 and 38 faces before the 5% step floor, 6
    and 2 after; the 2 x 0.5-degree scan 70, then 56: creases seen at a grazing angle)."""
    from scanmesh.synthetic import LineScanner, SphericalScanner, scan_scene, tunnel

    for sensor in (LineScanner(2.25, 0.15), SphericalScanner(2.0, 0.5)):
        cloud = scan_scene(tunnel(), sensor, noise=0.005, dropout=0.01, max_range=30.0, organized=grid, seed=0)
        mesh = scanmesh.reconstruct(cloud, method="spherical", quiet=True)
        assert mesh.metadata["carved"]["range_step"] <= 1e-3 * mesh.metadata["faces_before"], sensor


def _off_the_room(points):
    """Exact distance to the room's walls or the crate's faces, for points inside the room or out."""
    return distance_to_room(points) + np.linalg.norm(points - np.clip(points, *ROOM), axis=1)


def _on_faces(mesh):
    """Four points on each face (its centroid and three nearer its corners)."""
    w = np.array([[1, 1, 1], [3, 1, 1], [1, 3, 1], [1, 1, 3]]) / np.array([[3], [5], [5], [5]])
    return np.einsum("kj,fjd->fkd", w, mesh.vertices[mesh.faces]).reshape(-1, 3)


@pytest.mark.parametrize("organized", [False, True], ids=["unorganized", "grid"])
def test_faces_across_a_crease_are_split_at_its_corner(organized):
    """Lines 3 degrees apart, points 0.3 degrees apart along them: a face between the last
    line on one wall and the first on the next cuts the corner of the room (or the crate)
    by up to half its width. The corner of the planes on the edge's two sides is added and
    the faces are split there."""
    cloud = room_scan(az_step=3.0, el_step=0.3, noise=0.002, organized=organized)
    plain = scanmesh.reconstruct(cloud, method="spherical", quiet=True, creases=False)
    split = scanmesh.reconstruct(cloud, method="spherical", quiet=True)
    n = len(cloud.points)
    corners = split.vertices[n:]
    assert split.metadata["creases"] == len(corners) > 1000 and plain.metadata["creases"] == 0
    assert np.array_equal(split.vertices[:n], cloud.points)
    off = _off_the_room(corners)  # the range noise is 2 mm; measured: median 1.4-1.6 mm, 95% 6.6-6.9, 99% 13-15
    assert np.median(off) < 0.003 and np.percentile(off, 95) < 0.01 and np.percentile(off, 99) < 0.02
    far = [np.mean(_off_the_room(_on_faces(m)) > 0.01) for m in (plain, split)]
    assert far[1] < 0.2 * far[0], far  # measured: 1.0% of the points on faces more than 1 cm off, then 0.16%
    q = scanmesh.quality(split)
    assert q.nonmanifold_edges == q.nonmanifold_vertices == 0
    assert len(boundary_loops(split.faces)) == len(boundary_loops(plain.faces))  # a split rim edge is two


@pytest.mark.parametrize("cuts", [(0,), (1,), (2,), (0, 1), (1, 2), (2, 0), (0, 1, 2)])
def test_a_face_split_on_one_two_or_three_edges_is_tiled_by_faces_turned_like_it(cuts):
    """Face (0, 1, 2) with new points 3, 4, 5 at the middles of its edges 0-1, 1-2, 2-0."""
    from scanmesh.reconstruction.spherical_kernels import split_faces

    xyz = np.array([[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [0.5, 1.5, 1.0]])
    xyz = np.concatenate([xyz, (xyz + np.roll(xyz, -1, axis=0)) / 2])
    split = np.full((1, 3), -1, np.int64)
    for q in cuts:
        split[0, q] = 3 + q
    out = np.empty((4, 3), np.int64)
    m = split_faces(np.array([[0, 1, 2]]), split, xyz, out)
    assert m == len(cuts) + 1
    a, b, c = (xyz[out[:m, k]] for k in range(3))
    z = np.cross(b - a, c - a)[:, 2]  # twice the signed area, seen from +z
    assert (z > 0).all() and np.isclose(z.sum(), np.cross(xyz[1] - xyz[0], xyz[2] - xyz[0])[2])
    assert set(out[:m].ravel()) == {0, 1, 2, *(3 + q for q in cuts)}


@pytest.mark.parametrize("seed", range(3))
def test_no_plane_is_cut_by_the_range_step_rule_at_any_angle(seed):
    """The ground seen from a tilted sensor, from straight below to grazing at 30 m, with
    5 mm noise, by terrestrial and line scanners from 1:1 to 1:15, organized or not: the
    inverse range of a plane is linear in the direction, so no edge of it is a step."""
    from scipy.spatial.transform import Rotation

    from scanmesh.synthetic import LineScanner, SphericalScanner, scan_scene
    from scanmesh.synthetic.scenes import Scene

    ground = Scene("ground", np.array([[[-100.0, -100.0, 0.0], [100.0, 100.0, 0.0]]]), ("ground",), np.zeros((0, 6)), (), np.eye(4))
    rng = np.random.default_rng(seed)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("xyz", [rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(0, 360)], degrees=True).as_matrix()
    pose[:3, 3] = (0.0, 0.0, 1.5)
    for sensor in (SphericalScanner(2.0, 2.0), SphericalScanner(2.0, 0.5), LineScanner(4.5, 0.3)):
        for organized in (False, True):
            cloud = scan_scene(ground, sensor, pose, noise=0.005, dropout=0.01, max_range=30.0, organized=organized, seed=seed)
            mesh = scanmesh.reconstruct(cloud, method="spherical", quiet=True)
            assert mesh.metadata["carved"]["range_step"] == 0, (sensor, organized)
            assert mesh.metadata["creases"] <= 5e-4 * len(mesh.faces), (sensor, organized)


def test_grid_dropouts_are_bridged():
    """1% of the returns missing at random: the grid's own faces leave a diamond open around
    each; bridged, the grid path's boundary is about the unorganized path's (when bridging
    came in: 3,217 boundary edges against 921 before, 1,234 after; coverage 98.2% -> 99.0%.
    Now 608 of which 189 around the zenith, against 375)."""
    from scanmesh.synthetic import SphericalScanner, room, scan_scene

    options = dict(noise=0.005, dropout=0.01, max_range=30.0, seed=0)
    organized = scan_scene(room(), SphericalScanner(2.0, 2.0), **options)
    unorganized = scan_scene(room(), SphericalScanner(2.0, 2.0), organized=False, **options)
    grid = scanmesh.reconstruct(organized, method="spherical", quiet=True)
    sphere = scanmesh.reconstruct(unorganized, method="spherical", quiet=True)
    assert grid.metadata["connectivity"] == "grid"
    qg, qs = scanmesh.quality(grid), scanmesh.quality(sphere)
    assert qg.nonmanifold_edges == 0
    # points where two carved fans touched: 12 before the bridging, 2 after it, 0 once the
    # fans hanging by one point are dropped; the unorganized scan's 2, at the zenith, are
    # gone since the cut chords of its cap are put back
    assert qg.nonmanifold_vertices == 0 and qs.nonmanifold_vertices == 0
    assert sphere.metadata["rejoined"] > 0
    # the grid has no faces over the zenith's cap, inside its last row: leave that loop out
    up = grid.vertices - grid.metadata["sensor"]
    high = np.degrees(np.arctan2(up[:, 2], np.hypot(up[:, 0], up[:, 1]))) > 88.5
    zenith = sum(len(loop) for loop in boundary_loops(grid.faces) if high[loop].mean() > 0.5)
    assert 180 <= zenith <= 200  # the last row's 180 edges (2-degree steps), a few dropouts in it
    assert qg.boundary_edges - zenith <= 1.5 * qs.boundary_edges
    assert grid.metadata["unreferenced_vertices"] <= 0.001 * len(organized.points)


@pytest.mark.parametrize("noise", [0.0, 0.005])
def test_the_faces_do_not_depend_on_the_order_of_the_points(noise):
    """Unorganized points are taken in Morton order on the sphere and the faces given back
    in the input's numbering: a shuffled cloud gives the same faces, relabelled."""
    from scanmesh.synthetic import LineScanner, room, scan_scene

    cloud = scan_scene(room(), LineScanner(4.5, 0.3), noise=noise, dropout=0.01, organized=False, seed=0)
    shuffle = np.random.default_rng(1).permutation(len(cloud.points))
    mesh = scanmesh.reconstruct(cloud, method="spherical", quiet=True)
    again = scanmesh.reconstruct(cloud.with_(points=cloud.points[shuffle]), method="spherical", quiet=True)
    n = len(cloud.points)
    assert np.array_equal(mesh.vertices[:n], cloud.points) and np.array_equal(again.vertices[:n], cloud.points[shuffle])
    assert mesh.metadata["creases"] == again.metadata["creases"] > 0
    rows = [{tuple(sorted(map(tuple, m.vertices[f]))) for f in m.faces} for m in (mesh, again)]
    assert len(rows[0]) == len(mesh.faces) and rows[0] == rows[1]
    assert mesh.metadata["carved"] == again.metadata["carved"]


def test_dropouts_on_the_seam_columns_are_bridged_too():
    """Isolated cells missing from the first, the last and a middle column of a grid that
    goes once around: each diamond is closed, so the boundary is the intact grid's."""
    cloud = room_scan(az_step=2.0, el_step=2.0, noise=0.0, organized=True)
    intact = scanmesh.reconstruct(cloud, method="spherical", quiet=True)
    grid = cloud.grid.copy()
    rows, width = grid.shape
    for row, column in ((rows // 3, 0), (rows // 2, width - 1), (2 * rows // 3, width // 2)):
        grid[row, column] = -1
    holed = scanmesh.reconstruct(cloud.with_(grid=grid), method="spherical", quiet=True)
    assert holed.metadata["wrapped"] and holed.metadata["bridged"] == 6
    assert scanmesh.quality(holed).boundary_edges == scanmesh.quality(intact).boundary_edges


def test_a_face_hanging_by_one_point_is_dropped_and_what_hung_on_it_stays():
    """A fan of six faces about point 0; face A meets it at point 0 only; face B shares an
    edge with A alone. A is dropped (a one-face fan beside a six-face one); B then meets
    nothing and stays."""
    from scanmesh.reconstruction.spherical import _hanging_faces

    fan = [(0, k, k % 6 + 1) for k in range(1, 7)]
    faces = np.array(fan + [(0, 7, 8), (7, 9, 8)])
    assert _hanging_faces(faces, 10).tolist() == [False] * 6 + [True, False]


@pytest.mark.parametrize("restorable", [True, False])
def test_carved_faces_that_join_two_fans_at_a_point_are_put_back(restorable):
    """Six faces about point 0 with faces 1 and 4 carved: 0 is in two fans. Putting face 1
    back joins them (then face 4 has nothing to join and stays carved); faces carved for
    another reason than their length are never put back."""
    from scanmesh.reconstruction.spherical import _rejoined

    faces = np.array([(0, k, k % 6 + 1) for k in range(1, 7)])
    drop = np.isin(np.arange(6), [1, 4])
    back = _rejoined(faces, drop, np.full(6, restorable), 7)
    assert back.tolist() == ([False, True, False, False, False, False] if restorable else [False] * 6)


@pytest.mark.parametrize("sensor", ["tls", "line"])
def test_the_cap_at_the_zenith_is_closed_without_a_pinch(sensor):
    """Coarse unorganized scans: the last scan line about the zenith is a small circle whose
    cap the long-edge rule used to cut in part, leaving fans joined at a point (2 points at
    2 x 2 and 4 x 1 degrees, 1 for the line scanner)."""
    from scanmesh.reconstruction.spherical import reconstruct_spherical
    from scanmesh.synthetic import LineScanner, SphericalScanner, room, scan_scene

    scanner = SphericalScanner(4.0, 1.0) if sensor == "tls" else LineScanner(4.5, 0.3)
    cloud = scan_scene(room(), scanner, noise=0.005, dropout=0.01, max_range=30.0, seed=0, organized=False)
    mesh = reconstruct_spherical(cloud, creases=False)
    q = scanmesh.quality(mesh)
    assert q.nonmanifold_edges == q.nonmanifold_vertices == 0
    meta = mesh.metadata
    assert meta["rejoined"] > 0
    assert meta["faces_before"] - sum(meta["carved"].values()) == meta["faces_after"]  # faces put back not counted as carved
    if sensor == "tls":  # the terrestrial scan's last line stops 0.5 degrees short of the zenith: a face now spans it
        tri = mesh.vertices[mesh.faces] - cloud.viewpoint[:3, 3]
        x, y = tri[..., 0], tri[..., 1]
        turns = [x[:, k] * y[:, (k + 1) % 3] - y[:, k] * x[:, (k + 1) % 3] for k in range(3)]
        over = (tri[..., 2] > 0).all(axis=1) & (np.sign(turns[0]) == np.sign(turns[1])) & (np.sign(turns[1]) == np.sign(turns[2]))
        assert np.count_nonzero(over) == 1


def test_only_faces_cut_for_their_length_alone_and_short_may_be_put_back():
    """Faces 0-2 are cut by the long-edge rule, face 1 by the depth rule too, face 2 has an
    edge of two line steps: only face 0 may come back."""
    from scanmesh.reconstruction.spherical import _restorable

    step = np.radians(1.0)
    angles = np.array([0.0, 0.8, 2.0]) * step
    d = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(3)])
    d = np.vstack([d, [np.cos(0.5 * step), 0.0, np.sin(0.5 * step)]])
    faces = np.array([[0, 1, 3], [0, 1, 3], [0, 2, 3]])
    reasons = {"long_edge": np.array([True, True, True]), "depth_jump": np.array([False, True, False]), "range_step": np.zeros(3, bool)}
    assert _restorable(reasons, d, faces, np.full(4, step)).tolist() == [True, False, False]


def test_points_on_one_ray_keep_the_first_surface():
    cloud = room_scan(az_step=2.0, el_step=2.0, noise=0.0)
    behind = SENSOR + 1.5 * (cloud.points[:5] - SENSOR)  # the same directions, farther
    doubled = cloud.with_(points=np.concatenate([cloud.points, behind]))
    mesh = scanmesh.reconstruct(doubled, method="spherical", quiet=True)
    assert mesh.metadata["hidden"] == 5
    used = np.zeros(len(mesh.vertices), bool)
    used[mesh.faces.ravel()] = True
    n = len(doubled.points)
    assert not used[n - 5 : n].any() and used[:5].all()


def test_auto_leaves_other_clouds_to_their_paths():
    # a closed object seen from just outside: spans more than 80 degrees, but its back hides behind its front
    from scanmesh.synthetic import Sphere

    rng = np.random.default_rng(1)
    u = rng.normal(size=(20_000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    viewpoint = np.eye(4)
    viewpoint[:3, 3] = [0.0, 0.0, 1.05]
    assert not surrounds_sensor(scanmesh.PointCloud(u, viewpoint=viewpoint))
    assert scanmesh.reconstruct(scanmesh.PointCloud(u, viewpoint=viewpoint), quiet=True).metadata["method"] == "surface"
    # a closed model seen from its centroid, its limbs hiding one another (15.7% of its points)
    bunny = SHARED_DATA / "bunny" / "reconstruction" / "bun_zipper.ply"
    if bunny.exists():
        points = scanmesh.read(bunny).points
        viewpoint = np.eye(4)
        viewpoint[:3, 3] = points.mean(axis=0)
        assert not surrounds_sensor(scanmesh.PointCloud(points, viewpoint=viewpoint))
    # a narrow-field scan (a depth camera) stays on the planar range path
    scan = scanmesh.synthetic.scan(Sphere(), scanmesh.synthetic.look_at([0, 0, 3.0], [0, 0, 0]),
                                   scanmesh.synthetic.PinholeCamera(64, 48, 60.0))
    assert not surrounds_sensor(scan.cloud)
    assert scanmesh.reconstruct(scan.cloud, quiet=True).metadata["method"] == "range"
    # no viewpoint, no spherical path
    assert not surrounds_sensor(scanmesh.PointCloud(room_scan(az_step=4, el_step=4).points))


def test_bad_input():
    cloud = room_scan(az_step=4, el_step=4)
    with pytest.raises(DegenerateInputError, match="sensor position is unknown"):
        scanmesh.reconstruct(scanmesh.PointCloud(cloud.points), method="spherical")
    with pytest.raises(ValueError, match="sensor must be 3"):
        scanmesh.reconstruct(cloud, method="spherical", sensor=(1.0, 2.0))
    with pytest.raises(ValueError, match="max_view_angle_deg"):
        scanmesh.reconstruct(cloud, method="spherical", max_view_angle_deg=90)
    with pytest.raises(DegenerateInputError, match="4"):
        scanmesh.reconstruct(scanmesh.PointCloud(np.eye(3)), method="spherical", sensor=(0.0, 0.0, 0.0))
    el = np.radians(np.arange(-60.0, 90.0, 1.0))  # one line of a line scanner: its directions span a plane
    line = 3.0 * np.stack([np.cos(el), np.zeros_like(el), np.sin(el)], axis=1)
    with pytest.raises(DegenerateInputError, match="one plane through it"):
        scanmesh.reconstruct(line, method="spherical", sensor=(0.0, 0.0, 0.0))
    # a sensor given by hand equals the viewpoint's
    by_hand = scanmesh.reconstruct(scanmesh.PointCloud(cloud.points), method="spherical", sensor=SENSOR, quiet=True)
    np.testing.assert_array_equal(by_hand.faces, scanmesh.reconstruct(cloud, method="spherical", quiet=True).faces)


def test_cli_sensor_and_method(tmp_path, capsys):
    from scanmesh.cli.main import main

    cloud = room_scan(az_step=2.0, el_step=2.0)
    scanmesh.write(tmp_path / "room.ply", cloud.points)  # PLY: no viewpoint
    out = tmp_path / "mesh.ply"
    assert main(["reconstruct", str(tmp_path / "room.ply"), "-o", str(out), "--sensor", ",".join(map(str, SENSOR))]) == 0
    assert "(spherical)" in capsys.readouterr().out
    for bad in ("1,2", "1,2,nan", "a,b,c"):
        assert main(["reconstruct", str(tmp_path / "room.ply"), "-o", str(out), "--sensor", bad]) == 1
        assert capsys.readouterr().err.strip().count("\n") == 0
    assert main(["reconstruct", str(tmp_path / "room.ply"), "-o", str(out), "--method", "spherical"]) == 1
    assert "--sensor" in capsys.readouterr().err


PUMP = SHARED_DATA / "e57_pump" / "pumpAVisualReferenceImage.e57"


@pytest.mark.skipif(not PUMP.exists(), reason=f"shared data absent: {PUMP}")
def test_pump_through_its_grid_and_unorganized_agree():
    """Issue 19's goal on the shared E57 scan: each mesh covers 98% of the other within one spacing."""
    pytest.importorskip("pye57", reason="E57 needs pye57")
    from scipy.spatial import cKDTree

    from scanmesh.metrics.distance import point_to_mesh_distance

    cloud = scanmesh.read(PUMP)
    grid = scanmesh.reconstruct(cloud, method="spherical", quiet=True)
    loose = scanmesh.reconstruct(cloud.with_(grid=None), method="spherical", quiet=True)
    assert grid.metadata["connectivity"] == "grid" and loose.metadata["connectivity"] == "sphere"
    spacing = float(np.median(cKDTree(cloud.points).query(cloud.points, k=2)[0][:, 1]))
    for a, b in ((grid, loose), (loose, grid)):
        assert scanmesh.quality(a).nonmanifold_edges == 0
        distance = point_to_mesh_distance(a.vertices[a.faces].mean(axis=1), b)[0]
        assert np.mean(distance <= spacing) >= 0.98
        assert a.metadata["unreferenced_vertices"] <= 0.01 * len(cloud.points)


def test_cli_several_scans_from_inside_meshed_each_and_merged(tmp_path, capsys):
    """Two stations in a room, as one E57 site: each scan is meshed on its sphere, overlapping
    faces go to the nearer station, and the merged mesh covers both stations' views."""
    pytest.importorskip("pye57", reason="E57 needs pye57")
    from scanmesh.cli.main import main
    from scanmesh.synthetic import scenes, sensors, truth

    scene = scenes.room()
    sensor = sensors.SphericalScanner(az_step_deg=1.0, el_step_deg=1.0)
    first = scene.sensor_pose
    second = scenes.sensor_pose(first[:3, 3] + np.array([2.0, 0.8, 0.0]), yaw_deg=30.0)
    clouds = [sensors.scan_scene(scene, sensor, pose, noise=0.002, seed=k) for k, pose in enumerate((first, second))]
    scanmesh.write_scans(tmp_path / "site.e57", clouds)
    assert main(["reconstruct", str(tmp_path / "site.e57"), "-o", str(tmp_path / "site.ply")]) == 0
    assert "meshed on their sensors' spheres and merged" in capsys.readouterr().out
    mesh = scanmesh.read(tmp_path / "site.ply")
    for pose in (first, second):
        score = truth.ScanTruth(scene, sensor, pose).score(mesh)
        assert score.coverage >= 0.98 and score.off_truth < 0.005 and score.nonmanifold_edges == 0
    # the overlap went to one station or the other, not to both: far fewer faces than the two scans'
    alone = [scanmesh.reconstruct(c, quiet=True) for c in clouds]
    assert len(mesh.faces) < 0.8 * sum(len(m.faces) for m in alone)

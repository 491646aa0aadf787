"""Clouds that store every point twice (issue "Every point stored twice"): spacing, normals,
thresholds and voxel sizes come from the distinct points, so a doubled copy of every shared
scan gives what the scan itself gives.

A doubled copy is the scan's points indexed by ``idx (2n,)``: "repeated" is the scan then
the scan again (the first occurrences are the scan itself, in order), "shuffled" the same
2n rows in a fixed random order. Where a result depends on the input order even without
duplicates (k-nearest-neighbour ties, the surface reconstruction, splat drawing order), a
shuffled copy is compared with the scan taken in its first-occurrence order.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import scanmesh
from scanmesh.cli import info as info_verb
from scanmesh.cli import main as cli_main
from scanmesh.distinct import first_occurrences, sorted_unique
from scanmesh.geometry import PointCloud
from scanmesh.io.conf import read_conf
from scanmesh.normals import estimate_normals, orient_normals
from scanmesh.reconstruction.merge import _spacing as merge_spacing
from scanmesh.reconstruction.range_scan import _depth_steps, reconstruct_range, view_frame
from scanmesh.rendering import local_frames
from scanmesh.report.meshdata import cluster_decimate
from scanmesh.transforms import invert_rigid, rotation_angle_deg

# name: (path under shared/data, every how many points kept; 1 = all)
CLOUDS = {
    "bun000": ("bunny/scans/bun000.ply", 1),
    "bun045": ("bunny/scans/bun045.ply", 1),
    "bun0": ("pcl_bunny/bun0.pcd", 1),
    "bun4": ("pcl_bunny/bun4.pcd", 1),
    "capture0001": ("kinect_pairwise/capture0001.pcd", 8),
    "capture0002": ("kinect_pairwise/capture0002.pcd", 8),
    "samp11-utm": ("lidar_terrain/samp11-utm.pcd", 1),
    "samp11-utm-ground": ("lidar_terrain/samp11-utm-ground.pcd", 1),
    "horse": ("horse/horse.ply", 2),
    "igea": ("igea/igea.ply", 4),
    "dragon_small": ("dragon/dragon_small.obj", 1),
}
DOUBLINGS = ("repeated", "shuffled")

# pose agreement asked of alignments on doubled copies, and of forward-then-backward
# registrations (degrees; spacings of the target's distinct points)
SAME_POSE = (0.01, 0.01)
ROUND_TRIP = (0.05, 0.1)


@functools.cache
def _read(path: str):
    return scanmesh.read(path)


def _points(shared_data, name: str) -> np.ndarray:
    rel, step = CLOUDS[name]
    return _read(str(shared_data / rel)).points[::step]


def _doubled(n: int, doubling: str, seed: int = 0) -> np.ndarray:
    """``idx (2n,) int64``: every index of ``0 .. n-1`` twice, in the order ``doubling`` names."""
    idx = np.arange(2 * n) % n
    return idx if doubling == "repeated" else idx[np.random.default_rng(seed).permutation(2 * n)]


def _first_order(points: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The indices into ``points`` of the distinct points of ``points[idx]``, first occurrences in order."""
    return idx[first_occurrences(points[idx])[0]]


def _doubled_cloud(cloud: PointCloud, idx: np.ndarray) -> PointCloud:
    """``cloud`` with its points taken by ``idx``; normals, viewpoint along, its grid (if any)
    pointing at the first occurrence of each point."""
    grid = None
    if cloud.grid is not None:
        first = np.empty(len(cloud), np.int64)
        first[idx[::-1]] = np.arange(len(idx))[::-1]
        grid = np.where(cloud.grid >= 0, first[np.maximum(cloud.grid, 0)], -1)
    normals = None if cloud.normals is None else cloud.normals[idx]
    return PointCloud(cloud.points[idx], normals=normals, viewpoint=cloud.viewpoint, grid=grid, metadata=cloud.metadata)


def _spacing(points: np.ndarray) -> float:
    return info_verb.spacing_stats(points)["spacing_median"]


def _pose_error(A: np.ndarray, B: np.ndarray, spacing: float) -> tuple[float, float]:
    """``(degrees, spacings)`` between two rigid poses."""
    E = invert_rigid(A) @ B
    return rotation_angle_deg(E), float(np.linalg.norm(E[:3, 3])) / spacing


def _assert_same_pose(A, B, spacing, bound=SAME_POSE, what="pose"):
    degrees, spacings = _pose_error(A, B, spacing)
    assert degrees < bound[0] and spacings < bound[1], (
        f"{what}: {degrees:.4g} degrees, {spacings:.4g} spacings apart (bound {bound[0]} degrees, {bound[1]} spacings)")


@pytest.fixture(scope="module")
def pcd_files(shared_data, tmp_path_factory):
    """The PCL bunny pair written through scanmesh's PCD writer, ``{"doubled": {name: path},
    "original": {name: path}}``, same file names: bun0 repeated, bun4 shuffled; the originals
    in the doubled files' first-occurrence order and with the same header (the writer gives
    bun4, whose v.5 header has none, an identity VIEWPOINT like bun0's)."""
    out = {}
    for kind in ("doubled", "original"):
        folder = tmp_path_factory.mktemp(kind)
        out[kind] = {}
        for name, doubling in (("bun0", "repeated"), ("bun4", "shuffled")):
            cloud = _read(str(shared_data / CLOUDS[name][0]))
            idx = _doubled(len(cloud), doubling)
            path = folder / f"{name}.pcd"
            scanmesh.write(path, _doubled_cloud(cloud, idx if kind == "doubled" else _first_order(cloud.points, idx)))
            out[kind][name] = path
    return out


# ---------------------------------------------------------------- info


@pytest.mark.parametrize("name", sorted(CLOUDS))
def test_info_counts_the_duplicates_and_keeps_the_spacing(shared_data, name):
    P = _points(shared_data, name)
    own = info_verb.spacing_stats(P)
    twice = info_verb.spacing_stats(P[_doubled(len(P), "shuffled")])
    assert twice["duplicates"] == len(P) + own["duplicates"]
    assert twice["spacing_median"] == own["spacing_median"] > 0
    assert twice["spacing_p95"] == own["spacing_p95"]


def test_info_cli_reports_the_doubled_pcd(pcd_files, shared_data, capsys):
    assert cli_main.main(["info", str(pcd_files["doubled"]["bun0"]), "--json"]) == 0
    import json

    got = json.loads(capsys.readouterr().out)
    assert got["points"] == 2 * 397 and got["duplicates"] == 397
    assert got["spacing_median"] == _spacing(_points(shared_data, "bun0"))
    assert cli_main.main(["info", str(pcd_files["doubled"]["bun4"])]) == 0
    assert "361 exact duplicate points" in capsys.readouterr().out


def test_pcd_files_read_back_exactly(pcd_files, shared_data):
    for name, doubling in (("bun0", "repeated"), ("bun4", "shuffled")):
        P = _points(shared_data, name)
        idx = _doubled(len(P), doubling)
        assert np.array_equal(scanmesh.read(pcd_files["doubled"][name]).points, P[idx])
        assert np.array_equal(scanmesh.read(pcd_files["original"][name]).points, P[_first_order(P, idx)])


# ---------------------------------------------------------------- normals


@pytest.mark.parametrize("doubling", DOUBLINGS)
@pytest.mark.parametrize("name", sorted(CLOUDS))
def test_normals_come_from_distinct_neighbours(shared_data, name, doubling):
    P = _points(shared_data, name)
    idx = _doubled(len(P), doubling)
    N = estimate_normals(P[idx])
    first, slot = first_occurrences(P[idx])
    assert np.array_equal(N, N[first][slot])  # every copy has its first occurrence's normal
    # repeated: the first occurrences are the scan itself (less its own duplicates), in order
    assert np.array_equal(N[first], estimate_normals(P[_first_order(P, idx)]))


def test_normals_with_a_tree_given(shared_data):
    from scipy.spatial import cKDTree

    P = _points(shared_data, "bun4")
    D = P[_doubled(len(P), "repeated")]
    assert np.array_equal(estimate_normals(D, tree=cKDTree(D)), estimate_normals(P)[np.arange(len(D)) % len(P)])


def test_normals_of_fewer_than_three_distinct_points_fail():
    with pytest.raises(scanmesh.DegenerateInputError, match="3 distinct points"):
        estimate_normals(np.repeat(np.eye(3)[:2], 3, axis=0))


@pytest.mark.parametrize("doubling", DOUBLINGS)
@pytest.mark.parametrize("name", ["bun0", "bun4", "dragon_small", "samp11-utm-ground"])
def test_orientation_of_a_doubled_cloud(shared_data, name, doubling):
    P = _points(shared_data, name)
    idx = _doubled(len(P), doubling)
    order = _first_order(P, idx)
    unoriented = estimate_normals(P)
    O = orient_normals(P[idx], unoriented[idx])
    first, slot = first_occurrences(P[idx])
    assert np.array_equal(O, O[first][slot])
    assert np.array_equal(O[first], orient_normals(P[order], unoriented[order]))


# ---------------------------------------------------------------- reconstruction


def _face_set(mesh) -> set:
    """The faces as corner positions, each rotated to start at its smallest corner (orientation kept)."""
    out = set()
    for t in mesh.vertices[mesh.faces]:
        corners = [tuple(c) for c in t]
        i = corners.index(min(corners))
        out.add(tuple(corners[i:] + corners[:i]))
    return out


@pytest.mark.parametrize("doubling", DOUBLINGS)
@pytest.mark.parametrize("name", ["bun0", "bun4"])
def test_surface_reconstruction_of_the_doubled_pcl_bunny(shared_data, name, doubling):
    cloud = _read(str(shared_data / CLOUDS[name][0]))
    idx = _doubled(len(cloud), doubling)
    mesh = scanmesh.reconstruct(_doubled_cloud(cloud, idx), quiet=True)
    assert mesh.metadata["method"] == "surface" and mesh.metadata["duplicates"] == len(cloud)
    if doubling == "repeated":
        original = scanmesh.reconstruct(cloud, quiet=True)
        assert np.array_equal(mesh.faces, original.faces)
        assert np.array_equal(mesh.normals[: len(cloud)], original.normals)
    else:  # the surface pipeline depends on the input order: compare in first-occurrence order
        original = scanmesh.reconstruct(_doubled_cloud(cloud, _first_order(cloud.points, idx)), quiet=True)
    assert _face_set(mesh) == _face_set(original)


@pytest.mark.parametrize("doubling", DOUBLINGS)
def test_surface_reconstruction_of_a_doubled_bunny_scan(shared_data, doubling):
    P = _points(shared_data, "bun000")[::4]
    idx = _doubled(len(P), doubling)
    mesh = scanmesh.reconstruct(P[idx], quiet=True)
    order = np.arange(len(P)) if doubling == "repeated" else _first_order(P, idx)
    assert _face_set(mesh) == _face_set(scanmesh.reconstruct(P[order], quiet=True))


@pytest.mark.parametrize(("name", "use_grid", "doubling"), [
    ("bun000", True, "repeated"), ("bun000", True, "shuffled"), ("bun000", False, "shuffled"),
    ("samp11-utm-ground", True, "repeated"), ("samp11-utm-ground", True, "shuffled"),
])
def test_range_reconstruction_of_a_doubled_scan(shared_data, name, use_grid, doubling):
    cloud = _read(str(shared_data / CLOUDS[name][0]))
    idx = _doubled(len(cloud), doubling)
    mesh = scanmesh.reconstruct(_doubled_cloud(cloud, idx), method="range", quiet=True, use_grid=use_grid)
    original = scanmesh.reconstruct(cloud, method="range", quiet=True, use_grid=use_grid)
    assert mesh.metadata["method"] == original.metadata["method"] == "range"
    assert _face_set(mesh) == _face_set(original)
    assert mesh.metadata["median_spacing"] == original.metadata["median_spacing"]
    if doubling == "repeated":
        assert np.array_equal(mesh.faces, original.faces)


def _ramp(divisor: float) -> PointCloud:
    """An orthographic 10 x 1000 range grid of a ramp whose depth rises one step every
    ``divisor`` columns (so 1 - 1/divisor of the faces lie flat on one step)."""
    rows, cols = np.mgrid[0:10, 0:1000]
    depth = np.floor(cols / divisor) * 0.01
    P = np.column_stack([cols.ravel() * 0.001, rows.ravel() * 0.001, depth.ravel()])
    return PointCloud(P, grid=np.arange(P.shape[0]).reshape(10, 1000))


def test_depth_quantization_counts_distinct_points():
    # 625 depths over 10,000 points (6.25% per point) is not quantized, and the same ramp
    # stored twice is no denser; 313 depths (3.1%) are
    frame = view_frame(_ramp(1.6), view_direction=[0.0, 0.0, -1.0])
    for divisor, quantized in ((1.6, False), (3.2, True)):
        cloud = _ramp(divisor)
        faces = np.asarray(cloud.grid_faces())
        assert (_depth_steps(cloud.points, frame, faces) is not None) == quantized
        doubled = np.concatenate([cloud.points, cloud.points])
        assert (_depth_steps(doubled, frame, faces) is not None) == quantized


def test_kinect_depth_steps_of_a_doubled_frame(shared_data):
    cloud = _read(str(shared_data / CLOUDS["capture0001"][0]))
    frame, faces = view_frame(cloud), np.asarray(cloud.grid_faces())
    depth, step = _depth_steps(cloud.points, frame, faces)
    idx = _doubled(len(cloud), "shuffled")
    first = np.empty(len(cloud), np.int64)
    first[idx[::-1]] = np.arange(len(idx))[::-1]
    depth2, step2 = _depth_steps(cloud.points[idx], frame, first[faces])
    assert np.array_equal(depth2, depth[idx]) and np.array_equal(step2, step[idx])


def test_range_reconstruction_of_a_doubled_unorganized_cloud(shared_data):
    cloud = _read(str(shared_data / CLOUDS["bun4"][0]))
    idx = _doubled(len(cloud), "shuffled")
    mesh = reconstruct_range(PointCloud(cloud.points[idx]), quiet=True, view_direction=[0.0, 0.0, -1.0])
    original = reconstruct_range(PointCloud(cloud.points), quiet=True, view_direction=[0.0, 0.0, -1.0])
    assert _face_set(mesh) == _face_set(original)


# ---------------------------------------------------------------- rendering, merging, decimation


@pytest.mark.parametrize("doubling", DOUBLINGS)
@pytest.mark.parametrize("name", ["bun0", "bun000", "capture0001", "dragon_small"])
def test_render_of_a_doubled_cloud(shared_data, name, doubling):
    P = _points(shared_data, name)
    idx = _doubled(len(P), doubling)
    normals, spacing = local_frames(P[idx])
    order = np.arange(len(P)) if doubling == "repeated" else _first_order(P, idx)
    slot = first_occurrences(P[idx])[1]
    own_normals, own_spacing = local_frames(P[order])
    assert np.array_equal(spacing, own_spacing[slot]) and np.array_equal(normals, own_normals[slot])
    assert spacing.min() > 0
    assert np.array_equal(scanmesh.render(P[idx], width=160, height=120), scanmesh.render(P[order], width=160, height=120))


@pytest.mark.parametrize("name", sorted(CLOUDS))
def test_merge_spacing_of_a_doubled_scan(shared_data, name):
    P = _points(shared_data, name)
    idx = _doubled(len(P), "shuffled")
    own = merge_spacing(P)
    assert np.array_equal(merge_spacing(P[idx]), own[idx])


def test_merge_of_doubled_bunny_scans(shared_data):
    conf = read_conf(shared_data / "bunny/scans/bun.conf")
    names = ["bun000.ply", "bun045.ply", "bun090.ply"]
    scans = [_read(str(shared_data / "bunny/scans" / n)).points for n in names]
    poses = [conf.scans[n] for n in names]
    merged = scanmesh.merge_scans(scans, poses)
    twice = scanmesh.merge_scans([np.concatenate([s, s]) for s in scans], poses)
    assert twice.metadata["dropped_per_scan"] == [2 * d for d in merged.metadata["dropped_per_scan"]]
    for i, s in enumerate(scans):
        kept = merged.attributes["scan_index"][merged.attributes["scan"] == i]
        kept2 = twice.attributes["scan_index"][twice.attributes["scan"] == i]
        assert np.array_equal(kept2, np.concatenate([kept, kept + len(s)]))


def test_decimating_an_unwelded_mesh(shared_data):
    # one vertex per face corner (as STL stores meshes): every vertex repeated about six times
    mesh = _read(str(shared_data / "bunny/reconstruction/bun_zipper.ply"))
    V, F = cluster_decimate(mesh.vertices, mesh.faces, 20_000)
    U = mesh.vertices[mesh.faces.reshape(-1)]
    V2, F2 = cluster_decimate(U, np.arange(len(U)).reshape(-1, 3), 20_000)
    assert len(F2) <= 20_000 and abs(len(F2) - len(F)) < 0.02 * len(F)
    assert abs(len(V2) - len(V)) < 0.02 * len(V)


def test_ball_pivoting_radii_of_a_doubled_cloud(shared_data):
    # the report's Open3D baseline: its mean nearest-neighbour distance is 0 on a doubled cloud
    pytest.importorskip("open3d")
    from scanmesh.report.datasets import Loaded
    from scanmesh.report.runner import open3d_ball_pivoting

    cloud = _read(str(shared_data / CLOUDS["bun0"][0]))
    original = open3d_ball_pivoting(Loaded(cloud=cloud, reference=None, method="surface"))
    doubled = _doubled_cloud(cloud, _doubled(len(cloud), "repeated"))
    assert len(open3d_ball_pivoting(Loaded(cloud=doubled, reference=None, method="surface")).faces) >= len(original.faces) > 0


# ---------------------------------------------------------------- alignment


def _pcl_pair(shared_data):
    return _points(shared_data, "bun4"), _points(shared_data, "bun0")


def _scan_pair(shared_data):
    return _points(shared_data, "bun045")[::4], _points(shared_data, "bun000")[::4]


def _near_pose(shared_data):
    """bun4 -> bun0 by global registration, then turned 3 degrees and moved half a spacing."""
    from scipy.spatial.transform import Rotation

    src, tgt = _pcl_pair(shared_data)
    off = np.eye(4)
    off[:3, :3] = Rotation.from_rotvec(np.radians(3.0) * np.array([0.6, 0.8, 0.0])).as_matrix()
    off[:3, 3] = [0.002, -0.0015, 0.001]
    return off @ scanmesh.register_global(src, tgt).transform


@pytest.mark.parametrize("doubling", DOUBLINGS)
@pytest.mark.parametrize("case", ["pcl bunny from identity", "pcl bunny from near", "bunny scans from identity"])
def test_align_of_doubled_clouds(shared_data, case, doubling):
    src, tgt = _scan_pair(shared_data) if case.startswith("bunny scans") else _pcl_pair(shared_data)
    init = _near_pose(shared_data) if case.endswith("near") else None
    original = scanmesh.align(src, tgt, init=init)
    got = scanmesh.align(src[_doubled(len(src), doubling, 1)], tgt[_doubled(len(tgt), doubling, 2)], init=init)
    assert got.threshold == original.threshold
    _assert_same_pose(original.transform, got.transform, _spacing(tgt), what=case)


@pytest.mark.parametrize("doubling", DOUBLINGS)
@pytest.mark.parametrize("case", ["pcl bunny", "bunny scans"])
def test_register_global_of_doubled_clouds(shared_data, case, doubling):
    src, tgt = _scan_pair(shared_data) if case == "bunny scans" else _pcl_pair(shared_data)
    i, j = _doubled(len(src), doubling, 1), _doubled(len(tgt), doubling, 2)
    # register_global depends on the input order (bunny scans permuted: 0.023 degrees)
    original = scanmesh.register_global(src[_first_order(src, i)], tgt[_first_order(tgt, j)])
    got = scanmesh.register_global(src[i], tgt[j])
    assert not got.degenerate
    _assert_same_pose(original.transform, got.transform, _spacing(tgt), what=case)


def test_register_global_of_the_doubled_pcd_files(pcd_files, shared_data):
    original, doubled = ([scanmesh.read(files[n]) for n in ("bun4", "bun0")] for files in (pcd_files["original"], pcd_files["doubled"]))
    _assert_same_pose(scanmesh.register_global(*original).transform, scanmesh.register_global(*doubled).transform,
                      _spacing(_points(shared_data, "bun0")))


@pytest.mark.parametrize("case", ["pcl bunny", "bunny scans"])
def test_align_scans_of_doubled_clouds(shared_data, case):
    src, tgt = _scan_pair(shared_data) if case == "bunny scans" else _pcl_pair(shared_data)
    i = _doubled(len(src), "shuffled")
    original = scanmesh.align_scans([tgt, src[_first_order(src, i)]], quiet=True)  # order matters (see above)
    got = scanmesh.align_scans([tgt[_doubled(len(tgt), "repeated")], src[i]], quiet=True)
    _assert_same_pose(original.poses[1], got.poses[1], _spacing(tgt), what=case)


@pytest.mark.parametrize("order", [("bun4", "bun0"), ("bun0", "bun4")], ids="-".join)
def test_cli_align_of_the_doubled_pcd_files(pcd_files, shared_data, tmp_path, capsys, order):
    confs = {}
    for kind, files in pcd_files.items():
        confs[kind] = tmp_path / f"{kind}.conf"
        code = cli_main.main(["align", *(str(files[n]) for n in order), "-o", str(confs[kind]), "-q"])
        err = capsys.readouterr().err
        assert code == 0 and "coincide" not in err, f"scanmesh align {' '.join(order)}, {kind} files: {err.strip()}"
    a, b = read_conf(confs["original"]).scans, read_conf(confs["doubled"]).scans
    assert list(a) == list(b) == [f"{n}.pcd" for n in order]
    _assert_same_pose(a[f"{order[1]}.pcd"], b[f"{order[1]}.pcd"], _spacing(_points(shared_data, order[0])))


def _round_trip(source, target, spacing):
    forward = scanmesh.register_global(source, target)
    backward = scanmesh.register_global(target, source)
    _assert_same_pose(np.eye(4), forward.transform @ backward.transform, spacing, ROUND_TRIP, what="forward then backward")


def test_round_trip_on_the_kinect_pair(shared_data):
    first, second = (_read(str(shared_data / CLOUDS[n][0])) for n in ("capture0002", "capture0001"))
    _round_trip(first, second, _spacing(second.points))


def test_round_trip_on_the_doubled_pcd_files(pcd_files, shared_data):
    files = pcd_files["doubled"]
    _round_trip(scanmesh.read(files["bun4"]), scanmesh.read(files["bun0"]), _spacing(_points(shared_data, "bun0")))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(-5, 40), max_size=60), st.sampled_from([np.int32, np.int64]), st.integers(1, 3))
def test_sorted_unique_is_numpys_unique(values, dtype, columns):
    a = np.array(values, dtype=dtype)
    a = a[: len(a) - len(a) % columns].reshape(-1, columns)
    got = sorted_unique(a)
    assert got.dtype == a.dtype and np.array_equal(got, np.unique(a))

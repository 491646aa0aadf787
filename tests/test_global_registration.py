"""Global registration (FPFH + RANSAC + ICP): synthetic scans in random poses over many
seeds, determinism, failure reported without raising, FPFH invariances, and the real
bun045 -> bun000 pair from no initial pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from test_icp import pose_error, random_rotation

from scanmesh import synthetic
from scanmesh.alignment import register_global
from scanmesh.alignment.features import FPFH_LENGTH, N_BINS, fpfh, orient_towards
from scanmesh.alignment.global_registration import (
    MATCH_EPS,
    MIN_MUTUAL,
    VOXEL_FRACTION,
    _match,
    describe,
)
from scanmesh.geometry import PointCloud
from scanmesh.normals import estimate_normals
from scanmesh.transforms import apply_transform, invert_rigid, rigid, rotation_angle_deg


def moved(cloud: PointCloud, M: np.ndarray) -> PointCloud:
    """``cloud`` rigidly moved by ``M`` (points and sensor pose)."""
    return PointCloud(apply_transform(cloud.points, M), viewpoint=M @ cloud.viewpoint)


@pytest.fixture(scope="module")
def blob_scans():
    """Eight pairs of noisy Blob scans (1% outliers) 40-70 degrees apart around the shape."""
    shape = synthetic.Blob()
    camera = synthetic.OrthographicCamera(110, 110, 4.0 / 110)
    c = shape.bounding_sphere[0]
    pairs = []
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        a0 = rng.uniform(0, 2 * math.pi)
        a1 = a0 + math.radians(rng.uniform(40, 70))
        el = rng.uniform(-0.3, 0.6, size=2)
        poses = [synthetic.look_at(c + 4.0 * np.array([math.cos(a), math.sin(a), e]), c) for a, e in zip((a0, a1), el)]
        scans = [synthetic.scan(shape, p, camera, noise=2e-3, outliers=0.01, seed=seed * 2 + k) for k, p in enumerate(poses)]
        M = rigid(random_rotation(rng), rng.normal(size=3))  # any rotation of the source frame
        truth = invert_rigid(scans[1].pose) @ scans[0].pose @ invert_rigid(M)
        pairs.append((moved(scans[0].cloud, M), scans[1].cloud, truth))
    return pairs


def test_random_poses_are_recovered_over_seeds(blob_scans):
    errors = []
    for source, target, truth in blob_scans:
        result = register_global(source, target)
        errors.append(pose_error(result.transform, truth))
        if errors[-1][0] < 1.0:
            assert not result.degenerate and result.fitness > 0.4
    rot = np.array([e[0] for e in errors])
    shift = np.array([e[1] for e in errors])
    assert np.mean(rot < 1.0) >= 7 / 8, rot  # success rate
    assert np.median(rot) < 0.3 and np.median(shift) < 0.02, (rot, shift)


def test_result_is_deterministic(blob_scans):
    source, target, _ = blob_scans[0]
    a, b = register_global(source, target, seed=3), register_global(source, target, seed=3)
    np.testing.assert_array_equal(a.transform, b.transform)
    assert a.n_iter == b.n_iter and a.method == "fpfh_ransac+point_to_plane"


def test_given_descriptors_give_the_computed_result(blob_scans):
    source, target, _ = blob_scans[2]
    voxel = VOXEL_FRACTION * float(np.linalg.norm(target.points.max(axis=0) - target.points.min(axis=0)))
    src_d, tgt_d = describe(source, voxel), describe(target, voxel)
    inside = register_global(source, target, seed=1)
    for given in (
        register_global(source, target, seed=1, source_descriptors=src_d, target_descriptors=tgt_d),
        register_global(source, target, seed=1, target_descriptors=tgt_d),  # its voxel is the default
    ):
        np.testing.assert_array_equal(given.transform, inside.transform)
        assert (given.n_iter, given.fitness, given.inlier_rmse) == (inside.n_iter, inside.fitness, inside.inlier_rmse)
    m = len(tgt_d.points)
    assert tgt_d.normals.shape == (m, 3) and tgt_d.features.shape == (m, FPFH_LENGTH) and tgt_d.voxel_size == voxel
    assert not tgt_d.features.flags.writeable
    assert target.is_orthographic
    assert (tgt_d.normals @ target.viewpoint[:3, 2] >= 0).all()  # facing the (orthographic) sensor
    with pytest.raises(ValueError, match="voxel_size"):
        register_global(source, target, voxel_size=2 * voxel, target_descriptors=tgt_d)
    with pytest.raises(ValueError, match="Descriptors"):
        register_global(source, target, source_descriptors=tgt_d.features)


def test_unrelated_clouds_fail_without_raising(blob_scans):
    _, target, _ = blob_scans[0]
    noise = np.random.default_rng(0).uniform(-1, 1, size=(3000, 3))
    result = register_global(noise, target)
    assert result.degenerate and "failed" in result.degenerate_reason
    assert not result.converged


def test_without_refinement_ransac_alone_is_close(blob_scans):
    source, target, truth = blob_scans[1]
    coarse = register_global(source, target, refine=None)
    assert coarse.method == "fpfh_ransac"
    assert pose_error(coarse.transform, truth)[0] < 5.0


# --- FPFH -------------------------------------------------------------------------------


def test_fpfh_of_a_plane_is_the_flat_histogram():
    # coplanar points with equal normals: every pair has theta = alpha = phi = 0, the middle bins
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 1, (500, 2)), np.zeros(500)])
    normals = np.tile([0.0, 0.0, 1.0], (500, 1))
    f = fpfh(pts, normals, radius=0.15)
    assert f.shape == (500, FPFH_LENGTH)
    expected = np.zeros(FPFH_LENGTH)
    expected[[5, 16, 27]] = 200.0  # own SPFH (100) + neighbours' weighted mean (100)
    np.testing.assert_allclose(f, np.broadcast_to(expected, f.shape), atol=1e-9)


def test_fpfh_is_invariant_to_rigid_motion():
    pts, _ = synthetic.Blob().sample_surface(3000, seed=4)
    normals = estimate_normals(pts)
    normals = np.where((np.einsum("ij,ij->i", normals, pts) < 0)[:, None], -normals, normals)  # outward (star-shaped)
    rng = np.random.default_rng(5)
    M = rigid(random_rotation(rng), rng.normal(size=3))
    a = fpfh(pts, normals, radius=0.3)
    b = fpfh(apply_transform(pts, M), normals @ M[:3, :3].T, radius=0.3)
    # bin edges can split a value moved by rounding: compare histograms, not exact bins
    assert np.abs(a - b).sum(axis=1).max() < 1.0
    assert np.allclose(a.sum(axis=1), b.sum(axis=1))


def _fpfh_oracle(points, normals, radius):
    """FPFH from Rusu's definition, pair by pair in Python: the Darboux frame (u, v, w) on
    the point whose normal makes the smaller angle with the connecting line."""
    n = len(points)
    spfh = np.zeros((n, FPFH_LENGTH))
    nbrs = [[] for _ in range(n)]

    def bin_of(value, lo, hi):
        return min(max(math.floor(N_BINS * (value - lo) / (hi - lo)), 0), N_BINS - 1)

    for i in range(n):
        for j in range(i + 1, n):
            d = points[j] - points[i]
            dist = float(np.sqrt(d @ d))
            if dist == 0.0 or dist > radius:
                continue
            nbrs[i].append((j, dist))
            nbrs[j].append((i, dist))
            d = d / dist
            if abs(normals[i] @ d) >= abs(normals[j] @ d):
                u, t, line = normals[i], normals[j], d
            else:
                u, t, line = normals[j], normals[i], -d
            v = np.cross(u, line)
            if not v.any():
                continue
            v = v / np.sqrt(v @ v)
            w = np.cross(u, v)
            bins = (bin_of(math.atan2(w @ t, u @ t), -math.pi, math.pi), N_BINS + bin_of(v @ t, -1, 1), 2 * N_BINS + bin_of(u @ line, -1, 1))
            for k in (i, j):
                spfh[k, list(bins)] += 1.0
    counts = spfh[:, :N_BINS].sum(axis=1, keepdims=True)
    spfh = np.where(counts > 0, 100.0 * spfh / np.maximum(counts, 1), 0.0)
    out = spfh.copy()
    for i in range(n):
        if nbrs[i]:
            weights = np.array([1.0 / dist for _, dist in nbrs[i]])
            out[i] += weights @ spfh[[j for j, _ in nbrs[i]]] / weights.sum()
    return out


def test_fpfh_matches_the_definition():
    pts, _ = synthetic.Blob().sample_surface(300, seed=8)
    normals = estimate_normals(pts)
    normals = np.where((np.einsum("ij,ij->i", normals, pts) < 0)[:, None], -normals, normals)
    for radius in (0.2, 0.5):
        np.testing.assert_allclose(fpfh(pts, normals, radius=radius), _fpfh_oracle(pts, normals, radius), rtol=0, atol=1e-9)


def test_matches_are_the_mutual_nearest_descriptors(blob_scans):
    # the back query runs only for the picked target descriptors: same pairs as both full queries
    source, target, _ = blob_scans[3]
    voxel = VOXEL_FRACTION * float(np.linalg.norm(np.ptp(target.points, axis=0)))
    src, tgt = describe(source, voxel), describe(target, voxel)
    _, fwd = tgt.feature_tree.query(src.features, eps=MATCH_EPS)
    _, back = src.feature_tree.query(tgt.features, eps=MATCH_EPS)
    mutual = np.flatnonzero(back[fwd] == np.arange(len(fwd)))
    assert len(mutual) >= MIN_MUTUAL
    corr_s, corr_t = _match(src, tgt)
    np.testing.assert_array_equal(corr_s, mutual)
    np.testing.assert_array_equal(corr_t, fwd[mutual])


def test_orient_towards_faces_the_sensor():
    rng = np.random.default_rng(6)
    pts = rng.normal(size=(100, 3))
    normals = rng.normal(size=(100, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    pose = rigid(np.eye(3), [0.0, 0.0, 10.0])
    out = orient_towards(pts, normals, (pose, False), np.zeros((100, 1), np.int64))
    assert (np.einsum("ij,ij->i", out, pose[:3, 3] - pts) >= 0).all()
    np.testing.assert_array_equal(np.abs(out), np.abs(normals))
    tilted = rigid(Rotation.from_euler("x", 30, degrees=True).as_matrix(), [0.0, 0.0, 10.0])
    parallel = orient_towards(pts, normals, (tilted, True), np.zeros((100, 1), np.int64))  # orthographic: its +z
    assert (parallel @ tilted[:3, 2] >= 0).all()


def _cap(rng, n=600):
    """A noise-free spherical cap (unit sphere, 60 degrees from +z) and its outward normals."""
    z = rng.uniform(0.5, 1.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    r = np.sqrt(1 - z * z)
    pts = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    return pts, pts.copy()


def test_orient_towards_without_a_sensor_moves_with_the_points():
    # regression: with no viewpoint the normals used to face +z, so a view turned upside
    # down got the opposite signs and its FPFH descriptors matched nothing
    rng = np.random.default_rng(7)
    pts, outward = _cap(rng)
    flipped = np.where(rng.random(len(pts))[:, None] < 0.5, -outward, outward)
    for R in (np.eye(3), Rotation.from_euler("x", 180, degrees=True).as_matrix(), Rotation.random(random_state=3).as_matrix()):
        moved = pts @ R.T
        _, nbr = cKDTree(moved).query(moved, k=16)
        out = orient_towards(moved, flipped @ R.T, None, np.ascontiguousarray(nbr, dtype=np.int64))
        np.testing.assert_allclose(out, outward @ R.T, atol=1e-12)


# --- real data ---------------------------------------------------------------------------


def test_bun045_onto_bun000_from_no_pose_within_the_goal(shared_data):
    import scanmesh

    scans = shared_data / "bunny" / "scans"
    conf = scanmesh.read_conf(scans / "bun.conf")
    source, target = scanmesh.read(scans / "bun045.ply"), scanmesh.read(scans / "bun000.ply")
    truth = invert_rigid(conf.scans["bun000.ply"]) @ conf.scans["bun045.ply"]
    result = register_global(source, target)
    rot, shift = pose_error(result.transform, truth)
    assert rot < 0.1 and shift < 1e-4, (rot, shift)
    assert not result.degenerate and result.fitness > 0.9
    assert rotation_angle_deg(result.transform) > 30  # it came from far: the scans are 34 degrees apart

"""ICP (scanmesh.alignment.align): Kabsch against Horn's quaternion oracle, convergence on
synthetic scans with known poses, partial overlap, the degeneracy flag, voxel down-sampling,
the information matrix, and the real bun045 -> bun000 pair against bun.conf."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scanmesh import synthetic
from scanmesh.alignment import Alignment, align, voxel
from scanmesh.alignment.icp import (
    _plane_system,
    default_threshold,
    evaluate,
    kabsch,
    point_tree,
)
from scanmesh.alignment.voxel import bounding_box, box_diagonal, voxel_down_sample
from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.geometry import PointCloud
from scanmesh.transforms import apply_transform, invert_rigid, rigid, rotation_angle_deg


def random_rotation(rng, angle_deg=None) -> np.ndarray:
    """A uniform random rotation, or one of exactly ``angle_deg`` about a random axis."""
    if angle_deg is None:
        q = rng.normal(size=4)
        x, y, z, w = q / np.linalg.norm(q)
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = math.radians(angle_deg)
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def pose_error(T, truth) -> tuple[float, float]:
    """(rotation error in degrees, translation error) of ``T`` against ``truth``."""
    return rotation_angle_deg(invert_rigid(truth) @ T), float(np.linalg.norm(T[:3, 3] - truth[:3, 3]))


def horn_oracle(P, Q) -> np.ndarray:
    """Least-squares rigid transform by Horn's (1987) unit-quaternion method: an independent closed form."""
    pc, qc = P.mean(axis=0), Q.mean(axis=0)
    S = (P - pc).T @ (Q - qc)
    (sxx, sxy, sxz), (syx, syy, syz), (szx, szy, szz) = S
    N = np.array(
        [
            [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
            [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
            [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
            [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
        ]
    )
    w, x, y, z = np.linalg.eigh(N)[1][:, -1]
    R = np.array(
        [
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
        ]
    )
    return rigid(R, qc - R @ pc)


# --- Kabsch ---------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(3, 60), st.floats(0.0, 0.5), st.sampled_from([1e-3, 1.0, 1e3]))
def test_kabsch_matches_horn_oracle(seed, m, noise, scale):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(m, 3)) * scale + 1e3 * scale * rng.normal(size=3)
    truth = rigid(random_rotation(rng), rng.normal(size=3) * scale)
    Q = apply_transform(P, truth) + noise * scale * rng.normal(size=(m, 3))
    T = kabsch(P, Q)
    assert rotation_angle_deg(T[:3, :3] @ horn_oracle(P, Q)[:3, :3].T) < 1e-6
    def cost(X):
        return np.sum((apply_transform(P, X) - Q) ** 2)

    horn_cost = cost(horn_oracle(P, Q))
    ulp = 1e-14 * np.abs(P).max()  # float64 rounding of coordinates this large
    rounding = 4 * m * ulp * (np.sqrt(horn_cost / m) + ulp)
    assert cost(T) <= horn_cost * (1 + 1e-9) + rounding
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    if noise == 0.0:
        np.testing.assert_allclose(T, truth, atol=1e-8 * max(scale, 1.0) * 1e3)


def test_kabsch_returns_a_rotation_not_a_reflection():
    # mirrored points: the best orthogonal map is a reflection; Kabsch must still give det +1
    rng = np.random.default_rng(4)
    P = rng.normal(size=(30, 3))
    Q = P * np.array([1.0, 1.0, -1.0])
    T = kabsch(P, Q)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)


# --- synthetic scans with known poses --------------------------------------------------


@pytest.fixture(scope="module")
def blob_pair():
    """Two noisy scans of a Blob 50 degrees apart (with 1% outliers), each in its scanner
    frame, and the true source -> target transform."""
    shape = synthetic.Blob()
    camera = synthetic.OrthographicCamera(120, 120, 4.0 / 120)
    center = shape.bounding_sphere[0]
    poses = [
        synthetic.look_at(center + 4.0 * np.array([math.cos(a), math.sin(a), 0.4]), center) for a in (0.0, math.radians(50))
    ]
    scans = [synthetic.scan(shape, p, camera, noise=2e-3, outliers=0.01, seed=k) for k, p in enumerate(poses)]
    truth = invert_rigid(scans[1].pose) @ scans[0].pose
    return scans[0].cloud, scans[1].cloud, truth


def test_point_to_plane_converges_from_10_to_20_degrees_over_seeds(blob_pair):
    source, target, truth = blob_pair
    method = "point_to_plane"
    errors = []
    for seed in range(12):
        rng = np.random.default_rng(seed)
        angle = 10.0 + 10.0 * rng.random()
        kick = rigid(random_rotation(rng, angle), 0.1 * rng.normal(size=3))
        init = truth @ kick  # perturbed in the source frame
        result = align(source, target, init=init, method=method, max_iterations=100, voxel_sizes="auto")
        errors.append(pose_error(result.transform, truth))
        assert isinstance(result, Alignment) and result.method == method
    rot = np.array([e[0] for e in errors])
    shift = np.array([e[1] for e in errors])
    assert np.mean(rot < 0.5) >= 11 / 12, rot  # success rate
    assert np.median(rot) < 0.2 and np.median(shift) < 0.01, (rot, shift)


def test_point_to_point_recovers_a_moved_copy_exactly_and_improves_on_resampled_points():
    shape = synthetic.Blob()
    pts, _ = shape.sample_surface(4000, seed=1)
    rng = np.random.default_rng(0)
    truth = rigid(random_rotation(rng, 10.0), [0.1, 0.0, 0.0])
    copy = apply_transform(pts, invert_rigid(truth))
    exact = align(copy, pts, method="point_to_point", threshold=1.0, trim=1.0, max_iterations=200)
    assert pose_error(exact.transform, truth)[0] < 1e-9 and exact.converged
    resampled = apply_transform(shape.sample_surface(4000, seed=2)[0], invert_rigid(truth))
    result = align(resampled, pts, method="point_to_point", threshold=1.0, trim=1.0, max_iterations=200)
    assert pose_error(result.transform, truth)[0] < 2.0  # slow creep: stops on the step tolerance


def test_icp_result_reports_overlap_and_convergence(blob_pair):
    source, target, truth = blob_pair
    result = align(source, target, init=truth, voxel_sizes=None, trim=0.5)
    assert result.converged and not result.degenerate
    fitness, rmse = evaluate(source, target, result.transform, result.threshold)
    assert result.fitness == pytest.approx(fitness, abs=0.01)
    assert result.inlier_rmse == pytest.approx(rmse, rel=0.05)
    assert 0.3 < result.fitness < 0.95  # partial overlap: some source points see no target
    assert result.transform.flags.writeable is False
    summary = json.loads(json.dumps(result.as_dict()))
    assert summary["fitness"] == result.fitness and np.allclose(summary["transform"], result.transform)
    assert pose_error(result.transform, truth)[0] < 0.2


def test_trimming_rescues_small_overlap():
    # two scans 100 degrees apart overlap on a narrow band: plain ICP from 8 degrees off
    # drifts, trimmed ICP keeps the pose
    shape = synthetic.Blob()
    camera = synthetic.OrthographicCamera(120, 120, 4.0 / 120)
    c = shape.bounding_sphere[0]
    poses = [synthetic.look_at(c + 4.0 * np.array([math.cos(a), math.sin(a), 0.3]), c) for a in (0.0, math.radians(100))]
    scans = [synthetic.scan(shape, p, camera, noise=2e-3, seed=10 + k) for k, p in enumerate(poses)]
    truth = invert_rigid(scans[1].pose) @ scans[0].pose
    overlap, _ = evaluate(scans[0].cloud, scans[1].cloud, truth, 0.03)
    assert overlap < 0.5
    rng = np.random.default_rng(3)
    trimmed = []
    for _ in range(6):
        init = truth @ rigid(random_rotation(rng, 8.0), 0.05 * rng.normal(size=3))
        result = align(scans[0].cloud, scans[1].cloud, init=init, trim=0.4, voxel_sizes="auto", max_iterations=100)
        trimmed.append(pose_error(result.transform, truth)[0])
    assert max(trimmed) < 0.5, trimmed


def test_plane_sliding_on_plane_is_flagged():
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.uniform(0, 1, (3000, 2)), 1e-4 * rng.normal(size=3000)])
    b = np.column_stack([rng.uniform(0, 1, (3000, 2)), 1e-4 * rng.normal(size=3000)])
    result = align(a, b, threshold=0.05)
    assert result.degenerate
    assert "3 of 6" in result.degenerate_reason and "translation" in result.degenerate_reason
    # the unconstrained directions are not moved along: the in-plane shift stays small
    assert np.linalg.norm(result.transform[:2, 3]) < 0.01
    assert "WARNING" in result.summary_line()


def test_curved_surface_is_not_flagged(blob_pair):
    source, target, truth = blob_pair
    assert not align(source, target, init=truth).degenerate


# --- input handling ---------------------------------------------------------------------


def test_inputs_are_not_modified_and_may_be_read_only(blob_pair):
    source, target, truth = blob_pair
    src = source.points.copy()
    src.flags.writeable = False
    before = src.copy()
    init = truth.copy()
    init.flags.writeable = False
    result = align(src, target.points, init=init)
    np.testing.assert_array_equal(src, before)
    assert pose_error(result.transform, truth)[0] < 0.2


def test_bad_input_raises_clear_errors():
    pts = np.random.default_rng(0).normal(size=(50, 3))
    with pytest.raises(ValueError, match="method"):
        align(pts, pts, method="nearest")
    with pytest.raises(ValueError, match="trim"):
        align(pts, pts, trim=0.0)
    with pytest.raises(ValueError, match="rigid"):
        align(pts, pts, init=np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(DegenerateInputError, match="at least 3"):
        align(pts[:2], pts)
    bad = pts.copy()
    bad[7, 1] = np.nan
    with pytest.raises(InvalidDataError, match="point 7"):
        align(bad, pts)
    with pytest.raises(ValueError, match="voxel_sizes"):
        align(pts, pts, voxel_sizes="fine")
    with pytest.raises(ValueError, match="target_tree"):
        align(pts, pts, target_tree=point_tree(pts[::-1].copy()))


def test_a_given_target_tree_gives_the_same_result(blob_pair):
    source, target, truth = blob_pair
    init = truth @ rigid(random_rotation(np.random.default_rng(3), 8.0), [0.05, 0.0, 0.0])
    for sizes in (None, "auto"):
        own = align(source, target, init=init, voxel_sizes=sizes)
        given = align(source, target, init=init, voxel_sizes=sizes, target_tree=point_tree(target.points))
        np.testing.assert_array_equal(given.transform, own.transform)
        assert (given.n_iter, given.fitness, given.threshold) == (own.n_iter, own.fitness, own.threshold)
    assert own.threshold == default_threshold(target.points, point_tree(target.points))


def test_point_cloud_normals_are_used(blob_pair):
    # given (true) target normals and estimated ones give the same optimum
    shape = synthetic.Blob()
    camera = synthetic.OrthographicCamera(100, 100, 4.0 / 100)
    c = shape.bounding_sphere[0]
    poses = [synthetic.look_at(c + 4.0 * np.array([math.cos(a), math.sin(a), 0.4]), c) for a in (0.0, 0.6)]
    scans = [synthetic.scan(shape, p, camera, seed=k, normals=True) for k, p in enumerate(poses)]
    truth = invert_rigid(scans[1].pose) @ scans[0].pose
    with_normals = align(scans[0].cloud, scans[1].cloud, init=truth)
    without = align(scans[0].cloud, PointCloud(scans[1].cloud.points), init=truth)
    assert pose_error(with_normals.transform, truth)[0] < 0.05
    assert pose_error(without.transform, truth)[0] < 0.05


# --- voxels and the information matrix ---------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 300), st.floats(0.05, 2.0))
def test_voxel_centroids_match_brute_force(seed, n, size):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1, 1, size=(n, 3)) + 1e5
    centroids, inverse = voxel_down_sample(pts, size)
    cells = {}
    lo = pts.min(axis=0)
    for i, p in enumerate(pts):
        cells.setdefault(tuple(np.floor((p - lo) / size).astype(int)), []).append(i)
    assert len(centroids) == len(cells)
    for members in cells.values():
        assert len(set(inverse[members])) == 1
        np.testing.assert_allclose(centroids[inverse[members[0]]], pts[members].mean(axis=0), rtol=0, atol=1e-9)
    perm = rng.permutation(n)
    again, _ = voxel_down_sample(pts[perm], size)
    np.testing.assert_allclose(np.sort(again, axis=0), np.sort(centroids, axis=0), atol=1e-9)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_voxel_down_sample_refuses_non_finite_points(bad):
    # regression: a NaN cell key wrote outside the dense cell table (the process aborted)
    pts = np.random.default_rng(0).random((50, 3))
    pts[7, 1] = bad
    with pytest.raises(InvalidDataError, match="voxel_down_sample"):
        voxel_down_sample(pts, 0.1)


def test_voxel_grouping_by_table_and_by_sorting_agree(monkeypatch):
    # the dense cell table (small grids) and the sorted keys (large ones) are two routes to
    # the same cells: force each in turn on grids of a few to many cells per point
    rng = np.random.default_rng(7)
    pts = np.vstack([rng.normal(size=(500, 3)), rng.uniform(-3, 3, size=(20, 3))]) * 1e-3 + 2e6
    for size in (1e-5, 1e-4, 4e-4, 2e-3):
        monkeypatch.setattr(voxel, "DENSE_CELLS_PER_POINT", 0)
        sorted_route = voxel_down_sample(pts, size)
        monkeypatch.setattr(voxel, "DENSE_CELLS_PER_POINT", 10**9)
        table_route = voxel_down_sample(pts, size)
        for a, b in zip(sorted_route, table_route):
            np.testing.assert_array_equal(a, b)
        cells = np.floor((pts - pts.min(axis=0)) / size).astype(np.int64)
        first = cells[np.unique(table_route[1], return_index=True)[1]]
        assert (np.diff(first[:, 0]) >= 0).all()  # cells come in (x, y, z) grid order
        assert [tuple(c) for c in first] == sorted(map(tuple, first))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 200), st.sampled_from([1e-3, 1.0, 1e6]))
def test_bounding_box_is_numpys_min_and_max(seed, n, scale):
    pts = np.random.default_rng(seed).normal(size=(n, 3)) * scale
    lo, hi = bounding_box(pts)
    np.testing.assert_array_equal(lo, pts.min(axis=0))
    np.testing.assert_array_equal(hi, pts.max(axis=0))
    assert box_diagonal(pts) == float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    assert box_diagonal(pts[::-1].copy()) == box_diagonal(pts)


def test_bounding_box_of_no_points_is_refused():
    with pytest.raises(ValueError, match="no points"):
        bounding_box(np.zeros((0, 3)))


def _plane_system_oracle(p, q, n):
    """The point-to-plane and point-to-point normal equations from their definition: rows
    A of the linearized residuals in the unknowns (L w, t) about the centroid."""
    c = p.mean(axis=0)
    pc = p - c
    L = float(np.sqrt(np.mean(np.sum(pc * pc, axis=1)))) or 1.0
    A = np.hstack([np.cross(pc, n) / L, n])
    b = np.sum(n * (q - p), axis=1)
    # point-to-point residual p + w x (p - c) + t - q, per coordinate axis e
    rows = [np.hstack([np.cross(pc, np.broadcast_to(e, pc.shape)) / L, np.broadcast_to(e, pc.shape)]) for e in np.eye(3)]
    Ap = np.vstack(rows)
    bp = np.concatenate([(q - p)[:, k] for k in range(3)])
    return (A.T @ A, A.T @ b, c, L), (Ap.T @ Ap, Ap.T @ bp), float(np.sqrt(np.max(np.sum(pc * pc, axis=1))))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(6, 60), st.sampled_from([1e-3, 1.0, 1e3]))
def test_plane_system_matches_its_definition(seed, m, scale):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(m, 3)) * scale + 5 * scale
    q = p + rng.normal(size=(m, 3)) * 0.1 * scale
    n = rng.normal(size=(m, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    (H, g, c, L), (Hp, gp), radius = _plane_system(p, q, n)
    (H0, g0, c0, L0), (Hp0, gp0), radius0 = _plane_system_oracle(p, q, n)
    np.testing.assert_allclose(c, c0, rtol=1e-12, atol=1e-12 * scale)
    assert pytest.approx(L0, rel=1e-12) == L and radius == pytest.approx(radius0, rel=1e-12)
    for a, b in ((H, H0), (g, g0), (Hp, Hp0), (gp, gp0)):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())
    np.testing.assert_array_equal(H, H.T)


# --- real data ---------------------------------------------------------------------------


def test_bun045_onto_bun000_from_identity_within_the_goal(shared_data):
    import scanmesh

    scans = shared_data / "bunny" / "scans"
    conf = scanmesh.read_conf(scans / "bun.conf")
    source, target = scanmesh.read(scans / "bun045.ply"), scanmesh.read(scans / "bun000.ply")
    truth = invert_rigid(conf.scans["bun000.ply"]) @ conf.scans["bun045.ply"]
    result = align(source, target, voxel_sizes="auto")  # no initial pose
    rot, shift = pose_error(result.transform, truth)
    assert rot < 0.1 and shift < 1e-4, (rot, shift)
    assert result.converged and not result.degenerate and result.fitness > 0.9

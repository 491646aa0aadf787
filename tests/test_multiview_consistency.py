"""The bench's overlap residual and pose differences (benchmarks/bench_multiview.py) against
brute force on small synthetic scans: the figures the multi-view goal is judged by."""

from __future__ import annotations

import numpy as np

from benchmarks.bench_multiview import _differences, _pair_residuals, _residual
from scanmesh.normals import estimate_normals
from scanmesh.transforms import quaternion_to_matrix, rigid


def _brute(points, normals, poses, threshold, min_overlap):
    """Every point of i against every point of j, the nearest within threshold."""
    world = [p @ X[:3, :3].T + X[:3, 3] for p, X in zip(points, poses)]
    turned = [n @ X[:3, :3].T for n, X in zip(normals, poses)]
    sq, dist, count = 0.0, 0.0, 0
    for i, a in enumerate(world):
        for j, b in enumerate(world):
            if i == j:
                continue
            d = np.linalg.norm(a[:, None] - b[None], axis=2)
            near = d.argmin(axis=1)
            hit = d[np.arange(len(a)), near] <= threshold
            if hit.mean() < min_overlap:
                continue
            off = np.einsum("ij,ij->i", a[hit] - b[near[hit]], turned[j][near[hit]])
            sq += float(off @ off)
            dist += float(d[np.arange(len(a)), near][hit].sum())
            count += int(hit.sum())
    return np.sqrt(sq / count), dist / count


def test_residual_matches_brute_force():
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(20.0), np.arange(20.0)), -1).reshape(-1, 2)
    scans = []
    for shift in (0.0, 7.0, 14.0):  # overlapping strips of a wavy surface, with noise
        xy = grid * [1.0, 0.5] + [shift, 0.0]
        z = 0.3 * np.sin(xy[:, 0] / 3.0) + 0.05 * rng.standard_normal(len(xy))
        scans.append(np.column_stack([xy, z]))
    normals = [estimate_normals(p) for p in scans]
    # small rigid motions (quaternions (x, y, z, w) near the identity): the strips still overlap
    quaternions = [0.0, 0.0, 0.0, 1.0] + 0.01 * rng.standard_normal((3, 4))
    poses = np.array([rigid(quaternion_to_matrix(q), t) for q, t in zip(quaternions, 0.05 * rng.standard_normal((3, 3)))])
    pairs = _pair_residuals(scans, normals, poses, 0.6)
    for min_overlap in (0.05, 0.3):
        rms, nn, _ = _residual(pairs, min_overlap)
        assert np.allclose((rms, nn), _brute(scans, normals, poses, 0.6, min_overlap), rtol=1e-12)


def test_differences_are_relative_to_scan_zero():
    rng = np.random.default_rng(1)
    poses = np.array([rigid(quaternion_to_matrix(q), t) for q, t in zip(rng.standard_normal((4, 4)), rng.standard_normal((4, 3)))])
    frame = rigid(quaternion_to_matrix([0.9, 0.1, -0.3, 0.2]), [1.0, 2.0, 3.0])
    assert np.allclose(_differences(poses, frame[None] @ poses), 0.0, atol=1e-9)  # same poses in another frame
    # 0.01 degree about x and 1e-5 (0.01 "mm": the bench reads metres) on scan 2 alone
    turn = rigid(quaternion_to_matrix([np.sin(np.radians(0.005)), 0.0, 0.0, np.cos(np.radians(0.005))]), [0.0, 1e-5, 0.0])
    moved = poses.copy()
    moved[2] = moved[2] @ turn
    diff = _differences(poses, moved)
    assert np.allclose(diff[2], (0.01, 0.01), rtol=1e-6)
    assert np.allclose(np.delete(diff, 2, axis=0), 0.0, atol=1e-9)

"""Merging posed scans: poses applied, overlap duplicates removed spacing-aware, provenance kept."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from scanmesh.errors import InvalidDataError
from scanmesh.geometry import PointCloud
from scanmesh.reconstruction.merge import _spacing, merge_scans
from scanmesh.transforms import (
    apply_transform,
    invert_rigid,
    quaternion_to_matrix,
    rigid,
)


def _plane_scan(rng, x0, x1, step=1.0, jitter=0.1):
    x, y = np.meshgrid(np.arange(x0, x1, step), np.arange(0.0, 10.0, step))
    P = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    P[:, :2] += rng.uniform(-jitter, jitter, (len(P), 2))
    return P


def _random_pose(rng):
    q = rng.normal(size=4)
    return rigid(quaternion_to_matrix(q / np.linalg.norm(q)), rng.normal(scale=5.0, size=3))


def _check_provenance(merged, world_scans):
    scan = merged.attributes["scan"]
    index = merged.attributes["scan_index"]
    for i, W in enumerate(world_scans):
        mine = scan == i
        assert np.allclose(merged.points[mine], W[index[mine]], atol=1e-9)
        assert np.all(np.diff(index[mine]) > 0)  # in scan order, each point once


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), factor=st.sampled_from([0.3, 0.75, 1.5]))
def test_overlap_removed_and_nothing_else(seed, factor):
    rng = np.random.default_rng(seed)
    world = [_plane_scan(rng, 0.0, 12.0), _plane_scan(rng, 6.0, 18.0), _plane_scan(rng, 10.0, 25.0)]
    poses = [_random_pose(rng) for _ in world]
    clouds = [PointCloud(apply_transform(W, invert_rigid(T))) for W, T in zip(world, poses)]  # scan frames
    merged = merge_scans(clouds, poses, spacing_factor=factor)
    _check_provenance(merged, world)
    scan, index = merged.attributes["scan"], merged.attributes["scan_index"]
    kept = [index[scan == i] for i in range(3)]
    assert np.array_equal(kept[0], np.arange(len(world[0])))  # the first scan is never thinned
    # brute-force oracle: a later point is dropped iff a kept earlier point is within factor x spacing
    for i in (1, 2):
        earlier = np.concatenate([world[j][kept[j]] for j in range(i)])
        d = np.sqrt(((world[i][:, None, :] - earlier[None, :, :]) ** 2).sum(-1)).min(axis=1)
        expect = np.flatnonzero(~(d < factor * _spacing(world[i])))
        assert np.array_equal(kept[i], expect)
    md = merged.metadata
    assert md["points_before"] == sum(map(len, world))
    assert md["points_after"] == len(merged) == md["points_before"] - sum(md["dropped_per_scan"])
    assert md["dropped_per_scan"][0] == 0 and md["dropped_per_scan"][1] > 0


def test_without_dedup_or_poses_it_concatenates():
    rng = np.random.default_rng(0)
    A, B = _plane_scan(rng, 0, 5), _plane_scan(rng, 0, 5)
    merged = merge_scans([A, B], dedup=False)
    assert np.array_equal(merged.points, np.vstack([A, B]))
    assert np.array_equal(merged.attributes["scan"], np.repeat([0, 1], [len(A), len(B)]))
    single = merge_scans([PointCloud(A)])
    assert np.array_equal(single.points, A)


def test_normals_colors_and_viewpoints_follow_the_pose():
    rng = np.random.default_rng(1)
    P = _plane_scan(rng, 0, 6)
    normals = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    colors = np.tile(np.array([10, 20, 30], np.uint8), (len(P), 1))
    vp = rigid(np.eye(3), [1.0, 2.0, 30.0])
    T = _random_pose(rng)
    merged = merge_scans([PointCloud(P, normals=normals, colors=colors, viewpoint=vp)], [T])
    assert np.allclose(merged.normals, normals @ T[:3, :3].T)
    assert np.array_equal(merged.colors, colors)
    assert np.allclose(merged.metadata["viewpoints"][0], T[:3, :3] @ [1.0, 2.0, 30.0] + T[:3, 3])
    # without a viewpoint: a virtual sensor far back along the scan's view direction (PCA: +z side)
    plain = merge_scans([PointCloud(P)])
    vp0 = np.asarray(plain.metadata["viewpoints"][0])
    assert vp0[2] > 100.0 and np.allclose(vp0[:2], P[:, :2].mean(axis=0), atol=1e-6)
    # normals are dropped unless every scan has them
    mixed = merge_scans([PointCloud(P, normals=normals), PointCloud(P + [0, 0, 5.0])])
    assert mixed.normals is None


def test_bad_input():
    P = _plane_scan(np.random.default_rng(2), 0, 3)
    with pytest.raises(ValueError):
        merge_scans([])
    with pytest.raises(ValueError):
        merge_scans([P, P], [np.eye(4)])
    with pytest.raises(ValueError):
        merge_scans([P], [np.diag([2.0, 1.0, 1.0, 1.0])])  # not rigid
    with pytest.raises(ValueError):
        merge_scans([P], spacing_factor=-1)
    bad = P.copy()
    bad[0, 0] = np.inf
    with pytest.raises(InvalidDataError):
        merge_scans([P, bad])


def test_bunny_scans_with_conf(shared_data):
    import scanmesh

    folder = shared_data / "bunny/scans"
    conf = scanmesh.read_conf(folder / "bun.conf")
    clouds = [scanmesh.read(folder / name) for name in conf.scans]
    poses = list(conf.scans.values())
    merged = merge_scans(clouds, poses)
    md = merged.metadata
    assert md["points_before"] == sum(len(c) for c in clouds) == 362_272
    assert 0.3 * md["points_before"] < md["points_after"] < 0.5 * md["points_before"]
    # overlaps thinned: no two kept points of different scans closer than 0.75 x 0.5 mm grid step / 2
    d, j = cKDTree(merged.points).query(merged.points, k=2)
    scan = merged.attributes["scan"]
    other = scan[j[:, 1]] != scan
    assert d[other, 1].min() > 0.2e-3
    # every scan's sensor is on the outside of the bunny, far away (orthographic scans)
    centre = merged.points.mean(axis=0)
    assert all(np.linalg.norm(np.asarray(v) - centre) > 10.0 for v in md["viewpoints"])
    # the sensor of bun000 (identity pose) looks along -z: it sits on the +z side
    assert md["viewpoints"][0][2] > 10.0

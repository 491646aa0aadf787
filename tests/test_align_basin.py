"""ICP is local: what ``align`` says about how far it moved, how precise the pose is, and when
its start was evidently not near the answer (verification against global registration)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_icp import pose_error

import scanmesh
from scanmesh import synthetic
from scanmesh.alignment import align, register_global
from scanmesh.alignment.icp import pose_change
from scanmesh.transforms import apply_transform, invert_rigid, rigid, rotation_angle_deg


def _kinect_frames(shared_data, n=30_000):
    """The two Kinect frames of a room (finite points, a fixed sample of ``n`` each)."""
    rng = np.random.default_rng(0)
    frames = []
    for name in ("capture0001.pcd", "capture0002.pcd"):
        p = scanmesh.read(shared_data / "kinect_pairwise" / name).points
        p = p[np.isfinite(p).all(axis=1)]
        frames.append(p[np.sort(rng.choice(len(p), n, replace=False))])
    return frames


def test_icp_from_the_identity_on_scans_40_degrees_apart_warns(shared_data):
    # the silent wrong answer: two scans of a room 40 degrees apart, no init
    target, second = _kinect_frames(shared_data)
    close = register_global(second, target)  # consecutive frames: nearly aligned
    turn = rigid(Rotation.from_euler("y", 40, degrees=True).as_matrix(), [0.0, 0.0, 0.0])
    source = apply_transform(second, turn)
    truth = close.transform @ invert_rigid(turn)

    local = align(source, target)
    assert pose_error(local.transform, truth)[0] > 5  # ICP alone stays in the wrong basin
    assert local.warning.startswith("ICP from the start settled") and "init='global'" in local.warning
    assert "WARNING" in local.summary_line() and local.as_dict()["warning"] == local.warning
    assert local.moved_degrees == pytest.approx(rotation_angle_deg(local.transform), abs=1e-9)

    found = align(source, target, init="global")
    rot, _ = pose_error(found.transform, truth)
    assert rot < 0.1, rot
    assert found.warning == ""
    assert align(source, target, verify=False).warning == ""


def test_no_warning_when_the_start_is_in_the_basin(shared_data):
    scans = shared_data / "bunny" / "scans"
    conf = scanmesh.read_conf(scans / "bun.conf")
    truth = invert_rigid(conf.scans["bun000.ply"]) @ conf.scans["bun045.ply"]
    src = apply_transform(scanmesh.read(scans / "bun045.ply").points, truth)  # posed: the identity is near the answer
    tgt = scanmesh.read(scans / "bun000.ply").points
    result = align(src, tgt)
    assert result.warning == ""
    assert result.moved_degrees < 0.5
    given = align(src, tgt, init=np.eye(4))  # a given init is trusted unless verify=True
    assert given.warning == "" and given.moved_degrees == pytest.approx(result.moved_degrees, abs=1e-9)


def test_moved_is_measured_from_the_start():
    rng = np.random.default_rng(4)
    shape = synthetic.Blob()
    pts, _ = shape.sample_surface(4000, seed=1)
    start = rigid(Rotation.from_euler("z", 3, degrees=True).as_matrix(), [0.01, 0.0, 0.0])
    result = align(pts, pts + rng.normal(scale=1e-4, size=pts.shape), init=start, trim=1.0)
    degrees, distance = pose_change(start, result.transform, pts)
    assert result.moved_degrees == pytest.approx(degrees) and result.moved_distance == pytest.approx(distance)
    assert result.moved_degrees == pytest.approx(3.0, abs=0.05)


def test_uncertainty_grows_with_the_noise():
    shape = synthetic.Blob()
    pts, _ = shape.sample_surface(6000, seed=2)
    rng = np.random.default_rng(5)
    spread = []
    for sigma in (1e-4, 4e-4):
        noisy = pts + rng.normal(scale=sigma, size=pts.shape)
        spread.append(align(noisy, pts, init=np.eye(4), trim=1.0).uncertainty)
    assert 0 < spread[0] < spread[1]
    assert spread[1] / spread[0] == pytest.approx(4.0, rel=0.3)  # sigma / sqrt(m): linear in the noise
    assert np.isnan(align(pts, pts, init=np.eye(4), method="point_to_point").uncertainty)


def test_bad_init_string_is_refused():
    pts = np.random.default_rng(0).normal(size=(100, 3))
    with pytest.raises(ValueError, match="'global'"):
        align(pts, pts, init="best")

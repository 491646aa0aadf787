"""working_scale: a power of two only outside the usual units, exact round trips."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from scanmesh.working_scale import SCALE_FREE, scaled_pose, unscaled, working_scale


def test_usual_units_are_left_alone():
    rng = np.random.default_rng(0)
    for size in (1e-18, 1e-3, 1.0, 5e5, 1e18):
        assert working_scale(rng.random((50, 3)) * size) == 1.0
    assert working_scale(np.zeros((4, 3))) == 1.0 and working_scale(np.empty((0, 3))) == 1.0


@given(st.integers(-1000, 1000), st.integers(-1070, 1020))
def test_far_out_boxes_come_to_one_or_two(exponent, offset):
    pts = np.array([[0.0, 0.0, 0.0], [1.5, -0.25, 0.75]]) * 2.0**exponent
    pts = pts + 2.0 ** min(offset, exponent + 40)  # far from the origin too, while still distinct
    if not np.isfinite(pts).all() or len(np.unique(pts, axis=0)) < 2:
        return
    s = working_scale(pts)
    side = float(np.max(np.ptp(pts, axis=0)))
    if SCALE_FREE[0] <= side <= SCALE_FREE[1]:
        assert s == 1.0
    else:
        assert 1.0 <= side * s < 2.0 and np.frexp(s)[0] == 0.5  # a power of two
        assert np.isfinite(pts * s).all() and np.abs(pts * s).max() < 2.0**54


def test_unscaled_divides_by_the_power_exactly():
    assert unscaled(3.0, 0.5) == 6.0 and unscaled(3.0, 4.0, 2) == 0.1875
    assert unscaled(3.0, 2.0**-1000, 3) == np.inf and unscaled(3.0, 2.0**1000, 3) == 0.0


def test_scaled_pose_scales_the_translation_only():
    pose = np.eye(4)
    pose[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    pose[:3, 3] = [1.0, 2.0, 3.0]
    out = scaled_pose(pose, 2.0**-300)
    np.testing.assert_array_equal(out[:3, :3], pose[:3, :3])
    np.testing.assert_array_equal(out[:3, 3], pose[:3, 3] * 2.0**-300)
    assert pose[0, 3] == 1.0 and scaled_pose(None, 2.0) is None


@pytest.mark.parametrize("size", [1e-200, 1e200])
def test_a_box_just_inside_the_float_range(size):
    pts = np.array([[-1.0, 0.0, 0.0], [1.0, 0.5, 0.0]]) * size
    s = working_scale(pts)
    assert 1.0 <= 2 * size * s < 2.0

"""Pose-graph optimization: exact on trees, better than chaining on noisy loops, robust to a wrong edge."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from scanmesh.alignment.pose_graph import (
    PoseEdge,
    optimize_pose_graph,
    point_to_plane_information,
)
from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.transforms import apply_transform, invert_rigid, rigid, rotation_angle_deg

ROT_SIGMA = 0.01  # rad
TRANS_SIGMA = 0.002  # length units
INFO = np.diag([ROT_SIGMA**-2] * 3 + [TRANS_SIGMA**-2] * 3)


def _pose(rng, angle=np.pi, shift=1.0):
    return rigid(Rotation.from_rotvec(rng.uniform(-1, 1, 3) * angle / np.sqrt(3)).as_matrix(), rng.uniform(-shift, shift, 3))


def _twist_transform(xi):
    """Rigid transform close to ``Exp(xi)`` for small twists (rotation vector, then translation)."""
    return rigid(Rotation.from_rotvec(xi[:3]).as_matrix(), xi[3:])


def _truth(n, seed):
    rng = np.random.default_rng(seed)
    X = np.array([np.eye(4)] + [_pose(rng) for _ in range(n - 1)])
    return X, rng


def _measure(X, i, j, rng, noise=True):
    """Edge i -> j: ``T_ij = X_j^-1 X_i``, with noise applied in the target frame (as the information says)."""
    T = invert_rigid(X[j]) @ X[i]
    if noise:
        eta = rng.normal(size=6) * ([ROT_SIGMA] * 3 + [TRANS_SIGMA] * 3)
        T = _twist_transform(eta) @ T
    return PoseEdge(i, j, T, INFO)


def _graph(n, seed, loop_share=0.5):
    X, rng = _truth(n, seed)
    chain = [_measure(X, i, i + 1, rng) for i in range(n - 1)]
    loops = [_measure(X, i, j, rng) for i in range(n) for j in range(i + 2, n) if rng.random() < loop_share]
    return X, chain, loops, rng


def _max_rotation_error(X, Y):
    return max(rotation_angle_deg(invert_rigid(a) @ b) for a, b in zip(X, Y))


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 8), seed=st.integers(0, 2**32 - 1), robust=st.sampled_from(["line_process", "huber", None]))
def test_a_tree_reproduces_its_measurements_exactly(n, seed, robust):
    X, rng = _truth(n, seed)
    edges = [_measure(X, i, i + 1, rng) for i in range(n - 1)]
    result = optimize_pose_graph(n, edges, robust=robust)
    np.testing.assert_array_equal(result.poses[0], np.eye(4))
    for i, j, T, _ in edges:
        np.testing.assert_allclose(invert_rigid(result.poses[j]) @ result.poses[i], T, atol=1e-9)
    assert result.rotation_error_deg.max() < 1e-6
    assert result.converged


@pytest.mark.parametrize("seed", range(8))
def test_loops_reduce_the_error_of_chained_odometry(seed):
    n = 12
    X, chain, loops, _ = _graph(n, seed)
    chained = optimize_pose_graph(n, chain).poses
    result = optimize_pose_graph(n, chain + loops)
    assert result.converged
    err_chain = _max_rotation_error(X, chained)
    err_graph = _max_rotation_error(X, result.poses)
    assert err_graph < 0.7 * err_chain
    # consistent edges keep full weight under the robust loss
    assert result.weights.min() > 0.3


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("robust", ["line_process", "huber"])
def test_a_wrong_edge_is_down_weighted(seed, robust):
    n = 10
    _, chain, loops, rng = _graph(n, seed, loop_share=0.6)
    edges = chain + loops
    k = int(rng.integers(len(edges)))  # possibly a chain edge: in the initial spanning tree
    clean = optimize_pose_graph(n, edges[:k] + edges[k + 1 :], robust=robust).poses  # without it
    i, j, T, O = edges[k]
    edges[k] = PoseEdge(i, j, _twist_transform(np.array([0.5, -0.3, 0.2, 0.3, 0.1, -0.2])) @ T, O)
    result = optimize_pose_graph(n, edges, robust=robust)
    plain = optimize_pose_graph(n, edges, robust=None)
    err_robust = _max_rotation_error(clean, result.poses)
    err_plain = _max_rotation_error(clean, plain.poses)
    # Huber is convex: it bounds the wrong edge's pull; the line process removes it
    assert err_robust < (0.25 if robust == "line_process" else 0.5) * err_plain
    if robust == "line_process":
        assert result.weights[k] < 1e-3
        assert np.delete(result.weights, k).min() > 0.3
        assert err_robust < 0.01
    else:
        assert result.weights[k] < 0.1


def test_reference_and_init_are_respected():
    n = 6
    X, chain, loops, _ = _graph(n, 3)
    init = X.copy()
    init.flags.writeable = False
    result = optimize_pose_graph(n, chain + loops, reference=2, init=init)
    np.testing.assert_array_equal(result.poses[2], X[2])
    # the same relative poses as with the default start at node 0
    other = optimize_pose_graph(n, chain + loops, reference=0)
    rel_a = invert_rigid(result.poses[0]) @ result.poses[5]
    rel_b = invert_rigid(other.poses[0]) @ other.poses[5]
    assert rotation_angle_deg(invert_rigid(rel_a) @ rel_b) < 1e-4


def test_chi2_is_the_point_to_plane_displacement_of_the_error():
    rng = np.random.default_rng(5)
    P = rng.normal(size=(200, 3))  # source points, frame 0
    N = rng.normal(size=(200, 3))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    X = np.array([np.eye(4), _pose(rng)])
    T = invert_rigid(X[1]) @ X[0]  # exact measurement 0 -> 1
    moved = apply_transform(P, T)  # in frame 1
    omega = point_to_plane_information(moved, N)
    xi = np.array([2e-4, -1e-4, 3e-4, 1e-4, 2e-4, -3e-4])
    wrong = X.copy()
    wrong[0] = X[1] @ _twist_transform(xi) @ T  # so that X_1^-1 X_0 T^-1 = Exp(xi)
    result = optimize_pose_graph(2, [(0, 1, T, omega)], init=wrong, robust=None, max_iter=0)
    displaced = apply_transform(moved, _twist_transform(xi))
    expected = float(np.sum(np.einsum("ij,ij->i", displaced - moved, N) ** 2))
    assert result.chi2[0] == pytest.approx(expected, rel=1e-3)


def test_information_is_the_hessian_of_point_to_plane_cost():
    rng = np.random.default_rng(1)
    P = rng.normal(size=(50, 3))
    N = rng.normal(size=(50, 3))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    omega = point_to_plane_information(P, N)
    for _ in range(5):
        xi = rng.normal(size=6) * 1e-5
        moved = apply_transform(P, _twist_transform(xi))
        cost = np.sum(np.einsum("ij,ij->i", moved - P, N) ** 2)
        assert xi @ omega @ xi == pytest.approx(cost, rel=1e-3)
    assert np.allclose(omega, omega.T)


def test_bad_input_is_refused_in_one_line():
    T = np.eye(4)
    with pytest.raises(DegenerateInputError, match="do not connect"):
        optimize_pose_graph(3, [(0, 1, T, INFO)])
    with pytest.raises(InvalidDataError, match="two different nodes"):
        optimize_pose_graph(2, [(0, 0, T, INFO)])
    with pytest.raises(InvalidDataError, match="two different nodes"):
        optimize_pose_graph(2, [(0, 2, T, INFO)])
    with pytest.raises(InvalidDataError, match="rigid"):
        optimize_pose_graph(2, [(0, 1, 2 * T, INFO)])
    with pytest.raises(InvalidDataError, match="positive semi-definite"):
        optimize_pose_graph(2, [(0, 1, T, -INFO)])
    with pytest.raises(InvalidDataError, match="robust"):
        optimize_pose_graph(2, [(0, 1, T, INFO)], robust="cauchy")
    with pytest.raises(InvalidDataError, match="reference"):
        optimize_pose_graph(2, [(0, 1, T, INFO)], reference=5)
    with pytest.raises(InvalidDataError, match="init"):
        optimize_pose_graph(2, [(0, 1, T, INFO)], init=np.eye(4))


def test_inputs_are_not_modified():
    n = 5
    _, chain, loops, _ = _graph(n, 9)
    edges = []
    for i, j, T, O in chain + loops:
        T, O = T.copy(), O.copy()
        T.flags.writeable = False
        O.flags.writeable = False
        edges.append(PoseEdge(i, j, T, O))
    before = [e.transform.copy() for e in edges]
    optimize_pose_graph(n, edges)
    for e, b in zip(edges, before):
        np.testing.assert_array_equal(e.transform, b)

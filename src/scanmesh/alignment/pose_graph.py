"""Pose-graph optimization on SE(3): scan poses that agree best with many pairwise registrations.

Conventions
-----------
- A node ``i`` is a scan; its pose ``X_i`` (4x4) maps scan ``i``'s coordinates into the
  common (reference) frame.
- An edge ``(i, j, T_ij, Omega_ij)`` is a measurement of the relative pose: ``T_ij``
  maps scan ``i``'s coordinates into scan ``j``'s — what ``align(source=scan_i,
  target=scan_j).transform`` returns — so ideally ``X_j^-1 X_i = T_ij``.
- Twists are ``xi = (omega, v)`` (rotation first, radians and length units). Node
  poses are perturbed on the right, ``X <- X Exp(xi)`` (in the node's own frame).
- The residual of an edge is ``e = Log(X_j^-1 X_i T_ij^-1)`` (6,): the twist that would
  have to be applied, in scan ``j``'s (the target's) frame, on top of ``T_ij`` to reach
  the current relative pose — the target-frame small-angle parameters of ICP, as in
  Open3D. Its cost is ``chi2 = e^T Omega_ij e``; with the information of
  :func:`point_to_plane_information` that is the sum over the correspondences of the
  squared point-to-plane displacement the error causes (length units squared).

The solver is Levenberg–Marquardt over all poses but the reference's (held fixed: it
removes the gauge freedom) with a robust loss on ``chi2``: the line process of Choi,
Zhou & Koltun (2015) — equivalently Geman–McClure, ``rho(s) = mu s / (mu + s)`` with
edge weight ``rho'(s) = (mu / (mu + s))^2`` — or Huber. The non-convex line process
is reached by graduated non-convexity (``mu`` lowered from the scale of the largest
residual to its target), so a wrong edge is found even when it starts in the
initial spanning tree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial.transform import Rotation

from ..errors import DegenerateInputError, InvalidDataError
from ..spanning_tree import minimum_spanning_tree
from ..transforms import ROTATION_TOLERANCE, is_rotation

ROBUST_LOSSES = ("line_process", "huber", None)


class PoseEdge(NamedTuple):
    """One relative-pose measurement: ``transform`` (4, 4) maps ``source``'s frame into ``target``'s.

    ``information`` is (6, 6) symmetric positive semi-definite, over twists ``(omega, v)``
    in the source frame (see the module doc).
    """

    source: int
    target: int
    transform: np.ndarray
    information: np.ndarray


@dataclass(frozen=True)
class PoseGraphResult:
    """Optimized poses and the diagnostics of each edge.

    Attributes
    ----------
    poses : (n, 4, 4) float64, node frame -> reference frame; ``poses[reference]`` is the
        identity unless ``init`` gave it another pose.
    weights : (m,) float64 in ``[0, 1]``, the robust weight of each edge at the solution
        (1 without a robust loss); a wrong edge ends near 0.
    chi2 : (m,) float64, ``e^T Omega e`` of each edge at the solution.
    rotation_error_deg : (m,) float64, angle of each edge's residual rotation, degrees.
    translation_error : (m,) float64, length of each edge's residual translation
        (of ``X_j^-1 X_i T_ij^-1``), in the units of the poses.
    n_iter : Levenberg–Marquardt iterations taken (all rounds together).
    converged : the last round stopped on its step / cost tolerance, not on ``max_iter``.
    """

    poses: np.ndarray
    weights: np.ndarray
    chi2: np.ndarray
    rotation_error_deg: np.ndarray
    translation_error: np.ndarray
    n_iter: int
    converged: bool


def point_to_plane_information(points, normals) -> np.ndarray:
    """``(6, 6)`` information matrix ``sum_k J_k^T J_k`` of point-to-plane residuals.

    ``points (k, 3)`` are the aligned source points of one edge's correspondences and
    ``normals (k, 3)`` the unit normals at their target matches, both in the **target**
    frame; ``J_k = [p_k x n_k, n_k]`` is the derivative of the residual
    ``n_k . (p_k - q_k)`` under a small motion ``(omega, v)`` applied in the target frame
    after the edge's transform. ``e^T Omega e`` is then the sum of squared normal
    displacements a twist error ``e`` causes (length units squared).
    """
    P = np.asarray(points, dtype=np.float64)
    N = np.asarray(normals, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or N.shape != P.shape:
        raise InvalidDataError(f"points and normals must both have shape (k, 3), got {P.shape} and {N.shape}")
    J = np.concatenate([np.cross(P, N), N], axis=1)
    return J.T @ J


def optimize_pose_graph(
    n_nodes: int,
    edges: Sequence,
    *,
    reference: int = 0,
    init=None,
    robust: str | None = "line_process",
    robust_scale: float = 5.0,
    max_iter: int = 100,
    tolerance: float = 1e-10,
) -> PoseGraphResult:
    """Poses of ``n_nodes`` scans that best agree with the relative-pose ``edges``.

    Parameters
    ----------
    n_nodes : number of nodes (scans), ``0 .. n_nodes-1``.
    edges : sequence of :class:`PoseEdge` or ``(source, target, transform (4, 4),
        information (6, 6))`` tuples; ``transform`` maps source coordinates into the target's.
    reference : the node whose pose stays fixed.
    init : (n, 4, 4) starting poses; by default the measurements chained from the
        reference along the spanning tree of the edges with the largest information
        (trace), the reference at the identity.
    robust : ``"line_process"`` (Geman–McClure, with graduated non-convexity),
        ``"huber"`` or ``None`` (plain least squares).
    robust_scale : the Mahalanobis distance ``sqrt(chi2)`` at which the loss turns
        robust: ``mu = robust_scale**2`` for the line process (weight 1/4 there), the
        Huber threshold ``k = robust_scale``.
    max_iter : Levenberg–Marquardt iterations per round.
    tolerance : stop when the largest step component falls below this (radians /
        length units) or the cost changes by less than this fraction.

    Raises :class:`InvalidDataError` for malformed edges (index out of range, self loop,
    non-rigid transform, information not symmetric PSD) and :class:`DegenerateInputError`
    when the edges do not connect every node to the reference.
    """
    if robust not in ROBUST_LOSSES:
        raise InvalidDataError(f"robust must be one of {ROBUST_LOSSES}, got {robust!r}")
    if not (np.isfinite(robust_scale) and robust_scale > 0):
        raise InvalidDataError(f"robust_scale must be a positive number, got {robust_scale!r}")
    n = int(n_nodes)
    if n < 1:
        raise InvalidDataError(f"a pose graph needs at least one node, got {n_nodes!r}")
    if not 0 <= reference < n:
        raise InvalidDataError(f"reference node {reference} is not in 0..{n - 1}")
    src, dst, T, omega = _check_edges(n, edges)
    poses = _spanning_tree_poses(n, src, dst, T, omega, reference) if init is None else check_poses(init, n, name="init")

    if robust != "line_process":
        poses, n_iter, converged = _levenberg_marquardt(poses, src, dst, T, omega, reference, robust, robust_scale**2, max_iter, tolerance)
    else:
        # Graduated non-convexity: start where every edge is nearly quadratic, then lower
        # mu by 4x per round; the rounds before the last need only be roughly solved.
        mu_target = robust_scale**2
        chi2 = _residuals(poses, src, dst, T, omega)[1]
        mu = max(mu_target, 2.0 * float(chi2.max(initial=0.0)))
        n_iter = 0
        while mu > mu_target:
            poses, k, _ = _levenberg_marquardt(poses, src, dst, T, omega, reference, robust, mu, 10, 1e-6)
            n_iter += k
            mu = max(mu_target, mu / 4.0)
        poses, k, converged = _levenberg_marquardt(poses, src, dst, T, omega, reference, robust, mu, max_iter, tolerance)
        n_iter += k
    e, chi2 = _residuals(poses, src, dst, T, omega)
    weights = _robust_weight(chi2, robust, robust_scale**2)
    E = _exp(e)
    return PoseGraphResult(
        poses=poses,
        weights=weights,
        chi2=chi2,
        rotation_error_deg=np.degrees(np.linalg.norm(e[:, :3], axis=1)),
        translation_error=np.linalg.norm(E[:, :3, 3], axis=1),
        n_iter=n_iter,
        converged=converged,
    )


def _check_edges(n: int, edges) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    m = len(edges)
    src = np.empty(m, dtype=np.int64)
    dst = np.empty(m, dtype=np.int64)
    T = np.empty((m, 4, 4))
    omega = np.empty((m, 6, 6))
    for k, edge in enumerate(edges):
        if len(edge) != 4:
            raise InvalidDataError(f"edge {k}: expected (source, target, transform, information), got {len(edge)} items")
        i, j, Tk, Ok = edge
        if not (0 <= int(i) < n and 0 <= int(j) < n) or int(i) == int(j):
            raise InvalidDataError(f"edge {k}: nodes ({i}, {j}) must be two different nodes in 0..{n - 1}")
        Tk = np.asarray(Tk, dtype=np.float64)
        Ok = np.asarray(Ok, dtype=np.float64)
        if Tk.shape != (4, 4) or not np.isfinite(Tk).all() or not np.array_equal(Tk[3], [0, 0, 0, 1]) or not is_rotation(Tk):
            raise InvalidDataError(f"edge {k} ({i} -> {j}): transform must be a finite rigid 4x4")
        if Ok.shape != (6, 6) or not np.isfinite(Ok).all():
            raise InvalidDataError(f"edge {k} ({i} -> {j}): information must be a finite 6x6 matrix")
        scale = max(np.abs(Ok).max(), 1e-300)
        if np.abs(Ok - Ok.T).max() > 1e-9 * scale or np.linalg.eigvalsh(Ok).min() < -1e-9 * scale:
            raise InvalidDataError(f"edge {k} ({i} -> {j}): information must be symmetric positive semi-definite")
        src[k], dst[k], T[k], omega[k] = int(i), int(j), Tk, Ok
    return src, dst, T, omega


def check_poses(poses, n: int, *, name: str = "poses") -> np.ndarray:
    """A float64 copy of ``poses`` checked to be ``(n, 4, 4)`` finite rigid transforms.

    Raises :class:`InvalidDataError` naming ``name`` (and the first bad pose) otherwise.
    """
    X = np.array(poses, dtype=np.float64)  # a copy: the caller's array is never touched
    if X.shape != (n, 4, 4) or not np.isfinite(X).all():
        raise InvalidDataError(f"{name} must be ({n}, 4, 4) finite poses, got shape {X.shape}")
    for k in range(n):
        if not np.array_equal(X[k, 3], [0, 0, 0, 1]) or not is_rotation(X[k]):
            raise InvalidDataError(f"{name}: pose {k} is not a rigid transform (tolerance {ROTATION_TOLERANCE})")
    return X


def _spanning_tree_poses(n, src, dst, T, omega, reference) -> np.ndarray:
    strength = np.trace(omega, axis1=1, axis2=2)
    forest = minimum_spanning_tree(n, np.stack([src, dst], axis=1), -strength)
    if forest.n_components > 1:
        cut = np.flatnonzero(forest.labels != forest.labels[reference])
        raise DegenerateInputError(
            f"the edges do not connect {cut.size} of {n} nodes to the reference (e.g. node {int(cut[0])})",
            hint="add registrations that overlap those scans",
        )
    neighbours: list[list[tuple[int, np.ndarray]]] = [[] for _ in range(n)]
    for k in forest.index:
        i, j = int(src[k]), int(dst[k])
        neighbours[j].append((i, T[k]))  # X_i = X_j T_ij
        neighbours[i].append((j, _invert(T[k])))
    X = np.zeros((n, 4, 4))
    X[reference] = np.eye(4)
    done = np.zeros(n, dtype=bool)
    done[reference] = True
    stack = [reference]
    while stack:
        j = stack.pop()
        for i, Tij in neighbours[j]:
            if not done[i]:
                X[i] = X[j] @ Tij
                done[i] = True
                stack.append(i)
    return X


def _levenberg_marquardt(X, src, dst, T, omega, reference, robust, mu, max_iter, tolerance):
    n = X.shape[0]
    free = np.ones(n, dtype=bool)
    free[reference] = False
    column = np.full(n, -1)
    column[free] = np.arange(int(free.sum()))
    e, chi2 = _residuals(X, src, dst, T, omega)
    cost = _robust_cost(chi2, robust, mu)
    lam = 1e-4
    for it in range(1, max_iter + 1):
        if not free.any():
            return X, it - 1, True
        H, b = _normal_equations(T, src, dst, e, omega, _robust_weight(chi2, robust, mu), column)
        diag = H.diagonal()
        improved = False
        while lam < 1e12:
            A = H + sp.diags(lam * np.maximum(diag, 1e-12 * max(diag.max(), 1e-300)))
            step = spla.spsolve(A.tocsc(), -b).reshape(-1, 6)
            Xn = X.copy()
            Xn[free] = X[free] @ _exp(step)
            en, chi2n = _residuals(Xn, src, dst, T, omega)
            cost_n = _robust_cost(chi2n, robust, mu)
            if cost_n <= cost:
                improved = True
                break
            lam *= 4.0
        if not improved:
            return X, it, True  # no step lowers the cost: a minimum to rounding
        small = np.abs(step).max() < tolerance or cost - cost_n <= tolerance * max(cost, 1e-300)
        X, e, chi2, cost = Xn, en, chi2n, cost_n
        lam = max(lam / 3.0, 1e-12)
        if small:
            return X, it, True
    return X, max_iter, False


def _normal_equations(T, src, dst, e, omega, w, column):
    """Sparse ``H = sum w J^T Omega J`` and ``b = sum w J^T Omega e`` over the free nodes' twists."""
    # e = Log(X_j^-1 X_i T^-1): d e / d xi_i = Jr^-1(e) Ad(T), d e / d xi_j = -Jl^-1(e),
    # with Jr^-1 ~ I + ad(e) / 2 and Jl^-1 ~ I - ad(e) / 2 (first order in e).
    half = 0.5 * _ad(e)
    Ai = (np.eye(6) + half) @ _adjoint(T)
    Aj = -(np.eye(6) - half)
    WO = w[:, None, None] * omega
    blocks = {(0, 0): (Ai, Ai), (0, 1): (Ai, Aj), (1, 0): (Aj, Ai), (1, 1): (Aj, Aj)}
    node = (src, dst)
    nf = int((column >= 0).sum())
    rows, cols, vals = [], [], []
    b = np.zeros((nf, 6))
    for (a, c), (Ja, Jc) in blocks.items():
        ca, cc = column[node[a]], column[node[c]]
        keep = (ca >= 0) & (cc >= 0)
        blk = np.swapaxes(Ja, 1, 2) @ WO @ Jc
        r = (6 * ca[keep])[:, None, None] + np.arange(6)[None, :, None]
        q = (6 * cc[keep])[:, None, None] + np.arange(6)[None, None, :]
        rows.append(np.broadcast_to(r, blk[keep].shape).ravel())
        cols.append(np.broadcast_to(q, blk[keep].shape).ravel())
        vals.append(blk[keep].ravel())
    for a in (0, 1):
        Ja = (Ai, Aj)[a]
        ca = column[node[a]]
        keep = ca >= 0
        g = (np.swapaxes(Ja, 1, 2) @ WO @ e[:, :, None])[:, :, 0]
        np.add.at(b, ca[keep], g[keep])
    H = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(6 * nf, 6 * nf))
    return H.tocsr(), b.ravel()


def _residuals(X, src, dst, T, omega) -> tuple[np.ndarray, np.ndarray]:
    e = _log(_invert(X[dst]) @ X[src] @ _invert(T))
    chi2 = np.einsum("ki,kij,kj->k", e, omega, e)
    return e, np.maximum(chi2, 0.0)


def _robust_weight(chi2, robust, mu) -> np.ndarray:
    if robust is None:
        return np.ones_like(chi2)
    if robust == "huber":
        k = np.sqrt(mu)
        r = np.sqrt(chi2)
        return np.where(r <= k, 1.0, k / np.maximum(r, 1e-300))
    return (mu / (mu + chi2)) ** 2


def _robust_cost(chi2, robust, mu) -> float:
    if robust is None:
        return float(chi2.sum())
    if robust == "huber":
        k = np.sqrt(mu)
        r = np.sqrt(chi2)
        return float(np.where(r <= k, chi2, 2 * k * r - mu).sum())
    return float((mu * chi2 / (mu + chi2)).sum())


def _invert(T) -> np.ndarray:
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def _hat(w) -> np.ndarray:
    """Cross-product matrices ``(m, 3, 3)`` of vectors ``w (m, 3)``."""
    W = np.zeros(w.shape[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2] = -w[..., 2], w[..., 1]
    W[..., 1, 0], W[..., 1, 2] = w[..., 2], -w[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -w[..., 1], w[..., 0]
    return W


def _ad(xi) -> np.ndarray:
    """``ad(xi)`` (m, 6, 6) of twists ``(omega, v)``: ``[[omega^, 0], [v^, omega^]]``."""
    out = np.zeros(xi.shape[:-1] + (6, 6))
    Wo = _hat(xi[..., :3])
    out[..., :3, :3] = Wo
    out[..., 3:, 3:] = Wo
    out[..., 3:, :3] = _hat(xi[..., 3:])
    return out


def _adjoint(T) -> np.ndarray:
    """``Ad(T)`` (m, 6, 6) for twists ``(omega, v)``: ``[[R, 0], [t^ R, R]]``."""
    R = T[..., :3, :3]
    out = np.zeros(T.shape[:-2] + (6, 6))
    out[..., :3, :3] = R
    out[..., 3:, 3:] = R
    out[..., 3:, :3] = _hat(T[..., :3, 3]) @ R
    return out


def _v_coefficients(theta) -> tuple[np.ndarray, np.ndarray]:
    """``(1 - cos t) / t^2`` and ``(t - sin t) / t^3``, by their series for small ``t``."""
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    a = np.where(small, 0.5 - theta**2 / 24, (1 - np.cos(t)) / t**2)
    b = np.where(small, 1 / 6 - theta**2 / 120, (t - np.sin(t)) / t**3)
    return a, b


def _exp(xi) -> np.ndarray:
    """SE(3) exponential: 4x4 transforms ``(m, 4, 4)`` of twists ``xi (m, 6)`` as ``(omega, v)``."""
    w, v = xi[:, :3], xi[:, 3:]
    W = _hat(w)
    a, b = _v_coefficients(np.linalg.norm(w, axis=1))
    V = np.eye(3) + a[:, None, None] * W + b[:, None, None] * (W @ W)
    out = np.zeros((xi.shape[0], 4, 4))
    out[:, :3, :3] = Rotation.from_rotvec(w).as_matrix()
    out[:, :3, 3] = (V @ v[:, :, None])[:, :, 0]
    out[:, 3, 3] = 1.0
    return out


def _log(T) -> np.ndarray:
    """SE(3) logarithm: twists ``(m, 6)`` as ``(omega, v)`` of rigid transforms ``T (m, 4, 4)``."""
    w = Rotation.from_matrix(T[:, :3, :3]).as_rotvec()
    theta = np.linalg.norm(w, axis=1)
    W = _hat(w)
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    c = np.where(small, 1 / 12 + theta**2 / 720, (1 - t * np.sin(t) / (2 * (1 - np.cos(t)))) / t**2)
    Vinv = np.eye(3) - 0.5 * W + c[:, None, None] * (W @ W)
    v = (Vinv @ T[:, :3, 3, None])[:, :, 0]
    return np.concatenate([w, v], axis=1)

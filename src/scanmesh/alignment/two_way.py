"""Two-way ICP: the last stage of :func:`~scanmesh.alignment.register_global`.

One-way point-to-plane ICP pairs source points with the target and uses the target's
normals only, so registering A onto B and B onto A minimize two different objectives:
on real scans their poses do not compose to the identity (bun045/bun000 0.058 degrees,
the Kinect pair 0.145, the PCL bunny sub-samples 0.217; measured). :func:`refine_two_way`
pairs a fixed sample of each cloud with the other one — source sample to target with
the target's normals, target sample to source (in the source's frame) with the source's
— and solves one point-to-plane system over both sets. Each cloud's sample depends on
that cloud and the seed only, so the B-onto-A problem holds exactly the same pairs as
the A-onto-B one, mirrored: the two results are each other's inverse up to the
convergence tolerance.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..transforms import invert_rigid
from .icp import _degeneracy, _Level, _matches, _plane_step, _plane_system, fixed_sample, point_tree, spread
from .result import Alignment


def refine_two_way(
    source: np.ndarray,
    target: np.ndarray,
    init: np.ndarray,
    *,
    threshold: float,
    sample: int,
    seed: int = 0,
    trim: float = 0.5,
    max_iterations: int = 30,
    tolerance: float = 1e-3,
    source_tree: cKDTree | None = None,
    target_tree: cKDTree | None = None,
    source_normals: np.ndarray | None = None,
    target_normals: np.ndarray | None = None,
) -> Alignment:
    """Two-way trimmed point-to-plane ICP of ``source (n, 3)`` onto ``target (m, 3)`` from
    the rigid ``init (4, 4)``; returns an :class:`Alignment` (``method`` "two_way_point_to_plane").

    ``sample``: points of each cloud that take part (a fixed sample of each, seeded by
    ``seed``; all of a cloud with fewer). ``threshold``: correspondence distance (points'
    units); give a value that does not depend on which cloud is the source for the two
    directions to agree. ``trim``: share of each direction's distance-accepted pairs kept,
    the closest. Normals: given per cloud, else PCA of 16 nearest points for the points
    matched. Trees: :func:`~scanmesh.alignment.icp.point_tree` of exactly those points, built
    when None. A run ends when an update moves no matched point more than ``tolerance`` x
    ``threshold``. ``fitness`` / ``inlier_rmse``: those of the source sample onto the target
    at the final pose; ``uncertainty`` from the final two-way system.
    """
    forward = _Level(source[fixed_sample(len(source), sample, seed)], target, target_normals, target_tree or point_tree(target), 0.0, threshold)
    backward = _Level(target[fixed_sample(len(target), sample, seed)], source, source_normals, source_tree or point_tree(source), 0.0, threshold)
    T = np.array(init, dtype=np.float64)
    converged, n_iter = False, 0
    while n_iter < int(max_iterations):
        n_iter += 1
        pairs = _pairs(forward, backward, T, trim)
        if pairs is None:
            break
        (H, g, c, L), _, radius = _plane_system(*pairs)
        step, angle, shift = _plane_step(H, g, c, L)
        T = step @ T
        if angle * radius + shift <= tolerance * threshold:
            converged = True
            break
    _, _, fitness, rmse = _matches(forward, T, trim)
    pairs = _pairs(forward, backward, T, trim)
    system = None if pairs is None else _plane_system(*pairs)[0]
    degenerate, reason = _degeneracy(system, forward, T, trim)
    return Alignment(
        transform=T,
        fitness=fitness,
        inlier_rmse=rmse,
        n_iter=n_iter,
        converged=converged,
        degenerate=degenerate,
        degenerate_reason=reason,
        threshold=threshold,
        method="two_way_point_to_plane",
        uncertainty=float("nan") if pairs is None else spread(*pairs, system[0]),
    )


def _pairs(forward: _Level, backward: _Level, T: np.ndarray, trim: float):
    """``(p, q, n)`` of both directions in the target's frame: ``p`` moves with the pose
    update (source points), ``q`` is fixed (target points), ``n`` the normal of the point
    the sample point was matched to; None with fewer than 6 pairs."""
    R, t = T[:3, :3], T[:3, 3]
    p1, j1, _, _ = _matches(forward, T, trim)
    q2, j2, _, _ = _matches(backward, invert_rigid(T), trim)  # target sample in the source's frame
    if len(j1) + len(j2) < 6:
        return None
    p = np.concatenate([p1, backward.target[j2] @ R.T + t])
    q = np.concatenate([forward.target[j1], q2 @ R.T + t])
    n = np.concatenate([forward.normals_at(j1), backward.normals_at(j2) @ R.T])
    return p, q, n

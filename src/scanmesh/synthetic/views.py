"""Pairs of partial views of a model with the exact rigid motion between them.

A view is the set of model vertices whose normal faces a direction ``d`` (``normal . d > 0``),
as a bare point array: no viewpoint, no normals, no order shared with the other view, as
read from files without a sensor pose.

>>> import numpy as np
>>> from scanmesh import synthetic
>>> from scanmesh.rendering import vertex_normals      # area-weighted
>>> mesh = synthetic.Blob().truth_mesh(64)
>>> normals = vertex_normals(mesh.vertices, mesh.faces)
>>> pair = synthetic.view_pair(mesh.vertices, normals, 0.5, np.random.default_rng(0))
>>> abs(pair.overlap - 0.5) < 0.02, pair.truth.shape
(True, (4, 4))
>>> rotation_deg, shift = synthetic.oracle_floor(pair)   # Kabsch on the true correspondences

:func:`view_pair` makes the pair; :func:`registration_error` measures a registration
against ``pair.truth``; :func:`oracle_floor` is the error of the best fit on the known
correspondences, the floor no registration can beat at that noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from ..geometry import as_points
from ..transforms import apply_transform, invert_rigid, rigid, rotation_angle_deg

#: ``noise_kind`` values of :func:`view_pair`: ``"axis"``, each coordinate has standard deviation
#: ``noise x spacing``; ``"rms"``, the displacement's RMS length is ``noise x spacing``.
NOISE_KINDS = ("axis", "rms")
#: Bisection steps on the angle between the two view directions (2**-48 of pi: the achieved
#: overlap is as close as the model's vertex count allows).
_BISECTION_STEPS = 48


@dataclass(frozen=True, eq=False)
class ViewPair:
    """Two partial views of a model and the rigid transform between them (from :func:`view_pair`).

    ``source (m, 3)``, ``target (k, 3)`` float64: the views' points, noisy, outliers mixed in;
    ``truth (4, 4)``: the rigid transform mapping ``source`` onto ``target``, what a
    registration of source onto target should return; ``overlap``: the achieved
    ``|A ∩ B| / min(|A|, |B|)`` of the two views' vertex sets; ``spacing``: the model's median
    nearest-neighbour distance between distinct vertices; ``diagonal``: the model's
    bounding-box diagonal (both in the model's units); ``source_index (m,)``, ``target_index
    (k,)`` int64: the model vertex of each row, ``-1`` for an outlier; ``directions (2, 3)``:
    the view directions of the target (row 0) and of the source (row 1), in the model's frame.
    """

    source: np.ndarray
    target: np.ndarray
    truth: np.ndarray
    overlap: float
    spacing: float
    diagonal: float
    source_index: np.ndarray
    target_index: np.ndarray
    directions: np.ndarray

    def shared_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """``(source rows, target rows)`` int64 of the model vertices both views hold, paired
        (the same vertex, each with its own noise), ordered by vertex index."""
        s_rows, t_rows = np.flatnonzero(self.source_index >= 0), np.flatnonzero(self.target_index >= 0)
        _, i, j = np.intersect1d(self.source_index[s_rows], self.target_index[t_rows], assume_unique=True, return_indices=True)
        return s_rows[i].astype(np.int64), t_rows[j].astype(np.int64)


def model_spacing(vertices) -> float:
    """Median distance from each distinct vertex of ``vertices (n, 3)`` to its nearest other
    distinct vertex (model's units); duplicated positions count once."""
    v = np.unique(as_points(vertices, name="vertices"), axis=0)
    if len(v) < 2:
        raise ValueError("the spacing needs at least two distinct vertices")
    d, _ = cKDTree(v).query(v, k=2)
    return float(np.median(d[:, 1]))


def view_pair(
    vertices,
    normals,
    overlap: float,
    rng: np.random.Generator,
    *,
    noise: float = 0.5,
    outliers: float = 0.02,
    max_translation: float = 0.3,
    noise_kind: str = "axis",
    spacing: float | None = None,
) -> ViewPair:
    """Two partial views of the model ``vertices (n, 3)`` with unit ``normals (n, 3)`` that
    overlap by ``overlap`` (in (0, 1)), the source moved by a random rigid motion.

    The views: the target is the vertices with ``normal . d1 > 0`` for a direction ``d1``
    uniform on the sphere; the source those with ``normal . d2 > 0``, ``d2`` in a random plane
    through ``d1`` at the angle from ``d1`` found by bisection so that ``|A ∩ B| / min(|A|, |B|)``
    comes as close to ``overlap`` as the vertices allow (the closest value met is kept;
    ``ViewPair.overlap`` says what it is). Vertices with a zero normal are in no view.

    Then, per view, independently: Gaussian noise on every point (``noise_kind="axis"``: each
    coordinate ``N(0, (noise x spacing)^2)``; ``"rms"``: each coordinate ``N(0, (noise x
    spacing)^2 / 3)``, so the displacement's RMS length is ``noise x spacing``). The source is
    moved by ``M(p) = R (p - c) + c + t``: ``R`` uniform on SO(3) (scipy ``Rotation.random``
    with ``rng``), ``c`` the centroid of the source view's vertices (so ``M`` moves it by
    ``t``), ``t`` of uniformly random direction and length uniform in ``[0, max_translation x
    diagonal]``. ``truth`` is ``M``'s inverse. Then ``round(outliers x points)`` outliers,
    uniform in the view's own axis-aligned bounding box (after the motion), are added to each
    view, and each view's rows are shuffled (so row order tells nothing);
    ``source_index``/``target_index`` give each row's model vertex, ``-1`` for outliers.

    ``spacing``: the model's :func:`model_spacing` when already known (computed otherwise);
    the noise is scaled by it. The result depends only on the arguments and ``rng``'s state
    (which it advances). Raises ``ValueError`` for a bad argument or a model whose views
    cannot be made (fewer than 3 vertices facing a direction).
    """
    V = as_points(vertices, name="vertices")
    N = as_points(normals, name="normals")
    if N.shape != V.shape:
        raise ValueError(f"normals {N.shape} must have the shape of vertices {V.shape}")
    if not np.isfinite(V).all() or not np.isfinite(N).all():
        raise ValueError("vertices and normals must be finite")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if not 0.0 < overlap < 1.0:
        raise ValueError(f"overlap must lie in (0, 1), got {overlap}")
    if not (noise >= 0.0 and math.isfinite(noise)):
        raise ValueError(f"noise must be finite and >= 0, got {noise}")
    if not 0.0 <= outliers < 1.0:
        raise ValueError(f"outliers must lie in [0, 1), got {outliers}")
    if not (max_translation >= 0.0 and math.isfinite(max_translation)):
        raise ValueError(f"max_translation must be finite and >= 0, got {max_translation}")
    if noise_kind not in NOISE_KINDS:
        raise ValueError(f"noise_kind must be one of {', '.join(NOISE_KINDS)}, got {noise_kind!r}")
    if spacing is None:
        spacing = model_spacing(V)
    elif not (spacing > 0 and math.isfinite(spacing)):
        raise ValueError(f"spacing must be positive and finite, got {spacing}")
    diagonal = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))

    d1 = _unit(rng.normal(size=3))
    side = _unit(np.cross(d1, _unit(rng.normal(size=3))))
    in_a = N @ d1 > 0
    if in_a.sum() < 3:
        raise ValueError("fewer than 3 vertices face the first view direction: are the normals unit vectors?")
    angle, achieved = _bisect_angle(N, in_a, d1, side, overlap)
    d2 = math.cos(angle) * d1 + math.sin(angle) * side
    in_b = N @ d2 > 0
    target_index, source_index = np.flatnonzero(in_a), np.flatnonzero(in_b)

    sigma = float(noise) * float(spacing) / (math.sqrt(3.0) if noise_kind == "rms" else 1.0)
    target = V[target_index] + rng.normal(scale=sigma, size=(len(target_index), 3))
    source = V[source_index] + rng.normal(scale=sigma, size=(len(source_index), 3))

    R = Rotation.random(random_state=rng).as_matrix()
    length = rng.uniform(0.0, max_translation * diagonal)
    t = length * _unit(rng.normal(size=3))
    c = V[source_index].mean(axis=0)
    motion = rigid(R, c + t - R @ c)
    source = apply_transform(source, motion)

    target, target_index = _with_outliers(target, target_index, outliers, rng)
    source, source_index = _with_outliers(source, source_index, outliers, rng)
    for a in (source, target, source_index, target_index):
        a.flags.writeable = False
    return ViewPair(
        source=source,
        target=target,
        truth=invert_rigid(motion),
        overlap=achieved,
        spacing=float(spacing),
        diagonal=diagonal,
        source_index=source_index,
        target_index=target_index,
        directions=np.stack([d1, d2]),
    )


def registration_error(transform, truth, source) -> tuple[float, float]:
    """``(rotation degrees, translation)`` of a registration ``transform (4, 4)`` against the
    true ``truth (4, 4)`` (both map ``source`` onto the target).

    Rotation: the angle, in [0, 180], of ``truth^-1 @ transform``. Translation: the distance
    between where the two transforms put the centroid of ``source (m, 3)`` (all its rows,
    points' units), so it does not depend on where the origin is.
    """
    T = np.asarray(transform, dtype=np.float64)
    c = as_points(source, name="source").mean(axis=0)
    rotation = rotation_angle_deg(invert_rigid(truth) @ T)
    shift = float(np.linalg.norm(apply_transform(c[None], T)[0] - apply_transform(c[None], truth)[0]))
    return rotation, shift


def oracle_floor(pair: ViewPair) -> tuple[float, float]:
    """:func:`registration_error` of the Kabsch fit on the known correspondences of ``pair``
    (the model vertices both views hold, each with the noise its view gave it; no outliers):
    about the best any registration can do at that noise."""
    from ..alignment.icp import kabsch

    s, t = pair.shared_rows()
    return registration_error(kabsch(pair.source[s], pair.target[t]), pair.truth, pair.source)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _overlap(in_a: np.ndarray, in_b: np.ndarray) -> float:
    smaller = min(int(in_a.sum()), int(in_b.sum()))
    return int(np.count_nonzero(in_a & in_b)) / smaller if smaller else 0.0


def _bisect_angle(N, in_a, d1, side, goal) -> tuple[float, float]:
    """``(angle, overlap)``: the angle from ``d1`` towards ``side`` whose view's overlap with
    ``in_a`` is closest to ``goal`` among the bisection's steps (overlap 1 at angle 0, 0 at pi)."""
    lo, hi = 0.0, math.pi
    best = (math.inf, 0.0, 1.0)
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        d2 = math.cos(mid) * d1 + math.sin(mid) * side
        in_b = N @ d2 > 0
        got = _overlap(in_a, in_b) if in_b.sum() >= 3 else 0.0
        if abs(got - goal) < best[0]:
            best = (abs(got - goal), mid, got)
        if got > goal:
            lo = mid
        else:
            hi = mid
    return best[1], best[2]


def _with_outliers(points: np.ndarray, index: np.ndarray, share: float, rng: np.random.Generator):
    """``points`` and their ``index`` with ``round(share x len)`` uniform points of their
    bounding box appended (index -1), all rows then shuffled together."""
    k = round(share * len(points))
    lo, hi = points.min(axis=0), points.max(axis=0)
    points = np.concatenate([points, rng.uniform(lo, hi, size=(k, 3))])
    index = np.concatenate([index, np.full(k, -1)]).astype(np.int64)
    order = rng.permutation(len(points))
    return np.ascontiguousarray(points[order]), index[order]

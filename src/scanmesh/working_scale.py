"""A power-of-two scale that brings far-out coordinates into the range the predicates need.

The exact predicates multiply up to four coordinate differences (in-circle), and lengths
are compared squared; coordinates spanning more than about 1e75 or less than about 1e-75
overflow or underflow them. Multiplying every coordinate by a power of two is exact and
commutes with each operation (every product, sum and comparison scales exactly), so a
pipeline run on the scaled points makes the same decisions and gives the same mesh.
"""

from __future__ import annotations

import numpy as np

# bounding-box sizes worked on as they are (the usual units); others are scaled first
SCALE_FREE = (2.0**-64, 2.0**64)


def working_scale(points: np.ndarray) -> float:
    """A power of two bringing the largest side of the bounding box of ``points (n, d)``
    into [1, 2) when it is outside :data:`SCALE_FREE`; 1.0 otherwise (and for no or equal
    points). The scaled coordinates stay below 2**54: distinct floats near ``x`` differ by
    at least ``|x| * 2**-52``."""
    if len(points) == 0:
        return 1.0
    half = float(np.max(points.max(axis=0) * 0.5 - points.min(axis=0) * 0.5))  # no overflow
    if half == 0.0 or SCALE_FREE[0] <= 2.0 * half <= SCALE_FREE[1]:
        return 1.0
    _, e = np.frexp(half)
    return float(np.ldexp(1.0, -int(e)))  # 2 * half * scale in [1, 2)


def to_working(points: np.ndarray) -> tuple[np.ndarray, float]:
    """``(points in working units, scale)``: ``points`` itself (not copied) when the
    :func:`working_scale` is 1, else a scaled copy."""
    scale = working_scale(points)
    return (points, 1.0) if scale == 1.0 else (points * scale, scale)


def scaled_pose(pose: np.ndarray | None, scale: float) -> np.ndarray | None:
    """A 4x4 rigid ``pose`` (a scanner's viewpoint) for points multiplied by ``scale``: the
    same rotation, the translation scaled; None stays None."""
    if pose is None:
        return None
    out = np.array(pose, dtype=np.float64)
    out[:3, 3] *= scale
    return out


def unscaled(value: float, scale: float, power: int = 1) -> float:
    """``value`` measured on points multiplied by ``scale`` (a power of two), in the original
    units: divided by ``scale ** power`` exactly (a length: 1, an area: 2, a volume: 3),
    ``inf`` or 0 where that leaves the float range."""
    _, e = np.frexp(scale)  # scale = 2 ** (e - 1)
    with np.errstate(over="ignore", under="ignore"):
        return float(np.ldexp(value, -(int(e) - 1) * power))

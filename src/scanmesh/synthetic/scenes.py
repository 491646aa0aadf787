"""Scenes seen from inside, made of analytic primitives with exact ray casting and distance.

A :class:`Scene` is a union of two kinds of surface, in metres, z up:

- axis-aligned **boxes** ``(lo, hi)``: the six faces of the box. The same primitive serves
  as a room's shell (seen from inside), as furniture, buildings and cars (seen from
  outside), and, flat (``lo[2] == hi[2]``), as a rectangle of ground;
- **tubes** along x: the part ``z >= z_min`` of the cylinder of ``radius`` about the line
  ``y = y_axis, z = z_axis`` for ``x0 <= x <= x1``, open at both ends (a tunnel's vault
  above its floor).

Every face of a box and every tube is one numbered *part* (``Scene.part_names``): box
``k`` owns parts ``6 k + 2 axis + side`` (side 0 the ``lo`` face, 1 the ``hi`` one), the
tubes follow. :meth:`Scene.cast` gives each ray's first hit, :meth:`Scene.distance` the
exact distance to the union of the surfaces (hidden faces included: a cabinet's back
against the wall is surface too). Both are closed form, vectorised over the points.

Scenes: :func:`room` (a 6 x 4 x 3 m room with furniture), :func:`street` (40 m of street
between two rows of facades, with cars and open sky), :func:`tunnel` (60 m of round tunnel
of radius 3 m over a flat floor). Each carries a ``sensor_pose``: a level sensor standing
inside, turned so that the azimuth seam (its -x axis) faces a plain wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import as_points

_CHUNK = 1 << 18  # rays or points per vectorised pass: bounds the temporaries


def sensor_pose(position, *, yaw_deg: float = 0.0) -> np.ndarray:
    """Pose ``(4, 4)`` (sensor to world) of a level sensor at ``position`` turned ``yaw_deg``
    about z: its x axis points at azimuth ``yaw_deg`` in the world's xy plane."""
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    pose = np.eye(4)
    pose[:2, :2] = [[c, -s], [s, c]]
    pose[:3, 3] = np.asarray(position, dtype=np.float64)
    return pose


@dataclass(frozen=True, eq=False)
class Scene:
    """A union of boxes ``(k, 2, 3)`` (``lo``, ``hi`` corners) and tubes ``(m, 6)``
    (``x0, x1, y_axis, z_axis, radius, z_min``), named, with a default ``sensor_pose (4, 4)``."""

    name: str
    boxes: np.ndarray
    box_names: tuple[str, ...]
    tubes: np.ndarray
    tube_names: tuple[str, ...]
    sensor_pose: np.ndarray

    def __post_init__(self) -> None:
        boxes = np.asarray(self.boxes, dtype=np.float64).reshape(-1, 2, 3)
        tubes = np.asarray(self.tubes, dtype=np.float64).reshape(-1, 6)
        if len(boxes) != len(self.box_names) or len(tubes) != len(self.tube_names):
            raise ValueError("one name per box and per tube")
        if np.any(boxes[:, 0] > boxes[:, 1]):
            raise ValueError("every box needs lo <= hi")
        if np.any(tubes[:, 0] > tubes[:, 1]) or not np.all(tubes[:, 4] > 0):
            raise ValueError("every tube needs x0 <= x1 and a positive radius")
        for name, value in (("boxes", boxes), ("tubes", tubes), ("sensor_pose", np.asarray(self.sensor_pose, dtype=np.float64))):
            value.flags.writeable = False
            object.__setattr__(self, name, value)

    @property
    def part_names(self) -> tuple[str, ...]:
        """Names of the parts, in part order: ``"room x-"``, ``"table z+"`` ... then the tubes."""
        faces = tuple(f"{name} {axis}{side}" for name in self.box_names for axis in "xyz" for side in "-+")
        return faces + self.tube_names

    def cast(self, origins, directions) -> tuple[np.ndarray, np.ndarray]:
        """First hits of the rays ``origins + t directions``, ``t > 0`` (both ``(n, 3)``,
        directions of unit length, so ``t`` is the range in metres).

        Returns ``(range (n,) float64, part (n,) int32)``: ``inf`` and ``-1`` for a ray that
        hits nothing.
        """
        o, d = as_points(origins, name="origins"), as_points(directions, name="directions")
        if o.shape != d.shape:
            raise ValueError(f"origins {o.shape} and directions {d.shape} differ in shape")
        t = np.full(len(o), np.inf)
        part = np.full(len(o), -1, dtype=np.int32)
        for s in range(0, len(o), _CHUNK):
            cut = slice(s, s + _CHUNK)
            for k, (lo, hi) in enumerate(self.boxes):
                t_box, face = _box_hit(lo, hi, o[cut], d[cut])
                _keep_nearer(t[cut], part[cut], t_box, 6 * k + face)
            for k, tube in enumerate(self.tubes):
                _keep_nearer(t[cut], part[cut], _tube_hit(tube, o[cut], d[cut]), 6 * len(self.boxes) + k)
        return t, part

    def distance(self, points) -> np.ndarray:
        """Exact distance ``(n,)`` from each of ``points (n, 3)`` to the scene's surface."""
        p = as_points(points)
        best = np.full(len(p), np.inf)
        for s in range(0, len(p), _CHUNK):
            q, out = p[s:s + _CHUNK], best[s:s + _CHUNK]
            for lo, hi in self.boxes:
                np.minimum(out, _box_distance(lo, hi, q), out=out)
            for tube in self.tubes:
                np.minimum(out, _tube_distance(tube, q), out=out)
        return best


def _keep_nearer(t, part, t_new, part_new) -> None:
    """Keep, in place, the nearer of the hits ``(t, part)`` and ``(t_new, part_new)`` (a part
    per ray or one for all)."""
    better = t_new < t
    t[better] = t_new[better]
    part[better] = np.broadcast_to(part_new, t_new.shape)[better]


def _box_hit(lo, hi, o, d) -> tuple[np.ndarray, np.ndarray]:
    """First hit ``t (n,)`` (inf = none) of the rays on the faces of box ``[lo, hi]``, and the
    face ``2 axis + side`` hit: the entry face from outside, the exit face from inside."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1, t2 = (lo - o) * inv, (hi - o) * inv
    tmin, tmax = np.minimum(t1, t2), np.maximum(t1, t2)
    parallel = d == 0  # a ray parallel to a slab: inside it for every t, or never
    inside = (lo <= o) & (o <= hi)
    tmin[parallel] = np.where(inside[parallel], -np.inf, np.inf)
    tmax[parallel] = np.where(inside[parallel], np.inf, -np.inf)
    rows = np.arange(len(o))
    near_axis, far_axis = np.argmax(tmin, axis=1), np.argmin(tmax, axis=1)
    t_near, t_far = tmin[rows, near_axis], tmax[rows, far_axis]
    crosses = t_near <= t_far
    entering = crosses & (t_near > 0)
    leaving = crosses & ~entering & (t_far > 0)
    t = np.where(entering, t_near, np.where(leaving, t_far, np.inf))
    # entering through the hi face when moving down the axis; leaving through hi when moving up
    near_face = 2 * near_axis + (d[rows, near_axis] < 0)
    far_face = 2 * far_axis + (d[rows, far_axis] > 0)
    return t, np.where(entering, near_face, far_face).astype(np.int32)


def _tube_hit(tube, o, d) -> np.ndarray:
    """First hit ``t (n,)`` (inf = none) of the rays on a tube ``(x0, x1, y_axis, z_axis, radius, z_min)``."""
    x0, x1, yc, zc, r, z_min = tube
    v, w = o[:, 1] - yc, o[:, 2] - zc
    a = d[:, 1] ** 2 + d[:, 2] ** 2
    b = v * d[:, 1] + w * d[:, 2]
    c = v * v + w * w - r * r
    disc = b * b - a * c
    best = np.full(len(o), np.inf)
    ok = (a > 0) & (disc >= 0)
    root = np.sqrt(disc[ok])
    q = -(b[ok] + np.copysign(root, b[ok]))  # the stable pair of roots q / a and c / q
    with np.errstate(divide="ignore", invalid="ignore"):
        candidates = (q / a[ok], c[ok] / q)
    for t in candidates:
        x = o[ok, 0] + t * d[ok, 0]
        z = o[ok, 2] + t * d[ok, 2]
        valid = (t > 0) & (x >= x0) & (x <= x1) & (z >= z_min)
        best[ok] = np.where(valid & (t < best[ok]), t, best[ok])
    return best


def _box_distance(lo, hi, p) -> np.ndarray:
    """Distance ``(n,)`` from ``p`` to the faces of box ``[lo, hi]``: to the box from outside,
    to the nearest face from inside."""
    outside = np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=1)
    depth = np.minimum(p - lo, hi - p).min(axis=1)
    return np.where(depth > 0, depth, outside)


def _tube_distance(tube, p) -> np.ndarray:
    """Distance ``(n,)`` from ``p`` to a tube: the surface is the arc ``z >= z_min`` of the
    circle times the interval ``[x0, x1]``, so the squared distance is the sum of the two."""
    x0, x1, yc, zc, r, z_min = tube
    along = np.maximum(np.maximum(x0 - p[:, 0], p[:, 0] - x1), 0.0)
    v, w = p[:, 1] - yc, p[:, 2] - zc
    rho = np.hypot(v, w)
    s0 = max(-1.0, (z_min - zc) / r)  # the arc: sin(angle) >= s0
    # a point whose radial projection lies on the arc is nearest to that projection;
    # any other is nearest to the arc's nearer end (distance grows with the angle between)
    end_y, end_z = r * math.sqrt(1.0 - s0 * s0), r * s0
    to_end = np.hypot(np.abs(v) - end_y, w - end_z)
    across = np.where(w >= s0 * rho, np.abs(rho - r), to_end)
    return np.hypot(across, along)


def _box(lo, hi) -> list[list[float]]:
    return [list(map(float, lo)), list(map(float, hi))]


def room(width: float = 6.0, depth: float = 4.0, height: float = 3.0, *, furniture: bool = True) -> Scene:
    """A ``width x depth x height`` room (x, y, z; floor at z = 0, corner at the origin) with,
    unless ``furniture=False``, a sofa, a table with a box on it and a tall cabinet against a
    wall (blocks of 0.3 to 2 m: occluders and depth jumps). The sensor stands at 1.4 m,
    off-centre; its seam faces the x = 0 wall between the sofa and the table."""
    boxes, names = [_box((0, 0, 0), (width, depth, height))], ["room"]
    if furniture:
        sx, sy = width / 6.0, depth / 4.0  # furniture scales with the room
        items = {
            "sofa": ((0.2 * sx, 0.2 * sy, 0.0), (0.9 * sx, 1.6 * sy, 0.8)),
            "table": ((1.2 * sx, 2.8 * sy, 0.0), (2.4 * sx, 3.6 * sy, 0.75)),
            "box": ((1.5 * sx, 3.0 * sy, 0.75), (1.9 * sx, 3.3 * sy, 1.05)),
            "cabinet": ((4.6 * sx, 0.0, 0.0), (5.5 * sx, 0.5 * sy, min(2.0, height))),
        }
        for name, (lo, hi) in items.items():
            boxes.append(_box(lo, hi))
            names.append(name)
    pose = sensor_pose((0.55 * width, 0.475 * depth, min(1.4, 0.5 * height)))
    return Scene("room", np.array(boxes), tuple(names), np.zeros((0, 6)), (), pose)


# (x0, x1, height) of the buildings on each side of the street, for a 40 m street
_NORTH = ((-20.0, -9.0, 12.0), (-7.0, 2.0, 9.0), (3.5, 12.0, 15.0), (14.0, 20.0, 10.0))
_SOUTH = ((-20.0, -12.0, 10.0), (-10.0, 4.0, 14.0), (6.0, 20.0, 8.0))
# (x0, y0) of the 4.4 x 1.8 x 1.5 m cars
_CARS = ((-8.0, -5.0), (5.0, 3.4), (12.0, -4.8))


def street(length: float = 40.0, *, width: float = 12.0, building_depth: float = 8.0) -> Scene:
    """``length`` metres of street along x (centred on the origin), ``width`` between the
    facades (y = -width/2 and +width/2), ground at z = 0 out to the backs of the buildings:
    four buildings north, three south (8 to 15 m tall, gaps of 1.5 to 2 m between them),
    three parked cars, open sky (rays up or out of the ends hit nothing). The sensor stands
    at 1.8 m near the middle, its seam facing the south facade."""
    scale = length / 40.0
    half, back = 0.5 * width, 0.5 * width + building_depth
    boxes = [_box((-0.5 * length, -back, 0.0), (0.5 * length, back, 0.0))]
    names = ["ground"]
    for side, rows, (y0, y1) in (("north", _NORTH, (half, back)), ("south", _SOUTH, (-back, -half))):
        for k, (x0, x1, h) in enumerate(rows):
            boxes.append(_box((x0 * scale, y0, 0.0), (x1 * scale, y1, h)))
            names.append(f"{side} building {k}")
    for k, (x0, y0) in enumerate(_CARS):
        y0 *= width / 12.0
        boxes.append(_box((x0 * scale, y0, 0.0), (x0 * scale + 4.4, y0 + 1.8, 1.5)))
        names.append(f"car {k}")
    pose = sensor_pose((0.5 * scale, 0.5, 1.8), yaw_deg=90.0)
    return Scene("street", np.array(boxes), tuple(names), np.zeros((0, 6)), (), pose)


def tunnel(radius: float = 3.0, length: float = 60.0, *, axis_height: float = 1.0) -> Scene:
    """A round tunnel along x from 0 to ``length``: the vault of ``radius`` about the axis
    ``axis_height`` above a flat floor at z = 0 (the floor as wide as the vault at that
    height), open at both ends. The sensor stands at 1.5 m a third of the way in, off the
    axis, its seam facing the wall."""
    if not 0 <= axis_height < radius:
        raise ValueError(f"need 0 <= axis_height < radius, got {axis_height}, {radius}")
    half = math.sqrt(radius * radius - axis_height * axis_height)
    floor = np.array([_box((0.0, -half, 0.0), (length, half, 0.0))])
    vault = np.array([[0.0, length, 0.0, axis_height, radius, 0.0]])
    pose = sensor_pose((length / 3.0, 0.25 * radius, 1.5), yaw_deg=90.0)
    return Scene("tunnel", floor, ("floor",), vault, ("vault",), pose)


SCENES = {"room": room, "street": street, "tunnel": tunnel}

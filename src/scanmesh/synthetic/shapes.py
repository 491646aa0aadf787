"""Analytic test shapes with exact ray intersection: sphere, torus, bumpy blob, holed terrain.

Each shape lives in its own frame (z up): the closed shapes are centred at the origin,
the terrain is the height field ``z = f(x, y)`` over ``|x|, |y| <= half`` with a round
hole. Lengths are in arbitrary units; the defaults are about one unit in size.

Common methods (points are ``(n, 3) float64`` in the shape's frame):

- ``intersect(origins, directions) -> t (n,)``: range of the first hit along each unit
  ray, NaN for a miss (see :mod:`scanmesh.synthetic.fields` for the accuracy).
- ``implicit(points) -> (n,)``: the implicit function, negative inside / below, NaN
  off the terrain's domain.
- ``normals_at(points) -> (n, 3)``: unit normals (outward / upward) at surface points.
- ``project(points) -> (foot (n, 3), distance (n,))`` and ``distance(points) -> (n,)``:
  closest surface points and the point-to-surface distance.
- ``sample_surface(n, seed) -> (points (n, 3), normals (n, 3))``: uniform by area.
- ``truth_mesh(resolution) -> Mesh``: a triangulation with vertices exactly on the
  surface and true vertex normals, about ``resolution`` edges across the shape.
- ``bounding_sphere -> (center (3,), radius)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..geometry import Mesh, as_points
from . import fields
from .tessellate import holed_square, icosphere, periodic_grid


def _points(a, name: str = "points") -> np.ndarray:
    """``a`` as ``(n, 3) float64``, writable (the kernels are compiled for writable arrays only)."""
    arr = as_points(a, name=name)
    return arr if arr.flags.writeable else arr.copy()


class Shape:
    """Base of the analytic shapes: the kernels' ``kind``/``params`` and the common methods."""

    name = "shape"
    kind: int
    params: np.ndarray
    lipschitz: float = 1.0
    size: float = 1.0

    @property
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre ``(3,)`` and radius of a ball holding the whole surface."""
        return np.zeros(3), self.size

    def intersect(self, origins, directions) -> np.ndarray:
        """``t (n,)``: distance along each unit ray ``origins + t directions`` to its first hit (NaN = miss).

        Origins must lie outside the shape (closed shapes); only hits with ``t >= 0`` count.
        """
        o, d = _points(origins, "origins"), _points(directions, "directions")
        if o.shape != d.shape:
            raise ValueError(f"origins {o.shape} and directions {d.shape} differ in shape")
        return fields.cast(self.kind, self.params, self.lipschitz, self.size, self.bounding_sphere[1], o, d)

    def implicit(self, points) -> np.ndarray:
        """The implicit function ``(n,)`` at ``points``: negative inside (or below the terrain)."""
        return fields.evaluate(self.kind, self.params, _points(points))[0]

    def normals_at(self, points) -> np.ndarray:
        """Unit normals ``(n, 3)`` at surface ``points``: the normalized gradient of :meth:`implicit`."""
        grads = fields.evaluate(self.kind, self.params, _points(points))[1]
        return grads / np.linalg.norm(grads, axis=1, keepdims=True)

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Closest surface points ``(n, 3)`` and distances ``(n,)`` (see :func:`fields.closest`)."""
        return fields.closest(self.kind, self.params, _points(points))

    def distance(self, points) -> np.ndarray:
        """Unsigned distance ``(n,)`` from each point to the surface."""
        return self.project(points)[1]

    def sample_surface(self, n: int, seed=None) -> tuple[np.ndarray, np.ndarray]:
        """``n`` points uniform by area on the surface and their unit normals, both ``(n, 3)``."""
        rng = np.random.default_rng(seed)
        chunks, have = [], 0
        while have < n:
            pts = self._candidates(rng, max(1024, 2 * (n - have)))
            chunks.append(pts)
            have += len(pts)
        pts = np.concatenate(chunks)[:n]
        return pts, self.normals_at(pts)

    def _candidates(self, rng: np.random.Generator, m: int) -> np.ndarray:
        raise NotImplementedError

    def truth_mesh(self, resolution: int = 64) -> Mesh:
        raise NotImplementedError

    def _mesh(self, vertices: np.ndarray, faces: np.ndarray, resolution: int) -> Mesh:
        return Mesh(vertices, faces, normals=self.normals_at(vertices), metadata={"shape": self.name, "resolution": resolution})


def _unit_vectors(rng: np.random.Generator, m: int) -> np.ndarray:
    v = rng.normal(size=(m, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _icosphere_level(resolution: int) -> int:
    # an icosphere of level L has about 5 * 2**L edges around a great circle
    return max(0, math.ceil(math.log2(max(resolution, 5) / 5)))


class Sphere(Shape):
    """The sphere of ``radius`` around the origin; intersection in closed form."""

    name = "sphere"
    kind = fields.SPHERE

    def __init__(self, radius: float = 1.0) -> None:
        if not radius > 0:
            raise ValueError(f"radius must be positive, got {radius}")
        self.radius = float(radius)
        self.size = self.radius
        self.params = np.array([self.radius])

    def _candidates(self, rng, m):
        return self.radius * _unit_vectors(rng, m)

    def truth_mesh(self, resolution: int = 64) -> Mesh:
        """Icosphere with vertices on the sphere."""
        verts, faces = icosphere(_icosphere_level(resolution))
        return self._mesh(self.radius * verts, faces, resolution)


class Torus(Shape):
    """Ring torus around the z axis: tube of radius ``minor`` around a circle of radius ``major``.

    ``F`` is the exact signed distance, so ray marching takes Lipschitz steps of 1.
    """

    name = "torus"
    kind = fields.TORUS

    def __init__(self, major: float = 1.0, minor: float = 0.35) -> None:
        if not 0 < minor < major:
            raise ValueError(f"need 0 < minor < major, got minor={minor}, major={major}")
        self.major, self.minor = float(major), float(minor)
        self.size = self.major + self.minor
        self.params = np.array([self.major, self.minor])

    def _candidates(self, rng, m):
        phi = rng.uniform(0, 2 * np.pi, m)
        theta = rng.uniform(0, 2 * np.pi, m)
        # the area element is proportional to R + r cos(theta)
        keep = rng.uniform(0, self.major + self.minor, m) < self.major + self.minor * np.cos(theta)
        return self._point(phi[keep], theta[keep])

    def _point(self, phi, theta):
        ring = self.major + self.minor * np.cos(theta)
        return np.stack([ring * np.cos(phi), ring * np.sin(phi), self.minor * np.sin(theta)], axis=-1)

    def truth_mesh(self, resolution: int = 64) -> Mesh:
        """``resolution`` segments around the ring, proportionally fewer (at least 8) around the tube."""
        n_ring = max(8, int(resolution))
        n_tube = max(8, round(n_ring * self.minor / self.major))
        phi, theta = np.meshgrid(np.arange(n_ring) * (2 * np.pi / n_ring), np.arange(n_tube) * (2 * np.pi / n_tube), indexing="ij")
        return self._mesh(self._point(phi, theta).reshape(-1, 3), periodic_grid(n_ring, n_tube), resolution)


# direction, amplitude, sharpness: four lobes and three dents deep enough to be concave
_BLOB_BUMPS = (
    ((1.0, 0.0, 1.0), 0.55, 4.0),
    ((-1.0, 0.2, -0.2), 0.50, 5.0),
    ((0.0, 1.0, -1.0), 0.45, 4.0),
    ((0.2, -1.0, 0.4), 0.40, 6.0),
    ((0.0, 0.0, 1.0), -0.30, 12.0),
    ((0.1, 1.0, 0.3), -0.25, 10.0),
    ((-0.7, -0.2, -1.0), -0.25, 10.0),
)


class Blob(Shape):
    """Closed star-shaped blob ``|p| = r(u)``, ``r(u) = radius (1 + sum_k a_k exp(kappa_k (u.c_k - 1)))``.

    ``bumps`` is a sequence of ``(direction, amplitude, kappa)``; positive amplitudes make
    lobes, negative ones dents (concave where ``|a| kappa`` exceeds about ``1 + a``). The
    negative amplitudes must sum to more than -1 so that ``r > 0``.
    """

    name = "blob"
    kind = fields.BLOB

    def __init__(self, radius: float = 1.0, bumps: Sequence = _BLOB_BUMPS) -> None:
        if not radius > 0:
            raise ValueError(f"radius must be positive, got {radius}")
        rows = []
        for direction, amp, kappa in bumps:
            c = np.asarray(direction, dtype=np.float64)
            if not kappa > 0 or c.shape != (3,) or not np.linalg.norm(c) > 0:
                raise ValueError(f"a bump needs a nonzero 3-vector direction and kappa > 0, got {direction}, {kappa}")
            rows.append([*(c / np.linalg.norm(c)), float(amp), float(kappa)])
        table = np.array(rows, dtype=np.float64).reshape(-1, 5)
        amps, kappas = table[:, 3], table[:, 4]
        if not 1.0 + amps[amps < 0].sum() > 0:
            raise ValueError("the dents are too deep: the negative amplitudes must sum to more than -1")
        self.radius = float(radius)
        # |tangential gradient of r| <= radius * sum |a| sqrt(kappa / e)
        slope = self.radius * np.sum(np.abs(amps) * np.sqrt(kappas / np.e))
        self.params = np.concatenate([[self.radius, slope, len(table)], table.ravel()])
        # r over a dense set of directions, widened by slope * (covering radius of the set)
        dirs, faces = icosphere(5)
        r = 1.0 - self.implicit(dirs)
        cover = np.arccos(np.clip(np.einsum("ij,ij->i", dirs[faces[:, 0]], dirs[faces[:, 1]]), -1, 1)).max()
        self.r_min, self.r_max = r.min() - slope * cover, r.max() + slope * cover
        self.size = self.r_max
        # outside the blob |p| > r_min, so |grad F| <= sqrt(1 + (slope / r_min)^2)
        self.lipschitz = math.sqrt(1.0 + (slope / self.r_min) ** 2)
        self._area_bound = self.r_max * math.hypot(self.r_max, slope)

    def surface_point(self, directions) -> np.ndarray:
        """The surface points ``r(u) u`` ``(n, 3)`` in the given directions ``(n, 3)`` (normalized here)."""
        u = _points(directions, "directions")
        u = u / np.linalg.norm(u, axis=1, keepdims=True)
        return (1.0 - self.implicit(u))[:, None] * u

    def _candidates(self, rng, m):
        u = _unit_vectors(rng, m)
        f, grad = fields.evaluate(self.kind, self.params, u)
        r = 1.0 - f
        tangential = np.linalg.norm(u - grad, axis=1)
        # the area element over the unit sphere is r sqrt(r^2 + |grad_t r|^2)
        keep = rng.uniform(0, self._area_bound, m) < r * np.hypot(r, tangential)
        return r[keep, None] * u[keep]

    def truth_mesh(self, resolution: int = 64) -> Mesh:
        """Icosphere mapped radially onto the blob."""
        verts, faces = icosphere(_icosphere_level(resolution))
        return self._mesh(self.surface_point(verts), faces, resolution)


# centre x, centre y, amplitude, width: three hills and a valley
_TERRAIN_BUMPS = (
    (-0.4, 0.3, 0.35, 0.30),
    (0.5, 0.5, 0.20, 0.25),
    (0.1, -0.6, -0.25, 0.30),
    (-0.6, -0.5, 0.15, 0.20),
)


class Terrain(Shape):
    """Height field ``z = tilt . (x, y) + sum_k a_k exp(-|(x, y) - c_k|^2 / (2 s_k^2))``.

    Defined over the square ``|x|, |y| <= half`` minus the disk of ``hole_radius``
    around ``hole_center``, which must lie inside the square. An open surface, seen
    from both sides; normals point up.
    """

    name = "terrain"
    kind = fields.TERRAIN

    def __init__(
        self,
        half: float = 1.0,
        hole_center: tuple[float, float] = (0.25, -0.2),
        hole_radius: float = 0.3,
        tilt: tuple[float, float] = (0.08, -0.05),
        bumps: Sequence = _TERRAIN_BUMPS,
    ) -> None:
        hx, hy = map(float, hole_center)
        if not (half > 0 and hole_radius > 0 and abs(hx) + hole_radius < half and abs(hy) + hole_radius < half):
            raise ValueError("need half > 0 and a hole of positive radius strictly inside the square")
        table = np.array([[float(v) for v in b] for b in bumps], dtype=np.float64).reshape(-1, 4)
        if np.any(table[:, 3] <= 0):
            raise ValueError("bump widths must be positive")
        amps = table[:, 2]
        tx, ty = map(float, tilt)
        self.half, self.hole_center, self.hole_radius = float(half), (hx, hy), float(hole_radius)
        spread = (abs(tx) + abs(ty)) * self.half
        self.z_range = (amps[amps < 0].sum() - spread, amps[amps > 0].sum() + spread)
        slope = math.hypot(tx, ty) + np.sum(np.abs(amps) / table[:, 3]) * math.exp(-0.5)
        self.lipschitz = math.sqrt(1.0 + slope**2)
        self._area_bound = self.lipschitz
        self.size = math.sqrt(2.0) * self.half
        self.params = np.concatenate([[self.half, *self.z_range, hx, hy, self.hole_radius, tx, ty, len(table)], table.ravel()])

    @property
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        zlo, zhi = self.z_range
        return np.array([0.0, 0.0, 0.5 * (zlo + zhi)]), math.hypot(self.size, 0.5 * (zhi - zlo))

    def height(self, xy) -> np.ndarray:
        """``f(x, y)`` ``(n,)`` at ``xy (n, 2)`` (defined also over the hole and outside the square)."""
        xy = as_points(xy, name="xy", dims=2)
        return -fields.evaluate(self.kind, self.params, np.column_stack([xy, np.zeros(len(xy))]))[0]

    def implicit(self, points) -> np.ndarray:
        """``z - f(x, y)`` ``(n,)``, NaN where ``(x, y)`` is off the domain (outside the square or in the hole)."""
        pts = _points(points)
        values = fields.evaluate(self.kind, self.params, pts)[0]
        return np.where(fields.in_domain(self.params, pts), values, np.nan)

    def _lift(self, xy: np.ndarray) -> np.ndarray:
        return np.column_stack([xy, self.height(xy)])

    def _candidates(self, rng, m):
        xy = rng.uniform(-self.half, self.half, (m, 2))
        pts = np.column_stack([xy, np.zeros(m)])
        grads = fields.evaluate(self.kind, self.params, pts)[1]
        weight = np.linalg.norm(grads, axis=1)  # sqrt(1 + |grad f|^2), the area element
        keep = fields.in_domain(self.params, pts) & (rng.uniform(0, self._area_bound, m) < weight)
        return self._lift(xy[keep])

    def truth_mesh(self, resolution: int = 64) -> Mesh:
        """Rays from the hole's centre to the square's border (see :func:`tessellate.holed_square`)."""
        xy, faces = holed_square(self.half, self.hole_center, self.hole_radius, int(resolution))
        return self._mesh(self._lift(xy), faces, resolution)


SHAPES = {"sphere": Sphere, "torus": Torus, "blob": Blob, "terrain": Terrain}


def make_shape(name: str) -> Shape:
    """The shape called ``name`` (one of :data:`SHAPES`) with its default parameters."""
    try:
        return SHAPES[name]()
    except KeyError:
        raise ValueError(f"unknown shape {name!r}; choose one of {', '.join(SHAPES)}") from None

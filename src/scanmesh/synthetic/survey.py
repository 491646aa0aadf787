"""A synthetic airborne LiDAR survey of any size, streamed chunk by chunk and seeded: test and benchmark data.

>>> from scanmesh.synthetic.survey import plan_survey, survey_chunks, write_survey
>>> plan = plan_survey(100_000, seed=1, density=2.0)     # about 50,000 m^2
>>> sum(len(c) for c in survey_chunks(plan, chunk=30_000))
100000
>>> write_survey("big.laz", 100_000_000)                 # doctest: +SKIP

The scene, in metres, UTM zone 32N (EPSG:32632) around E 500,000 m, N 5,400,000 m: a
square of ``points / density`` m^2 (the mean density counts water, which returns nothing).
Fractal ground (gradient-noise octaves, 2 km to 8 m); settlements of rectangular buildings
with flat or gabled roofs; lakes and a meandering river, where no pulse returns; forest,
whose pulses return up to 4 times along the ray. It is flown in parallel north-south
strips (alternately north and south, :data:`OVERLAP` side overlap by default) by an
oscillating-mirror scanner whose aircraft speed varies along each strip and whose pulse
rate varies from strip to strip, so the density is not uniform: overlaps hold twice
the points, and strips and stretches of them differ by 2-3x. Points come in the order
a real file holds them: strip, then scan line, then pulse (``gps_time`` never decreases).

Classes (ASPRS): 2 ground, 3/4/5 low/medium/high vegetation, 6 building. A pulse that
lands just outside a building's footprint gives a *wall column*: 3 to 15 returns at one
``x, y`` on the wall (after quantisation) from the roof's edge down to the ground (its foot
class 2, the rest 6), the degenerate input a 2.5-D triangulation must survive.

Files are LAS 1.4, point format 6 (30 bytes: return numbers up to 15, ``gps_time``,
``point_source_id`` = strip number from 1, scan angle, scan direction and edge-of-line
flags), scale 0.01 m, offsets the survey's centre rounded to 1 km (z offset 0), the CRS as
an OGC WKT VLR (what LAS 1.4 prescribes for format 6; laspy's ``header.parse_crs()``
reads it when pyproj is installed). A ``.laz`` is compressed by lazrs, in parallel when
laspy offers it (the same bytes either way).

Every random number of a point is a hash of ``(seed, strip, line, pulse)``: the same
arguments give the same points and the same file bytes whatever the chunk size, and
memory is bounded by the chunk, not the survey. The survey holds exactly ``points``:
its size is planned so that the strips hold that many (estimated by generating a sample
of the scan lines), and the last strip stops where the count is reached (or goes on a
little beyond the square when the estimate fell short).
"""

from __future__ import annotations

import collections
import datetime
import math
import os
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import MissingDependencyError, ScanmeshError
from . import survey_kernels as K

CENTRE = (500_000.0, 5_400_000.0)  # easting, northing (m), UTM zone 32N
OVERLAP = 0.25  # side overlap of neighbouring strips, a fraction of the swath
DENSITY = 10.0  # points per m^2 over the surveyed square, water included
CHUNK = 1 << 19  # points generated and written per step
BLOCK_POINTS = 1 << 16  # pulses per block of scan lines, the unit of work of one thread
HALF_FOV = 20.0  # degrees each side of nadir
SPEED = 60.0  # m/s, the aircraft's mean ground speed
TURN = 90.0  # s between strips
SWATH = 600.0  # m, the widest swath; smaller surveys fly at least 3 strips
SURVEY_DATE = datetime.date(2024, 6, 1)
# adjusted standard GPS time (GPS seconds - 1e9) of 09:00 UTC on SURVEY_DATE, the first pulse
GPS_START = (SURVEY_DATE - datetime.date(1980, 1, 6)).days * 86400.0 + 9 * 3600 + 18 - 1e9
BLOCK = 40.0  # m, the lattice of building plots in a settlement (one building per plot at most)
SAMPLE = 200_000  # pulses generated to estimate how many points a planned survey holds
MAX_SIDE = 40_000.0  # m: LAS's 32-bit integers at 0.01 m reach +-21.47 km from the offset

# EPSG:32632 as OGC WKT 1 (as GDAL writes it), so no CRS library is needed to write it
WKT_32632 = (
    'PROJCS["WGS 84 / UTM zone 32N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,'
    'AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],PRIMEM["Greenwich",0,AUTHORITY["EPSG","8901"]],'
    'UNIT["degree",0.0174532925199433,AUTHORITY["EPSG","9122"]],AUTHORITY["EPSG","4326"]],'
    'PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",9],'
    'PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],PARAMETER["false_northing",0],'
    'UNIT["metre",1,AUTHORITY["EPSG","9001"]],AXIS["Easting",EAST],AXIS["Northing",NORTH],AUTHORITY["EPSG","32632"]]'
)


@dataclass(frozen=True)
class SurveyPlan:
    """Everything a survey's points are a function of (see :func:`plan_survey`). Metres, UTM 32N.

    ``bounds = (x0, y0, x1, y1)`` the surveyed square; ``offsets (3,)`` the LAS offsets;
    ``strips (k, S_FIELDS)`` and ``counts (k, 2)`` (pulses per line, lines) of the flight
    strips, west to east (columns ``survey_kernels.S_*``); ``buildings (b, B_FIELDS)``
    (columns ``survey_kernels.B_*``: centre, orientation, half sizes, base, eave height,
    roof rise, albedo); ``lakes``: one ``(m, 2)`` polygon each; ``river``: ``(r, 2, 2)``,
    the left and right bank at each of ``r`` cross-sections (the water between consecutive
    ones is a quadrilateral).
    """

    points: int
    seed: int
    density: float
    overlap: float
    bounds: tuple[float, float, float, float]
    offsets: np.ndarray
    strips: np.ndarray = field(repr=False)
    counts: np.ndarray = field(repr=False)
    buildings: np.ndarray = field(repr=False)
    lakes: tuple[np.ndarray, ...] = field(repr=False)
    river: np.ndarray = field(repr=False)
    scene: tuple = field(repr=False)  # the arrays the kernels take (survey_kernels.fill)

    @property
    def area(self) -> float:
        """The surveyed square's area (m^2)."""
        x0, y0, x1, y1 = self.bounds
        return (x1 - x0) * (y1 - y0)

    @cached_property
    def water(self) -> tuple[np.ndarray, ...]:
        """Every water polygon ``(m, 2)``: the lakes, then the river as one polygon (left bank, right bank back)."""
        return (*self.lakes, np.concatenate([self.river[:, 0], self.river[::-1, 1]]))


@dataclass(frozen=True)
class SurveyChunk:
    """Consecutive points of a survey: ``records (n,)`` in LAS point format 6 (``survey_kernels.RECORD``).

    Coordinates as a LAS reader gives them, ``x = X * 0.01 + offset`` (m, float64).
    """

    records: np.ndarray
    offsets: np.ndarray

    def __len__(self) -> int:
        return len(self.records)

    @property
    def x(self) -> np.ndarray:
        return self.records["X"] * K.SCALE + self.offsets[0]

    @property
    def y(self) -> np.ndarray:
        return self.records["Y"] * K.SCALE + self.offsets[1]

    @property
    def z(self) -> np.ndarray:
        return self.records["Z"] * K.SCALE + self.offsets[2]

    @property
    def return_number(self) -> np.ndarray:
        return self.records["bit_fields"] & 15

    @property
    def number_of_returns(self) -> np.ndarray:
        return self.records["bit_fields"] >> 4

    @property
    def classification(self) -> np.ndarray:
        return self.records["classification"]

    @property
    def intensity(self) -> np.ndarray:
        return self.records["intensity"]

    @property
    def gps_time(self) -> np.ndarray:
        """Adjusted standard GPS time (s)."""
        return self.records["gps_time"]

    @property
    def strip(self) -> np.ndarray:
        """The flight strip, from 1 (the record's ``point_source_id``)."""
        return self.records["point_source_id"]


@dataclass(frozen=True)
class SurveyResult:
    """What :func:`write_survey` wrote: ``points``, the square's ``area`` (m^2), the header's
    ``mins``/``maxs`` (3,) (m), the file's ``size`` (bytes) and the ``seconds`` it took."""

    path: str
    points: int
    area: float
    mins: tuple[float, float, float]
    maxs: tuple[float, float, float]
    size: int
    seconds: float
    strips: int
    buildings: int
    lakes: int


def plan_survey(points: int, *, seed: int = 0, density: float = DENSITY, overlap: float = OVERLAP) -> SurveyPlan:
    """Plan a survey of exactly ``points`` returns (>= 1) at ``density`` points per m^2
    (mean over the square, > 0), strips overlapping by ``overlap`` (0 <= overlap <= 0.6) of
    their swath, from ``seed`` (>= 0). Takes well under a second at any size."""
    points, seed = _whole(points, "points", 1), _whole(seed, "seed", 0)
    if not (math.isfinite(density) and density > 0):
        raise ScanmeshError(f"density must be a positive number of points per m^2, got {density}")
    if not 0 <= overlap <= 0.6:
        raise ScanmeshError(f"overlap must be a fraction between 0 and 0.6 of the swath, got {overlap}")
    side = math.sqrt(points / density)
    if side > MAX_SIDE:
        raise ScanmeshError(
            f"{points:,} points at {density:g} per m^2 cover a square of {side / 1000:.1f} km; LAS at 0.01 m holds "
            f"at most {MAX_SIDE / 1000:.0f} km", hint="raise the density"
        )
    x0, y0 = CENTRE[0] - side / 2, CENTRE[1] - side / 2
    bounds = (x0, y0, x0 + side, y0 + side)
    rng = np.random.default_rng([seed, 0x5EED])
    salt = K.salts(seed)
    offsets = np.array([round(CENTRE[0] / 1000) * 1000.0, round(CENTRE[1] / 1000) * 1000.0, 0.0])
    lakes, centres, river = _water(rng, bounds)
    water = _water_index(lakes, centres, river, bounds)
    band = 0.5 / math.sqrt(density * (1 - overlap))  # the wall band: half the nominal pulse spacing
    bld = _buildings(rng, bounds, band, salt, water)
    features = (offsets, *water, bld, *_building_index(bld, band, water))
    flight = _flight(rng, bounds, overlap, band)
    scale = 1.0
    for _ in range(4):  # scale the pulse density until the strips hold `points` to 0.2 %
        strips, counts = _strips(flight, density * (1 - overlap) * scale, bounds)
        scene = (np.uint64(seed), salt, strips, counts, *features)
        held = _estimate(scene)
        if abs(held - points) <= 0.002 * points:
            break
        scale *= points / max(held, 1.0)
    return SurveyPlan(points, seed, float(density), float(overlap), bounds, offsets, strips, counts, bld, tuple(lakes), river, scene)


def survey_chunks(plan: SurveyPlan, *, chunk: int = CHUNK) -> Iterator[SurveyChunk]:
    """The survey's points in order, ``chunk`` at a time (the last chunk holds the rest).

    The points do not depend on ``chunk`` (>= 1). Blocks of scan lines are generated on
    every core, a few blocks ahead of the consumer: memory is about ``30 * chunk`` bytes
    plus :data:`BLOCK_POINTS` times ``30 * 4`` per core.
    """
    chunk = _whole(chunk, "chunk", 1)
    workers = max(1, min(os.cpu_count() or 1, 8))
    blocks = _blocks(plan)
    left = plan.points
    parts: list[np.ndarray] = []
    held = 0
    with ThreadPoolExecutor(workers, thread_name_prefix="scanmesh-survey") as pool:
        ahead = collections.deque(pool.submit(_block, plan, *next(blocks)) for _ in range(2 * workers))
        try:
            while left > 0:
                while held < min(chunk, left):
                    part = ahead.popleft().result()
                    ahead.append(pool.submit(_block, plan, *next(blocks)))
                    parts.append(part)
                    held += len(part)
                want = min(chunk, left)
                joined = parts[0] if len(parts) == 1 else np.concatenate(parts)
                parts, held, left = [joined[want:]], held - want, left - want
                yield SurveyChunk(joined[:want], plan.offsets)
        finally:
            for pending in ahead:
                pending.cancel()


def _blocks(plan: SurveyPlan) -> Iterator[tuple[int, int, int]]:
    """The survey's scan lines as blocks ``(strip, first, end)`` of about :data:`BLOCK_POINTS` pulses, in order;
    the last strip's go on for ever."""
    last = len(plan.counts) - 1
    for s, (pulses, lines) in enumerate(plan.counts):
        step = max(1, BLOCK_POINTS // int(pulses))
        first = 0
        while s == last or first < lines:
            end = first + step if s == last else min(first + step, int(lines))
            yield s, first, end
            first = end


def _block(plan: SurveyPlan, s: int, first: int, end: int) -> np.ndarray:
    """The records of scan lines ``first .. end - 1`` of strip ``s``."""
    room = int(plan.counts[s, 0]) * K.MAX_RETURNS
    out = np.empty(int((end - first) * plan.counts[s, 0] * 1.25) + room, K.RECORD)
    pos, j = K.fill(out, 0, s, first, end, plan.scene)
    while j < end:
        out = np.concatenate([out[:pos], np.empty(max(len(out), room), K.RECORD)])
        pos, j = K.fill(out, pos, s, j, end, plan.scene)
    return out[:pos]


def write_survey(
    path: str | os.PathLike,
    points: int,
    *,
    seed: int = 0,
    density: float = DENSITY,
    overlap: float = OVERLAP,
    chunk: int = CHUNK,
    quiet: bool = False,
) -> SurveyResult:
    """Write the survey of :func:`plan_survey` as one LAS 1.4 file (``.las``, or LAZ for ``.laz``), atomically.

    The same arguments give the same bytes, whatever ``chunk``. Progress on a terminal
    unless ``quiet``. :class:`MissingDependencyError` without laspy (and lazrs for LAZ).
    """
    from ..io.atomic import atomic_path
    from ..progress import Progress

    start = time.perf_counter()
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix not in (".las", ".laz"):
        raise ScanmeshError("a survey is written as .las or .laz (the suffix decides)", path=os.fspath(path))
    laspy = _laspy(path)
    backend = _laz_backend(laspy, path) if suffix == ".laz" else None
    plan = plan_survey(points, seed=seed, density=density, overlap=overlap)
    header = _header(laspy, plan)
    point_format = header.point_format
    with atomic_path(path) as tmp, Progress("synth terrain", total=plan.points, quiet=quiet) as progress:
        options = {"do_compress": True, "laz_backend": backend} if backend is not None else {"do_compress": False}
        with laspy.open(tmp, mode="w", header=header, **options) as writer:
            for part in survey_chunks(plan, chunk=chunk):
                writer.write_points(laspy.PackedPointRecord(part.records, point_format))
                progress.advance(len(part))
            mins, maxs = tuple(float(v) for v in writer.header.mins), tuple(float(v) for v in writer.header.maxs)
    return SurveyResult(
        os.fspath(path), plan.points, plan.area, mins, maxs, os.path.getsize(path), time.perf_counter() - start,
        len(plan.strips), len(plan.buildings), len(plan.lakes),
    )


def _whole(value, name: str, least: int) -> int:
    """``value`` as an int >= ``least``; one error line for anything else (a float must be whole)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer, float, np.floating)):
        raise ScanmeshError(f"{name} must be a whole number, got {value!r}")
    if isinstance(value, (float, np.floating)) and not (math.isfinite(value) and value == int(value)):
        raise ScanmeshError(f"{name} must be a whole number, got {value!r}")
    if int(value) < least:
        raise ScanmeshError(f"{name} must be at least {least}, got {value!r}")
    return int(value)


def _water(rng, bounds) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Lakes (one per 2.5 km^2, at least one; radius 60-250 m, at most a sixth of the side),
    each a polygon ``(40, 2)`` star-shaped about its centre (``centres (l, 2)``), and a river
    crossing the square west to east (20-30 m wide, at most a 30th of the side; see :class:`SurveyPlan`)."""
    x0, y0, x1, _ = bounds
    side = x1 - x0
    cx, cy = x0 + side / 2, y0 + side / 2
    lakes, centres = [], []
    for _ in range(max(1, round(side * side / 2.5e6))):
        radius = min(rng.uniform(60.0, 250.0), side / 6)
        centre = rng.uniform([x0 + radius, y0 + radius], [x1 - radius, y0 + side - radius])
        phi = np.linspace(0.0, 2 * np.pi, 40, endpoint=False)
        r = np.ones_like(phi)
        for f, a in zip((2, 3, 4), rng.uniform(0.0, [0.15, 0.12, 0.08])):
            r += a * np.cos(f * phi + rng.uniform(0, 2 * np.pi))
        lakes.append(centre + radius * r[:, None] * np.column_stack([np.cos(phi), np.sin(phi)]))
        centres.append(centre)
    # the river: a centre line through the middle fifth, turned up to 30 degrees, meandering
    angle = rng.uniform(-np.pi / 6, np.pi / 6)
    e, n = np.array([np.cos(angle), np.sin(angle)]), np.array([-np.sin(angle), np.cos(angle)])
    width = min(rng.uniform(20.0, 30.0), side / 30)
    step = min(10.0, side / 200)
    t = np.arange(-0.65 * side, 0.65 * side + step, step)
    waves = [(0.02 * side, side * rng.uniform(0.4, 1.0), rng.uniform(0, 2 * np.pi)) for _ in range(2)]
    m = sum(a * np.sin(2 * np.pi * t / w + p) for a, w, p in waves)
    centre_line = np.array([cx, cy + rng.uniform(-0.2, 0.2) * side]) + t[:, None] * e + m[:, None] * n
    tangent = np.gradient(centre_line, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    half = width / 2 * (1.0 + 0.25 * np.sin(2 * np.pi * t / (side * rng.uniform(0.3, 0.6))))
    river = np.stack([centre_line + half[:, None] * normal, centre_line - half[:, None] * normal], axis=1)
    return lakes, np.array(centres), river


def _buildings(rng, bounds, band: float, salt, water) -> np.ndarray:
    """Settlements (one per 2 km^2, at least one, of 200-500 m radius) of buildings on a lattice of
    :data:`BLOCK` m plots, none near water: ``(b, B_FIELDS)`` (see :class:`SurveyPlan`)."""
    x0, y0, x1, _ = bounds
    side = x1 - x0
    nb = int(side // BLOCK)
    if nb < 1:
        return np.empty((0, K.B_FIELDS))
    chance = np.zeros((nb, nb))
    centres = (np.arange(nb) + 0.5) * BLOCK
    for _ in range(max(1, round(side * side / 2e6))):
        radius = min(rng.uniform(200.0, 500.0), side / 3)
        sx, sy = rng.uniform(0.0, side, 2)
        chance = np.maximum(chance, 0.85 * np.exp(-(((centres[None, :] - sx) ** 2 + (centres[:, None] - sy) ** 2) / radius**2)))
    iy, ix = np.nonzero(rng.uniform(size=chance.shape) < chance)
    k = len(ix)
    a = rng.uniform(5.0, 14.0, k)
    b = np.minimum(rng.uniform(4.0, 9.0, k), a)
    fit = (BLOCK / 2 - 1.5 - band) / np.hypot(a, b)  # the building and its wall band within the plot
    a, b = a * np.minimum(fit, 1.0), b * np.minimum(fit, 1.0)
    slack = BLOCK / 2 - 1.5 - band - np.hypot(a, b)
    turn = rng.uniform(-0.15, 0.15, k) + np.where(rng.uniform(size=k) < 0.3, np.pi / 2, 0.0)
    out = np.empty((k, K.B_FIELDS))
    out[:, K.B_CX] = x0 + (ix + 0.5) * BLOCK + rng.uniform(-1, 1, k) * slack / 1.5
    out[:, K.B_CY] = y0 + (iy + 0.5) * BLOCK + rng.uniform(-1, 1, k) * slack / 1.5
    out[:, K.B_COS], out[:, K.B_SIN] = np.cos(turn), np.sin(turn)
    out[:, K.B_A], out[:, K.B_B] = a, b
    block = rng.uniform(size=k) < 0.25  # a quarter are blocks of 8-25 m with flat roofs, the rest houses
    out[:, K.B_EAVE] = np.where(block, rng.uniform(8.0, 25.0, k), rng.uniform(3.0, 8.0, k))
    out[:, K.B_RISE] = np.where(~block & (rng.uniform(size=k) < 0.7), b * rng.uniform(0.4, 0.9, k), 0.0)
    out[:, K.B_ALBEDO] = rng.uniform(0.3, 0.7, k)
    # base: the highest ground under the corners and centre; dropped when water comes within 3 m
    u = np.array([-1.0, -1.0, 1.0, 1.0, 0.0, -1.0, 1.0, 0.0, 0.0])
    v = np.array([-1.0, 1.0, -1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 1.0])
    pu, pv = u[None, :] * (a[:, None] + band + 3.0), v[None, :] * (b[:, None] + band + 3.0)
    px = out[:, [K.B_CX]] + pu * out[:, [K.B_COS]] - pv * out[:, [K.B_SIN]]
    py = out[:, [K.B_CY]] + pu * out[:, [K.B_SIN]] + pv * out[:, [K.B_COS]]
    wet = K.water_at(px.ravel(), py.ravel(), *water).reshape(px.shape).any(axis=1)
    qx = out[:, [K.B_CX]] + u[None, :5] * a[:, None] * out[:, [K.B_COS]] - v[None, :5] * b[:, None] * out[:, [K.B_SIN]]
    qy = out[:, [K.B_CY]] + u[None, :5] * a[:, None] * out[:, [K.B_SIN]] + v[None, :5] * b[:, None] * out[:, [K.B_COS]]
    out[:, K.B_BASE] = K.ground_at(qx.ravel(), qy.ravel(), salt).reshape(qx.shape).max(axis=1)
    return np.ascontiguousarray(out[~wet])


def _bin(boxes: np.ndarray, grid: np.ndarray, nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """The items whose ``boxes (p, 4)`` (x0, y0, x1, y1) meet each grid cell, as CSR ``(start (nx*ny + 1,), items)``."""
    lo = np.floor((boxes[:, :2] - grid[:2]) * grid[2]).astype(np.int64)
    hi = np.floor((boxes[:, 2:] - grid[:2]) * grid[2]).astype(np.int64)
    lo = np.clip(lo, 0, [nx - 1, ny - 1])
    hi = np.clip(hi, 0, [nx - 1, ny - 1])
    w, h = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    per = w * h
    item = np.repeat(np.arange(len(boxes)), per)
    local = np.arange(per.sum()) - np.repeat(np.cumsum(per) - per, per)
    cell = (lo[item, 1] + local // w[item]) * nx + lo[item, 0] + local % w[item]
    order = np.argsort(cell, kind="stable")
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(np.bincount(cell, minlength=nx * ny), out=start[1:])
    return start, item[order].astype(np.int64)


def _water_index(lakes, centres, river, bounds) -> tuple:
    """The water as the kernels take it: ``(grid, nx, ny, flags, verts, starts, boxes, cell_start, cell_items)``.

    The polygons tested are small and convex, so that a point near the shore tests a few
    edges: each lake as a fan of triangles from its centre, the river as its
    quadrilaterals. The index is a grid of at most 512 x 512 cells (``grid = (x0, y0,
    1 / cell)``) over the square and a quarter of its side around it, listing the polygons
    whose bounding box meets each cell, and the cells' flags (:func:`_water_flags`; the
    buildings add theirs).
    """
    x0, y0, x1, _ = bounds
    side = x1 - x0
    cell = max(1.5 * side / 512, 1.0)
    nx = ny = math.ceil(1.5 * side / cell)
    grid = np.array([x0 - 0.25 * side, y0 - 0.25 * side, 1.0 / cell])
    fans = np.concatenate([np.stack([np.broadcast_to(c, p.shape), p, np.roll(p, -1, axis=0)], axis=1) for c, p in zip(centres, lakes)])
    quads = np.stack([river[:-1, 0], river[1:, 0], river[1:, 1], river[:-1, 1]], axis=1)
    verts = np.concatenate([fans.reshape(-1, 2), quads.reshape(-1, 2)])
    starts = np.concatenate([np.arange(0, 3 * len(fans), 3), 3 * len(fans) + np.arange(0, 4 * len(quads) + 1, 4)]).astype(np.int64)
    boxes = np.vstack([np.hstack([fans.min(axis=1), fans.max(axis=1)]), np.hstack([quads.min(axis=1), quads.max(axis=1)])])
    cell_start, cell_items = _bin(boxes, grid, nx, ny)
    outlines = [*lakes, np.concatenate([river[:, 0], river[::-1, 1]])]
    flags = _water_flags(outlines, grid, nx, ny, (verts, starts, boxes, cell_start, cell_items))
    return grid, nx, ny, flags, verts, starts, boxes, cell_start, cell_items


def _building_index(bld: np.ndarray, band: float, water: tuple) -> tuple[np.ndarray, np.ndarray]:
    """The buildings (grown by the wall band) meeting each cell of the water's grid, as CSR;
    flags those cells :data:`~.survey_kernels.BUILT`."""
    grid, nx, ny, flags = water[:4]
    c, s, a, b = (bld[:, [k]] for k in (K.B_COS, K.B_SIN, K.B_A, K.B_B))
    reach = np.hstack([np.abs(c) * a + np.abs(s) * b, np.abs(s) * a + np.abs(c) * b]) + band
    centre = bld[:, [K.B_CX, K.B_CY]]
    cell_start, cell_items = _bin(np.hstack([centre - reach, centre + reach]), grid, nx, ny)
    flags[np.diff(cell_start) > 0] |= K.BUILT
    return cell_start, cell_items


def _water_flags(outlines, grid, nx: int, ny: int, water) -> np.ndarray:
    """The cells' flags ``(nx * ny,)`` uint8: :data:`~.survey_kernels.SHORE` where an edge of the
    water's ``outlines`` (closed polygons) meets the cell's bounding box, :data:`~.survey_kernels.WET`
    where none does and the cell's centre is in water."""
    ends = [(p, np.roll(p, -1, axis=0)) for p in outlines]
    edges = np.concatenate([np.hstack([np.minimum(a, b), np.maximum(a, b)]) for a, b in ends])
    flags = np.zeros(nx * ny, dtype=np.uint8)
    flags[np.diff(_bin(edges, grid, nx, ny)[0]) > 0] = K.SHORE
    near = np.nonzero((np.diff(water[3]) > 0) & (flags == 0))[0]
    x = grid[0] + (near % nx + 0.5) / grid[2]
    y = grid[1] + (near // nx + 0.5) / grid[2]
    everywhere = np.full(nx * ny, K.SHORE, dtype=np.uint8)  # test each polygon of the cell
    flags[near[K.water_at(x, y, grid, nx, ny, everywhere, *water)]] = K.WET
    return flags


def _flight(rng, bounds, overlap: float, band: float) -> dict:
    """The strips' geometry and their random character (pulse-rate factor, speed variation), before the density is set."""
    x0, _, x1, _ = bounds
    side = x1 - x0
    k = max(3, math.ceil((side / SWATH - 1) / (1 - overlap)) + 1)
    swath = side / (1 + (k - 1) * (1 - overlap))
    return {
        "k": k,
        "swath": swath,
        "band": band,
        "centres": x0 + swath / 2 + np.arange(k) * swath * (1 - overlap),
        "rate": rng.permutation(np.geomspace(0.6, 1.5, k)),  # the strips' pulse-rate factors: 2.5x from sparsest to densest
        "alpha": rng.uniform(0.25, 0.4, k),  # speed varies by +-alpha along a strip
        "period": side * rng.uniform(0.6, 1.4, k),  # ... over this distance
        "phi": rng.uniform(0.0, 2 * np.pi, k),
    }


def _strips(flight: dict, density: float, bounds) -> tuple[np.ndarray, np.ndarray]:
    """The strip table ``(k, S_FIELDS)`` and ``counts (k, 2)`` for a single-strip pulse density
    of ``density`` points per m^2 (times each strip's rate factor)."""
    _, y0, _, y1 = bounds
    length = y1 - y0
    k, swath = flight["k"], flight["swath"]
    strips = np.empty((k, K.S_FIELDS))
    counts = np.empty((k, 2), dtype=np.int64)
    tanmax = math.tan(math.radians(HALF_FOV))
    t0 = GPS_START
    for s in range(k):
        rate = density * flight["rate"][s]
        n = max(2, round(swath * math.sqrt(rate)))
        dt = n / (rate * swath * SPEED)  # along-track spacing 1 / (rate * across-track spacing)
        alpha, phi = flight["alpha"][s], flight["phi"][s]
        omega = 2 * math.pi * SPEED / flight["period"][s]
        lo, hi = 0.0, 2 * length / (SPEED * (1 - alpha))
        for _ in range(60):  # bisect for the time the aircraft has flown the strip's length
            mid = (lo + hi) / 2
            flown = SPEED * mid - SPEED * alpha / omega * (math.cos(omega * mid + phi) - math.cos(phi))
            lo, hi = (mid, hi) if flown < length else (lo, mid)
        lines = int(hi // dt) + 1
        d = 1.0 if s % 2 == 0 else -1.0
        strips[s] = 0.0
        strips[s, [K.S_CX, K.S_DIR, K.S_Y0, K.S_V0]] = flight["centres"][s], d, y0 if d > 0 else y1, SPEED
        strips[s, [K.S_ALPHA, K.S_OMEGA, K.S_PHI, K.S_DT]] = alpha, omega, phi, dt
        strips[s, [K.S_TANMAX, K.S_H, K.S_T0, K.S_BAND]] = tanmax, swath / 2 / tanmax, t0, flight["band"]
        counts[s] = n, lines
        t0 += lines * dt + TURN
    return strips, counts


def _estimate(scene) -> float:
    """How many points the strips of ``scene`` hold, from every m-th scan line (about :data:`SAMPLE` pulses)."""
    strips, counts = scene[2], scene[3]
    pulses = float((counts[:, 0] * counts[:, 1]).sum())
    m = max(1, math.ceil(pulses / SAMPLE))
    scratch = np.empty(int(counts[:, 0].max()) * K.MAX_RETURNS, K.RECORD)
    total = 0.0
    for s in range(len(strips)):
        lines = np.arange(m // 2, counts[s, 1], m, dtype=np.int64)
        if len(lines) == 0:
            lines = np.zeros(1, dtype=np.int64)
        total += K.count_lines(scratch, s, lines, scene) * counts[s, 1] / len(lines)
    return total


def _laspy(path):
    try:
        import laspy
    except ImportError:
        raise MissingDependencyError("writing LAS/LAZ needs laspy", path=os.fspath(path), hint="pip install scanmesh[las]") from None
    return laspy


def _laz_backend(laspy, path):
    """lazrs, in parallel when available: both write the same bytes."""
    for backend in (laspy.LazBackend.LazrsParallel, laspy.LazBackend.Lazrs):
        if backend.is_available():
            return backend
    raise MissingDependencyError("writing LAZ needs lazrs", path=os.fspath(path), hint="pip install scanmesh[las]")


def _header(laspy, plan: SurveyPlan):
    """A LAS 1.4 point format 6 header: 0.01 m, the plan's offsets, EPSG:32632 as WKT, a fixed date."""
    from .. import __version__

    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.full(3, K.SCALE)
    header.offsets = plan.offsets
    header.system_identifier = "scanmesh synth terrain"
    header.generating_software = f"scanmesh {__version__}"
    header.creation_date = SURVEY_DATE
    header.global_encoding.gps_time_type = laspy.header.GpsTimeType.STANDARD
    header.global_encoding.wkt = True
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(WKT_32632))
    return header

"""Scans taken from inside a scene (360 degrees): triangulate on the sensor's sphere of directions, lift, carve.

A terrestrial laser scanner turning on its axis, a rotating line scanner or a spinning
LiDAR stands inside what it scans: its points surround it, and no single central
projection holds them (:mod:`.range_scan` takes at most 80 degrees off one axis). Each
point is still seen along one ray from the sensor, so the scan is a height field over
the sphere of directions about the sensor:

- **Triangulation on the sphere, exactly.** The Delaunay triangulation of points on a
  sphere is their convex hull, so the points' unit directions about the sensor are
  triangulated by the exact 3-D hull (:func:`scanmesh.convex_hull_3d`): no azimuth seam
  to stitch (no crack, no doubled band) and no pole to special-case. Points sharing one
  direction (a ray hitting twice: the first surface hides the rest) are represented by
  the one nearest to the sensor; directions so close that rounding leaves them inside
  the hull are hidden likewise. Both are counted (``metadata["hidden"]``).
- **Organized input** (a scanner's row/column grid: E57 ``rowIndex`` / ``columnIndex``)
  goes through its grid instead (``use_grid``), its columns joined across the seam when
  they span the full turn (:func:`_wrapped_faces`), and each isolated missing cell (a
  dropout) bridged by two faces over the diamond its neighbours leave open
  (:func:`_dropout_faces`). Unorganized points are taken in Morton order on the sphere
  (:func:`_sphere_order`): the result does not depend on their order.
- **Lift and carve.** The faces join the points themselves (creases, below, add corners);
  what the triangulation adds that is not surface is carved, as the planar range path does,
  with the rules stated on the sphere:

  - ``long_edge`` — an edge longer *on the sphere* than ``max_edge_factor`` times the
    sampling step in its own direction bridges missing samples (dropouts, the blind cone
    below a tripod, the sky). Sampling from inside is anisotropic (a line scanner's lines
    may lie 20 times farther apart than its points along them), so the step is measured
    in two directions at each point (:func:`_steps`): the shortest edge out of it, and
    the shortest edge across that one (more than 60 degrees from it), each at least the
    median of the same step over the point and its neighbours. Seen from either
    end, an edge may go up to ``max_edge_factor`` line steps across the lines, and along
    them up to that many point steps, growing to line steps as the edge crosses to the
    next line (a diagonal between two lines may slide along them; an edge along a line
    skips a point at two steps).
  - ``depth_jump`` — a face whose corners' ranges spread more than a surface inclined
    ``max_view_angle_deg`` to the ray would give over its longest edge (the tangent of the
    angle times its nearest range times that edge's angle) spans an occlusion edge — plus
    :data:`DEPTH_NOISE_SIGMAS` times the scan's range noise, estimated from the points
    (the robust spread of each point's range against its neighbours' along the dense
    sampling direction): the planar path's face-normal test would carve a noisy grazing
    wall as well.
  - ``range_step`` — a face with an edge that steps in inverse range (``1 / r``) more
    than the surfaces on either side of it explain. The inverse range of a plane is linear
    in the direction at any angle to the ray, so along an edge its slope lies between the
    slopes that each end's own side gives (a plane fitted to the inverse range over the
    end's neighbours away from the other end), on one surface, across a crease and over
    a surface that bends one way. An edge outside that interval and steeper than both
    sides, by more than the range noise and :data:`STEP_BEND` allow, joins a surface to
    one it hides: a facade to a wall seen through a gap, whose range ratio of 1.17 over one
    2.25-degree line step the depth-jump rule reads as an 81-degree surface. No plane at
    any angle to the ray is carved by it (tested).
  - ``back_facing`` (grid connectivity only) — a grid face clockwise seen from the
    sensor: folded over by a depth jump.
  - put back (``metadata["rejoined"]``) — faces cut by the long-edge rule alone, each
    edge within :data:`REJOIN_LINE_STEPS` line steps of both its ends, where that joins fans that
    the cuts left meeting at one point (:func:`_rejoined`): the cap inside a terrestrial
    scan's last line about the zenith, a small circle whose chords run along it at one end.
  - ``hanging`` — after the rules above, a fan of at most :data:`HANGING_FACES` faces that
    meets the rest at one point only, beside a larger fan there, so that the result is a
    manifold at its points as well as its edges.
- **Creases** (``creases``). An edge between two scan lines on either side of a
  building's corner, or of a wall's join with the floor, cuts the corner by up to half its
  length: 80% of the street's line scan's misses (surface farther than 1 cm from the mesh)
  had only their own surface's points around them, and lay a median 13 cm off. Along each
  kept edge the two ends' own-side planes (the ones ``range_step`` fits) meet at a point;
  where that point lies inside the edge, the planes turn there by more than
  :data:`CREASE_TURN_DEG` and it lies more than :data:`CREASE_OFFSET_SIGMAS` times the range
  noise off the edge, it is added as a vertex and the faces holding the edge are split
  there (:func:`_split_creases`), so the mesh follows both surfaces into their corner.

Vertices of the result are the scan's points, in order, then the corners added at creases
(``metadata["creases"]``; each takes the normal, colour and attributes of the nearer end of
its edge); faces are counter-clockwise seen from the sensor.
``metadata["unreferenced_vertices"]`` counts every point no face uses: hidden points,
points at the sensor, and points whose every face was carved.
"""

from __future__ import annotations

import numpy as np

from ..errors import DegenerateInputError
from ..geometry import Mesh, PointCloud, as_points, check_finite, index_dtype
from .range_scan import carving_limits

MAX_EDGE_FACTOR = 2.5
"""Default ``max_edge_factor``: the planar range path's, measured here in steps on the sphere."""

ACROSS_COS = 0.5
"""An edge more than 60 degrees from a point's shortest edge measures the step across it."""

SAME_RAY = 1e-6
"""Directions closer than this many median sampling steps are one ray (they differ by the
rounding of the points' coordinates; scanners step by 1e-5 radians or more)."""

MAX_VIEW_ANGLE_DEG = 85.0
"""Default ``max_view_angle_deg``. Occlusion edges are found by ``range_step``, which takes
no angle, so the angle only has to stop what that rule cannot judge; at the planar path's 80
degrees it also carved grazing ground and walls (the synthetic street's and tunnel's
terrestrial scans: 10-199 points left in no face at 80, 0-9 at 85, and 0.4 points more
coverage; the same faces off the truth)."""

STEP_BEND = 0.5
"""``range_step``'s allowance for curved surfaces: ``STEP_BEND * w * span``, a share of the
inverse range ``w`` per radian of the angle ``span`` the test looks over (a plane's slopes
are exact; a curved surface's turn)."""

STEP_MIN_JUMP = 0.05
"""``range_step`` judges only edges whose ends' ranges differ by more than this share of the
nearer: a face across a smaller step lies within 2% of the range of the surfaces on both
sides. Measured on the synthetic scenes: the edges it carved with both ends on one surface
(a tunnel's floor and vault seen from inside, where nothing is hidden; a street's facades)
stepped by 1.5-10.5%, those across an occlusion by 13-27% (10th to 90th percentile). The
tunnel's line scan lost 113 faces to the rule before this floor, 6 after; its 2 x 0.5-degree
scan 70, then 56 (0.05%: a crease seen at a grazing angle, where a side's fit reaches over it)."""

DEPTH_NOISE_SIGMAS = 6.0
"""A face is a depth jump when its ranges spread more than a surface at ``max_view_angle_deg``
would give plus this many times the range noise: sensors measure range with noise of the
order of their angular step times the range (5 mm at 0.1 degrees and 3 m), which alone
would tip a grazing face past any angle."""


def sensor_position(cloud: PointCloud, sensor=None) -> np.ndarray:
    """The sensor's ``(3,)`` position: ``sensor`` when given, else the translation of the cloud's ``viewpoint``."""
    if sensor is not None:
        s = np.asarray(sensor, dtype=np.float64)
        if s.shape != (3,) or not np.isfinite(s).all():
            raise ValueError(f"sensor must be 3 finite coordinates, got {sensor!r}")
        return s
    if cloud.viewpoint is None or cloud.is_orthographic:
        raise DegenerateInputError("reconstruct_spherical: the sensor position is unknown (no viewpoint)",
                                   hint="pass sensor=(x, y, z) (CLI: --sensor X,Y,Z)")
    return np.asarray(cloud.viewpoint[:3, 3], dtype=np.float64)


def reconstruct_spherical(
    cloud,
    *,
    sensor=None,
    max_edge_factor: float = MAX_EDGE_FACTOR,
    max_view_angle_deg: float = MAX_VIEW_ANGLE_DEG,
    use_grid: bool = True,
    creases: bool = True,
    quiet: bool = False,
) -> Mesh:
    """Mesh of one scan taken from inside a scene (see the module doc).

    Parameters
    ----------
    cloud : PointCloud (its ``viewpoint`` gives the sensor position unless ``sensor``
        does; its ``grid`` is used when present) or an ``(n, 3)`` array with ``sensor``.
    sensor : optional ``(3,)`` sensor position, in the points' frame.
    max_edge_factor : an edge longer on the sphere than this many sampling steps in its
        direction is a bridge. Default :data:`MAX_EDGE_FACTOR`.
    max_view_angle_deg : a face steeper than this to its ray by more than the range noise
        explains is a depth jump; in ``(0, 90)``. Default :data:`MAX_VIEW_ANGLE_DEG`.
    use_grid : use the grid's connectivity when the cloud is organized.
    creases : add a point where an edge crosses a crease, and split its faces there
        (:func:`_split_creases`).
    quiet : no progress line.

    Returns
    -------
    Mesh with the scan's points as vertices (same order, with their normals, colours,
    attributes), then the corners added at creases, faces ``(m, 3)`` counter-clockwise seen
    from the sensor. ``metadata``:
    ``connectivity`` ("grid" or "sphere"), ``sensor`` (3 floats), ``faces_before``,
    ``faces_after`` (after the crease splits, which add faces), ``carved`` (faces per
    reason, each counted once in the order
    back_facing, long_edge, depth_jump, range_step, then ``hanging``: fans of at most
    :data:`HANGING_FACES` faces left joined to the rest at one point; ``long_edge`` leaves out
    the faces put back, so ``faces_before`` less their sum are the faces kept before the
    crease splits), ``range_noise`` (the
    estimate, in the points' units), ``hidden`` (points represented by another on their ray),
    ``at_sensor``, ``unreferenced_vertices``, ``median_steps`` (the median short and long
    sampling steps, radians), ``wrapped`` (grid columns joined across the
    seam), ``bridged`` (faces added over grid dropouts, counted in ``faces_before``),
    ``creases`` (corners added), ``rejoined`` (carved faces put back where they join fans
    meeting at a point) and the two thresholds.
    """
    from ..progress import Progress

    max_edge_factor, max_view_angle_deg = carving_limits(max_edge_factor, max_view_angle_deg, right_angle=False)
    if not isinstance(cloud, PointCloud):
        cloud = PointCloud(as_points(cloud))
    points = cloud.points
    check_finite(points, "reconstruct_spherical")
    origin = sensor_position(cloud, sensor)
    n = len(points)
    local = points - origin
    distance = np.linalg.norm(local, axis=1)
    seen = distance > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        directions = local / distance[:, None]
    grid = cloud.grid if use_grid and cloud.grid is not None else None
    wrapped, bridged = False, 0
    order = None
    if grid is None:
        # the kernels walk rings and faces: unorganized points taken in Morton order on the
        # sphere lie near their neighbours in memory (a shuffled 158k-point tunnel: 0.96-1.24 s,
        # then 0.76-0.79 s, measured); the faces are given back in the input's numbering
        order = _sphere_order(directions)
        local, distance, seen, directions = local[order], distance[order], seen[order], directions[order]
    with Progress("360-degree scan: triangulating", quiet=quiet):
        if grid is None:
            faces, hidden = _sphere_faces(directions, distance, seen)
        else:
            faces, wrapped, bridged = _wrapped_faces(grid, directions)
            faces = faces[seen[faces].all(axis=1)]
            hidden = 0
    with Progress("360-degree scan: carving", quiet=quiet):
        reasons = {}
        if grid is not None:
            faces, reasons["back_facing"] = _orient_to_sensor(local, faces)
        reasons["long_edge"], reasons["depth_jump"], reasons["range_step"], short, long_, noise, sides = _carve(
            directions, distance, faces, n, max_edge_factor, max_view_angle_deg)
    carved, drop = {}, np.zeros(len(faces), bool)
    for name, mask in reasons.items():
        carved[name] = int(np.count_nonzero(mask & ~drop))
        drop |= mask
    rejoined = _rejoined(faces, drop, _restorable(reasons, sides[0], faces, long_), n)
    carved["long_edge"] -= int(np.count_nonzero(rejoined))
    drop &= ~rejoined
    hanging = _hanging_faces(faces[~drop], n)
    carved["hanging"] = int(np.count_nonzero(hanging))
    drop[np.flatnonzero(~drop)[hanging]] = True
    ends, corners, kept = _split_creases(directions, distance, faces, drop, sides, noise, creases)
    if order is not None:
        ends = order[ends]
        kept = np.where(kept < n, order[np.minimum(kept, n - 1)], kept)
    vertices, normals, colors, attributes = _with_corners(cloud, ends, origin + corners)
    kept = kept.astype(index_dtype(len(vertices)))
    used = np.zeros(n, bool)
    used[kept[kept < n]] = True
    finite = np.isfinite(short) & np.isfinite(long_)
    metadata = {
        "connectivity": "sphere" if grid is None else "grid",
        "sensor": [float(x) for x in origin],
        "faces_before": len(faces),
        "faces_after": len(kept),
        "carved": carved,
        "hidden": int(hidden),
        "at_sensor": int(n - np.count_nonzero(seen)),
        "unreferenced_vertices": int(n - np.count_nonzero(used)),
        "median_steps": [float(np.median(short[finite])), float(np.median(long_[finite]))] if finite.any() else [float("nan")] * 2,
        "range_noise": noise,
        "wrapped": wrapped,
        "bridged": bridged,
        "creases": len(ends),
        "rejoined": int(np.count_nonzero(rejoined)),
        "max_edge_factor": max_edge_factor,
        "max_view_angle_deg": max_view_angle_deg,
    }
    return Mesh(vertices, kept, normals=normals, colors=colors, attributes=attributes, metadata=metadata)


CREASE_TURN_DEG = 30.0
"""An edge crosses a crease when the planes fitted on its two sides turn by more than this
where they meet (see :func:`_split_creases`). Measured on the synthetic room, street and
tunnel (line scans 2.25 x 0.15 degrees and terrestrial 2 x 0.5, unorganized, 5 mm noise):
from 10 to 45 degrees the coverage and the faces off the truth stay the same (within 0.1
points and 0.01%), while the corners added on the tunnel's curved vault fall from 5,926
and 1,718 to 1,488 and 448; at 30, 2,355 and 670 — a margin below the 45 degrees of a
chamfer."""

CREASE_OFFSET_SIGMAS = 2.0
"""... and their corner lies farther off the edge than this many times the range noise (the
cut the edge makes is then more than the noise spreads the points)."""


def _split_creases(directions, distance, faces, drop, sides, noise: float, enabled: bool):
    """``(ends (k, 2), corners (k, 3), faces)``: the edges of the kept faces (``faces`` less
    those marked in ``drop``) that cross a crease, the corner on each (relative to the
    sensor), and the kept faces split there. ``sides``: :func:`_carve`'s, over all ``faces``.

    Between two scan lines, or two points, on either side of a building's corner, an edge
    cuts the corner by up to half its length; the corner of the two sides' planes along the
    edge (:func:`~.spherical_kernels.crease_corners`) is added as a point and the faces
    holding the edge are split at it, so the mesh follows both surfaces to their crease."""
    from . import spherical_kernels as kernels

    n = len(directions)
    kept = np.ascontiguousarray(faces[~drop], dtype=np.int64)
    none = np.zeros((0, 2), np.int64), np.zeros((0, 3)), kept
    if not enabled or len(kept) == 0:
        return none
    d, w, first_indptr, first_slope = sides
    # each side's plane over the kept faces only: across a carved depth jump a side reaches
    # the hidden surface (35 of 2,183 corners of a room more than 2 cm off, then 6). A point
    # in no dropped face has the same ring as before (in face order): its fit is copied.
    touched = np.zeros(n, np.bool_)
    touched[faces[drop].ravel()] = True
    indptr, indices = kernels.adjacency(kept, n)
    slope, spread, reach = np.empty(len(indices)), np.empty(len(indices)), np.empty(len(indices))
    kernels.side_slopes(d, w, indptr, indices, ACROSS_COS, touched, slope, spread, reach)
    kernels.copy_rows(first_indptr, first_slope, indptr, slope, ~touched)
    ends = np.empty((3 * len(kept), 2), np.int64)
    corner = np.empty((3 * len(kept), 3))
    split = np.empty((len(kept), 3), np.int64)
    k = kernels.crease_corners(d, distance, kept, indptr, indices, slope, float(np.cos(np.radians(CREASE_TURN_DEG))),
                               CREASE_OFFSET_SIGMAS * noise, split, ends, corner)
    if k == 0:
        return none
    split[split >= 0] += n
    xyz = np.concatenate([d * distance[:, None], corner[:k]])
    out = np.empty((4 * len(kept), 3), np.int64)
    m = kernels.split_faces(kept, split, xyz, out)
    return ends[:k], corner[:k], out[:m]


def _with_corners(cloud: PointCloud, ends: np.ndarray, corners: np.ndarray):
    """``(vertices, normals, colors, attributes)``: the cloud's points and per-point arrays
    followed by ``corners (k, 3)``, each taking the arrays of the nearer end of its edge ``ends (k, 2)``."""
    if len(ends) == 0:
        return cloud.points, cloud.normals, cloud.colors, cloud.attributes
    pts = cloud.points
    nearer = np.where(np.linalg.norm(corners - pts[ends[:, 0]], axis=1) <= np.linalg.norm(corners - pts[ends[:, 1]], axis=1), ends[:, 0], ends[:, 1])

    def extended(values):
        return None if values is None else np.concatenate([values, values[nearer]])

    return (np.concatenate([pts, corners]), extended(cloud.normals), extended(cloud.colors),
            {name: extended(values) for name, values in cloud.attributes.items()})


REJOIN_LINE_STEPS = 1.0
"""A face cut by the long-edge rule alone may be put back (:func:`_rejoined`) when every edge
of it is at most this many line steps of both its ends. Measured over eight coarse scans
(room, tunnel; 2 x 2, 4 x 1 degrees and line scans): the faces of zenith caps have their
longest edge at 0.01-1.00 line steps; at 2.5 (``max_edge_factor``) faces over the far end
of the tunnel, where returns beyond the range limit are missing, came back too, 1.45 m
off the surface."""


def _restorable(reasons: dict, d: np.ndarray, faces: np.ndarray, long_: np.ndarray) -> np.ndarray:
    """``(m,) bool``: the faces cut by the long-edge rule and by no other of ``reasons`` (the
    carving masks), whose every edge, on the sphere of unit directions ``d (n, 3)``, is at
    most :data:`REJOIN_LINE_STEPS` line steps (``long_``, radians) of both its ends."""
    ok = reasons["long_edge"].copy()
    for name, mask in reasons.items():
        if name != "long_edge":
            ok &= ~mask
    for k in range(3):
        a, b = faces[ok, k], faces[ok, (k + 1) % 3]
        angle = np.arctan2(np.linalg.norm(np.cross(d[a], d[b]), axis=1), np.einsum("ij,ij->i", d[a], d[b]))
        ok[ok] = angle <= REJOIN_LINE_STEPS * np.minimum(long_[a], long_[b])  # NaN (a point in no face): False
    return ok


def _rejoined(faces: np.ndarray, drop: np.ndarray, restorable: np.ndarray, n: int) -> np.ndarray:
    """``(m,) bool``: dropped faces put back where the kept ones meet at a point in several
    fans. The ``restorable`` dropped faces form patches (joined through edges); a patch at
    such a point, or all the patches around it together, is put back when that leaves
    fewer of its corners in several fans and puts none there that was not
    (:func:`~.spherical_kernels.rejoin_patches`).

    Near the zenith of a terrestrial scan the scan lines are small circles about the pole,
    and the cap inside the last one is triangulated by chords that run along the lines at
    one end: the long-edge rule cuts some of them and leaves the cap in fans joined at a
    point (1-2 such points on the coarse synthetic rooms). The chords are no longer than a
    line step, and putting the cut ones back closes the cap."""
    from ..mesh_topology import face_components, vertex_fans
    from . import spherical_kernels as kernels

    back = np.zeros(len(faces), bool)
    if not (drop & restorable).any():
        return back
    # all the work is on the faces at a corner of a candidate, kept or not, renumbered
    mark = np.zeros(n, bool)
    mark[faces[drop & restorable]] = True
    near = np.flatnonzero(mark[faces].any(axis=1))
    ids, local = np.unique(faces[near], return_inverse=True)
    F = np.ascontiguousarray(local.reshape(-1, 3), dtype=np.int64)
    kept = ~drop[near]
    fans = vertex_fans(F[kept], len(ids))
    bad = np.flatnonzero((fans > 1) & mark[ids])
    if len(bad) == 0:
        return back
    rows = np.flatnonzero(drop[near] & restorable[near])
    labels, _ = face_components(F[rows])
    # the patches at a point in several fans, then, per such point, all those around it together
    corner, label = F[rows].reshape(-1), np.repeat(labels, 3)
    at = np.isin(corner, bad) & (label >= 0)
    pairs = np.unique(np.column_stack([corner[at], label[at]]), axis=0)
    groups = [np.array([k]) for k in np.unique(pairs[:, 1])]
    split = np.flatnonzero(np.diff(pairs[:, 0])) + 1
    groups += [g for g in np.split(pairs[:, 1], split) if len(g) > 1]
    if not groups:  # every point in several fans has a candidate at it; degenerate ones aside
        return back
    order = np.argsort(labels, kind="stable")
    first = np.searchsorted(labels[order], np.arange(labels.max() + 2))
    members = [np.concatenate([order[first[k] : first[k + 1]] for k in g]) for g in groups]
    ptr = np.concatenate([[0], np.cumsum([len(x) for x in members])]).astype(np.int64)
    kernels.rejoin_patches(F, len(ids), kept, ptr, rows[np.concatenate(members)].astype(np.int64))
    back[near[kept & drop[near]]] = True
    return back


HANGING_FACES = 3
"""A fan of at most this many faces that meets the rest of the mesh at one point only, beside
a larger fan there, is dropped (``carved["hanging"]``), so that the mesh is a manifold at
its points too. Carving leaves such fans: at the 110 points where fans met in synthetic
room, street and tunnel scans, the smaller fans held 1 face at 101, 2 at 7, 3 at 1; after
the drop, none is left in the benchmark's scans (2 in a 2-degree room). A random
(non-scanner) sampling, whose long-edge carving is ragged, loses more: a 56k-point room
2,539 faces and 3% of its coverage."""


def _hanging_faces(faces: np.ndarray, n: int) -> np.ndarray:
    """``(m,) bool``: the faces of ``faces (m, 3)`` in a fan of at most :data:`HANGING_FACES`
    faces at a point that has a larger fan (or, of equal ones, another first), found again
    after each drop until none is left."""
    from . import spherical_kernels as kernels

    faces = np.ascontiguousarray(faces, dtype=np.int64)
    drop = np.zeros(len(faces), bool)
    while kernels.hanging_fans(faces, n, HANGING_FACES, drop):
        pass
    return drop


def _sphere_order(directions: np.ndarray) -> np.ndarray:
    """A permutation ``(n,)`` of unit ``directions (n, 3)`` (NaN rows last) along a Morton curve
    over azimuth and elevation, 16 bits each."""
    d = np.nan_to_num(directions)
    codes = np.zeros(len(d), np.uint64)
    for shift, angle, span in ((0, np.arctan2(d[:, 1], d[:, 0]), np.pi), (1, np.arcsin(np.clip(d[:, 2], -1.0, 1.0)), 0.5 * np.pi)):
        q = np.clip((angle + span) / (2.0 * span) * 65535.0, 0.0, 65535.0).astype(np.uint64)
        for mask, k in ((0x0000FFFF0000FFFF, 16), (0x00FF00FF00FF00FF, 8), (0x0F0F0F0F0F0F0F0F, 4), (0x3333333333333333, 2), (0x5555555555555555, 1)):
            q = (q | (q << np.uint64(k))) & np.uint64(mask)
        codes |= q << np.uint64(shift)
    codes[np.isnan(directions).any(axis=1)] = np.iinfo(np.uint64).max
    return np.argsort(codes, kind="stable")


def _sphere_faces(directions: np.ndarray, distance: np.ndarray, seen: np.ndarray) -> tuple[np.ndarray, int]:
    """Delaunay faces on the sphere (the exact hull of the distinct directions), ``(m, 3)``
    int64 indices of the points, counter-clockwise seen from the sensor; and how many seen
    points no face can use (a nearer point on their ray, or rounded inside the hull)."""
    from ..distinct import first_occurrences
    from ..hull import convex_hull_3d

    index = np.flatnonzero(seen)
    # nearest first, so that of the points on one ray the first occurrence is the first surface
    index = index[np.argsort(distance[index], kind="stable")]
    first, _ = first_occurrences(directions[index])
    keep = np.sort(index[first])  # the input order (Morton, for the unorganized path)
    if len(keep) < 4:
        raise DegenerateInputError(f"reconstruct_spherical: {len(keep)} distinct directions from the sensor; a triangulation needs 4")
    try:
        faces = keep[convex_hull_3d(directions[keep])]
    except DegenerateInputError:
        raise DegenerateInputError(
            "reconstruct_spherical: every direction from the sensor lies in one plane through it (a single line "
            "of a line scanner?); there is no surface to triangulate on the sphere",
            hint="give the whole sweep, or reconstruct a planar scan with method='range'") from None
    faces = _nearest_on_ray(faces, directions, distance, seen)
    used = np.zeros(len(directions), bool)
    used[faces.ravel()] = True
    # the hull is counter-clockwise seen from outside the sphere: reversed, seen from its centre
    return np.ascontiguousarray(faces[:, [0, 2, 1]]), int(np.count_nonzero(seen) - np.count_nonzero(used))


def _nearest_on_ray(faces: np.ndarray, directions: np.ndarray, distance: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """``faces`` with each vertex replaced by the nearest point on its ray: a seen point no
    face uses whose direction lies within :data:`SAME_RAY` median steps of a vertex's is on
    that vertex's ray (its direction differs by rounding only), and the nearer of them is
    the surface the ray met first."""
    from scipy.spatial import cKDTree

    in_face = np.zeros(len(directions), bool)
    in_face[faces.ravel()] = True
    vertices, spare = np.flatnonzero(in_face), np.flatnonzero(seen & ~in_face)
    if not len(spare):
        return faces
    step = float(np.median(_angles(directions, faces[:, 0], faces[:, 1])))
    dist, slot = cKDTree(directions[vertices]).query(directions[spare], distance_upper_bound=SAME_RAY * step)
    on_ray = np.isfinite(dist)
    spare, owner = spare[on_ray], vertices[slot[on_ray]]
    nearer = distance[spare] < distance[owner]
    if not nearer.any():
        return faces
    spare, owner = spare[nearer], owner[nearer]
    order = np.lexsort((distance[spare], owner))  # per owner, its nearest spare first
    spare, owner = spare[order], owner[order]
    first = np.r_[True, owner[1:] != owner[:-1]]
    replace = np.arange(len(directions))
    replace[owner[first]] = spare[first]
    return replace[faces]


def _wrapped_faces(grid: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, bool, int]:
    """``(faces (m, 3) int64, wrapped, bridged)``: the grid's faces, with its dropouts
    bridged (:func:`_dropout_faces`; ``bridged`` faces, the last ones), joined across the seam
    (``wrapped``) when the columns go once around the sensor: the last column's directions
    lie within one and a half column steps of the first's (then the last column is joined to
    the first), or within a quarter of a step (the last column repeats the first, as
    scanners recording 0 and 360 degrees do: the first takes its place, and its points stay
    unreferenced)."""
    from ..organized import grid_triangles

    seam, step = _seam_gap(grid, directions)
    wrapped = bool(seam < 1.5 * step)
    if wrapped:
        grid = np.hstack([grid if seam > 0.25 * step else grid[:, :-1], grid[:, :1]])
    faces = np.asarray(grid_triangles(grid), dtype=np.int64)
    # joined, the first column's dropouts have the last column to their left
    around = np.hstack([grid[:, -2:-1], grid]) if wrapped else grid
    bridges = _dropout_faces(around, directions)
    return np.concatenate([faces, bridges]), wrapped, len(bridges)


def _dropout_faces(grid: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Two faces ``(2m, 3)`` int64 over each missing cell of ``grid`` whose eight neighbours
    are all there (a dropout: the grid's own faces leave a diamond open around it), split
    along the diamond's shorter diagonal on the sphere; counter-clockwise in (column, row)
    like :func:`scanmesh.organized.grid_triangles`' faces. The carving judges them as it
    judges the others."""
    g = np.asarray(grid)
    if g.shape[0] < 3 or g.shape[1] < 3:
        return np.empty((0, 3), np.int64)
    inner = g[1:-1, 1:-1] < 0
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                inner &= g[1 + dr:g.shape[0] - 1 + dr, 1 + dc:g.shape[1] - 1 + dc] >= 0
    r, c = np.nonzero(inner)
    r, c = r + 1, c + 1
    north, south, west, east = g[r - 1, c], g[r + 1, c], g[r, c - 1], g[r, c + 1]
    across = _angles(directions, west, east) <= _angles(directions, north, south)
    first = np.where(across[:, None], np.c_[west, north, east], np.c_[north, east, south])
    second = np.where(across[:, None], np.c_[west, east, south], np.c_[north, south, west])
    return np.concatenate([first, second]).astype(np.int64)


def _seam_gap(grid: np.ndarray, directions: np.ndarray) -> tuple[float, float]:
    """The median angle (radians) between the last and the first column's directions, row
    by row, and the median angle between neighbouring columns; NaN when unknown."""
    if grid.shape[1] < 8:
        return float("nan"), float("nan")

    def median_angle(a, b):
        both = (a >= 0) & (b >= 0)
        return float(np.median(_angles(directions, a[both], b[both]))) if both.any() else float("nan")

    return median_angle(grid[:, -1], grid[:, 0]), median_angle(grid[:, :-1], grid[:, 1:])


def _orient_to_sensor(local: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Grid faces turned counter-clockwise seen from the sensor (by majority, exactly), and the
    mask of those that disagree or are edge-on: folded over by a depth jump."""
    from ..predicates import orient3d

    if len(faces) == 0:
        return faces, np.zeros(0, bool)
    sign = orient3d(local[faces[:, 0]], local[faces[:, 1]], local[faces[:, 2]], np.zeros((len(faces), 3)))
    if np.count_nonzero(sign > 0) > np.count_nonzero(sign < 0):
        faces = faces[:, [0, 2, 1]]
        sign = -sign
    return faces, ~(sign < 0)


def _angles(directions: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angles (radians) between ``directions[a]`` and ``directions[b]``, accurate for small ones."""
    p, q = directions[a], directions[b]
    return 2.0 * np.arcsin(np.clip(0.5 * np.linalg.norm(p - q, axis=1), 0.0, 1.0))


def _carve(directions, distance, faces, n, max_edge_factor: float, max_view_angle_deg: float):
    """``(long_edge, depth_jump, range_step, short, long, noise, sides)``: the three carving
    masks of ``faces`` (see the module doc), each point's short and long sampling step
    (radians, NaN for points in no face), the range noise (the robust spread of the range
    second differences, in the points' units) and ``sides = (d, w, indptr, slope)``: the
    directions (zero for points at the sensor), the inverse ranges, the CSR of the faces'
    edges and each end's own-side slope along them (:func:`~.spherical_kernels.side_slopes`)."""
    from . import spherical_kernels as kernels

    faces = np.ascontiguousarray(faces, dtype=np.int64)
    d = np.ascontiguousarray(np.nan_to_num(directions))
    indptr, indices = kernels.adjacency(faces, n)
    short, long_, residual = np.empty(n), np.empty(n), np.empty(n)
    axis = np.empty((n, 3))
    kernels.steps(d, distance, indptr, indices, ACROSS_COS, short, long_, axis, residual)
    # a point's steps are at least the median of its ring's: the close pairs of a random
    # (non-scanner) sampling do not shrink them (a randomly sampled room: 0.93% of the points
    # carved off and 88.6% of it covered within 1 cm, then 0.02% and 94.3%; a scanner's
    # steps, alike along its lines, are left as they were)
    around = np.empty(n)
    for own in (short, long_):
        kernels.ring_medians(own, indptr, indices, around)
        np.fmax(own, around, out=own)
    finite = residual[np.isfinite(residual)]
    # a second difference of equal steps has 1.5 times the variance of one range: MAD -> sigma
    noise = float(1.4826 * np.median(np.abs(finite)) / np.sqrt(1.5)) if finite.size else 0.0
    long_edge, depth_jump = np.empty(len(faces), np.bool_), np.empty(len(faces), np.bool_)
    kernels.carve(d, distance, faces, short, long_, axis, max_edge_factor, float(np.tan(np.radians(max_view_angle_deg))),
                  DEPTH_NOISE_SIGMAS * noise, long_edge, depth_jump)
    m = len(indices)
    slope, spread, reach = np.empty(m), np.empty(m), np.empty(m)
    with np.errstate(divide="ignore"):  # points at the sensor are in no face
        w = 1.0 / distance
    kernels.side_slopes(d, w, indptr, indices, ACROSS_COS, np.ones(n, np.bool_), slope, spread, reach)
    range_step = np.empty(len(faces), np.bool_)
    kernels.range_steps(d, distance, faces, indptr, indices, slope, spread, reach, DEPTH_NOISE_SIGMAS * noise, STEP_BEND, STEP_MIN_JUMP, range_step)
    return long_edge, depth_jump, range_step, short, long_, noise, (d, w, indptr, slope)


HALF_ANGLE_DEG = 80.0
"""``auto``'s span test: points farther than this off their mean direction from the sensor do
not fit one central projection (the planar range path's limit)."""

HIDDEN_SHARE = 0.05
"""``auto``'s ray test: a range image of its sensor has at most this share of points whose
nearest neighbour in direction lies more than :data:`HIDDEN_DEPTH` farther or nearer along
the ray. Measured: synthetic rooms, streets and tunnels from inside, 0.1-0.6%; the vertices of
closed models seen from their centroid, where their limbs hide one another: the bunny 15.7%,
the horse 21%, the dragon 51%; an object seen from outside, about half. (A closed object
that is star-shaped about the viewpoint, a ball around it, hides nothing: it is a range
image of that point, and the spherical path closes it.)"""

HIDDEN_DEPTH = 0.1
"""Relative range difference at which the nearest point in direction is on another surface."""

SAMPLE = 20_000
"""Points ``auto``'s tests look at (a fixed stride through the cloud)."""


def surrounds_sensor(cloud: PointCloud) -> bool:
    """``auto``'s test for a scan taken from inside a scene: the cloud has a sensor (a
    ``viewpoint`` that is no orthographic camera's), its points span more than
    :data:`HALF_ANGLE_DEG` off their mean direction from it, and (unorganized clouds) at
    most :data:`HIDDEN_SHARE` of them have their nearest neighbour in direction on another
    surface along the ray. A PCD file's default identity ``VIEWPOINT`` passes only when the
    points around the origin pass both tests."""
    from scipy.spatial import cKDTree

    if cloud.viewpoint is None or cloud.is_orthographic or len(cloud.points) < 4:
        return False
    stride = max(1, len(cloud.points) // SAMPLE)
    local = cloud.points[::stride] - cloud.viewpoint[:3, 3]
    distance = np.linalg.norm(local, axis=1)
    local, distance = local[distance > 0], distance[distance > 0]
    if len(local) < 4:
        return False
    directions = local / distance[:, None]
    mean = directions.mean(axis=0)
    norm = float(np.linalg.norm(mean))
    if norm > 0 and (directions @ mean / norm).min() >= np.cos(np.radians(HALF_ANGLE_DEG)):
        return False
    if cloud.grid is not None:
        return True
    _, nearest = cKDTree(directions).query(directions, k=2)
    near, far = np.minimum(distance, distance[nearest[:, 1]]), np.maximum(distance, distance[nearest[:, 1]])
    return float(np.mean(far - near > HIDDEN_DEPTH * near)) <= HIDDEN_SHARE

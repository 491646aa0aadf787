"""Single range scans (2.5-D): project on the view plane, triangulate, lift, carve.

A range scan sees each surface point along one ray from the scanner, so the scan is a
height field over the scanner's image plane: triangulating the projected points and
lifting them back gives a surface mesh. What the plain triangulation adds that is not
surface (it fills the convex hull of the projection) is carved away afterwards:

- ``long_edge`` — a triangle with an edge longer than ``max_edge_factor`` times the local
  sampling spacing of its end points (the smaller of the two) bridges a hole or a
  concavity. Spacing is measured in the view plane, where a scanner samples evenly
  whatever the surface tilt: per point, the mean length of its edges in the Euclidean
  minimum spanning tree (EMST) of the projected points — or, when larger, half the
  distance to its :data:`DENSITY_NEIGHBOURS`-th nearest view-plane neighbour, looked for
  in its Delaunay 2-ring (0.7 of the step on a square grid: below the EMST mean on evenly
  sampled scans, so it takes over only where samples come in tight clumps). That matters
  for the LiDAR tiles, stored as float32 UTM: their points sit on lines 0.5 m apart, 3 cm
  apart along a line, and the EMST mean collapses to the clumps' 3 cm. As in the paper,
  the EMST's own edges are always kept (edges lighter than the pivot weight, plus the
  MST edges that connect what they leave apart), so no point is cut off by a locally
  sparse sampling.
- ``view_angle`` — a triangle whose normal makes more than ``max_view_angle_deg`` with the
  view ray through its centroid is (nearly) edge-on to the scanner: it spans a depth jump
  (an occlusion boundary) rather than a surface the scanner saw. Unless the sensor
  quantizes depth (a Kinect: a coordinate with few distinct values) and the face's
  corners lie within :data:`QUANTIZED_STEPS` steps: grazing floors and walls become
  staircases of steep faces, and a jump of a step or two is no occlusion.
- ``back_facing`` (grid connectivity only) — a grid triangle that is clockwise seen from
  the scanner, i.e. folded over by a depth jump. Delaunay triangles cannot be.

The view plane and the rays come from, in this order:

1. ``view_direction`` when given: orthographic projection along it (scanner -> scene);
2. the cloud's ``viewpoint`` with ``metadata["camera"] == "orthographic"`` (the synthetic
   orthographic scanner): parallel rays along the viewpoint's -z axis; any other
   ``viewpoint`` (PCD ``VIEWPOINT``, a Kinect frame): central projection from
   the sensor position (rays diverge from it), except an identity viewpoint lying more
   than :data:`FAR_VIEWPOINT` bounding-box diagonals from the points — the PCD default in
   georeferenced coordinates (the airborne LiDAR tiles in UTM), which says nothing about
   the sensor: z is up in such frames, so the scan is seen from above (along -z);
3. the cloud's ``grid`` (Stanford range scans, which carry no pose): the image plane
   fitted to the grid. Points are modelled as ``p = o + col*u + row*v + t*d``; the least
   squares affine fit of ``p`` on ``(col, row, 1)`` leaves residuals along ``d`` only, so
   ``d`` is their principal axis (the image-plane normal ``u x v`` when the residuals have
   no dominant axis, e.g. a flat target). Sign: the scanner is on the side of ``u x v``
   (Stanford's convention: grid triangles are counter-clockwise seen from the scanner).
   On the bunny scans this is the scans' own -z within 1.3 to 3.3 degrees;
4. else the best-fit (PCA) plane of the points, seen from its +z side.

Vertices of the result are the scan's points, in order (none dropped): a point merged
with another in the view plane (same projected position; ``Triangulation.duplicates``) is
left unreferenced, and the face uses the point of the group nearest to the scanner —
the first surface the ray meets (for airborne LiDAR, the top of the canopy: a surface
model). ``metadata["unreferenced_vertices"]`` counts every point no face uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DegenerateInputError
from ..geometry import Mesh, PointCloud, as_points, check_finite, index_dtype
from ..working_scale import scaled_pose, to_working, unscaled

MAX_EDGE_FACTOR = 2.5
"""Default ``max_edge_factor``: on bun000 the grid's own triangles reach about 1.8x the
local spacing at the 99th percentile (the sampling is 1.4x denser along rows than across
them); bridges over one missing sample start at 2x, wider holes at 3x."""

MAX_VIEW_ANGLE_DEG = 80.0
"""Default ``max_view_angle_deg``: 99% of bun000's grid-covered triangles face the scanner
within 79 degrees, and half of plain Delaunay's spurious triangles are steeper; 85 lets
twice as many spurious triangles through on bun090. A Kinect's depth quantization (about
2.6 cm steps at 3 m against 5 mm between pixels) makes far floors and walls 79 degrees
steep or more: 80 carves about 10% of a Kinect frame's triangles, 85 about 4%, unless
such staircases are recognized (:data:`QUANTIZED_STEPS`; then 80 carves 4%)."""

QUANTIZED_SHARE = 0.05
"""A depth coordinate with fewer distinct values than this per point is quantized: the
Kinect frames hold about 230 depth levels (2.5 cm apart at 3 m) for 250,000 points; the
bunny scans' depths are nearly all distinct."""

QUANTIZED_MIN_LEVELS = 16
"""Fewer distinct depths are a few flat levels (terraces, a step), not a quantized depth."""

QUANTIZED_FLAT_FACES = 0.3
"""A quantized scan has at least this share of faces flat on one depth step (the Kinect
frames: 52% of the grid's faces)."""

QUANTIZED_STEPS = 2
"""On a quantized scan a steep face whose corners lie within this many depth steps is a
staircase on a grazing surface, not a depth jump: a grid triangle spans two pixel steps,
and a surface rising one step per pixel gives it corners two steps apart. On the Kinect
frames, 80-degree faces: 15,700 span 2 steps, 4,500 span 3, 11,300 span 10 or more."""

DENSITY_NEIGHBOURS = 6
"""The neighbour whose distance gives the clump-proof spacing estimate (see the module doc)."""

FAR_VIEWPOINT = 100.0
"""An identity viewpoint farther than this many bounding-box diagonals is ignored (see the module doc)."""

_MAX_HALF_ANGLE_DEG = 80.0  # central projection: every point within this of the view axis


@dataclass(frozen=True)
class ViewFrame:
    """How a scan is projected on its view plane.

    origin : (3,) float64, local origin (the points' centroid) subtracted before
        projecting, so georeferenced coordinates keep their precision.
    axes : (3, 3) float64, rows ``u, v, d``: an orthonormal frame with ``u x v = -d``;
        ``d`` is the view direction (scanner -> scene; the mean view axis for a central
        projection). Counter-clockwise in the ``(u, v)`` plane is counter-clockwise seen
        from the scanner.
    sensor : (3,) float64 sensor position relative to ``origin`` for a central
        projection, or None for an orthographic one.
    source : where the frame came from: ``"view_direction"``, ``"orthographic"``,
        ``"viewpoint"``, ``"georeferenced"``, ``"grid"`` or ``"pca"``.
    """

    origin: np.ndarray
    axes: np.ndarray
    sensor: np.ndarray | None
    source: str

    @property
    def projection(self) -> str:
        """``"perspective"`` (central projection from ``sensor``) or ``"orthographic"``."""
        return "orthographic" if self.sensor is None else "perspective"

    def project(self, local: np.ndarray) -> np.ndarray:
        """View-plane coordinates ``(n, 2) float64`` of points ``(n, 3)`` given relative to ``origin``.

        Orthographic: ``(p.u, p.v)``; perspective: ``(q.u / q.d, q.v / q.d)`` with
        ``q = p - sensor`` (a point of the unit image plane in front of the sensor).
        """
        if self.sensor is None:
            return np.ascontiguousarray(local @ self.axes[:2].T)
        q = (local - self.sensor) @ self.axes.T
        return np.ascontiguousarray(q[:, :2] / q[:, 2:3])

    def rays(self, local: np.ndarray) -> np.ndarray:
        """Unit view rays ``(n, 3)`` (scanner -> point) at points ``(n, 3)`` relative to ``origin``."""
        if self.sensor is None:
            return np.broadcast_to(self.axes[2], local.shape)
        q = local - self.sensor
        return q / np.linalg.norm(q, axis=1)[:, None]

    def depth(self, local: np.ndarray) -> np.ndarray:
        """``(n,)`` distance along the view ray from the scanner side (smaller = nearer the scanner)."""
        if self.sensor is None:
            return local @ self.axes[2]
        return np.linalg.norm(local - self.sensor, axis=1)


def reconstruct_range(
    cloud,
    *,
    view_direction=None,
    max_edge_factor: float = MAX_EDGE_FACTOR,
    max_view_angle_deg: float = MAX_VIEW_ANGLE_DEG,
    use_grid: bool = True,
    quiet: bool = False,
) -> Mesh:
    """Mesh of one range scan: view-plane triangulation carved to the surface the scanner saw.

    Parameters
    ----------
    cloud : PointCloud (its ``grid`` and ``viewpoint`` are used when present) or an
        ``(n, 3)`` array of finite coordinates.
    view_direction : optional ``(3,)`` direction the scanner looks along (scanner ->
        scene); overrides the viewpoint and grid (see the module doc for the order).
    max_edge_factor : a triangle edge longer than this times the local view-plane
        spacing (the smaller of its ends') is a bridge, unless it is an EMST edge. Raise
        it for scans with missing samples you want bridged; lower it (towards 2) for
        strictly one-sample connectivity. Default :data:`MAX_EDGE_FACTOR`.
    max_view_angle_deg : a triangle whose normal is farther than this from its view ray
        is a depth jump. In ``(0, 90]``; 90 keeps all but the exactly edge-on ones.
        Default :data:`MAX_VIEW_ANGLE_DEG`.
    use_grid : use the grid's connectivity (``PointCloud.grid_faces()``) instead of a
        Delaunay triangulation when the cloud is organized; the carving is the same. On
        the ten bunny scans and the two Kinect frames the result is better: the same
        surface (within 0.5% of the faces) and none of the 0.1-0.3% of Delaunay faces that
        bridge a missing sample or join non-neighbouring cells.
    quiet : no progress line.

    Returns
    -------
    Mesh whose vertices are the scan's points (same order, with its normals, colours and
    attributes) and whose faces ``(m, 3)`` are counter-clockwise seen from the scanner.
    ``metadata``: ``connectivity`` ("grid" or "delaunay"), ``projection``, ``view_source``,
    ``view_direction`` (3 floats), ``sensor`` (3 floats or None), ``faces_before``,
    ``faces_after``, ``carved`` (faces per reason, each face counted once in the order
    back_facing, long_edge, view_angle), ``view_plane_duplicates`` (points merged in the
    view plane), ``unreferenced_vertices``, ``median_spacing`` (view-plane units: the
    points' units, or radians-like image coordinates for a central projection), and the
    two thresholds.

    Raises
    ------
    ValueError for bad parameters; InvalidDataError for non-finite points;
    DegenerateInputError when the points do not span the view plane.
    """
    from ..progress import Progress

    max_edge_factor, max_view_angle_deg = carving_limits(max_edge_factor, max_view_angle_deg, right_angle=True)
    if not isinstance(cloud, PointCloud):
        cloud = PointCloud(as_points(cloud))
    original = cloud.points
    check_finite(original, "reconstruct_range")
    # far-out units: every step commutes exactly with this power-of-two scale
    points, scale = to_working(original)
    if scale != 1.0:
        cloud = cloud.with_(points=points, viewpoint=scaled_pose(cloud.viewpoint, scale))
    n = len(points)
    grid = cloud.grid if use_grid and cloud.grid is not None else None

    with Progress("range scan: projecting", quiet=quiet):
        frame = view_frame(cloud, view_direction=view_direction)
        local = points - frame.origin
        X = frame.project(local)
    with Progress("range scan: triangulating", quiet=quiet):
        tri = _triangulate(X)
        rep = tri.duplicates.astype(np.int64)
        n_dup = int(np.count_nonzero(rep != np.arange(n)))
        tree = _view_plane_emst(tri, X)
        tree_edges = tree.edges
        if grid is None:
            faces = tri.triangles.astype(np.int64)
            if n_dup:  # a merged position is represented by its point nearest the scanner
                nearest = _nearest_of_groups(rep, frame.depth(local))
                faces, tree_edges = nearest[faces], nearest[tree_edges]
        else:
            faces = np.asarray(cloud.grid_faces(), dtype=np.int64)
    with Progress("range scan: carving", quiet=quiet):
        spacing = _spacing(tri, X, tree)[rep]  # a merged point gets its position's spacing
        reasons = {}
        if grid is not None:
            faces, back = _orient_grid_faces(X, faces)
            reasons["back_facing"] = back
        reasons["long_edge"] = _long_edges(faces, X, spacing, _edge_keys(tree_edges, n), max_edge_factor)
        # exact duplicates merge in the view plane too: none there, none at all
        steps = _depth_steps(points, frame, faces, distinct=None if n_dup else n)
        reasons["view_angle"] = _steep(faces, local, frame, max_view_angle_deg, steps)
    carved = {}
    drop = np.zeros(len(faces), bool)
    for name, mask in reasons.items():
        carved[name] = int(np.count_nonzero(mask & ~drop))
        drop |= mask
    kept = faces[~drop].astype(index_dtype(n))
    used = np.zeros(n, bool)
    used[kept.ravel()] = True
    finite = spacing[np.isfinite(spacing)]
    metadata = {
        "connectivity": "delaunay" if grid is None else "grid",
        "projection": frame.projection,
        "view_source": frame.source,
        "view_direction": [float(x) for x in frame.axes[2]],
        "sensor": None if frame.sensor is None else [float(x) for x in (frame.sensor + frame.origin) / scale],
        "faces_before": len(faces),
        "faces_after": len(kept),
        "carved": carved,
        "view_plane_duplicates": int(n_dup),
        "unreferenced_vertices": int(n - np.count_nonzero(used)),
        # image coordinates of a central projection have no unit
        "median_spacing": unscaled(float(np.median(finite)), scale, 1 if frame.sensor is None else 0) if finite.size else float("nan"),
        "max_edge_factor": max_edge_factor,
        "max_view_angle_deg": max_view_angle_deg,
    }
    return Mesh(original, kept, normals=cloud.normals, colors=cloud.colors, attributes=cloud.attributes,
                metadata=metadata)


def uncovered_by_grid(grid: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(m,) bool``: the faces of a mesh over an organized scan's points that its grid mesh does not cover.

    ``grid (H, W)`` int index grid (-1 = empty), ``faces (m, 3)`` integer indices of the
    points the grid indexes. A face is covered when its three cells fit in one 2x2 block
    of the grid: then each of its edges is a grid edge or a diagonal of a block, and it
    lies on the grid mesh's surface whichever diagonal the grid mesh chose (a block with
    one cell empty gives exactly the grid's triangle). A face with a vertex outside the
    grid, or spanning two cells or more in a row or column (a bridge over a hole or
    between non-neighbours), is uncovered — the "spurious" faces of issue 5.
    """
    g = np.asarray(grid)
    F = np.asarray(faces, dtype=np.int64)
    rc = np.full((int(max(g.max(initial=-1), F.max(initial=-1))) + 1, 2), -(2**40), np.int64)
    rows, cols = np.nonzero(g >= 0)
    rc[g[rows, cols]] = np.column_stack([rows, cols])
    cells = rc[F]
    return (np.ptp(cells[:, :, 0], axis=1) > 1) | (np.ptp(cells[:, :, 1], axis=1) > 1) | (cells[:, :, 0] < 0).any(axis=1)


def view_frame(cloud: PointCloud, *, view_direction=None) -> ViewFrame:
    """The :class:`ViewFrame` of a scan, chosen as the module doc says."""
    points = cloud.points
    if len(points) == 0:
        raise DegenerateInputError("reconstruct_range: the scan has no points")
    origin = points.mean(axis=0)
    local = points - origin
    if view_direction is not None:
        d = np.asarray(view_direction, dtype=np.float64)
        if d.shape != (3,) or not np.isfinite(d).all() or not np.any(d):
            raise ValueError(f"view_direction must be a finite non-zero (3,) vector, got {view_direction!r}")
        return ViewFrame(origin, _frame_axes(d), None, "view_direction")
    vp = cloud.viewpoint
    if vp is not None and cloud.is_orthographic:
        return ViewFrame(origin, _frame_axes(-vp[:3, 2]), None, "orthographic")
    if vp is not None:
        sensor = vp[:3, 3] - origin
        diagonal = float(np.linalg.norm(np.ptp(points, axis=0)))
        if np.array_equal(vp, np.eye(4)) and np.linalg.norm(sensor) > FAR_VIEWPOINT * max(diagonal, 1e-300):
            return ViewFrame(origin, _frame_axes(np.array([0.0, 0.0, -1.0])), None, "georeferenced")
        return _central_frame(origin, local, sensor)
    if cloud.grid is not None:
        d = _grid_view_direction(cloud.grid, local)
        if d is not None:
            return ViewFrame(origin, _frame_axes(d), None, "grid")
    return ViewFrame(origin, _frame_axes(_pca_normal(local)), None, "pca")


def carving_limits(max_edge_factor, max_view_angle_deg, *, right_angle: bool) -> tuple[float, float]:
    """The two carving thresholds as floats, checked: a positive edge factor, an angle in
    ``(0, 90]`` (``(0, 90)`` unless ``right_angle``); ValueError naming the bad one."""
    factor = _positive(max_edge_factor, "max_edge_factor")
    angle = _positive(max_view_angle_deg, "max_view_angle_deg")
    if angle > 90.0 or (angle == 90.0 and not right_angle):
        raise ValueError(f"max_view_angle_deg must be in (0, 90{']' if right_angle else ')'}, got {max_view_angle_deg}")
    return factor, angle


def _positive(value, name: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _frame_axes(d: np.ndarray) -> np.ndarray:
    """Rows ``u, v, d`` with ``d`` normalized and ``u x v = -d``.

    ``u`` is the coordinate axis least aligned with ``d``, made orthogonal to it, so an
    axis-aligned ``d`` gives axis-aligned ``u, v`` and the projection copies coordinates
    exactly (view-plane duplicates are then exactly the coordinate duplicates).
    """
    d = d / np.linalg.norm(d)
    k = int(np.argmin(np.abs(d)))
    u = -d[k] * d
    u[k] += 1.0
    u /= np.linalg.norm(u)
    v = np.cross(u, d)
    return np.stack([u, v / np.linalg.norm(v), d])


def _central_frame(origin: np.ndarray, local: np.ndarray, sensor: np.ndarray) -> ViewFrame:
    """Central projection from ``sensor``: view axis = mean unit ray; every point must be in front."""
    rays = local - sensor
    length = np.linalg.norm(rays, axis=1)
    if not np.all(length > 0):
        raise DegenerateInputError(
            f"reconstruct_range: point {int(np.argmin(length))} is at the sensor position (viewpoint)",
            hint="pass view_direction= to project orthographically instead",
        )
    axis = (rays / length[:, None]).mean(axis=0)
    if not np.linalg.norm(axis) > 0:
        raise DegenerateInputError("reconstruct_range: the points surround the viewpoint; no view axis",
                                   hint="pass view_direction= to project orthographically instead")
    axes = _frame_axes(axis)
    cos = (rays @ axes[2]) / length
    if cos.min() < np.cos(np.radians(_MAX_HALF_ANGLE_DEG)):
        raise DegenerateInputError(
            f"reconstruct_range: point {int(np.argmin(cos))} is {np.degrees(np.arccos(cos.min())):.0f} degrees off "
            f"the view axis (at most {_MAX_HALF_ANGLE_DEG:.0f} fit one central projection)",
            hint="pass view_direction= to project orthographically instead",
        )
    return ViewFrame(origin, axes, sensor, "viewpoint")


def _grid_view_direction(grid: np.ndarray, local: np.ndarray) -> np.ndarray | None:
    """The view direction fitted to a range grid (module doc, item 3), or None if the grid is too small."""
    rows, cols = np.nonzero(grid >= 0)
    if rows.size < 4:
        return None
    A = np.column_stack([cols, rows, np.ones_like(rows)]).astype(np.float64)
    A[:, :2] -= A[:, :2].mean(axis=0)
    P = local[grid[rows, cols]]
    M, _, rank, _ = np.linalg.lstsq(A, P, rcond=None)
    if rank < 3:
        return None
    plane_normal = np.cross(M[0], M[1])
    if not np.linalg.norm(plane_normal) > 0:
        return None
    _, s, vt = np.linalg.svd(P - A @ M, full_matrices=False)
    d = vt[0] if s[0] > 4.0 * s[1] else plane_normal
    return d if d @ plane_normal < 0 else -d


def _pca_normal(local: np.ndarray) -> np.ndarray:
    """Unit normal of the best-fit plane (smallest principal axis), with a non-positive z."""
    _, s, vt = np.linalg.svd(local - local.mean(axis=0), full_matrices=False)
    if len(s) < 2 or not s[1] > 0:
        raise DegenerateInputError("reconstruct_range: the points lie on one line; there is no view plane")
    d = vt[-1] if len(s) == 3 else np.cross(vt[0], vt[1])
    return -d if d[2] > 0 else d


def _triangulate(X: np.ndarray):
    """The Delaunay triangulation of the view-plane points (DegenerateInputError if they are collinear)."""
    from ..delaunay2d import delaunay

    try:
        return delaunay(X)
    except DegenerateInputError as exc:
        raise DegenerateInputError(f"reconstruct_range: the projected points do not span the view plane ({exc})",
                                   hint="pass view_direction= if the scanner's direction is known") from None


def _view_plane_emst(tri, X: np.ndarray):
    """EMST of the distinct view-plane points: the minimum spanning forest of the Delaunay
    edges (which contain an EMST), merged duplicates left out."""
    from ..spanning_tree import minimum_spanning_tree

    edges = tri.edges.astype(np.int64)
    lengths = np.hypot(X[edges[:, 0], 0] - X[edges[:, 1], 0], X[edges[:, 0], 1] - X[edges[:, 1], 1])
    return minimum_spanning_tree(len(X), edges, lengths)


def _nearest_of_groups(rep: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """``(n,) int64`` map from each group representative ``rep`` to the group's point of smallest ``depth``."""
    order = np.lexsort((depth, rep))  # by group, nearest first
    first = np.ones(len(order), bool)
    first[1:] = rep[order[1:]] != rep[order[:-1]]
    nearest = np.arange(len(rep))
    nearest[rep[order[first]]] = order[first]
    return nearest


def _spacing(tri, X: np.ndarray, tree) -> np.ndarray:
    """Per distinct point, the larger of the mean EMST edge and the clump-proof density
    estimate (module doc); ``nan`` at merged duplicates."""
    from ..spanning_tree import local_spacing
    from .range_kernels import kth_ring_distance

    mean = local_spacing(len(X), tree.edges, tree.weights, reduce="mean")
    indptr, indices = tri.vertex_neighbors
    ring = np.empty(len(X))
    kth_ring_distance(X, indptr, indices, DENSITY_NEIGHBOURS, ring)
    return np.fmax(mean, 0.5 * ring)


def _edge_keys(edges: np.ndarray, n: int) -> np.ndarray:
    """Sorted int64 keys ``min * n + max`` of undirected edges ``(e, 2)``."""
    e = np.asarray(edges, dtype=np.int64)
    return np.sort(np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1]))


def _contains(keys: np.ndarray, query: np.ndarray) -> np.ndarray:
    if keys.size == 0:
        return np.zeros(query.shape, bool)
    pos = np.minimum(np.searchsorted(keys, query), keys.size - 1)
    return keys[pos] == query


def _long_edges(faces, X, spacing, tree_keys, factor: float) -> np.ndarray:
    """Faces with a non-tree edge longer than ``factor`` x the smaller end spacing (view plane)."""
    n = len(X)
    out = np.zeros(len(faces), bool)
    for j in range(3):
        a, b = faces[:, j], faces[:, (j + 1) % 3]
        length = np.hypot(X[a, 0] - X[b, 0], X[a, 1] - X[b, 1])
        s = np.fmin(spacing[a], spacing[b])  # nan only where neither end has a tree edge
        with np.errstate(invalid="ignore"):
            long = ~(length <= factor * s)
        at = np.flatnonzero(long)  # few: look up only these among the tree edges
        key = np.minimum(a[at], b[at]) * n + np.maximum(a[at], b[at])
        out[at[~_contains(tree_keys, key)]] = True
    return out


def _depth_steps(points: np.ndarray, frame: ViewFrame, faces: np.ndarray, *, distinct: int | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """``(depth (n,), step (n,))`` when the sensor quantized depth, else None.

    Depth is the coordinate nearest the view direction (within 30 degrees). It is
    quantized when it takes at least :data:`QUANTIZED_MIN_LEVELS` distinct values but
    fewer than :data:`QUANTIZED_SHARE` per distinct point (``distinct``: their count,
    counted when None; a point stored twice is one sample), and at least
    :data:`QUANTIZED_FLAT_FACES` of the ``faces (m, 3)`` have their three corners at one
    depth: a sensor's steps are coarser than its pixels, so most faces lie flat on a step
    even on tilted surfaces (a noiseless ramp whose depth changes every row has few
    depths too, but no flat face). A point's ``step`` is the median gap between
    consecutive distinct depths among the ten around its own (a Kinect's step grows with
    the square of the depth; a level no point took does not make a step wide)."""
    axis = int(np.argmax(np.abs(frame.axes[2])))
    if abs(frame.axes[2, axis]) < np.cos(np.radians(30.0)) or not len(faces):
        return None
    depth = points[:, axis]
    levels, index = np.unique(depth, return_inverse=True)
    if not QUANTIZED_MIN_LEVELS <= len(levels) < QUANTIZED_SHARE * len(points):
        return None
    if distinct is None:
        from ..distinct import first_occurrences

        distinct = len(first_occurrences(points)[0])
    if not len(levels) < QUANTIZED_SHARE * distinct:
        return None
    corners = index[faces]
    flat = (corners[:, 0] == corners[:, 1]) & (corners[:, 1] == corners[:, 2])
    if flat.mean() < QUANTIZED_FLAT_FACES:
        return None
    gaps = np.diff(levels)
    window = np.lib.stride_tricks.sliding_window_view(np.pad(gaps, 5, mode="edge"), 10)
    step = np.median(window, axis=1)[: len(levels)]
    return depth, step[index]


def _steep(faces, local, frame: ViewFrame, max_angle_deg: float, steps: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """Faces whose normal is more than ``max_angle_deg`` from the view ray through their
    centroid, except, on a quantized scan (``steps``, see :func:`_depth_steps`), those
    whose corners lie within :data:`QUANTIZED_STEPS` depth steps (the smallest of their
    corners'): quantization turns a grazing surface into a staircase of steep faces."""
    a, b, c = local[faces[:, 0]], local[faces[:, 1]], local[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    area2 = np.linalg.norm(normal, axis=1)
    ray = frame.rays((a + b + c) / 3.0)
    facing = np.abs(np.einsum("ij,ij->i", normal, ray))
    with np.errstate(invalid="ignore"):
        steep = ~(facing > np.cos(np.radians(max_angle_deg)) * area2)
    if steps is not None:
        depth, step = steps
        # depths are multiples of the step up to float rounding: count steps to the nearest;
        # a face edge-on to its ray (or of no area) is no staircase step
        staircase = (facing > 0) & (np.rint(np.ptp(depth[faces], axis=1) / step[faces].min(axis=1)) <= QUANTIZED_STEPS)
        steep &= ~staircase
    return steep


def _orient_grid_faces(X: np.ndarray, faces: np.ndarray):
    """Grid faces turned counter-clockwise seen from the scanner, and the back-facing mask.

    The grid's winding is one convention for the whole grid; the exact orientation of
    the projected faces decides it by majority. Faces that disagree (or are flat in the
    view plane) are folded over a depth jump.
    """
    from ..predicates import orient2d

    if len(faces) == 0:
        return faces, np.zeros(0, bool)
    sign = orient2d(X[faces[:, 0]], X[faces[:, 1]], X[faces[:, 2]])
    if np.count_nonzero(sign < 0) > np.count_nonzero(sign > 0):
        faces = faces[:, [0, 2, 1]]
        sign = -sign
    return faces, ~(sign > 0)

"""ASTM E57 terrestrial laser scans, read and written through pye57's bindings of libE57Format (extra ``scanmesh[e57]``).

An E57 file holds several scans ("data3D"), each with its pose in the file's common
frame (a unit quaternion and a translation: ``p_common = R p_scanner + t``), its points
as Cartesian (``cartesianX/Y/Z``) or spherical (``sphericalRange``, ``sphericalAzimuth``,
``sphericalElevation``, radians) coordinates, and optional per-point fields. Mapping:

- points: float64; spherical coordinates become ``x = r cos(el) cos(az)``,
  ``y = r cos(el) sin(az)``, ``z = r sin(el)``. A point whose ``cartesianInvalidState``
  (``sphericalInvalidState``) is not 0 (1: a direction without a range, 2: no return)
  is left out; ``metadata["invalid"]`` counts them and ``metadata["kept"]`` gives the
  record index of every point kept (when any was left out).
- a scan with no valid point is left out of :func:`read_scans` (its index in every other
  scan's ``metadata["empty_scans"]``); asked for alone (``read(scan=k)``) it is an error.
- pose: applied by default (points in the common frame, ``viewpoint`` = the pose: the
  scanner sits at its scanner frame's origin); with ``apply_pose=False`` the points stay
  in scanner coordinates and ``viewpoint`` is the identity. Either way
  ``metadata["pose"]`` is the 4x4 pose and ``metadata["pose_applied"]`` says which.
- ``colorRed/Green/Blue`` -> ``colors (n, 3) uint8``, scaled from the file's colour limits
  to 0..255 when they are wider; ``nor:normalX/Y/Z`` (the surface-normals extension that
  CloudCompare and others write) -> ``normals``, rotated with the pose.
- ``rowIndex`` / ``columnIndex`` -> ``grid (H, W)``: ``grid[row - row0, column - column0]``
  is the point's index, over the rows and columns the kept points use (``row0``,
  ``column0`` in ``metadata["grid_origin"]``). A cell hit by several points (several
  returns of one pulse) keeps the first; ``metadata["grid_collisions"]`` counts the
  others, which stay in the cloud, and every record's ``rowIndex`` / ``columnIndex``
  is then kept as attributes too (so that writing the cloud back keeps them all).
- every other numeric point field (``intensity``, ``timeStamp``, ``returnIndex`` ...) ->
  an attribute of its E57 name (``scanmesh:NAME`` fields, which this writer uses for
  attributes E57 has no name for, come back as ``NAME``); fields of other types are
  named in ``metadata["skipped_fields"]``.

Writing keeps a cloud's points in double precision (pye57's own writer stores float32) —
as the scaled integers they were read from when a cloud read from E57 still lies on that
grid bit for bit (``metadata["coordinate_scales"]``), so such a file keeps its size —
its colours (RGB; an alpha channel has no E57 field and is dropped), normals, numeric
attributes and grid (as ``rowIndex`` / ``columnIndex``, when every
point is in the grid), and its scanner pose: the pose is ``metadata["pose"]`` for a
cloud read with ``apply_pose=False``, else its ``viewpoint`` (the points are then stored
in that scanner frame, as E57 expects: reading them back with the pose applied agrees
with the original to a few units in the last place), else the identity. Not written:
attributes that are not one number per point (vectors, strings), a grid that does not
hold every point (unless every point's ``rowIndex`` / ``columnIndex`` attribute is there),
a mesh's faces (refused, as E57 holds points). Numbers are written as E57 integers
(int64 on reading) or doubles: a float32 or uint16 attribute comes back as float64 or int64.
"""

from __future__ import annotations

import os
import re
import uuid

import numpy as np

from ..errors import FormatError, InvalidDataError, MissingDependencyError
from ..geometry import Mesh, PointCloud
from ..progress import Progress
from ..transforms import is_rotation, matrix_to_quaternion, quaternion_to_matrix, rigid
from .atomic import atomic_path
from .validate import finish

_HINT = "pip install scanmesh[e57]"
# exporters write poses with as few as 4 digits (w = z = 0.7071: norm 0.99999); the
# quaternion is normalized, and only one further off than this is refused
QUATERNION_TOLERANCE = 1e-3
_HEADER_BYTES = 48  # signature, version, physical length, XML offset and length, page size
CHUNK = 1 << 18  # points per read or write call: 2 MB per float64 field
_CARTESIAN = ("cartesianX", "cartesianY", "cartesianZ")
_SPHERICAL = ("sphericalRange", "sphericalAzimuth", "sphericalElevation")
_COLORS = ("colorRed", "colorGreen", "colorBlue")
_NORMALS = ("nor:normalX", "nor:normalY", "nor:normalZ")
_GRID = ("rowIndex", "columnIndex")
_INVALID = {"cartesianInvalidState", "sphericalInvalidState"}
NORMALS_URI = "http://www.libe57.org/E57_NOR_surface_normals.txt"
ATTRIBUTES_URI = "urn:scanmesh:e57:attributes:1"
_ATTRIBUTE_PREFIX = "scanmesh:"
_INTEGER_FIELDS = {"returnIndex", "returnCount", "isColorInvalid", "isIntensityInvalid", "isTimeStampInvalid"}
_FLOAT_FIELDS = {"intensity", "timeStamp"}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
# a grid may be this many times emptier than full (a scan of a room under open sky is
# mostly sky) plus this many cells; sparser index fields are no grid worth allocating
GRID_CELLS_PER_POINT = 64
GRID_SLACK_CELLS = 1 << 20


def _libe57(path):
    try:
        from pye57 import libe57
    except ImportError:
        raise MissingDependencyError("reading and writing E57 needs pye57", path=str(path), hint=_HINT) from None
    return libe57


def _reason(exc) -> str:
    """libE57Format's exception in one line: its first line carries the reason (``checksum mismatch ...``)."""
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _format_error(path, exc) -> FormatError:
    return FormatError(f"not a valid E57 file: {_reason(exc)}", path=str(path), hint="the file is truncated or corrupt; export it again")


# --- reading ---------------------------------------------------------------------------


def read(path, *, scan: int | None = None, apply_pose: bool = True, drop_invalid: bool = False) -> PointCloud:
    """One scan of the E57 file at ``path`` as a :class:`PointCloud`: scan ``scan``, by default
    the first that holds a valid point.

    ``metadata["scans"]`` is the number of scans in the file and ``metadata["scan"]``
    this one's index; see the module doc for the mapping and :func:`read_scans` for all.
    """
    return _read(path, None if scan is None else [scan], apply_pose=apply_pose, drop_invalid=drop_invalid, first=scan is None)[0]


def read_scans(path, *, apply_pose: bool = True, drop_invalid: bool = False) -> list[PointCloud]:
    """Every scan of the E57 file at ``path``, in file order (see the module doc)."""
    return _read(path, None, apply_pose=apply_pose, drop_invalid=drop_invalid)


def _read(path, which: list[int] | None, *, apply_pose: bool, drop_invalid: bool, first: bool = False) -> list[PointCloud]:
    """The scans ``which`` (None: every scan that holds a valid point, or with ``first`` the first of them)."""
    lib = _libe57(path)
    size = os.path.getsize(path)
    with open(path, "rb") as handle:
        head = handle.read(_HEADER_BYTES)
    if head[:8] != b"ASTM-E57":
        raise FormatError("not an E57 file (it does not start with the ASTM-E57 signature)", path=str(path))
    if len(head) < _HEADER_BYTES:
        raise FormatError(f"E57 header truncated: {len(head)} bytes of {_HEADER_BYTES}", path=str(path), hint="the file is truncated")
    claimed = int.from_bytes(head[16:24], "little")  # filePhysicalLength
    if claimed != size:
        raise FormatError(f"the header says the file has {claimed:,} bytes but it has {size:,}", path=str(path),
                          hint="the file is truncated or was cut short in transfer" if size < claimed else "the file is corrupt")
    try:
        image = lib.ImageFile(str(path), "r")
    except lib.E57Exception as exc:
        raise _format_error(path, exc) from None
    try:
        root = image.root()
        if not root.isDefined("data3D"):
            raise FormatError("the file has no data3D section (no scans)", path=str(path))
        scans = lib.VectorNode(root.get("data3D"))
        count = scans.childCount()
        if count == 0:
            raise InvalidDataError("the file holds no scans", path=str(path), hint="nothing to work on")
        every = which is None
        which = list(range(count)) if every else which
        for k in which:
            if not 0 <= k < count:
                raise InvalidDataError(f"scan {k} asked for; the file holds {count} (0..{count - 1})", path=str(path))
        clouds, empty = [], []
        for k in which:
            try:
                clouds.append(_read_scan(lib, image, lib.StructureNode(scans.get(k)), path, k, count, size,
                                         apply_pose=apply_pose, drop_invalid=drop_invalid))
            except _EmptyScan as exc:
                if not every:
                    raise InvalidDataError(str(exc), path=str(path), hint="nothing to work on") from None
                empty.append(k)
                continue
            if first:
                break
        if not clouds:
            raise InvalidDataError(f"none of the file's {count} scans holds a valid point", path=str(path), hint="nothing to work on")
        if empty:
            clouds = [c.with_(metadata={**c.metadata, "empty_scans": empty}) for c in clouds]
        return clouds
    except lib.E57Exception as exc:
        raise _format_error(path, exc) from None
    finally:
        image.close()


class _EmptyScan(Exception):
    """A scan with no valid point: skipped when every scan is read, an error when it alone is asked for."""


def _field_bits(lib, node) -> tuple[str, int] | None:
    """``(kind, bits)`` of a numeric prototype field: ``"integer"`` (its values' range in
    bits) or ``"float"`` (32 or 64), or None for a field that is no number."""
    kind = node.type()
    if kind == lib.E57_INTEGER:
        n = lib.IntegerNode(node)
        return "integer", (int(n.maximum()) - int(n.minimum())).bit_length()
    if kind == lib.E57_SCALED_INTEGER:
        n = lib.ScaledIntegerNode(node)
        return "float", (int(n.maximum()) - int(n.minimum())).bit_length()
    if kind == lib.E57_FLOAT:
        return "float", 32 if lib.FloatNode(node).precision() == lib.E57_SINGLE else 64
    return None


def _pose(lib, node, path, k: int) -> np.ndarray:
    """The scan's 4x4 pose (identity when it has none); refuses a rotation that is no unit quaternion."""
    if not node.isDefined("pose"):
        return np.eye(4)

    w, x, y, z = (_number(lib, node, f"pose/rotation/{c}", float(c == "w")) for c in "wxyz")
    t = [_number(lib, node, f"pose/translation/{c}", 0.0) for c in "xyz"]
    q = np.array([x, y, z, w])
    norm = float(np.linalg.norm(q))
    if not (np.isfinite(q).all() and np.isfinite(t).all() and abs(norm - 1.0) < QUATERNION_TOLERANCE):
        raise FormatError(f"scan {k}: its pose is no rotation (quaternion {[w, x, y, z]}, norm {norm:.9g}) "
                          f"and translation {t}", path=str(path), hint="fix the scan's pose where the file was made")
    return rigid(quaternion_to_matrix(q), t)


def _number(lib, node, name: str, default: float) -> float:
    """The number at ``name`` below ``node`` (an integer, scaled integer or float element), or ``default``."""
    if not node.isDefined(name):
        return default
    child = node.get(name)
    kind = child.type()
    if kind == lib.E57_INTEGER:
        return float(lib.IntegerNode(child).value())
    if kind == lib.E57_SCALED_INTEGER:
        return float(lib.ScaledIntegerNode(child).scaledValue())
    if kind == lib.E57_FLOAT:
        return float(lib.FloatNode(child).value())
    return default


def _string(lib, node, name: str) -> str | None:
    return lib.StringNode(node.get(name)).value() if node.isDefined(name) else None


def _read_scan(lib, image, node, path, k: int, count: int, file_size: int, *, apply_pose: bool, drop_invalid: bool) -> PointCloud:
    points_node = lib.CompressedVectorNode(node.get("points"))
    n = int(points_node.childCount())
    prototype = lib.StructureNode(points_node.prototype())
    fields: dict[str, str] = {}
    skipped = []
    bits = 0
    for i in range(prototype.childCount()):
        child = prototype.get(i)
        found = _field_bits(lib, child)
        if found is None:
            skipped.append(child.elementName())
            continue
        fields[child.elementName()], field_bits = found
        bits += field_bits
    if all(c in fields for c in _CARTESIAN):
        coordinates, state = _CARTESIAN, "cartesianInvalidState"
    elif all(c in fields for c in _SPHERICAL):
        coordinates, state = _SPHERICAL, "sphericalInvalidState"
    else:
        raise FormatError(f"scan {k} has neither cartesianX/Y/Z nor sphericalRange/Azimuth/Elevation point fields "
                          f"(it has {', '.join(fields) or 'none'})", path=str(path))
    if n < 0:
        raise FormatError(f"scan {k} claims {n:,} points", path=str(path), hint="the file is corrupt")
    # compressed records take at least their fields' bits (and a byte, when every field is constant)
    if n * max(bits, 8) > 8 * file_size:
        raise FormatError(f"scan {k} claims {n:,} points of at least {max(bits, 8)} bits each, more than the file's "
                          f"{file_size:,} bytes hold", path=str(path), hint="the file is truncated or corrupt")
    if n == 0:
        raise _EmptyScan(f"scan {k} holds no points")
    columns = _read_columns(lib, image, points_node, fields, coordinates, n, path, k)
    xyz = columns.pop("_xyz")
    if coordinates is _SPHERICAL:
        r, azimuth, elevation = xyz.T
        xyz = np.stack([r * np.cos(elevation) * np.cos(azimuth), r * np.cos(elevation) * np.sin(azimuth),
                        r * np.sin(elevation)], axis=1)
    for c in coordinates:
        del columns[c]
    metadata: dict = {"format": "e57", "scan": k, "scans": count, "fields": list(fields)}
    for key, value in (("name", _string(lib, node, "name")), ("guid", _string(lib, node, "guid"))):
        if value is not None:
            metadata[key] = value
    if skipped:
        metadata["skipped_fields"] = skipped
    keep = None
    if state in columns:
        valid = columns.pop(state) == 0
        for other in _INVALID - {state}:
            columns.pop(other, None)
        if not valid.all():
            keep = np.flatnonzero(valid)
            metadata["invalid"] = n - len(keep)
            metadata["kept"] = keep
            xyz = xyz[keep]
            columns = {name: column[keep] for name, column in columns.items()}
    if len(xyz) == 0:
        raise _EmptyScan(f"scan {k}: every point is marked invalid")
    colors = None
    if all(c in columns for c in _COLORS):
        colors = np.stack([_to_byte(lib, prototype, node, c, columns.pop(c)) for c in _COLORS], axis=1)
    normals = np.stack([columns.pop(c) for c in _NORMALS], axis=1) if all(c in columns for c in _NORMALS) else None
    grid = None
    if all(c in columns for c in _GRID):
        bounds = [_number(lib, node, f"indexBounds/{c}", np.nan) for c in ("rowMinimum", "rowMaximum", "columnMinimum", "columnMaximum")]
        rows, cols = columns.pop("rowIndex"), columns.pop("columnIndex")
        grid = _grid(rows, cols, bounds, metadata)
        if grid is None or "grid_collisions" in metadata:  # the grid cannot say every record's place: keep them
            columns["rowIndex"], columns["columnIndex"] = rows, cols
    pose = _pose(lib, node, path, k)
    metadata["pose"] = pose
    metadata["pose_applied"] = apply_pose
    identity = np.array_equal(pose, np.eye(4))
    scales = _coordinate_scales(lib, prototype) if coordinates is _CARTESIAN else None
    if scales is not None and (identity or not apply_pose):
        metadata["coordinate_scales"] = scales
    if apply_pose and not identity:
        xyz = xyz @ pose[:3, :3].T + pose[:3, 3]
        normals = None if normals is None else normals @ pose[:3, :3].T
    attributes = {name.removeprefix(_ATTRIBUTE_PREFIX): column for name, column in columns.items()}
    cloud = finish(path, xyz, normals=normals, colors=colors, attributes=attributes, grid=grid,
                   viewpoint=pose if apply_pose else np.eye(4), metadata=metadata, drop_invalid=drop_invalid)
    if keep is not None and cloud.metadata.get("dropped_invalid"):
        # finish() dropped NaN points after the invalid ones: compose the record indices
        cloud = cloud.with_(metadata={**cloud.metadata, "kept": keep[cloud.metadata["kept"]]})
    return cloud


def _coordinate_scales(lib, prototype) -> list[tuple[float, float]] | None:
    """``(scale, offset)`` of each of cartesianX/Y/Z when all three are scaled integers, else None."""
    out = []
    for name in _CARTESIAN:
        child = prototype.get(name)
        if child.type() != lib.E57_SCALED_INTEGER:
            return None
        node = lib.ScaledIntegerNode(child)
        out.append((float(node.scale()), float(node.offset())))
    return out


def _on_grid(local: np.ndarray, scales) -> list[np.ndarray] | None:
    """The raw integers of ``local (n, 3)`` on the scaled-integer grid ``scales`` when
    ``raw * scale + offset`` (what libE57Format computes) gives every coordinate back bit
    for bit, else None."""
    raws = []
    for axis, (scale, offset) in enumerate(scales):
        if not scale > 0:
            return None
        with np.errstate(all="ignore"):
            raw = np.rint((local[:, axis] - offset) / scale)
        if not (np.abs(raw).max() < 2.0**62 and np.array_equal(raw * scale + offset, local[:, axis])):
            return None
        raws.append(raw.astype(np.int64))
    return raws


def _read_columns(lib, image, points_node, fields: dict[str, str], coordinates, n: int, path, k: int) -> dict[str, np.ndarray]:
    """Every numeric field of the scan's ``n`` records, read in chunks of :data:`CHUNK`:
    the coordinates as ``"_xyz" (n, 3) float64``, integer fields int64, the others float64."""
    chunk = min(n, CHUNK)
    xyz = np.empty((n, 3))
    out: dict[str, np.ndarray] = {}
    staging: dict[str, np.ndarray] = {}
    buffers = lib.VectorSourceDestBuffer()
    for name, kind in fields.items():
        # libE57Format's buffers take int64 as 'q' (numpy's longlong); numpy's int64 is 'l' here
        dtype = np.longlong if kind == "integer" else np.float64
        staging[name] = np.empty(chunk, dtype)
        out[name] = xyz[:, coordinates.index(name)] if name in coordinates else np.empty(n, np.int64 if kind == "integer" else np.float64)
        buffers.append(lib.SourceDestBuffer(image, name, staging[name], chunk, True, True))
    reader = points_node.reader(buffers)
    done = 0
    try:
        with Progress(f"reading scan {k}", total=n) as progress:
            while done < n:
                got = reader.read()
                if got == 0:
                    break
                if done + got > n:
                    raise FormatError(f"scan {k} holds more records than its {n:,}", path=str(path))
                for name, column in out.items():
                    column[done:done + got] = staging[name][:got]
                done += got
                progress.advance(got)
    finally:
        reader.close()
    if done < n:
        raise FormatError(f"scan {k} claims {n:,} points but its data end after {done:,}", path=str(path),
                          hint="the file is truncated or corrupt")
    out["_xyz"] = xyz
    return out


def _to_byte(lib, prototype, node, name: str, values: np.ndarray) -> np.ndarray:
    """Colour values as uint8: as they are when the colour's limits (the scan's
    ``colorLimits``, else the field's own range) lie within 0..255, else scaled from those
    limits to 0..255 (16-bit and 0..1 colours). A float field with no limits of its own
    is taken as 0..1, 0..255 or 0..65535 by its largest value."""
    field = prototype.get(name)
    if node.isDefined(f"colorLimits/{name}Maximum"):
        lo, hi = _number(lib, node, f"colorLimits/{name}Minimum", 0.0), _number(lib, node, f"colorLimits/{name}Maximum", 255.0)
    elif field.type() == lib.E57_INTEGER:
        lo, hi = float(lib.IntegerNode(field).minimum()), float(lib.IntegerNode(field).maximum())
    elif field.type() == lib.E57_FLOAT:
        lo, hi = lib.FloatNode(field).minimum(), lib.FloatNode(field).maximum()
    else:
        lo, hi = 0.0, 255.0
    if not hi - lo < 65536:  # a float field's default range (the whole double range): the values decide
        top = float(values.max(initial=0.0))
        lo, hi = 0.0, 1.0 if top <= 1 else 255.0 if top <= 255 else 65535.0
    if lo >= 0 and hi <= 255 and (hi > 1 or field.type() == lib.E57_INTEGER):
        return np.clip(values, 0, 255).astype(np.uint8)
    return np.clip(np.rint((values - lo) * (255.0 / max(hi - lo, 1e-300))), 0, 255).astype(np.uint8)


def _grid(rows: np.ndarray, columns: np.ndarray, bounds: list[float], metadata: dict) -> np.ndarray | None:
    """The ``(H, W)`` index grid of the kept points' row and column indices (see the module doc).

    It spans the scan's ``indexBounds`` (row and column minimum and maximum; NaN where the
    file has none) when they hold every index, else the indices' own range."""
    lo_r, hi_r, lo_c, hi_c = int(rows.min()), int(rows.max()), int(columns.min()), int(columns.max())
    if np.isfinite(bounds).all() and bounds[0] <= lo_r and hi_r <= bounds[1] and bounds[2] <= lo_c and hi_c <= bounds[3]:
        lo_r, hi_r, lo_c, hi_c = (int(b) for b in bounds)
    row0, col0 = lo_r, lo_c
    height, width = hi_r - lo_r + 1, hi_c - lo_c + 1
    if height * width > GRID_CELLS_PER_POINT * len(rows) + GRID_SLACK_CELLS:
        metadata["grid_skipped"] = f"{height:,} x {width:,} cells for {len(rows):,} points"
        return None
    cells = (rows - row0) * width + (columns - col0)
    grid = np.full(height * width, -1, dtype=np.int32)
    metadata["grid_origin"] = (row0, col0)
    if np.bincount(cells, minlength=height * width).max() <= 1:  # one point per cell: the common case, 3x faster
        grid[cells] = np.arange(len(cells), dtype=np.int32)
    else:
        used, first = np.unique(cells, return_index=True)
        grid[used] = first
        metadata["grid_collisions"] = len(cells) - len(first)
    return grid.reshape(height, width)


# --- writing ---------------------------------------------------------------------------


def write(path, obj, **_options) -> None:
    """Write one point cloud (or a mesh's vertices) as a one-scan E57 file, atomically."""
    write_scans(path, [obj])


def write_scans(path, clouds, *, names: list[str] | None = None) -> None:
    """Write ``clouds`` (PointClouds, Meshes' vertices, ``(n, 3)`` arrays, or trimesh / Open3D / PyVista
    objects) as the scans of one E57 file, atomically.

    ``names`` default to each cloud's ``metadata["name"]``, else ``scan K``. See the module
    doc for what is kept and how the pose is chosen.
    """
    from ..geometry import as_points
    from ..interop import coerce

    clouds = [coerce(c) for c in clouds]  # trimesh, Open3D, PyVista objects
    clouds = [c.to_cloud() if isinstance(c, Mesh) else c if isinstance(c, PointCloud) else PointCloud(as_points(c))
              for c in clouds]
    if not clouds:
        raise InvalidDataError("no scans to write", path=str(path))
    if names is not None and len(names) != len(clouds):
        raise ValueError(f"{len(names)} names for {len(clouds)} scans")
    plans = [_plan(path, cloud, k) for k, cloud in enumerate(clouds)]
    lib = _libe57(path)
    import pye57

    with atomic_path(path) as tmp:
        e57 = pye57.E57(tmp, mode="w")  # its header: format name, versions, guid, creation time, data3D
        image = e57.image_file
        try:
            if any(plan["normals"] is not None for plan in plans):
                image.extensionsAdd("nor", NORMALS_URI)
            if any(any(name.startswith(_ATTRIBUTE_PREFIX) for name in plan["attributes"]) for plan in plans):
                image.extensionsAdd(_ATTRIBUTE_PREFIX[:-1], ATTRIBUTES_URI)
            for k, (cloud, plan) in enumerate(zip(clouds, plans)):
                name = names[k] if names is not None else str(cloud.metadata.get("name", f"scan {k}"))
                _write_scan(lib, image, e57.data3d, plan, name)
            image.close()
        except lib.E57Exception as exc:
            image.cancel()
            raise InvalidDataError(f"cannot write E57: {_reason(exc)}", path=str(path)) from None
        except BaseException:
            image.cancel()
            raise


def _plan(path, cloud: PointCloud, k: int) -> dict:
    """What one cloud's scan holds: scanner-frame points, pose, and the fields to write."""
    if len(cloud.points) == 0:
        raise InvalidDataError(f"scan {k}: nothing to write: no points", path=str(path))
    pose = None
    if cloud.metadata.get("pose_applied") is False and "pose" in cloud.metadata:
        pose, local = np.asarray(cloud.metadata["pose"], dtype=np.float64), cloud.points
    elif cloud.viewpoint is not None and not np.array_equal(cloud.viewpoint, np.eye(4)):
        pose = np.asarray(cloud.viewpoint, dtype=np.float64)
    if pose is None:
        pose, local = np.eye(4), cloud.points
    elif cloud.metadata.get("pose_applied") is not False:
        if not is_rotation(pose):
            raise InvalidDataError(f"scan {k}: its viewpoint is not a rigid transform", path=str(path))
        local = (cloud.points - pose[:3, 3]) @ pose[:3, :3]
    if not np.isfinite(local).all():
        raise InvalidDataError(f"scan {k}: points with NaN or Inf coordinates; no reader would take them back", path=str(path))
    normals = None
    if cloud.normals is not None:
        normals = cloud.normals @ pose[:3, :3] if cloud.metadata.get("pose_applied") is not False else cloud.normals
    attributes = {}
    for name, values in cloud.attributes.items():
        values = np.asarray(values)
        if values.ndim != 1 or values.dtype.kind not in "biuf":
            continue  # E57 point fields are numbers: vectors and strings have no place
        if not _NAME.fullmatch(name):
            raise InvalidDataError(f"scan {k}: attribute {name!r} is no E57 field name (letters, digits, _)", path=str(path),
                                   hint="rename the attribute")
        if values.dtype.kind == "f" and not np.isfinite(values).all():
            raise InvalidDataError(f"scan {k}: attribute {name!r} has NaN or Inf values, which E57 fields cannot hold",
                                   path=str(path), hint="drop or fill them first")
        standard = name in _FLOAT_FIELDS or name in _INTEGER_FIELDS or name in _GRID
        attributes[name if standard else _ATTRIBUTE_PREFIX + name] = values
    grid_index = None
    if all(name in attributes for name in _GRID):  # every record's row and column, as read from a multi-return scan
        rows, columns = (np.asarray(attributes.pop(name), np.int64) for name in _GRID)
        grid_index = (rows, columns, (int(rows.min()), int(rows.max())), (int(columns.min()), int(columns.max())))
    elif cloud.grid is not None:
        filled = cloud.grid[cloud.grid >= 0]
        if len(filled) == len(cloud.points) and np.bincount(filled, minlength=len(filled)).max() == 1:  # each point once
            row0, col0 = (int(v) for v in cloud.metadata.get("grid_origin", (0, 0)))
            r, c = np.nonzero(cloud.grid >= 0)
            rows, columns = np.empty(len(filled), np.int64), np.empty(len(filled), np.int64)
            rows[filled], columns[filled] = r + row0, c + col0
            height, width = cloud.grid.shape
            grid_index = (rows, columns, (row0, row0 + height - 1), (col0, col0 + width - 1))
    scales = cloud.metadata.get("coordinate_scales")
    raw = _on_grid(local, scales) if scales is not None and local is cloud.points else None
    return {"local": local, "pose": pose, "normals": normals, "colors": cloud.colors, "attributes": attributes, "grid": grid_index,
            "scaled": None if raw is None else dict(zip(_CARTESIAN, zip(raw, scales)))}


def _write_scan(lib, image, data3d, plan: dict, name: str) -> None:
    local, pose = plan["local"], plan["pose"]
    scan = lib.StructureNode(image)
    scan.set("guid", lib.StringNode(image, f"{{{uuid.uuid4()}}}"))
    scan.set("name", lib.StringNode(image, name))
    scan.set("description", lib.StringNode(image, "written by scanmesh"))
    lo, hi = local.min(axis=0), local.max(axis=0)
    bounds = lib.StructureNode(image)
    for axis, a, b in zip("xyz", lo, hi):
        bounds.set(f"{axis}Minimum", lib.FloatNode(image, float(a)))
        bounds.set(f"{axis}Maximum", lib.FloatNode(image, float(b)))
    scan.set("cartesianBounds", bounds)
    x, y, z, w = matrix_to_quaternion(pose[:3, :3])
    pose_node, rotation, translation = lib.StructureNode(image), lib.StructureNode(image), lib.StructureNode(image)
    for key, value in zip("wxyz", (w, x, y, z)):
        rotation.set(key, lib.FloatNode(image, float(value)))
    for key, value in zip("xyz", pose[:3, 3]):
        translation.set(key, lib.FloatNode(image, float(value)))
    pose_node.set("rotation", rotation)
    pose_node.set("translation", translation)
    scan.set("pose", pose_node)

    scaled = plan["scaled"] or {}
    columns: dict[str, np.ndarray] = {c: scaled[c][0] if c in scaled else local[:, i] for i, c in enumerate(_CARTESIAN)}
    if plan["colors"] is not None:
        columns.update({c: plan["colors"][:, i] for i, c in enumerate(_COLORS)})
        limits = lib.StructureNode(image)
        for c in _COLORS:
            limits.set(f"{c}Minimum", lib.IntegerNode(image, 0))
            limits.set(f"{c}Maximum", lib.IntegerNode(image, 255))
        scan.set("colorLimits", limits)
    if plan["normals"] is not None:
        columns.update({c: plan["normals"][:, i] for i, c in enumerate(_NORMALS)})
    extent = {}
    if plan["grid"] is not None:
        rows, cols, extent["rowIndex"], extent["columnIndex"] = plan["grid"]
        columns.update(rowIndex=rows, columnIndex=cols)
        index = lib.StructureNode(image)
        for c, field in (("row", "rowIndex"), ("column", "columnIndex")):
            index.set(f"{c}Minimum", lib.IntegerNode(image, extent[field][0]))
            index.set(f"{c}Maximum", lib.IntegerNode(image, extent[field][1]))
        scan.set("indexBounds", index)
    columns.update(plan["attributes"])
    if "intensity" in columns:
        limits = lib.StructureNode(image)
        limits.set("intensityMinimum", lib.FloatNode(image, float(columns["intensity"].min())))
        limits.set("intensityMaximum", lib.FloatNode(image, float(columns["intensity"].max())))
        scan.set("intensityLimits", limits)

    prototype = lib.StructureNode(image)
    integer = {}
    for field, values in columns.items():
        integer[field] = values.dtype.kind in "biu"
        if field in scaled:  # raw integers, as the source file stored them
            (scale, offset), lo_i, hi_i = scaled[field][1], int(values.min()), int(values.max())
            prototype.set(field, lib.ScaledIntegerNode(image, lo_i, lo_i, hi_i, scale, offset))
        elif integer[field]:
            lo_i, hi_i = extent.get(field, (int(values.min()), int(values.max())))
            prototype.set(field, lib.IntegerNode(image, lo_i, lo_i, hi_i))
        else:
            lo_f, hi_f = float(values.min()), float(values.max())
            prototype.set(field, lib.FloatNode(image, lo_f, lib.E57_DOUBLE, lo_f, hi_f))
    points = lib.CompressedVectorNode(image, prototype, lib.VectorNode(image, True))
    scan.set("points", points)
    data3d.append(scan)

    n = len(local)
    chunk = min(n, CHUNK)
    staging = {field: np.empty(chunk, np.longlong if integer[field] else np.float64) for field in columns}
    buffers = lib.VectorSourceDestBuffer()
    for field, array in staging.items():
        buffers.append(lib.SourceDestBuffer(image, field, array, chunk, True, field not in scaled))
    writer = points.writer(buffers)
    with Progress(f"writing {name}", total=n) as progress:
        for start in range(0, n, chunk):
            stop = min(start + chunk, n)
            for field, values in columns.items():
                staging[field][:stop - start] = values[start:stop]
            writer.write(stop - start)
            progress.advance(stop - start)
    writer.close()

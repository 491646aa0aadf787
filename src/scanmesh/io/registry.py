"""One registry of file formats, keyed by extension; the format modules load lazily.

Each format module defines ``read(path, **options)`` returning a :class:`PointCloud` or
:class:`Mesh`, and, when it can write, ``write(path, obj, **options)`` that writes through
:func:`scanmesh.io.atomic.atomic_output`.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

from ..errors import InvalidDataError, ScanmeshError, UnsupportedFormatError

# formats that store points but no faces: writing a mesh there would lose its faces
POINT_ONLY = {".xyz", ".pcd", ".e57"}

# extension -> (module, can_read, can_write)
FORMATS: dict[str, tuple[str, bool, bool]] = {
    ".ply": ("ply", True, True),
    ".obj": ("obj", True, True),
    ".off": ("off", True, True),
    ".stl": ("stl", True, True),
    ".xyz": ("xyz", True, True),
    ".pts": ("xyz", True, False),
    ".txt": ("xyz", True, False),
    ".csv": ("xyz", True, False),
    ".asc": ("xyz", True, False),
    ".pcd": ("pcd", True, True),
    ".las": ("las", True, False),
    ".laz": ("las", True, False),
    ".e57": ("e57", True, True),
}


def extension(path: str | os.PathLike) -> str:
    """The lower-case extension of ``path`` (``".ply"``), ignoring a trailing ``.gz`` never."""
    return Path(path).suffix.lower()


def format_module(path: str | os.PathLike, *, writing: bool = False):
    """Import and return the format module for ``path``'s extension, or raise."""
    ext = extension(path)
    entry = FORMATS.get(ext)
    verb = "write" if writing else "read"
    if entry is None or not entry[2 if writing else 1]:
        able = sorted(e for e, (_, r, w) in FORMATS.items() if (w if writing else r))
        what = f"unknown file extension {ext!r}" if entry is None else f"scanmesh cannot {verb} {ext} files"
        raise UnsupportedFormatError(what, path=str(path), hint=f"can {verb}: {' '.join(able)}")
    return importlib.import_module(f"scanmesh.io.{entry[0]}")


def check_mesh_output(path: str | os.PathLike, n_faces: int | None = None) -> None:
    """Raise unless ``path``'s format can hold a mesh's faces (before any work is done on it)."""
    format_module(path, writing=True)
    if extension(path) in POINT_ONLY:
        faces = "the mesh's faces" if n_faces is None else f"the mesh's {n_faces:,} faces"
        raise UnsupportedFormatError(
            f"{extension(path)} files hold points only; {faces} would be lost",
            path=str(path),
            hint="write a mesh format (.ply .obj .off .stl), or mesh.to_cloud() (CLI: --points-only) for just the vertices",
        )


def read(path: str | os.PathLike, **options):
    """Read a point cloud or mesh from ``path``, choosing the reader by extension.

    Returns a :class:`~scanmesh.geometry.PointCloud` (files without faces) or a
    :class:`~scanmesh.geometry.Mesh`. Raises a :class:`~scanmesh.errors.ScanmeshError`
    subclass naming the file on any problem.
    """
    return _reading(path, format_module(path).read, **options)


def _reading(path, reader, **options):
    """``reader(path, **options)`` after the checks every read shares, its failures as one-line errors."""
    if not os.path.exists(path):
        raise ScanmeshError("no such file", path=str(path), hint="check the path")
    if os.path.isdir(path):
        raise ScanmeshError("is a folder, not a file", path=str(path))
    if not os.path.isfile(path):
        raise ScanmeshError("is not a regular file (a pipe or device?)", path=str(path), hint="copy it to a file first")
    try:
        return reader(path, **options)
    except ScanmeshError as exc:
        _printable(exc)
        raise
    except MemoryError:
        raise ScanmeshError("not enough memory to read this file", path=str(path)) from None
    except OSError as exc:
        raise ScanmeshError(f"cannot read: {exc.strerror or exc}", path=str(path)) from None


def read_scans(path: str | os.PathLike, **options) -> list:
    """Every scan in the file at ``path``: a list of :class:`~scanmesh.geometry.PointCloud`.

    Formats that hold several scans (E57) give them all, in file order, in the file's
    common frame (``apply_pose=False``: each in its scanner's frame, see
    :mod:`scanmesh.io.e57`); every other format gives ``[read(path)]``.
    """
    module = format_module(path)
    if not hasattr(module, "read_scans"):
        return [read(path, **options)]
    return _reading(path, module.read_scans, **options)


def write_scans(path: str | os.PathLike, clouds, **options) -> None:
    """Write ``clouds`` as the scans of one file (E57), atomically; see :mod:`scanmesh.io.e57`."""
    from ..geometry import Mesh

    module = format_module(path, writing=True)
    if not hasattr(module, "write_scans"):
        raise UnsupportedFormatError(f"{extension(path)} files hold one scan", path=str(path),
                                     hint="write several scans to .e57, or each to a file of its own")
    clouds = list(clouds)
    for obj in clouds:
        if isinstance(obj, Mesh) and len(obj.faces):
            check_mesh_output(path, len(obj.faces))
    try:
        module.write_scans(path, clouds, **options)
    except OSError as exc:
        raise ScanmeshError(f"cannot write: {exc.strerror or exc}", path=str(path)) from None


def _escaped(text: str) -> str:
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _printable(exc: ScanmeshError) -> None:
    """Escape control characters a reader quoted from the file (``\\x1b``, ``\\x00``) in ``exc``'s message and hint.

    The message is printed on a terminal, which would act on them.
    """
    if not str(exc).isprintable():
        exc.message = _escaped(exc.message)
        exc.hint = None if exc.hint is None else _escaped(exc.hint)
        exc.args = (str(exc),)


def write(path: str | os.PathLike, obj, **options) -> None:
    """Write ``obj`` (PointCloud, Mesh, a trimesh / Open3D / PyVista object, or ``(n, 3)``
    points) to ``path`` atomically.

    Refuses (:class:`InvalidDataError`) an empty object or NaN/Inf coordinates, which no
    reader would accept back, and (:class:`UnsupportedFormatError`) a mesh with faces to a
    points-only format (``.xyz``, ``.pcd``): pass ``mesh.to_cloud()`` to keep the vertices.
    """
    import numpy as np

    from ..geometry import Mesh, PointCloud, as_points
    from ..interop import coerce

    obj = coerce(obj)
    if not isinstance(obj, (PointCloud, Mesh)):
        obj = PointCloud(as_points(obj))
    module = format_module(path, writing=True)
    if len(obj.points) == 0:
        raise InvalidDataError("nothing to write: no points", path=str(path))
    if not np.isfinite(obj.points).all():
        bad = int((~np.isfinite(obj.points).all(axis=1)).sum())
        raise InvalidDataError(f"{bad:,} points have NaN or Inf coordinates; no reader would take them back", path=str(path))
    if isinstance(obj, Mesh) and len(obj.faces):
        check_mesh_output(path, len(obj.faces))
    try:
        module.write(path, obj, **options)
    except ScanmeshError:
        raise
    except OSError as exc:
        raise ScanmeshError(f"cannot write: {exc.strerror or exc}", path=str(path)) from None

"""Stanford scanalyze ``.conf`` files: the pose of each range scan in a common frame.

Lines are ``camera tx ty tz qx qy qz qw`` (the viewer's pose) and
``bmesh <file> tx ty tz qx qy qz qw`` (``mesh`` is accepted too), one per scan. With
``R(q)`` the rotation matrix of the unit quaternion ``(qx, qy, qz, qw)``, a scan point
``p`` lies at ``R(q).T @ p + t`` in the common frame (checked on the Stanford bunny:
the ten scans overlap within 0.5 mm only under this reading). So the 4x4 transform
scanmesh returns for a line is ``T[:3, :3] = R(q).T``, ``T[:3, 3] = t``, and
``apply_transform(points, T)`` moves a scan into the common frame. The camera line is
converted by the same rule (that reading is not checked on data).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import FormatError, InvalidDataError, ScanmeshError
from ..transforms import matrix_to_quaternion, quaternion_to_matrix, rigid
from .atomic import atomic_output


@dataclass(frozen=True)
class Conf:
    """A parsed ``.conf``: ``camera`` 4x4 (or None) and ``scans`` file name -> 4x4 float64, in file order."""

    camera: np.ndarray | None
    scans: dict[str, np.ndarray]


def pose_to_transform(t, q) -> np.ndarray:
    """The 4x4 transform of a ``.conf`` pose: translation ``t (3,)``, quaternion ``q (4,)`` as (x, y, z, w)."""
    return rigid(quaternion_to_matrix(q).T, t)


def transform_to_pose(T) -> tuple[np.ndarray, np.ndarray]:
    """``(t (3,), q (4,) as (x, y, z, w) with w >= 0)`` of a rigid 4x4 ``T``: the inverse of :func:`pose_to_transform`."""
    T = np.asarray(T, dtype=np.float64)
    return T[:3, 3].copy(), matrix_to_quaternion(T[:3, :3].T)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


# A decimal number as the .conf files write them (ASCII digits only): Python's float() also takes
# "1_0" (as 10), "\u0661" (Arabic-Indic one), "nan" and "infinity", none of which is a pose.
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", re.ASCII)


def pose_numbers(tokens: list[str]) -> np.ndarray | None:
    """The float64 values of ``tokens`` when each is a plain ASCII decimal within the float range, else None.

    Shared by the ``.conf`` poses and the PCD ``VIEWPOINT``.
    """
    if not all(_NUMBER.fullmatch(v) for v in tokens):
        return None
    values = np.array([float(v) for v in tokens])
    return values if np.isfinite(values).all() else None


def scaled_quaternion(q: np.ndarray) -> np.ndarray | None:
    """``q (4,)`` times a power of two (exact, the same rotation) so its norm neither overflows nor underflows; None if zero."""
    big = np.abs(q).max()
    if big == 0:
        return None
    return q if 2.0**-500 <= big <= 2.0**500 else np.ldexp(q, -np.frexp(big)[1])


def _pose(path, numbers: list[str], line: int) -> np.ndarray:
    if len(numbers) != 7:
        raise FormatError(f"expected 7 numbers (tx ty tz qx qy qz qw), got {len(numbers)}", path=path, line=line)
    values = pose_numbers(numbers)
    if values is None:
        raise FormatError(f"expected numbers (finite decimals), got {' '.join(numbers)!r}", path=path, line=line)
    q = scaled_quaternion(values[3:])
    if q is None:
        raise FormatError("the quaternion is zero", path=path, line=line)
    return _frozen(pose_to_transform(values[:3], q))


def read_conf(path) -> Conf:
    """Read a ``.conf`` file (see the module doc for the convention).

    Raises :class:`FormatError` with the line number for unknown lines, bad numbers,
    a zero quaternion or a scan named twice, and for a file with no ``bmesh`` line.
    """
    try:
        with open(path, "rb") as handle:
            text = handle.read().decode("utf-8").removeprefix("\ufeff")  # a byte-order mark, as some editors write
    except UnicodeDecodeError:
        raise FormatError("not a text file", path=str(path)) from None
    except OSError as exc:
        raise ScanmeshError(f"cannot read: {exc.strerror or exc}", path=str(path)) from None
    camera = None
    scans: dict[str, np.ndarray] = {}
    for line, raw in enumerate(text.split("\n"), start=1):  # not splitlines(): it also breaks at \f, \x1c, \x85 ... which editors do not count
        tokens = raw.split("#", 1)[0].split()
        if not tokens:
            continue
        keyword = tokens[0]
        if keyword == "camera":
            if camera is not None:
                raise FormatError("a second camera line", path=str(path), line=line)
            camera = _pose(str(path), tokens[1:], line)
        elif keyword in ("bmesh", "mesh"):
            if len(tokens) < 2:
                raise FormatError(f"{keyword} line without a file name", path=str(path), line=line)
            name = tokens[1]
            if name in scans:
                raise FormatError(f"scan {name!r} appears twice", path=str(path), line=line)
            scans[name] = _pose(str(path), tokens[2:], line)
        else:
            raise FormatError(f"unknown line {keyword!r}; expected camera or bmesh", path=str(path), line=line)
    if not scans:
        raise FormatError("no bmesh lines: the file poses no scans", path=str(path), hint="is this a Stanford .conf file?")
    return Conf(camera, scans)


def _line(keyword: str, T, path) -> str:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise InvalidDataError(f"{keyword}: pose must be a 4x4 rigid transform", path=str(path))
    try:
        t, q = transform_to_pose(T)
    except ValueError:
        raise InvalidDataError(f"{keyword}: pose is not rigid (its 3x3 block is not a rotation)", path=str(path)) from None
    return keyword + " " + " ".join(repr(float(v)) for v in (*t, *q)) + "\n"


def write_conf(path, scans: Mapping[str, np.ndarray], *, camera=None) -> None:
    """Write ``scans`` (file name -> 4x4 rigid transform into the common frame) as ``bmesh`` lines, atomically.

    ``camera`` (4x4, optional) becomes the ``camera`` line. Numbers are written with
    the shortest text that reads back exactly; :func:`read_conf` returns the same
    transforms to rounding (~1e-16). Raises :class:`InvalidDataError` for a name with
    whitespace or a transform that is not rigid.
    """
    lines = [] if camera is None else [_line("camera", camera, path)]
    for name, T in scans.items():
        if not name or any(ch.isspace() for ch in name) or "#" in name:
            raise InvalidDataError(f"scan name {name!r} cannot be written (no whitespace or '#')", path=str(path))
        lines.append(_line(f"bmesh {name}", T, path))
    with atomic_output(path) as handle:
        handle.write("".join(lines).encode("utf-8"))

"""Plain-text point tables (.xyz .pts .txt .csv .asc).

A table has one point per line: ``x y z [nx ny nz] [r g b] [more columns...]``, separated
by whitespace, commas or semicolons; ``#`` starts a comment; an optional first line of
column names (``x y z nx ...``, ``//X,Y,Z,R,G,B`` as CloudCompare writes) is recognised by
being non-numeric; a ``.pts`` file may start with a point-count line. Numbers are parsed
exactly by :mod:`scanmesh.io.text`.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import FormatError
from .atomic import atomic_output
from .text import SEPARATORS, colors_to_uint8, first_lines, load_bytes, table, write_rows
from .validate import finish

_ALIASES = {
    "x": "x", "y": "y", "z": "z",
    "nx": "nx", "ny": "ny", "nz": "nz",
    "normal_x": "nx", "normal_y": "ny", "normal_z": "nz", "n_x": "nx", "n_y": "ny", "n_z": "nz",
    "r": "r", "g": "g", "b": "b", "red": "r", "green": "g", "blue": "b",
    "a": "a", "alpha": "a",
}
_UNIT_TOLERANCE = 1e-3  # |n| within this of 1 makes a column triple normals


def _header_names(text: bytes) -> list[str]:
    names = [t.decode("utf-8", "replace") for t in SEPARATORS.split(text.strip()) if t]
    if names and names[0].startswith("//"):
        names[0] = names[0][2:]
    return [_ALIASES.get(name.lower(), name.lower()) for name in names if name]


def _is_header(text: bytes) -> bool:
    """A first line is a header of column names when its first token is not a number.

    A line of separators only (``;``, ``,,``) holds no token and is no header: the table
    parser then names it as a row without numbers.
    """
    tokens = [t for t in SEPARATORS.split(text.strip()) if t]
    if not tokens:
        return False
    try:
        float(tokens[0])
    except ValueError:
        return True
    return False


def _looks_unit(block: np.ndarray) -> bool:
    norms = np.sqrt((block * block).sum(axis=1))
    return bool(np.all(np.abs(norms - 1.0) <= _UNIT_TOLERANCE))


def _looks_color(block: np.ndarray) -> bool:
    if not np.isfinite(block).all() or block.min() < 0:
        return False
    integral = np.array_equal(block, np.floor(block))
    return bool((integral and block.max() <= 255) or block.max() <= 1.0)


def guess_columns(values: np.ndarray, *, pts: bool) -> list[str]:
    """Column names for a headerless table ``values (n, k)``, k >= 3.

    ``x y z`` first; then, for each following triple, ``nx ny nz`` if every row is a unit
    vector (within 1e-3), else ``r g b`` if all are integers in 0..255 or all in [0, 1];
    the first remaining column is ``intensity``, further ones ``scalar_<k>``.
    A ``.pts`` file (Leica order) with 4 or 7 columns is ``x y z intensity [r g b]``.
    """
    k = values.shape[1]
    if pts and k in (4, 7):
        return ["x", "y", "z", "intensity"] + (["r", "g", "b"] if k == 7 else [])
    names = ["x", "y", "z"]
    col = 3
    while col + 3 <= k:
        block = values[:, col : col + 3]
        if "nx" not in names and _looks_unit(block):
            names += ["nx", "ny", "nz"]
        elif "r" not in names and _looks_color(block):
            names += ["r", "g", "b"]
        else:
            break
        col += 3
    rest = k - col
    return names + (["intensity"] if rest else []) + [f"scalar_{i}" for i in range(1, rest)]


def _assemble(path, values: np.ndarray, names: list[str], *, drop_invalid: bool, metadata: dict):
    where = {name: i for i, name in enumerate(names)}
    if len(where) != len(names):
        raise FormatError(f"column names repeat: {' '.join(names)}", path=path)
    missing = [c for c in "xyz" if c not in where]
    if missing:
        raise FormatError(f"no {'/'.join(missing)} column among {' '.join(names)}", path=path,
                          hint="name the columns: scanmesh.read(path, columns=[...])")
    used = {"x", "y", "z"}
    points = values[:, [where["x"], where["y"], where["z"]]]
    normals = colors = None
    if all(c in where for c in ("nx", "ny", "nz")):
        normals = values[:, [where["nx"], where["ny"], where["nz"]]]
        used |= {"nx", "ny", "nz"}
    if all(c in where for c in "rgb"):
        channels = ["r", "g", "b"] + (["a"] if "a" in where else [])
        colors = colors_to_uint8(values[:, [where[c] for c in channels]])
        used |= set(channels)
    attributes = {name: values[:, i] for name, i in where.items() if name not in used}
    metadata["columns"] = names
    return finish(path, points, normals=normals, colors=colors, attributes=attributes,
                  metadata=metadata, drop_invalid=drop_invalid)


def _check_line_ends(path, buf: np.ndarray) -> None:
    """Refuse carriage returns that end lines on their own (classic Mac OS files).

    The table parser takes a lone CR for a blank, so ``0 0 0\\r1 0 0\\r`` would read as one
    row of six numbers: refused rather than misread.
    """
    cr = np.flatnonzero(buf[:-1] == 13)  # one at the very end of the file ends nothing
    if len(cr) == 0:
        return
    lone = cr[buf[cr + 1] != 10]
    if len(lone):
        line = int(np.count_nonzero(buf[: lone[0]] == 10)) + 1
        raise FormatError("a carriage return without a line feed ends a line (old Mac OS line ends)", path=path,
                          line=line, hint="convert the line ends to LF or CRLF")


def read(path, *, drop_invalid: bool = False, columns=None):
    """Read a text point table: a :class:`~scanmesh.geometry.PointCloud`.

    ``columns``: names for the columns, overriding the header line and the guess of
    :func:`guess_columns` (``x y z`` required; ``nx ny nz``, ``r g b [a]`` recognised;
    others become attributes). ``metadata``: ``format`` (the extension: "xyz", "csv" ...),
    ``encoding`` "ascii", ``columns`` (what each column was taken as).
    """
    buf = load_bytes(path)
    _check_line_ends(path, buf)
    lines = first_lines(buf, 2)
    if not lines:
        raise FormatError("the file holds no data lines", path=path)
    start, end, line = lines[0]
    first = bytes(buf[start:end])
    commas = bool(re.search(rb"[,;]", first)) or (len(lines) > 1 and b"," in bytes(buf[lines[1][0]:lines[1][1]]))
    metadata = {"format": Path(path).suffix.lower().lstrip(".") or "xyz", "encoding": "ascii"}
    header = None
    expected = -1
    pos = start  # at the first significant line, whose number is `line` (blank and comment lines before it counted once)
    if _is_header(first):
        header = _header_names(first)
        pos, line = end + 1, line + 1
    elif Path(path).suffix.lower() == ".pts" and len(lines) > 1 and re.fullmatch(rb"\s*\d+\s*", first):
        expected = int(first)
        pos, line = end + 1, line + 1
    values, pos, line = table(path, buf, pos, line, max_rows=expected, commas=commas, what="point")
    if expected >= 0 and pos < len(buf) and len(first_lines(buf[pos:], 1)):
        raise FormatError(f"the count line says {expected:,} points but more rows follow", path=path, line=line)
    if len(values) and values.shape[1] < 3:
        raise FormatError(f"rows have {values.shape[1]} numbers; need at least x y z", path=path, line=lines[0][2])
    names = list(columns) if columns is not None else header
    if names is None:
        names = guess_columns(values, pts=Path(path).suffix.lower() == ".pts") if len(values) else ["x", "y", "z"]
    names = [_ALIASES.get(str(c).lower(), str(c).lower()) for c in names]
    if len(values) and len(names) != values.shape[1]:
        raise FormatError(f"{len(names)} column names for rows of {values.shape[1]} numbers", path=path)
    if not len(values):
        values = np.empty((0, len(names)))
    return _assemble(path, values, names, drop_invalid=drop_invalid, metadata=metadata)


def write(path, obj, *, ascii: bool = False) -> None:
    """Write ``x y z [nx ny nz] [r g b]`` rows (no header) for a PointCloud or a Mesh's vertices.

    Floats are written with the shortest text that reads back to the same float64.
    """
    points = np.asarray(obj.points, dtype=np.float64)
    parts, fmt = [points], "%r %r %r"
    if obj.normals is not None:
        parts.append(obj.normals)
        fmt += " %r %r %r"
    if obj.colors is not None:
        parts.append(obj.colors[:, :3].astype(np.float64))
        fmt += " %d %d %d"
    with atomic_output(path) as handle:
        write_rows(handle, fmt + "\n", np.hstack(parts).astype(np.float64))

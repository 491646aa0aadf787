"""Numeric-text kernels shared by every text format (XYZ, OBJ, OFF, ASCII STL, ASCII PCD).

Number parsing is exact: tokens take a Clinger fast path in numba (at most 18 significant
digits with a decimal exponent in [-22, 22], where one IEEE multiply or divide of exact
operands rounds correctly); the rest (17-digit ``repr`` output, huge exponents) are
converted by Python's correctly rounded ``float``. So every token reads as the same
float64 as ``float(token)``.

Kernels: :func:`parse_float`, :func:`parse_int`, :func:`record_slow`, :func:`read_rows`
and its driver :func:`table`, :func:`exact_floats`; the text writer :func:`write_rows`.
"""

from __future__ import annotations

import re

import numpy as np
from numba import njit

from ..errors import FormatError
from .validate import check_fits

SEPARATORS = re.compile(rb"[\s,;]+")
BLANKS = re.compile(rb"\s+")
OK, SLOW, BAD = 0, 1, 2  # parse_float / parse_int status
_POW10 = np.array([float(10**k) for k in range(23)])  # exact doubles 1e0 .. 1e22

# read_rows error codes
E_TOKEN, E_COLUMNS, E_SHORT, E_MIXED = 1, 2, 3, 4


@njit(cache=True)
def is_space(c) -> bool:
    """Blank within a line: space, tab, CR, vertical tab, form feed (not newline)."""
    return c == 32 or c == 9 or c == 13 or c == 11 or c == 12


@njit(cache=True)
def _is_digit(c) -> bool:
    return 48 <= c <= 57


@njit(cache=True)
def _word_at(buf, i, n, word) -> bool:
    """True when the lower-case ASCII ``word`` (uint8 array) matches ``buf[i:]`` case-insensitively."""
    if i + len(word) > n:
        return False
    for k in range(len(word)):
        if (buf[i + k] | 32) != word[k]:
            return False
    return True


@njit(cache=True)
def _sign(buf, j, n):
    """``(negative, index after an optional '+' or '-')``."""
    if j < n and (buf[j] == 43 or buf[j] == 45):
        return buf[j] == 45, j + 1
    return False, j


_NAN = np.frombuffer(b"nan", dtype=np.uint8)
_INF = np.frombuffer(b"inf", dtype=np.uint8)
_INFINITY = np.frombuffer(b"infinity", dtype=np.uint8)


@njit(cache=True)
def parse_float(buf, i, n):
    """Parse a decimal number starting at ``buf[i]`` (uint8 array, ``n`` its usable length).

    Returns ``(value, end, status)``: ``end`` is the index after the token; status
    ``OK`` (value exact), ``SLOW`` (valid, but ``value`` must come from
    :func:`exact_floats`) or ``BAD`` (not a number; ``end == i``). Accepts
    ``[+-]digits[.digits][e[+-]digits]``, ``.5``, ``5.`` and ``nan``/``inf``/``infinity``
    in any case. The caller checks what follows the token.
    """
    neg, j = _sign(buf, i, n)
    if j < n and ((buf[j] | 32) == 110 or (buf[j] | 32) == 105):
        if _word_at(buf, j, n, _NAN):
            return np.nan, j + 3, OK
        if _word_at(buf, j, n, _INFINITY):
            return (-np.inf if neg else np.inf), j + 8, OK
        if _word_at(buf, j, n, _INF):
            return (-np.inf if neg else np.inf), j + 3, OK
        return 0.0, i, BAD
    m = 0
    nd = 0  # significant digits held in m
    scale = 0  # value = m * 10**scale
    digits = 0
    slow = False
    while j < n and _is_digit(buf[j]):
        d = buf[j] - 48
        digits += 1
        if m == 0 and d == 0:
            pass
        elif nd < 18:
            m = m * 10 + d
            nd += 1
        else:
            scale += 1
            slow = True
        j += 1
    if j < n and buf[j] == 46:
        j += 1
        while j < n and _is_digit(buf[j]):
            d = buf[j] - 48
            digits += 1
            if m == 0 and d == 0:
                scale -= 1
            elif nd < 18:
                m = m * 10 + d
                nd += 1
                scale -= 1
            else:
                slow = True
            j += 1
    if digits == 0:
        return 0.0, i, BAD
    if j < n and (buf[j] | 32) == 101:
        eneg, k = _sign(buf, j + 1, n)
        if not (k < n and _is_digit(buf[k])):
            return 0.0, i, BAD
        e = 0
        while k < n and _is_digit(buf[k]):
            if e < 100000:
                e = e * 10 + (buf[k] - 48)
            k += 1
        scale += -e if eneg else e
        j = k
    if m == 0:
        return (-0.0 if neg else 0.0), j, OK
    if slow or m > 9007199254740992 or scale < -22 or scale > 22:
        return 0.0, j, SLOW
    v = m * _POW10[scale] if scale >= 0 else m / _POW10[-scale]
    return (-v if neg else v), j, OK


@njit(cache=True)
def parse_int(buf, i, n):
    """Parse ``[+-]digits`` at ``buf[i]``: ``(value, end, status)``, status ``OK`` or ``BAD``.

    Magnitudes of 2**62 and more are ``BAD`` (no index or count is that large).
    """
    neg, j = _sign(buf, i, n)
    if not (j < n and _is_digit(buf[j])):
        return 0, i, BAD
    v = 0
    while j < n and _is_digit(buf[j]):
        v = v * 10 + (buf[j] - 48)
        if v >= 4611686018427387904:
            return 0, i, BAD
        j += 1
    return (-v if neg else v), j, OK


@njit(cache=True)
def record_slow(slow, nslow, start, end, slot):
    """Note slow token ``nslow`` = ``(start, end, slot)`` in ``slow (k, 3) int64`` while it has room.

    Returns ``nslow + 1``. The caller sizes ``slow`` and runs the kernel again with
    ``(nslow, 3)`` when the count came out larger (growing it inside a hot loop costs more).
    """
    if nslow < len(slow):
        slow[nslow, 0] = start
        slow[nslow, 1] = end
        slow[nslow, 2] = slot
    return nslow + 1


SLOW_ROOM = 4096  # slow tokens noted in the first run of a kernel


@njit(cache=True)
def skip_line(buf, i, n):
    """Index just after the next newline at or after ``i`` (``n`` if none)."""
    while i < n and buf[i] != 10:
        i += 1
    return i + 1 if i < n else n


@njit(cache=True)
def skip_blank(buf, i, n):
    """Index of the first byte at or after ``i`` that is not a within-line blank."""
    while i < n and is_space(buf[i]):
        i += 1
    return i


@njit(cache=True)
def _field_end(buf, j, n, commas):
    """After a number ending at ``j``: ``(next index, status)`` past blanks and one separator.

    ``status`` is 0 (fine), ``E_TOKEN`` or ``E_MIXED`` (blanks between the numbers of a
    comma-separated row, as decimal commas give: ``1,5 2,5 3,5``).
    """
    k = skip_blank(buf, j, n)
    if k < n and commas and (buf[k] == 44 or buf[k] == 59):
        k = skip_blank(buf, k + 1, n)
        if k >= n or buf[k] == 10 or buf[k] == 35:
            return k, E_TOKEN
        return k, 0
    if commas and k < n and buf[k] != 10 and buf[k] != 35:
        return k, E_MIXED
    if k == j and k < n and buf[k] != 10 and buf[k] != 35:
        return k, E_TOKEN  # a number glued to something else, e.g. "1.5x"
    return k, 0


@njit(cache=True)
def read_rows(buf, pos, line, max_rows, ncols, commas, values, slow):
    """Parse rows of ``ncols`` numbers, one row per line, from ``buf[pos:]`` into ``values``.

    Blank lines and ``#`` comments are skipped. Stops after ``max_rows`` rows (``-1``:
    at the end of the buffer); at most ``len(values) // ncols`` rows are stored.
    Slow tokens go to ``slow`` (see :func:`record_slow`).

    Returns ``(rows, pos, line, nslow, err, err_line, err_pos, err_value)``; ``err`` is
    0 or one of ``E_TOKEN`` (bad token at ``err_pos``), ``E_MIXED`` (blank-separated
    numbers in a comma-separated table), ``E_COLUMNS`` (a row has
    ``err_value`` numbers), ``E_SHORT`` (the buffer ended, or the rows do not fit).
    """
    n = len(buf)
    capacity = len(values) // ncols
    nslow = 0
    rows = 0
    while max_rows < 0 or rows < max_rows:
        i = skip_blank(buf, pos, n)
        if i >= n:
            break
        if buf[i] == 10 or buf[i] == 35:
            pos = skip_line(buf, i, n)
            line += 1
            continue
        if rows >= capacity:
            return rows, pos, line, nslow, E_SHORT, line, pos, 0
        count = 0
        row_start = rows * ncols
        while i < n and buf[i] != 10 and buf[i] != 35:
            v, j, status = parse_float(buf, i, n)
            if status == BAD:
                return rows, pos, line, nslow, E_TOKEN, line, i, 0
            k, separator_error = _field_end(buf, j, n, commas)
            if separator_error:
                return rows, pos, line, nslow, separator_error, line, i, 0
            if count < ncols:
                values[row_start + count] = v
                if status == SLOW:
                    nslow = record_slow(slow, nslow, i, j, row_start + count)
            count += 1
            i = k
        if count != ncols:
            return rows, pos, line, nslow, E_COLUMNS, line, pos, count
        rows += 1
        pos = skip_line(buf, i, n)
        line += 1
    if max_rows >= 0 and rows < max_rows:
        return rows, pos, line, nslow, E_SHORT, line, pos, 0
    return rows, pos, line, nslow, 0, 0, 0, 0


def load_bytes(path) -> np.ndarray:
    """The whole file as a writable ``uint8`` array."""
    return np.fromfile(path, dtype=np.uint8)


def exact_floats(buf: np.ndarray, slow: np.ndarray) -> np.ndarray:
    """Correctly rounded values of the slow tokens ``slow (k, 3)`` = ``(start, end, slot)`` rows."""
    out = np.empty(len(slow))
    data = memoryview(buf)
    for k, (start, end, _) in enumerate(slow.tolist()):
        out[k] = float(bytes(data[start:end]))
    return out


def fill_slow(buf: np.ndarray, flat: np.ndarray, slow: np.ndarray) -> None:
    """Write the exact values of ``slow`` tokens into ``flat`` at their slots (in place)."""
    if len(slow):
        flat[slow[:, 2]] = exact_floats(buf, slow)


def line_text(buf: np.ndarray, pos: int, limit: int = 40) -> str:
    """A short printable excerpt of the token at byte ``pos``, for error messages."""
    end = min(len(buf), pos + limit)
    chunk = bytes(buf[pos:end]).split(b"\n", 1)[0].split()
    token = chunk[0] if chunk else b""
    return token.decode("latin-1")[:limit]


def rows_error(path, buf, err: int, err_line: int, err_pos: int, err_value: int, *, ncols: int, what: str, expected_rows=None, rows=0):
    """The :class:`FormatError` for a :func:`read_rows` error code."""
    if err == E_TOKEN:
        return FormatError(f"expected a number, got {line_text(buf, err_pos)!r}", path=path, line=err_line)
    if err == E_MIXED:
        return FormatError(
            "numbers separated by blanks in a comma-separated table", path=path, line=err_line,
            hint="decimal commas? write numbers with a decimal point",
        )
    if err == E_COLUMNS:
        return FormatError(
            f"{what} row has {err_value} numbers, the rows before have {ncols}", path=path, line=err_line
        )
    if expected_rows is not None:
        return FormatError(
            f"header says {expected_rows:,} {what} rows but the file ends after {rows:,}",
            path=path,
            hint="the file is truncated or its header count is wrong",
        )
    return FormatError(f"more {what} rows than the file size allows", path=path)


def _first_row_width(buf: np.ndarray, pos: int, commas: bool) -> int:
    """How many numbers the first data line at or after ``pos`` holds (0 when there is none)."""
    lines = first_lines(buf[pos:], 1)
    if not lines:
        return 0
    start, end, _ = lines[0]
    text = bytes(buf[pos + start : pos + end]).split(b"#", 1)[0]
    return len([t for t in (SEPARATORS if commas else BLANKS).split(text.strip()) if t])


def table(path, buf, pos, line, *, max_rows=-1, ncols=-1, commas=False, what="data"):
    """Run :func:`read_rows` and return ``(values (rows, ncols) float64, pos, line)`` or raise.

    ``ncols = -1`` takes the width of the first row. With ``max_rows`` given the file
    must hold that many rows (checked against the bytes left before allocating: a
    row takes at least two bytes a number).
    """
    if ncols < 0:
        ncols = _first_row_width(buf, pos, commas)
        if ncols == 0 and first_lines(buf[pos:], 1):
            ncols = 1  # a first row of separators only (';'): read_rows names its line, as for any later row
    if max_rows >= 0:
        check_fits(path, count=max_rows, item_bytes=2 * max(ncols, 1), available=len(buf) - pos + 1, what=f"{what} rows")
        capacity = max_rows
    else:
        capacity = int(np.count_nonzero(buf[pos:] == 10)) + 1
    if ncols == 0:
        if max_rows > 0:
            raise FormatError(f"header says {max_rows:,} {what} rows but the file holds none", path=path)
        return np.empty((0, 0)), pos, line
    values = np.empty(min(capacity, (len(buf) - pos) // (2 * ncols) + 1) * ncols)
    slow = np.empty((SLOW_ROOM, 3), np.int64)
    for _ in range(2):
        rows, end, end_line, nslow, err, err_line, err_pos, err_value = read_rows(
            buf, pos, line, max_rows, ncols, commas, values, slow)
        if err or nslow <= len(slow):
            break
        slow = np.empty((nslow, 3), np.int64)
    if err:
        raise rows_error(path, buf, err, err_line, err_pos, err_value, ncols=ncols, what=what,
                         expected_rows=None if max_rows < 0 else max_rows, rows=rows)
    values = values[: rows * ncols]
    fill_slow(buf, values, slow[:nslow])
    return values.reshape(rows, ncols), end, end_line


def colors_to_uint8(values: np.ndarray) -> np.ndarray:
    """Colour channels as ``uint8``: values in [0, 1] are scaled by 255, larger ones taken as 0..255.

    The scale is decided for the whole array (all channels, all points), rounding to nearest.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.size and np.nanmax(v) <= 1.0:
        v = v * 255.0
    return np.clip(np.rint(v), 0, 255).astype(np.uint8)


def write_rows(handle, fmt: str, values, *, chunk: int = 65536) -> None:
    """Write rows as text lines ``fmt % row`` to the binary ``handle``.

    ``values`` is an ``(n, k)`` array or a list of ``k`` columns ``(n,)`` of any numeric
    dtypes (each formatted as the Python number it holds, so int64 stays exact).
    ``fmt`` holds ``k`` conversions and ends with a newline; use ``%r`` for floats (the
    shortest text that reads back as the same float64) and ``%d`` for integers.
    """
    if isinstance(values, np.ndarray):
        for start in range(0, len(values), chunk):
            block = values[start : start + chunk]
            handle.write(((fmt * len(block)) % tuple(block.ravel().tolist())).encode("ascii"))
        return
    for start in range(0, len(values[0]) if values else 0, chunk):
        columns = [np.asarray(c)[start : start + chunk].tolist() for c in values]
        flat = [v for row in zip(*columns) for v in row]
        handle.write(((fmt * len(columns[0])) % tuple(flat)).encode("ascii"))


def line_end(buf: np.ndarray, pos: int, chunk: int = 65536) -> int:
    """Index of the first newline at or after ``pos`` (``len(buf)`` if none)."""
    while pos < len(buf):
        hit = bytes(buf[pos : pos + chunk]).find(b"\n")
        if hit >= 0:
            return pos + hit
        pos += chunk
    return len(buf)


def first_lines(buf: np.ndarray, count: int):
    """Up to ``count`` significant (non-blank, non-comment) lines: ``(start, end, line_number)``."""
    out, pos, line = [], 0, 1
    while pos < len(buf) and len(out) < count:
        end = line_end(buf, pos)
        text = bytes(buf[pos:end]).strip()
        if text and not text.startswith(b"#"):
            out.append((pos, end, line))
        pos, line = end + 1, line + 1
    return out

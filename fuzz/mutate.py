"""Mutations of a seed's bytes: blind ones anywhere, and aimed ones at the header's fields.

Blind: bit flips, byte overwrites (random or boundary bytes), truncations, inserted and
deleted runs, a run copied over another. Aimed: a number in a text header (PLY, PCD,
OFF, PTS counts and sizes, a ``.conf`` pose) replaced by a huge, negative,
non-numeric or fractional value; a binary header field (LAS counts and offsets, the
laszip VLR, the LAZ chunk table's offset and count, a PCD ``binary_compressed``
size pair, an STL triangle count) set to such an integer; NaN/Inf written over a
payload number. Every case is a pure function of ``(seed, format, case number)``.
"""

from __future__ import annotations

import random
import re
import struct

NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")

TEXT_VALUES = [
    b"0", b"-1", b"-2147483649", b"2147483648", b"4294967296", b"9223372036854775808", b"1000000000000",
    b"1e12", b"1e309", b"-1e309", b"nan", b"inf", b"-inf", b"NaN", b"1.5", b"-0", b"0x10", b"abc", b"", b" ",
    b"99999999999999999999999999", b"1_000", b"\xd9\xa1", b"\xff", b"\x00", b"3" * 40, b"+5", b"5e-324", b"1e-400",
]
INTEGERS = [0, 1, 2, 3, 7, 255, 256, 65535, 65536, 2**31 - 1, 2**31, 2**32 - 1, 2**32, 2**48, 2**63 - 1, 2**63, 2**64 - 1,
            10**6, 10**9, 10**12]
FLOATS32 = [struct.pack("<f", v) for v in (float("nan"), float("inf"), float("-inf"), 3.4e38, 1e-45)] + [b"\x7f\xa0\x00\x00"[::-1]]
FLOATS64 = [struct.pack("<d", v) for v in (float("nan"), float("inf"), float("-inf"), 1.7e308, 5e-324)]
BOUNDARY_BYTES = [0x00, 0xFF, 0x7F, 0x80, 0x01, 0xFE, ord("\n"), ord("\r"), ord(" "), ord("-"), ord("."), ord("e"),
                  ord("9"), ord("0"), ord("#"), ord(","), ord(";"), ord("/"), ord("n")]
INSERTS = [b"\n", b"\r\n", b" ", b"\x00", b"\xff\xff\xff\xff", b"nan", b"inf", b"-", b"1e999", b"\n\n\n", b"#",
           b"end_header\n", b"DATA ascii\n", b"element vertex 1000000000000\n", b"property list uint int vertex_indices\n",
           b"f 1 2 3\n", b"v 1e400 0 0\n", b"vn nan nan nan\n", b"3 0 1 2\n", b"facet normal 0 0 0\n", b"endsolid\n",
           b"FIELDS x y z\n", b"POINTS 4294967296\n", b"bmesh x.ply 0 0 0 0 0 0 0\n", b";", b",", b"\t"]


# words a header may hold, per format family: swapped in for a header word
KEYWORDS = {
    "ply": [b"ply", b"format", b"ascii", b"binary_little_endian", b"binary_big_endian", b"1.0", b"2.0", b"element",
            b"vertex", b"face", b"tristrips", b"range_grid", b"property", b"list", b"char", b"uchar", b"short", b"ushort",
            b"int", b"uint", b"float", b"double", b"int8", b"uint8", b"int16", b"uint16", b"int32", b"uint32", b"float32",
            b"float64", b"int64", b"x", b"y", b"z", b"nx", b"red", b"alpha", b"vertex_indices", b"vertex_index",
            b"obj_info", b"num_rows", b"num_cols", b"comment", b"end_header"],
    "pcd": [b"VERSION", b"FIELDS", b"COLUMNS", b"SIZE", b"TYPE", b"COUNT", b"WIDTH", b"HEIGHT", b"VIEWPOINT", b"POINTS",
            b"DATA", b"ascii", b"binary", b"binary_compressed", b"binaryscompressed", b"F", b"U", b"I", b"1", b"2", b"3",
            b"4", b"8", b"x", b"y", b"z", b"rgb", b"rgba", b"normal_x", b"curvature", b"_", b".7", b"0.7", b".5"],
    "off": [b"OFF", b"COFF", b"NOFF", b"CNOFF", b"STOFF", b"4OFF", b"nOFF", b"OFF BINARY", b"3", b"4", b"0"],
    "obj": [b"v", b"vn", b"vt", b"vp", b"f", b"l", b"p", b"o", b"g", b"s", b"usemtl", b"mtllib", b"#", b"1//1", b"1/1/1",
            b"-1", b"0", b"-0"],
    "stl": [b"solid", b"facet", b"normal", b"outer", b"loop", b"vertex", b"endloop", b"endfacet", b"endsolid"],
    "text": [b"x", b"y", b"z", b"nx", b"r", b"g", b"b", b"//X", b"X", b"intensity", b"3", b"-3", b";", b",", b"x,y,z"],
    "conf": [b"camera", b"bmesh", b"mesh", b"bun000.ply", b"#", b"0", b"1", b"nan"],
}


def _family(fmt: str) -> str:
    for family in ("ply", "pcd", "off", "obj", "stl", "conf"):
        if fmt.startswith(family):
            return family
    return "text"


def _swap_word(rng: random.Random, fmt: str, data: bytearray, end: int) -> bool:
    """Replace one word of the header with a keyword of the format (or delete, or repeat it)."""
    words = list(re.finditer(rb"[^\s]+", bytes(data[:end])))
    if not words or fmt in ("las", "laz", "stl-binary"):
        return False
    m = rng.choice(words)
    choice = rng.random()
    if choice < 0.7:
        data[m.start():m.end()] = rng.choice(KEYWORDS[_family(fmt)])
    elif choice < 0.85:
        del data[m.start():m.end()]
    else:
        data[m.end():m.end()] = b" " + m.group()
    return True


def _line_edit(rng: random.Random, data: bytearray, end: int) -> bool:
    """Delete, repeat or swap whole lines (header lines half the time)."""
    limit = min(end if rng.random() < 0.5 else len(data), len(data))
    if limit < 2:
        return False
    pos = rng.randrange(limit)
    a = data.rfind(b"\n", 0, pos) + 1
    b = data.find(b"\n", pos)
    b = len(data) if b < 0 else b + 1
    line = bytes(data[a:b])
    choice = rng.random()
    if choice < 0.4:
        del data[a:b]
    elif choice < 0.8:
        data[a:a] = line * rng.choice([1, 1, 2, 100])
    else:
        c = data.find(b"\n", b)
        c = len(data) if c < 0 else c + 1
        data[a:c] = data[b:c] + line
    return True


def header_end(fmt: str, data: bytes) -> int:
    """Where the header (the part whose fields are aimed at) ends, in bytes."""
    if fmt.startswith("ply"):
        at = data.find(b"end_header")
        return len(data) if at < 0 else at + 11
    if fmt.startswith("pcd"):
        at = data.find(b"\nDATA")
        return len(data) if at < 0 else data.find(b"\n", at + 1) + 1 or len(data)
    if fmt == "stl-binary":
        return min(len(data), 84)
    if fmt in ("las", "laz"):
        return min(len(data), _las_point_offset(data) or 375)
    if fmt == "e57":
        return min(len(data), 48)
    if fmt in ("off", "pts", "xyz", "csv", "obj", "stl-ascii"):
        at = 0
        for _ in range(2):
            nxt = data.find(b"\n", at)
            if nxt < 0:
                return len(data)
            at = nxt + 1
        return at
    return len(data)  # .conf: every line is a header of sorts


def _las_point_offset(data: bytes) -> int | None:
    return struct.unpack_from("<I", data, 96)[0] if len(data) >= 100 and data[:4] == b"LASF" else None


def binary_fields(fmt: str, data: bytes) -> list[tuple[int, int]]:
    """(offset, size) of the little-endian integer fields worth setting to boundary values."""
    fields: list[tuple[int, int]] = []
    if fmt == "e57" and len(data) >= 48:  # version, physical length, XML offset and length, page size
        fields += [(8, 4), (12, 4), (16, 8), (24, 8), (32, 8), (40, 8)]
    if fmt in ("las", "laz") and len(data) >= 227:
        fields += [(94, 2), (96, 4), (100, 4), (104, 1), (105, 2), (107, 4), (111, 4)]
        if data[25] >= 3:
            fields += [(227, 8)]
        if data[25] >= 4 and len(data) >= 375:
            fields += [(235, 8), (243, 4), (247, 8)]
        offset = struct.unpack_from("<H", data, 94)[0]  # header size: the VLRs follow
        point_offset = _las_point_offset(data) or 0
        for _ in range(min(struct.unpack_from("<I", data, 100)[0], 8)):
            if offset + 54 > len(data):
                break
            length = struct.unpack_from("<H", data, offset + 20)[0]
            fields.append((offset + 20, 2))
            user = data[offset + 2:offset + 18].rstrip(b"\0")
            record = offset + 54
            if user == b"laszip encoded" and record + 34 <= len(data):
                fields += [(record, 2), (record + 2, 2), (record + 8, 4), (record + 12, 4), (record + 16, 8),
                           (record + 24, 8), (record + 32, 2)]
                for item in range(min(struct.unpack_from("<H", data, record + 32)[0], 8)):
                    at = record + 34 + 6 * item
                    if at + 6 <= len(data):
                        fields += [(at, 2), (at + 2, 2), (at + 4, 2)]
            offset = record + length
        if fmt == "laz" and point_offset + 8 <= len(data):
            fields.append((point_offset, 8))  # the chunk table's offset
            table = struct.unpack_from("<q", data, point_offset)[0]
            if table >= 0 and table + 8 <= len(data):
                fields += [(table, 4), (table + 4, 4)]  # version, number of chunks
    elif fmt == "pcd-compressed":
        end = header_end(fmt, data)
        if end + 8 <= len(data):
            fields += [(end, 4), (end + 4, 4)]
    elif fmt == "stl-binary" and len(data) >= 84:
        fields.append((80, 4))
    return fields


def _set_int(rng: random.Random, data: bytearray, offset: int, size: int) -> None:
    old = int.from_bytes(data[offset:offset + size], "little")
    choice = rng.random()
    if choice < 0.5:
        value = rng.choice(INTEGERS)
    elif choice < 0.75:
        value = old + rng.choice([-1, 1, -2, 2, 8, -8]) if rng.random() < 0.5 else old * rng.choice([2, 10, 1000, 2**16])
    else:
        value = rng.getrandbits(8 * size)
    value %= 1 << (8 * size)  # negative values wrap to their two's complement
    data[offset:offset + size] = value.to_bytes(size, "little")


def _aim_text_header(rng: random.Random, data: bytearray, end: int) -> bool:
    numbers = list(NUMBER.finditer(bytes(data[:end])))
    if not numbers:
        return False
    m = rng.choice(numbers)
    value = rng.choice(TEXT_VALUES) if rng.random() < 0.8 else str(int(float(m.group()) * rng.choice([2, 10, 1000, -1]) if _finite(m.group()) else 0)).encode()
    data[m.start():m.end()] = value
    return True


def _finite(token: bytes) -> bool:
    try:
        return abs(float(token)) < 1e15
    except ValueError:
        return False


def _nan_payload(rng: random.Random, fmt: str, data: bytearray, start: int) -> None:
    if start >= len(data):
        return
    if fmt in ("ply-le", "ply-be", "stl-binary", "pcd-binary", "las", "laz", "pcd-compressed"):
        big = fmt == "ply-be"
        value = rng.choice(FLOATS32 + FLOATS64)
        if big:
            value = value[::-1]
        width = len(value)
        at = start + rng.randrange(0, max(1, (len(data) - start) // width)) * width
        data[at:at + width] = value
        return
    numbers = list(NUMBER.finditer(bytes(data[start:start + 65536])))
    if numbers:
        m = rng.choice(numbers)
        data[start + m.start():start + m.end()] = rng.choice([b"nan", b"inf", b"-inf", b"NaN", b"1e400", b"-1e400", b"nan(0x1)", b"Infinity"])


# --- E57: every 1024-byte page ends in a CRC-32C of its other 1020 bytes, so a blind
# mutation only ever reaches libE57Format's checksum test; most E57 cases therefore mend
# the checksums afterwards, and some edit the XML section as XML (same pages, new lengths).

def _crc32c_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
        table.append(crc)
    return table


_CRC32C = _crc32c_table()
E57_PAGE, E57_PAYLOAD = 1024, 1020


def crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for byte in data:
        crc = _CRC32C[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def _e57_mend_checksums(data: bytearray, seed: bytes) -> None:
    """Recompute the checksum of every whole page of ``data`` that differs from ``seed``'s page at that place."""
    for at in range(0, len(data) - E57_PAGE + 1, E57_PAGE):
        page = data[at:at + E57_PAGE]
        if page != seed[at:at + E57_PAGE]:
            data[at + E57_PAYLOAD:at + E57_PAGE] = crc32c(bytes(page[:E57_PAYLOAD])).to_bytes(4, "big")


E57_XML_WORDS = [b"Integer", b"ScaledInteger", b"Float", b"String", b"Structure", b"Vector", b"CompressedVector", b"Blob",
                 b"single", b"double", b"recordCount", b"fileOffset", b"minimum", b"maximum", b"scale", b"offset",
                 b"precision", b"prototype", b"codecs", b"points", b"data3D", b"cartesianX", b"sphericalRange", b"rowIndex",
                 b"allowHeterogeneousChildren", b"length", b""]


def _e57_xml_edit(rng: random.Random, seed: bytes) -> bytes | None:
    """``seed`` (an E57 file) with a number or a word of its XML section changed, the file re-paged with valid checksums."""
    if len(seed) < E57_PAGE or seed[:8] != b"ASTM-E57":
        return None
    xml_offset, xml_length = struct.unpack_from("<QQ", seed, 24)
    logical = bytearray(b"".join(seed[i:i + E57_PAYLOAD] for i in range(0, len(seed) - E57_PAGE + 1, E57_PAGE)))
    start = (xml_offset // E57_PAGE) * E57_PAYLOAD + xml_offset % E57_PAGE
    if start + xml_length > len(logical):
        return None
    xml = bytearray(logical[start:start + xml_length])
    if rng.random() < 0.6:
        numbers = list(NUMBER.finditer(bytes(xml)))
        if not numbers:
            return None
        m = rng.choice(numbers)
        xml[m.start():m.end()] = rng.choice(TEXT_VALUES) if rng.random() < 0.7 else str(
            int(float(m.group()) * rng.choice([2, 10, 1000, -1])) if _finite(m.group()) else 0).encode()
    else:
        words = list(re.finditer(rb"[A-Za-z][A-Za-z0-9]*", bytes(xml)))
        if not words:
            return None
        m = rng.choice(words)
        xml[m.start():m.end()] = rng.choice(E57_XML_WORDS)
    logical[start:] = xml  # the XML section ends the file
    logical += bytes(-len(logical) % E57_PAYLOAD)
    pages = len(logical) // E57_PAYLOAD
    struct.pack_into("<Q", logical, 16, pages * E57_PAGE)  # filePhysicalLength
    struct.pack_into("<Q", logical, 32, len(xml))  # xmlLogicalLength
    out = bytearray()
    for k in range(pages):
        payload = bytes(logical[k * E57_PAYLOAD:(k + 1) * E57_PAYLOAD])
        out += payload + crc32c(payload).to_bytes(4, "big")
    return bytes(out)


def mutate(rng: random.Random, fmt: str, seed: bytes) -> tuple[bytes, list[str]]:
    """One mutated copy of ``seed`` and the names of the mutations applied (1 to 4 of them)."""
    if fmt == "e57" and rng.random() < 0.4:
        edited = _e57_xml_edit(rng, seed)
        if edited is not None:
            return edited, ["e57-xml"]
    data = bytearray(seed)
    end = header_end(fmt, seed)
    fields = binary_fields(fmt, seed)
    applied = []
    for _ in range(rng.choice([1, 1, 1, 2, 2, 3, 4])):
        n = len(data)
        kind = rng.random()
        near_header = rng.random() < 0.5 and end > 0
        pos = rng.randrange(min(end, n) if near_header and min(end, n) > 0 else max(n, 1)) if n else 0
        if kind < 0.14 and n:
            data[pos] ^= 1 << rng.randrange(8)
            applied.append(f"flip@{pos}")
        elif kind < 0.26 and n:
            data[pos] = rng.choice(BOUNDARY_BYTES) if rng.random() < 0.6 else rng.randrange(256)
            applied.append(f"byte@{pos}")
        elif kind < 0.34:
            cut = rng.randrange(n + 1) if rng.random() < 0.7 else max(0, n - rng.randrange(1, 16))
            del data[cut:]
            applied.append(f"truncate@{cut}")
        elif kind < 0.44:
            blob = rng.choice(INSERTS) if rng.random() < 0.6 else bytes(rng.randrange(256) for _ in range(rng.randrange(1, 9)))
            data[pos:pos] = blob
            applied.append(f"insert@{pos}")
        elif kind < 0.50 and n:
            length = rng.randrange(1, 17)
            del data[pos:pos + length]
            applied.append(f"delete@{pos}+{length}")
        elif kind < 0.55 and n > 2:
            a, length = rng.randrange(n), rng.randrange(1, 33)
            data[pos:pos + length] = data[a:a + length]
            applied.append(f"splice@{pos}")
        elif kind < 0.63:
            if _swap_word(rng, fmt, data, min(end, len(data))):
                applied.append("header-word")
        elif kind < 0.68:
            if _line_edit(rng, data, min(end, len(data))):
                applied.append("line-edit")
        elif kind < 0.82:
            if fields and (rng.random() < 0.8 or fmt in ("las", "laz", "stl-binary")):
                offset, size = rng.choice(fields)
                if offset + size <= len(data):
                    _set_int(rng, data, offset, size)
                    applied.append(f"field@{offset}:{size}")
            elif _aim_text_header(rng, data, min(end, len(data))):
                applied.append("header-number")
        elif kind < 0.91:
            _nan_payload(rng, fmt, data, min(end, len(data)))
            applied.append("nan-payload")
        elif n:
            # a burst of random bytes in the payload (the LAZ abort came from a few changed point bytes)
            start = min(end, n - 1)
            at = rng.randrange(start, n)
            for i in range(rng.randrange(1, 6)):
                if at + i < len(data):
                    data[at + i] = rng.randrange(256)
            applied.append(f"burst@{at}")
    if fmt == "e57" and rng.random() < 0.75:
        _e57_mend_checksums(data, seed)
        applied.append("e57-checksums")
    return bytes(data), applied

"""PLY reader and writer: real scans, every type and encoding, strips, grids, malformed files, fuzzing.

The oracle for decoding is ``encode`` below, an independent byte-level PLY writer built on
``struct``; for ASCII numbers, Python's correctly rounded ``float()``; for the real files,
the counts of ``../shared/data/MANIFEST.md``.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scanmesh.errors import FormatError, InvalidDataError, ScanmeshError
from scanmesh.geometry import Mesh, PointCloud
from scanmesh.io import ply
from scanmesh.io import read as registry_read

ENCODINGS = ("ascii", "binary_little_endian", "binary_big_endian")
STRUCT = {"char": "b", "uchar": "B", "short": "h", "ushort": "H", "int": "i", "uint": "I", "float": "f", "double": "d"}
ALIAS = {
    "int8": "char", "uint8": "uchar", "int16": "short", "uint16": "ushort",
    "int32": "int", "uint32": "uint", "float32": "float", "float64": "double",
}  # fmt: skip
NUMPY = {
    "char": np.int8, "uchar": np.uint8, "short": np.int16, "ushort": np.uint16,
    "int": np.int32, "uint": np.uint32, "float": np.float32, "double": np.float64,
}  # fmt: skip
GRID_HEADER = ["obj_info num_cols 2", "obj_info num_rows 2"]
XYZ = [("x", "float"), ("y", "float"), ("z", "float")]


def encode(elements, encoding="ascii", header=()) -> bytes:
    """A PLY file: ``elements`` = [(name, props, rows)], a prop ``(name, type)`` or
    ``(name, (count_type, item_type))`` for a list, a row a tuple of values (sequences for lists)."""
    lines = ["ply", f"format {encoding} 1.0", *header]
    for name, props, rows in elements:
        lines.append(f"element {name} {len(rows)}")
        for pname, ptype in props:
            kind = f"list {ptype[0]} {ptype[1]}" if isinstance(ptype, tuple) else ptype
            lines.append(f"property {kind} {pname}")
    out = ["\n".join(lines + ["end_header"]).encode() + b"\n"]
    order = ">" if encoding == "binary_big_endian" else "<"
    for _, props, rows in elements:
        for row in rows:
            if encoding == "ascii":
                words = []
                for (_, ptype), value in zip(props, row):
                    words += [str(len(value)), *map(repr, value)] if isinstance(ptype, tuple) else [repr(value)]
                out.append((" ".join(words) + "\n").encode())
                continue
            for (_, ptype), value in zip(props, row):
                if isinstance(ptype, tuple):
                    count, item = (STRUCT[ALIAS.get(t, t)] for t in ptype)
                    out.append(struct.pack(order + count + item * len(value), len(value), *value))
                else:
                    out.append(struct.pack(order + STRUCT[ALIAS.get(ptype, ptype)], value))
    return b"".join(out)


SQUARE = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (0.0, 1.0, 0.0)]


def tiny_mesh(faces=((0, 1, 2),), extra=()):
    """The four vertices of SQUARE and the given faces (each a vertex list)."""
    return [("vertex", XYZ, SQUARE), *extra, ("face", [("vertex_indices", ("uchar", "int"))], [(list(f),) for f in faces])]


def grid_scan(cells):
    """The four vertices of SQUARE and a range_grid element with the given cells (vertex lists)."""
    return [("vertex", XYZ, SQUARE), ("range_grid", [("vertex_indices", ("uchar", "int"))], [(c,) for c in cells])]


@pytest.fixture
def put(tmp_path):
    """Write bytes to a fresh .ply file in tmp_path and return its path."""
    counter = iter(range(10**6))

    def _put(data: bytes, name: str | None = None):
        path = tmp_path / (name or f"f{next(counter)}.ply")
        path.write_bytes(data)
        return path

    return _put


# --------------------------------------------------------------------------- real data

ZIPPER = {
    "bun_zipper.ply": (35947, 69451), "bun_zipper_res2.ply": (8171, 16301),
    "bun_zipper_res3.ply": (1889, 3851), "bun_zipper_res4.ply": (453, 948),
}  # fmt: skip
SCANS = {
    "bun000": 40256, "bun045": 40097, "bun090": 30379, "bun180": 40251, "bun270": 31701,
    "bun315": 35336, "chin": 37738, "ear_back": 32193, "top2": 38298, "top3": 36023,
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(ZIPPER))
def test_zipper_reconstructions(shared_data, name):
    mesh = ply.read(shared_data / "bunny/reconstruction" / name)
    assert isinstance(mesh, Mesh)
    assert (len(mesh.vertices), len(mesh.faces)) == ZIPPER[name]
    assert sorted(mesh.attributes) == ["confidence", "intensity"]
    assert mesh.attributes["confidence"].dtype == np.float32
    assert mesh.metadata["encoding"] == "ascii"
    assert mesh.metadata["comments"] == ["comment zipper output"]


def test_zipper_bbox(shared_data):
    mesh = ply.read(shared_data / "bunny/reconstruction/bun_zipper.ply")
    np.testing.assert_allclose(mesh.bounds, [[-0.09469, 0.032987, -0.061874], [0.061009, 0.187321, 0.0588]], atol=1e-6)


@pytest.mark.parametrize("name", sorted(SCANS))
def test_stanford_scans_grid(shared_data, name):
    cloud = ply.read(shared_data / "bunny/scans" / f"{name}.ply")
    assert isinstance(cloud, PointCloud)
    assert len(cloud) == SCANS[name]
    assert cloud.grid.shape == (400, 512) and cloud.grid.dtype == np.int32
    filled = cloud.grid[cloud.grid >= 0]
    assert len(filled) == SCANS[name]
    assert np.array_equal(np.sort(filled), np.arange(SCANS[name]))  # each vertex in exactly one cell
    assert "obj_info num_cols 512" in cloud.metadata["comments"]
    assert cloud.metadata["elements"] == {"vertex": SCANS[name], "range_grid": 204800}


def test_scan_grid_orientation_and_spacing(shared_data):
    """Rows go bottom to top (world y grows with the row), columns along x; grid triangles are
    short (about the scan spacing) and face the scanner (+z)."""
    from scipy.spatial import cKDTree

    cloud = ply.read(shared_data / "bunny/scans/bun000.ply")
    rows, cols = np.nonzero(cloud.grid >= 0)
    pts = cloud.points[cloud.grid[rows, cols]]
    assert np.corrcoef(rows, pts[:, 1])[0, 1] > 0.99
    assert np.corrcoef(cols, pts[:, 0])[0, 1] > 0.99
    tris = cloud.grid_faces()
    edges = np.linalg.norm(cloud.points[tris[:, [1, 2, 0]]] - cloud.points[tris], axis=2)
    spacing = np.median(cKDTree(cloud.points).query(cloud.points, k=2)[0][:, 1])
    assert spacing < np.median(edges) < 2 * spacing
    v = cloud.points
    normal_z = np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]])[:, 2]
    assert np.mean(normal_z > 0) > 0.99


def test_horse_big_endian_matches_meshlab_reexport(shared_data):
    be = ply.read(shared_data / "horse/horse.ply")
    le = ply.read(shared_data / "horse/meshlab_reexport/horse.ply")
    assert (len(be.vertices), len(be.faces)) == (48485, 96966)
    assert be.metadata["encoding"] == "binary_big_endian" and le.metadata["encoding"] == "binary_little_endian"
    assert np.array_equal(be.vertices, le.vertices) and np.array_equal(be.faces, le.faces)
    assert be.colors.shape == (48485, 3) and (be.colors == 255).all()
    assert (be.attributes["confidence"] == 1.0).all()
    assert le.normals.shape == (48485, 3) and be.normals is None


def test_igea_triangle_strip(shared_data):
    mesh = ply.read(shared_data / "igea/igea.ply")
    assert len(mesh.vertices) == 134345
    assert mesh.metadata["strip_triangles"] == 268686
    assert len(mesh.faces) == 268686 - mesh.metadata["degenerate_dropped"]
    f = mesh.faces.astype(np.int64)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = directed[:, 0] * len(mesh.vertices) + directed[:, 1]
    assert len(np.unique(key)) == len(key)  # the alternating rule orients the strip consistently


def test_real_files_match_plyfile(shared_data):
    plyfile = pytest.importorskip("plyfile")
    for rel in ("bunny/reconstruction/bun_zipper_res4.ply", "horse/horse.ply", "horse/meshlab_reexport/horse.ply"):
        ours = ply.read(shared_data / rel)
        theirs = plyfile.PlyData.read(str(shared_data / rel))
        v = theirs["vertex"]
        assert np.array_equal(ours.points, np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64))
        if "face" in theirs:
            assert np.array_equal(ours.faces, np.vstack(theirs["face"]["vertex_indices"]))


def test_real_file_round_trips(shared_data, tmp_path):
    mesh = ply.read(shared_data / "bunny/reconstruction/bun_zipper_res3.ply")
    for ascii in (False, True):
        ply.write(tmp_path / "out.ply", mesh, ascii=ascii)
        back = ply.read(tmp_path / "out.ply")
        assert np.array_equal(back.vertices, mesh.vertices) and np.array_equal(back.faces, mesh.faces)
        assert b"property float x" in (tmp_path / "out.ply").read_bytes()[:300]
    scan = ply.read(shared_data / "bunny/scans/bun270.ply")
    ply.write(tmp_path / "scan.ply", scan)
    assert np.array_equal(ply.read(tmp_path / "scan.ply").grid, scan.grid)


# --------------------------------------------------------------------------- types and encodings

EXTREMES = {
    "char": (-128, 127), "uchar": (0, 255), "short": (-32768, 32767), "ushort": (0, 65535),
    "int": (-(2**31), 2**31 - 1), "uint": (0, 2**32 - 1), "float": (-1.5, 3.25), "double": (-1e300, 0.1),
}  # fmt: skip


@pytest.mark.parametrize("encoding", ENCODINGS)
@pytest.mark.parametrize("aliases", [False, True])
def test_every_scalar_type(put, encoding, aliases):
    rename = {v: k for k, v in ALIAS.items()} if aliases else {}
    types = list(EXTREMES)
    props = [("x", rename.get("short", "short")), ("y", rename.get("double", "double")), ("z", rename.get("uchar", "uchar"))]
    props += [(f"a_{t}", rename.get(t, t)) for t in types]
    rows = [(-3, 0.5, 7, *(EXTREMES[t][0] for t in types)), (4, -2.0, 0, *(EXTREMES[t][1] for t in types))]
    cloud = ply.read(put(encode([("vertex", props, rows)], encoding)))
    assert np.array_equal(cloud.points, [[-3, 0.5, 7], [4, -2.0, 0]])
    for t in types:
        values = cloud.attributes[f"a_{t}"]
        assert values.dtype == NUMPY[t] and values.dtype.isnative
        assert values.tolist() == [NUMPY[t](v) for v in EXTREMES[t]]
    assert cloud.metadata["encoding"] == encoding


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_normals_colors_alpha(put, encoding):
    props = XYZ + [(a, "float") for a in ("nx", "ny", "nz")] + [(a, "uchar") for a in ("red", "green", "blue", "alpha")]
    props.append(("intensity", "ushort"))
    rows = [(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 10, 20, 30, 40, 500), (1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 255, 0, 1, 2, 7)]
    cloud = ply.read(put(encode([("vertex", props, rows)], encoding)))
    assert np.array_equal(cloud.normals, [[0, 0, 1], [1, 0, 0]])
    assert cloud.colors.dtype == np.uint8 and cloud.colors.tolist() == [[10, 20, 30, 40], [255, 0, 1, 2]]
    assert list(cloud.attributes) == ["intensity"] and cloud.attributes["intensity"].tolist() == [500, 7]


def test_diffuse_colors_and_non_uchar_colors(put):
    diffuse = XYZ + [("diffuse_red", "uchar"), ("diffuse_green", "uchar"), ("diffuse_blue", "uchar")]
    cloud = ply.read(put(encode([("vertex", diffuse, [(0.0, 0.0, 0.0, 1, 2, 3)])])))
    assert cloud.colors.tolist() == [[1, 2, 3]] and not cloud.attributes
    floats = XYZ + [("red", "float"), ("green", "float"), ("blue", "float")]
    cloud = ply.read(put(encode([("vertex", floats, [(0.0, 0.0, 0.0, 0.5, 0.25, 1.0)])])))
    assert cloud.colors is None and sorted(cloud.attributes) == ["blue", "green", "red"]


@pytest.mark.parametrize("encoding", ENCODINGS)
@pytest.mark.parametrize(("count", "index"), [("uchar", "int"), ("ushort", "uint"), ("int", "short"), ("uint8", "uint8"), ("char", "int32")])
def test_polygons_fan_triangulated(put, encoding, count, index):
    props = [("vertex_indices", (count, index))]
    faces = [(list(range(6)),), ([0, 1, 2],), ([5, 4, 3, 2],)]
    verts = [(float(i), float(i * i), 0.0) for i in range(6)]
    mesh = ply.read(put(encode([("vertex", XYZ, verts), ("face", props, faces)], encoding)))
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5], [0, 1, 2], [5, 4, 3], [5, 3, 2]]
    assert mesh.metadata["polygons"] == 3 and mesh.metadata["triangulated_polygons"] == 2


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_vertex_index_name_and_face_properties(put, encoding):
    face = ("face", [("flags", "int"), ("vertex_index", ("uchar", "uint")), ("quality", "float")], [(7, [0, 1, 2], 0.5), (8, [0, 2, 3], 1.5)])
    mesh = ply.read(put(encode([("vertex", XYZ, SQUARE), face], encoding)))
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert mesh.metadata["face_properties"]["flags"].tolist() == [7, 8]
    assert mesh.metadata["face_properties"]["quality"].tolist() == [0.5, 1.5]


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_face_with_two_vertices_is_an_error(put, encoding):
    path = put(encode(tiny_mesh(faces=[(0, 1, 2), (1, 2, 3), (2, 3)]), encoding))
    with pytest.raises(FormatError, match=r"face 2 has 2 vertices") as info:
        ply.read(path)
    assert str(path) in str(info.value)


def reference_strips(rows):
    """The strip rule written out plainly: all triangles, and those without a repeated index."""
    tris = []
    for row in rows:
        strip = []
        for v in list(row) + [-1]:
            if v == -1:
                for k in range(len(strip) - 2):
                    a, b, c = strip[k : k + 3]
                    tris.append((a, b, c) if k % 2 == 0 else (b, a, c))
                strip = []
            else:
                strip.append(v)
    return tris, [t for t in tris if len(set(t)) == 3]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    rows=st.lists(st.lists(st.integers(-1, 5), max_size=14), min_size=1, max_size=4),
    encoding=st.sampled_from(ENCODINGS),
)
def test_triangle_strips_match_reference(put, rows, encoding):
    verts = [(float(i), float(i % 3), float(i // 3)) for i in range(6)]
    data = encode([("vertex", XYZ, verts), ("tristrips", [("vertex_indices", ("int", "int"))], [(r,) for r in rows])], encoding)
    every, kept = reference_strips(rows)
    obj = ply.read(put(data))
    assert obj.metadata["strip_triangles"] == len(every)
    assert obj.metadata["degenerate_dropped"] == len(every) - len(kept)
    faces = obj.faces.tolist() if isinstance(obj, Mesh) else []
    assert [tuple(f) for f in faces] == kept


def test_strip_with_unsigned_restart_and_bad_entry(put):
    verts = SQUARE
    strips = [("vertex_indices", ("int", "uint"))]
    unsigned = encode([("vertex", XYZ, verts), ("tristrips", strips, [([0, 1, 2, 2**32 - 1, 1, 2, 3],)])], "binary_little_endian")
    assert ply.read(put(unsigned)).faces.tolist() == [[0, 1, 2], [1, 2, 3]]
    bad = encode([("vertex", XYZ, verts), ("tristrips", [("vertex_indices", ("int", "int"))], [([0, 1, 2, -3],)])])
    with pytest.raises(FormatError, match="-3"):
        ply.read(put(bad))


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_unknown_elements_skipped_or_kept(put, encoding):
    extra = ("material", [("name", ("uchar", "uchar")), ("shine", "double"), ("ids", ("ushort", "int"))], [([1, 2, 3], 0.5, []), ([], 2.0, [9, -9])])
    data = encode(tiny_mesh(faces=[(0, 1, 2)], extra=[extra]), encoding)
    kept = ply.read(put(data))
    assert kept.faces.tolist() == [[0, 1, 2]]
    material = kept.metadata["extra_elements"]["material"]
    assert material["shine"].tolist() == [0.5, 2.0]
    assert material["name"].offsets.tolist() == [0, 3, 3] and material["name"].values.tolist() == [1, 2, 3]
    assert material["ids"].offsets.tolist() == [0, 0, 2] and material["ids"].values.tolist() == [9, -9]
    skipped = ply.read(put(data), keep_elements=False)
    assert skipped.faces.tolist() == [[0, 1, 2]] and "extra_elements" not in skipped.metadata
    assert skipped.metadata["elements"] == {"vertex": 4, "material": 2, "face": 1}


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_range_grid_synthetic(put, encoding):
    header = ["obj_info num_cols 3", "obj_info num_rows 2"]
    data = encode(grid_scan([[], [2], [0], [], [1], [3]]), encoding, header)  # 2 rows x 3 columns
    cloud = ply.read(put(data))
    assert cloud.grid.tolist() == [[-1, 2, 0], [-1, 1, 3]]
    bad_shape = data.replace(b"num_rows 2", b"num_rows 3")
    with pytest.raises(FormatError, match="num_rows 3"):
        ply.read(put(bad_shape))
    out_of_range = encode(grid_scan([[9]] * 6), encoding, header)
    with pytest.raises(InvalidDataError, match="vertex 9"):
        ply.read(put(out_of_range))


def test_comments_obj_info_and_metadata(put):
    data = encode(tiny_mesh(), "ascii", ["comment made by hand", "obj_info scanner 7"])
    mesh = ply.read(put(data))
    assert mesh.metadata["comments"] == ["comment made by hand", "obj_info scanner 7"]
    assert mesh.metadata["format"] == "ply" and mesh.metadata["elements"] == {"vertex": 4, "face": 1}


def test_crlf_header_and_registry_dispatch(put):
    path = put(encode(tiny_mesh(), "ascii").replace(b"\n", b"\r\n"))
    assert registry_read(path).faces.tolist() == [[0, 1, 2]]


@given(st.floats(allow_nan=False, width=64))
@settings(max_examples=150, deadline=None)
def test_ascii_doubles_read_exactly(value):
    assert _ascii_double(repr(value)) == value


@given(st.from_regex(r"[+-]?([0-9]{1,22}(\.[0-9]{0,22})?|\.[0-9]{1,22})([eE][+-]?[0-9]{1,3})?", fullmatch=True))
@settings(max_examples=150, deadline=None)
def test_ascii_decimal_strings_correctly_rounded(text):
    assert _ascii_double(text) == float(text)


def _ascii_double(text: str) -> float:
    import tempfile
    from pathlib import Path

    header = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty double v\nend_header\n"
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "v.ply"
        path.write_text(header + f"0 0 0 {text}\n")
        return float(ply.read(path).attributes["v"][0])


def test_ascii_special_values(put):
    data = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty double v\nend_header\n"
    cloud = ply.read(put(data + b"0 0 0 nan\n0 0 0 -Infinity\n-0 0 0 +inf\n"))
    v = cloud.attributes["v"]
    assert np.isnan(v[0]) and v[1] == -np.inf and v[2] == np.inf
    assert np.signbit(cloud.points[2, 0])


# --------------------------------------------------------------------------- trailing data, counts, errors


def test_trailing_data_rules(put):
    ascii_ok = ply.read(put(encode(tiny_mesh()) + b"\n  \t\n"))
    assert ascii_ok.faces.tolist() == [[0, 1, 2]]
    with pytest.raises(FormatError, match="unexpected data after the last element"):
        ply.read(put(encode(tiny_mesh()) + b"0\n"))
    binary = encode(tiny_mesh(), "binary_little_endian")
    assert ply.read(put(binary + b"\0\0\n")).metadata["trailing_bytes"] == 3
    with pytest.raises(FormatError, match="3 unexpected bytes") as info:
        ply.read(put(binary + b"abc"))
    assert info.value.offset == len(binary)


def test_huge_claim_fails_before_allocating(put):
    data = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    with pytest.raises(FormatError, match="claims 1,000,000,000,000"):
        ply.read(put(data + bytes(100)))
    ascii = data.replace(b"binary_little_endian", b"ascii")
    with pytest.raises(FormatError, match="claims"):
        ply.read(put(ascii + b"0 0 0\n" * 10))


def _malformed_cases():
    asc = encode(tiny_mesh())
    le = encode(tiny_mesh(), "binary_little_endian")
    be = encode(tiny_mesh(), "binary_big_endian")
    head = asc[: asc.index(b"end_header")]
    signed = encode([tiny_mesh()[0], ("face", [("vertex_indices", ("char", "int"))], [([0, 1, 2],)])], "binary_little_endian")
    return {
        "empty file": b"",
        "not ply": b"PLY\nformat ascii 1.0\n",
        "truncated header": asc[:30],
        "missing end_header": head,
        "no format line": b"ply\nelement vertex 0\nend_header\n",
        "bad format": b"ply\nformat utf8 1.0\nend_header\n",
        "unknown property type": asc.replace(b"float y", b"half y"),
        "float list length type": asc.replace(b"list uchar int", b"list float int"),
        "float face indices": asc.replace(b"list uchar int", b"list uchar float"),
        "unknown header line": asc.replace(b"element face", b"elephant face"),
        "bad element count": asc.replace(b"element face 1", b"element face -1"),
        "duplicate property": asc.replace(b"property float y", b"property float x"),
        "no vertex element": b"ply\nformat ascii 1.0\nelement point 1\nproperty float x\nend_header\n1\n",
        "ascii truncated body": asc[:-4],
        "ascii bad token": asc.replace(b"1.0 0.0 0.0", b"1.0 zero 0.0"),
        "ascii garbage byte": asc.replace(b"1.0 0.0 0.0", b"1.0 0\x00 0.0"),
        "ascii count lies (more)": asc.replace(b"element vertex 4", b"element vertex 5"),
        "ascii count lies (fewer)": asc.replace(b"element vertex 4", b"element vertex 3"),
        "ascii list length too long": asc.replace(b"3 0 1 2", b"9 0 1 2"),
        "ascii list length over type": asc.replace(b"3 0 1 2", b"300 0 1 2"),
        "ascii non-integer index": asc.replace(b"3 0 1 2", b"3 0 1.5 2"),
        "ascii bad face index": asc.replace(b"3 0 1 2", b"3 0 1 7"),
        "le truncated body": le[:-5],
        "be truncated body": be[:-5],
        "le truncated vertices": le[: len(le) - 13 - 20],
        "le count lies (more)": le.replace(b"element vertex 4", b"element vertex 5"),
        "le count lies (fewer)": le.replace(b"element vertex 4", b"element vertex 3"),
        "le list length past the end": le[:-13] + b"\xc8" + le[-12:],
        "le negative list length": signed[:-13] + b"\xfd" + signed[-12:],
        "be bad face index": be[:-4] + struct.pack(">i", -5),
        "range grid without match": encode(grid_scan([[0]]), "ascii", GRID_HEADER),
    }


MALFORMED = _malformed_cases()


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_inputs_raise_one_clear_error(put, case):
    path = put(MALFORMED[case], "bad input.ply")
    with pytest.raises(ScanmeshError) as info:
        ply.read(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    assert "Traceback" not in message and "numpy" not in message.lower()


def test_error_locations(put):
    asc = encode(tiny_mesh())
    with pytest.raises(FormatError) as info:
        ply.read(put(asc.replace(b"1.0 0.0 0.0", b"1.0 zero 0.0")))
    assert info.value.line == 11  # 9 header lines, then the second vertex
    with pytest.raises(FormatError) as info:
        ply.read(put(asc.replace(b"float y", b"half y")))
    assert info.value.line == 5
    le = encode(tiny_mesh(), "binary_little_endian")
    with pytest.raises(FormatError) as info:
        ply.read(put(le[:-5]))
    assert info.value.offset == len(le) - 13 + 1  # just after the face's length byte


# --------------------------------------------------------------------------- fuzzing


FUZZ_BASES = [
    encode(tiny_mesh([(0, 1, 2), (0, 1, 2, 3)], [("extra", [("v", ("uchar", "short")), ("w", "float")], [([1, 2], 0.5), ([], 1.0)])]), enc)
    for enc in ENCODINGS
] + [
    encode(grid_scan([[0], [], [3], [1]]), enc, GRID_HEADER)
    for enc in ENCODINGS
]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    base=st.sampled_from(FUZZ_BASES),
    cut=st.none() | st.integers(0, 400),
    edits=st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255)), max_size=4),
    insert=st.none() | st.tuples(st.integers(0, 400), st.binary(min_size=1, max_size=6)),
)
def test_fuzz_only_scanmesh_errors(put, base, cut, edits, insert):
    data = bytearray(base)
    for pos, byte in edits:
        if data:
            data[pos % len(data)] = byte
    if insert is not None:
        pos, blob = insert
        data[pos % (len(data) + 1) : pos % (len(data) + 1)] = blob
    if cut is not None:
        del data[cut:]
    try:
        ply.read(put(bytes(data)))
    except ScanmeshError as exc:
        assert "\n" not in str(exc)


# --------------------------------------------------------------------------- writing


def _clouds():
    n = st.integers(1, 12)

    def build(count, data):
        coords = data.draw(st.sampled_from(["float32", "float64", "utm"]))
        rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
        points = rng.normal(size=(count, 3))
        if coords == "float32":
            points = points.astype(np.float32).astype(np.float64)
        elif coords == "utm":
            points += [500000.0, 5.4e6, 300.0]
        normals = rng.normal(size=(count, 3)) if data.draw(st.booleans()) else None
        colors = None
        if data.draw(st.booleans()):
            colors = rng.integers(0, 256, size=(count, data.draw(st.sampled_from([3, 4]))), dtype=np.uint8)
        attributes = {}
        for dtype in data.draw(st.lists(st.sampled_from(["i1", "u1", "i2", "u2", "i4", "u4", "f4", "f8"]), max_size=3, unique=True)):
            if dtype[0] in "iu":
                info = np.iinfo(dtype)
                attributes[f"attr_{dtype}"] = rng.integers(info.min, info.max, size=count, endpoint=True, dtype=dtype)
            else:
                attributes[f"attr_{dtype}"] = rng.normal(size=count).astype(dtype)
        faces = None
        if data.draw(st.booleans()):
            faces = rng.integers(0, count, size=(data.draw(st.integers(1, 10)), 3))
        if faces is not None:
            return Mesh(points, faces, normals, colors, attributes)
        grid = None
        if data.draw(st.booleans()):
            cells = np.full(count + 3, -1)
            cells[rng.permutation(count + 3)[:count]] = rng.permutation(count)
            grid = cells.reshape(1, -1)
        return PointCloud(points, normals, colors, attributes, grid)

    return st.builds(build, n, st.data())


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(obj=_clouds(), encoding=st.sampled_from(ENCODINGS))
def test_write_read_round_trip(tmp_path, obj, encoding):
    path = tmp_path / "round.ply"
    ply.write(path, obj, ascii=encoding == "ascii", big_endian=encoding == "binary_big_endian")
    back = ply.read(path)
    assert type(back) is type(obj)
    assert np.array_equal(back.points, obj.points)
    for name in ("normals", "colors"):
        a, b = getattr(obj, name), getattr(back, name)
        assert (a is None and b is None) or np.array_equal(a, b)
    assert sorted(back.attributes) == sorted(obj.attributes)
    for key, values in obj.attributes.items():
        assert back.attributes[key].dtype == values.dtype and np.array_equal(back.attributes[key], values)
    if isinstance(obj, Mesh):
        assert np.array_equal(back.faces, obj.faces)
    else:
        assert (obj.grid is None and back.grid is None) or np.array_equal(back.grid, obj.grid)
    assert back.metadata["encoding"] == encoding


def test_writer_chooses_float_or_double(tmp_path):
    exact = PointCloud(np.array([[0.5, 1.25, -3.0]]))
    ply.write(tmp_path / "a.ply", exact)
    assert b"property float x" in (tmp_path / "a.ply").read_bytes()
    utm = PointCloud(np.array([[512701.37, 5403550.12, 295.25]]))
    ply.write(tmp_path / "b.ply", utm)
    assert b"property double x" in (tmp_path / "b.ply").read_bytes()
    assert np.array_equal(ply.read(tmp_path / "b.ply").points, utm.points)


def test_writer_converts_bool_and_wide_ints_and_refuses_lossy(tmp_path):
    cloud = PointCloud(np.zeros((2, 3)), attributes={"flag": np.array([True, False]), "id": np.array([5, 2**31 + 1])})
    ply.write(tmp_path / "ok.ply", cloud)
    back = ply.read(tmp_path / "ok.ply")
    assert back.attributes["flag"].tolist() == [1, 0] and back.attributes["id"].dtype == np.uint32
    lossy = PointCloud(np.zeros((1, 3)), attributes={"big": np.array([2**40])})
    with pytest.raises(InvalidDataError, match="big"):
        ply.write(tmp_path / "lossy.ply", lossy)
    assert not (tmp_path / "lossy.ply").exists()
    with pytest.raises(InvalidDataError, match="property name"):
        ply.write(tmp_path / "name.ply", PointCloud(np.zeros((1, 3)), attributes={"two words": np.zeros(1)}))
    with pytest.raises(ScanmeshError, match="single line"):
        ply.write(tmp_path / "c.ply", cloud, comments=("a\nb",))


def test_writer_comments_and_header(tmp_path):
    mesh = Mesh(np.eye(3), [[0, 1, 2]])
    ply.write(tmp_path / "m.ply", mesh, ascii=True, comments=("hello there",))
    text = (tmp_path / "m.ply").read_text()
    assert text.startswith("ply\nformat ascii 1.0\n")
    assert "comment hello there\n" in text and "property list uchar int vertex_indices\n" in text
    assert text.endswith("3 0 1 2\n")


def test_cli_reports_one_line_error(put, capsys):
    from scanmesh.cli.main import main

    path = put(encode(tiny_mesh(), "binary_big_endian")[:-3], "cut.ply")
    assert main(["info", "--no-spacing", str(path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(path) in err and "byte" in err and "Traceback" not in err


def test_range_grid_size_with_a_non_ascii_digit_is_a_format_error(tmp_path):
    # fuzz finding (issue 17): str.isdigit() accepts '¹' (latin-1 0xB9), int() does not: a ValueError traceback
    f = tmp_path / "grid_superscript_rows.ply"
    f.write_bytes(b"ply\nformat ascii 1.0\nobj_info num_cols 1\nobj_info num_rows 1\xb9\nelement vertex 1\n"
                  b"property float x\nproperty float y\nproperty float z\nelement range_grid 1\n"
                  b"property list uchar int vertex_indices\nend_header\n0 0 0\n1 0\n")
    with pytest.raises(FormatError, match="range_grid has 1 cells but obj_info says num_rows 1") as exc:
        registry_read(f)
    assert str(f) in str(exc.value) and "\n" not in str(exc.value)

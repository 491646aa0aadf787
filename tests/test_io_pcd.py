"""PCD (all three encodings, v0.5 and v0.7 headers, organized clouds) and the LZF codec behind binary_compressed."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scanmesh
from scanmesh.errors import FormatError, InvalidDataError, ScanmeshError
from scanmesh.geometry import PointCloud
from scanmesh.io import lzf

# --- LZF ---------------------------------------------------------------------------------


def lzf_oracle(data: bytes) -> bytes:
    """A plain Python LZF decoder, written from the format description, as the reference.

    Raises ``ValueError`` for a block that reads past the input or refers before the output.
    """
    out = bytearray()
    i = 0
    while i < len(data):
        ctrl = data[i]
        i += 1
        if ctrl < 32:
            if i + ctrl + 1 > len(data):
                raise ValueError("literal run past the end")
            out += data[i : i + ctrl + 1]
            i += ctrl + 1
        else:
            length = ctrl >> 5
            if length == 7:
                if i >= len(data):
                    raise ValueError("length byte past the end")
                length += data[i]
                i += 1
            if i >= len(data):
                raise ValueError("offset byte past the end")
            start = len(out) - ((ctrl & 31) << 8) - data[i] - 1
            i += 1
            if start < 0:
                raise ValueError("reference before the output")
            for k in range(length + 2):
                out.append(out[start + k])
    return bytes(out)


compressible = st.one_of(
    st.binary(max_size=3000),
    st.lists(st.sampled_from([b"a", b"ab", b"\x00" * 7, b"xyz", bytes(range(40))]), max_size=300).map(b"".join),
    st.tuples(st.binary(min_size=1, max_size=20), st.integers(1, 600)).map(lambda p: p[0] * p[1]),
)


@given(compressible)
@settings(max_examples=150, deadline=None)
def test_lzf_round_trip_and_oracle_agree(data):
    packed = lzf.compress(data)
    assert len(packed) <= len(data) + len(data) // 32 + 1
    assert lzf_oracle(packed.tobytes()) == data
    assert lzf.decompress(packed, len(data)).tobytes() == data


def test_lzf_compresses_repetition_and_reads_long_back_references():
    data = bytes(range(256)) * 64
    packed = lzf.compress(data)
    assert len(packed) < len(data) // 20
    assert lzf.decompress(packed, len(data)).tobytes() == data


@given(st.binary(max_size=200), st.integers(0, 2000), st.booleans())
@settings(max_examples=300, deadline=None)
def test_lzf_decompress_of_garbage_raises_or_matches_oracle(data, size, true_size):
    try:
        expected = lzf_oracle(data)
    except ValueError:
        expected = None
    if true_size and expected is not None:
        size = len(expected)
    try:
        out = lzf.decompress(data, size)
    except FormatError as exc:
        assert "LZF" in str(exc)
        assert expected is None or len(expected) != size  # refused only what is not a valid stream of that size
        return
    assert out.tobytes() == expected and len(expected) == size


def test_lzf_errors_name_the_byte_offset():
    with pytest.raises(FormatError, match="before the start") as exc:
        lzf.decompress(bytes([0x20, 0x05]), 10, path="f.pcd", offset=100)
    assert exc.value.offset == 100
    with pytest.raises(FormatError, match="runs past the end") as exc:
        lzf.decompress(bytes([0x00, 65, 0x05, 66]), 10, path="f.pcd", offset=100)
    assert exc.value.offset == 102
    with pytest.raises(FormatError, match="expands to 1 bytes"):
        lzf.decompress(bytes([0x00, 65]), 10)
    with pytest.raises(FormatError, match="beyond"):
        lzf.decompress(bytes([0x03, 1, 2, 3, 4]), 2)


def test_lzf_size_claim_is_checked_before_allocating():
    with pytest.raises(FormatError, match="cannot expand"):
        lzf.decompress(b"\x00" * 1024, 4_000_000_000)


# --- the real files ------------------------------------------------------------------------


@pytest.mark.parametrize("name, finite", [("capture0001.pcd", 249_647), ("capture0002.pcd", 249_931)])
def test_kinect_frames_are_organized_with_holes(shared_data, name, finite):
    cloud = scanmesh.read(shared_data / "kinect_pairwise" / name)
    assert len(cloud) == finite and cloud.grid.shape == (480, 640)
    assert int((cloud.grid >= 0).sum()) == finite
    filled = cloud.grid[cloud.grid >= 0]
    np.testing.assert_array_equal(np.sort(filled), np.arange(finite))
    assert np.all(np.diff(filled) > 0)  # points are stored in row-major pixel order
    assert cloud.metadata["encoding"] == "binary_compressed"
    np.testing.assert_allclose(cloud.viewpoint, np.diag([1.0, -1.0, -1.0, 1.0]), atol=1e-15)  # VIEWPOINT 0 0 0 0 1 0 0
    assert cloud.points[:, 2].min() > 1.5 and cloud.points[:, 2].max() < 3.2


@pytest.mark.parametrize("name, count, ymax", [("samp11-utm.pcd", 38_010, 5.40385e6), ("samp11-utm-ground.pcd", 21_786, 5.40385e6)])
def test_utm_lidar_stays_in_file_coordinates(shared_data, name, count, ymax):
    path = shared_data / "lidar_terrain" / name
    cloud = scanmesh.read(path)
    assert len(cloud) == count and cloud.grid is None and "origin" not in cloud.metadata
    assert cloud.points.dtype == np.float64
    assert cloud.bounds[0, 0] == pytest.approx(512701, abs=1) and cloud.bounds[1, 1] == pytest.approx(ymax, rel=1e-5)
    raw = _raw_float32_columns(path, count)
    np.testing.assert_array_equal(cloud.points, raw)  # float32 values, widened exactly


def _raw_float32_columns(path, count):
    """Oracle for a 3-field float32 binary_compressed file: oracle LZF, then the SoA layout."""
    data = path.read_bytes()
    start = data.index(b"DATA binary_compressed\n") + len("DATA binary_compressed\n")
    size = int(np.frombuffer(data[start : start + 4], "<u4")[0])
    raw = lzf_oracle(data[start + 8 : start + 8 + size])
    return np.frombuffer(raw, "<f4").reshape(3, count).T.astype(np.float64)


def test_pcl_bunny_ascii_files(shared_data):
    bun0 = scanmesh.read(shared_data / "pcl_bunny/bun0.pcd")
    assert len(bun0) == 397 and bun0.normals is not None and bun0.attributes["curvature"].dtype == np.float32
    assert bun0.points[0].tolist() == [0.0054215998, 0.11349, 0.040748999]  # decimal values kept exactly
    assert bun0.metadata["version"] == "0.7" and bun0.metadata["encoding"] == "ascii"
    bun4 = scanmesh.read(shared_data / "pcl_bunny/bun4.pcd")
    assert len(bun4) == 361 and bun4.viewpoint is None and bun4.metadata["version"] == ".5"
    assert bun4.bounds[0].tolist() == [-0.061512, 0.03681, -0.043472]


# --- synthetic files ------------------------------------------------------------------------


def header(fields, sizes, types, counts, width, height=1, data="ascii", extra=""):
    return (f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {sizes}\nTYPE {types}\nCOUNT {counts}\n"
            f"WIDTH {width}\nHEIGHT {height}\n{extra}POINTS {width * height}\nDATA {data}\n").encode()


def test_every_type_and_size_in_binary(tmp_path):
    codes = ["i1", "<i2", "<i4", "<i8", "u1", "<u2", "<u4", "<u8", "<f4", "<f8"]
    names = [f"a{i}" for i in range(len(codes))]
    record = np.dtype([("x", "<f8"), ("y", "<f4"), ("z", "<f4")] + list(zip(names, codes)))
    rows = np.zeros(3, dtype=record)
    rows["x"], rows["y"], rows["z"] = [1, 2, 3], [4, 5, 6], [7, 8, 9]
    for name, code in zip(names, codes):
        rows[name] = np.arange(3) * (-1 if np.dtype(code).kind in "if" else 1) + (100 if np.dtype(code).itemsize > 1 else 1)
    sizes = " ".join(str(record[i].itemsize) for i in range(len(record)))
    types = " ".join({"i": "I", "u": "U", "f": "F"}[record[i].kind] for i in range(len(record)))
    head = header("x y z " + " ".join(names), sizes, types, " ".join(["1"] * len(record)), 3, data="binary")
    path = tmp_path / "t.pcd"
    path.write_bytes(head + rows.tobytes())
    cloud = scanmesh.read(path)
    assert cloud.points.tolist() == [[1, 4, 7], [2, 5, 8], [3, 6, 9]]
    for name, code in zip(names, codes):
        assert cloud.attributes[name].dtype == np.dtype(code) and cloud.attributes[name].tolist() == rows[name].tolist()


def test_multi_element_fields_are_skipped_and_padding_ignored(tmp_path):
    text = header("x y z fpfh _", "4 4 4 4 1", "F F F F U", "1 1 1 3 1", 2)
    path = tmp_path / "f.pcd"
    path.write_bytes(text + b"0 0 0 1 2 3 0\n1 1 1 4 5 6 0\n")
    cloud = scanmesh.read(path)
    assert cloud.metadata["skipped_fields"] == ["fpfh"] and dict(cloud.attributes) == {}


@pytest.mark.parametrize("token, rgb", [("4278255360", [0, 255, 0]), ("16711680", [255, 0, 0]), ("2.3509886e-38", [255, 255, 255])])
def test_ascii_packed_rgb_as_integer_or_float_bits(tmp_path, token, rgb):
    path = tmp_path / "c.pcd"
    path.write_bytes(header("x y z rgb", "4 4 4 4", "F F F F", "1 1 1 1", 1) + f"0 0 0 {token}\n".encode())
    assert scanmesh.read(path).colors.tolist() == [rgb]


def test_rgba_and_separate_rgb_fields(tmp_path):
    path = tmp_path / "c.pcd"
    path.write_bytes(header("x y z rgba", "4 4 4 4", "F F F U", "1 1 1 1", 1) + f"0 0 0 {0x80102030}\n".encode())
    assert scanmesh.read(path).colors.tolist() == [[0x10, 0x20, 0x30, 0x80]]
    path.write_bytes(header("x y z r g b", "4 4 4 1 1 1", "F F F U U U", "1 1 1 1 1 1", 1) + b"0 0 0 9 8 7\n")
    cloud = scanmesh.read(path)
    assert cloud.colors.tolist() == [[9, 8, 7]] and dict(cloud.attributes) == {}


def test_unorganized_nan_points_follow_drop_invalid(tmp_path):
    path = tmp_path / "n.pcd"
    path.write_bytes(header("x y z", "4 4 4", "F F F", "1 1 1", 3) + b"0 0 0\nnan nan nan\n1 1 1\n")
    with pytest.raises(InvalidDataError, match="NaN"):
        scanmesh.read(path)
    assert scanmesh.read(path, drop_invalid=True).points.tolist() == [[0, 0, 0], [1, 1, 1]]


def test_organized_nan_points_are_no_returns(tmp_path):
    path = tmp_path / "o.pcd"
    path.write_bytes(header("x y z", "4 4 4", "F F F", "1 1 1", 2, 2) + b"0 0 0\nnan nan nan\n1 1 1\n2 nan 2\n")
    cloud = scanmesh.read(path)
    assert cloud.points.tolist() == [[0, 0, 0], [1, 1, 1]] and cloud.grid.tolist() == [[0, -1], [1, -1]]


@pytest.mark.parametrize(
    "data, match, where",
    [
        (b"", "no DATA line", None),
        (b"VERSION 0.7\nFIELDS x y z\n", "no DATA line", None),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nBOGUS 1\nDATA ascii\n0 0 0\n", "unknown header entry 'BOGUS'", ("line", 6)),
        (b"FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n0 0 0\n", "SIZE has 2 entries", ("line", 2)),
        (b"FIELDS x y z\nSIZE 4 4 3\nTYPE F F F\nWIDTH 1\nDATA ascii\n0 0 0\n", "TYPE F with SIZE 3", ("line", 3)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA gzip\n0 0 0\n", "DATA 'gzip'", ("line", 5)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 2\nPOINTS 3\nDATA ascii\n", "POINTS 3 but WIDTH", ("line", 6)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH -1\nDATA ascii\n", "non-negative integers", ("line", 4)),
        (b"FIELDS x y x\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n0 0 0\n", "appears twice", ("line", 1)),
        (b"FIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n0 0 0\n", "no x y z fields", None),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nVIEWPOINT 0 0 0 0 0 0 0\nDATA ascii\n0 0 0\n", "VIEWPOINT", ("line", 5)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA ascii\n0 0 0\n0 x 0\n", "'x'", ("line", 7)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA ascii\n0 0 0\n0    0\n", "2 numbers", ("line", 7)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA ascii\n0 0 0\n1 1 1\n2 2 2\n", "more rows after", ("line", 8)),
        (b"FIELDS x y z i\nSIZE 4 4 4 1\nTYPE F F F U\nWIDTH 1\nDATA ascii\n0 0 0 300\n", "not such integers", ("line", 6)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA binary\n" + b"\0" * 20, "header claims 2 points", ("offset", 0)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA binary\n" + b"\0" * 24, "after the 1 points", ("offset", 12)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA binary_compressed\n\x01", "two size words", ("offset", 0)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA binary_compressed\n"
         + np.array([100, 12], "<u4").tobytes(), "compressed size 100", ("offset", 0)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA binary_compressed\n"
         + np.array([1, 4_000_000_000], "<u4").tobytes() + b"\0", "uncompressed size 4,000,000,000", ("offset", 4)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 100000000\nDATA binary_compressed\n"
         + np.array([2, 1_200_000_000], "<u4").tobytes() + b"\0\0", "cannot expand", ("offset", 8)),
        (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA binary_compressed\n"
         + np.array([2, 12], "<u4").tobytes() + b"\x20\x00", "back reference", ("offset", 8)),
    ],
)
def test_malformed_pcd(tmp_path, data, match, where):
    path = tmp_path / "bad.pcd"
    path.write_bytes(data)
    with pytest.raises(ScanmeshError, match=match) as exc:
        scanmesh.read(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)
    if where is not None:
        kind, value = where
        if kind == "offset":  # counted from the first byte after the DATA line
            value += data.index(b"\n", data.index(b"DATA")) + 1
        assert getattr(exc.value, kind) == value


# --- writing ------------------------------------------------------------------------------------


def same_cloud(a, b):
    np.testing.assert_array_equal(a.points, b.points)
    for x, y in ((a.normals, b.normals), (a.colors, b.colors), (a.grid, b.grid)):
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)
    assert sorted(a.attributes) == sorted(b.attributes)
    for key in a.attributes:
        assert a.attributes[key].dtype == b.attributes[key].dtype
        np.testing.assert_array_equal(a.attributes[key], b.attributes[key])


ENCODINGS = [{}, {"ascii": True}, {"compressed": True}]


@pytest.mark.parametrize("options", ENCODINGS, ids=["binary", "ascii", "compressed"])
def test_round_trip_with_everything(tmp_path, options):
    rng = np.random.default_rng(7)
    n = 60
    cloud = PointCloud(
        rng.normal(size=(n, 3)) * 1e6,
        normals=rng.normal(size=(n, 3)).astype(np.float32),
        colors=rng.integers(0, 256, (n, 3)),
        attributes={"intensity": rng.integers(0, 65535, n).astype(np.uint16), "ring": rng.integers(-100, 100, n).astype(np.int8),
                    "t": rng.normal(size=n), "flag": rng.random(n) < 0.5},
        viewpoint=np.array([[0, -1, 0, 1.5], [1, 0, 0, -2], [0, 0, 1, 0.25], [0, 0, 0, 1.0]]),
    )
    path = tmp_path / "w.pcd"
    scanmesh.write(path, cloud, **options)
    back = scanmesh.read(path)
    expected = cloud.with_(attributes={**cloud.attributes, "flag": cloud.attributes["flag"].astype(np.uint8)})
    same_cloud(expected, back)
    np.testing.assert_allclose(back.viewpoint, cloud.viewpoint, atol=1e-15)
    text = path.read_bytes()[:400].decode("ascii", "replace")
    assert "SIZE 8 8 8 4 4 4 4 2 1 8 1" in text and "TYPE F F F F F F F U I F U" in text


@pytest.mark.parametrize("options", ENCODINGS, ids=["binary", "ascii", "compressed"])
def test_organized_round_trip_keeps_the_grid(shared_data, tmp_path, options):
    cloud = scanmesh.read(shared_data / "kinect_pairwise/capture0001.pcd")
    path = tmp_path / "k.pcd"
    scanmesh.write(path, cloud, **options)
    back = scanmesh.read(path)
    same_cloud(cloud, back)
    assert b"SIZE 4 4 4\n" in path.read_bytes()[:300]  # float32 coordinates stay float32


def test_rgba_written_as_unsigned(tmp_path):
    cloud = PointCloud(np.zeros((2, 3)), colors=[[1, 2, 3, 4], [250, 251, 252, 253]])
    scanmesh.write(tmp_path / "c.pcd", cloud, ascii=True)
    assert scanmesh.read(tmp_path / "c.pcd").colors.tolist() == [[1, 2, 3, 4], [250, 251, 252, 253]]


def test_write_refuses_bad_attribute_names_and_viewpoints(tmp_path):
    with pytest.raises(InvalidDataError, match="cannot be a PCD field"):
        scanmesh.write(tmp_path / "a.pcd", PointCloud(np.zeros((1, 3)), attributes={"two words": [1]}))
    with pytest.raises(InvalidDataError, match="not a rigid"):
        scanmesh.write(tmp_path / "a.pcd", PointCloud(np.zeros((1, 3)), viewpoint=np.diag([2.0, 1, 1, 1])))
    assert not (tmp_path / "a.pcd").exists()


def test_files_we_write_open_in_open3d(tmp_path):
    o3d = pytest.importorskip("open3d")
    rng = np.random.default_rng(2)
    cloud = PointCloud(rng.random((500, 3)).astype(np.float32).astype(np.float64), normals=np.tile([0.0, 0, 1], (500, 1)))
    for options in ENCODINGS:
        path = tmp_path / "o.pcd"
        scanmesh.write(path, cloud, **options)
        peer = o3d.io.read_point_cloud(str(path))
        np.testing.assert_array_equal(np.asarray(peer.points), cloud.points)
        np.testing.assert_array_equal(np.asarray(peer.normals), cloud.normals)


# --- fuzzing ------------------------------------------------------------------------------------


def _valid(encoding: str) -> bytes:
    rng = np.random.default_rng(11)
    cloud = PointCloud(rng.random((12, 3)), attributes={"i": rng.integers(0, 9, 12).astype(np.uint8)})
    import io

    from scanmesh.io.pcd import _fields, _header_text, _layout

    index, holes, w, h = _layout(cloud)
    fields = _fields("x", cloud, index, holes)
    raw = b"".join(np.ascontiguousarray(v, dtype=d).tobytes() for _, d, _, v in fields)
    body = io.BytesIO()
    if encoding == "binary_compressed":
        packed = lzf.compress(raw)
        body.write(np.array([len(packed), len(raw)], "<u4").tobytes() + packed.tobytes())
    else:
        record = np.dtype([(f"f{i}", d) for i, (_, d, _, _) in enumerate(fields)])
        rows = np.empty(len(index), dtype=record)
        for i, (_, _, _, v) in enumerate(fields):
            rows[f"f{i}"] = v
        body.write(rows.tobytes())
    return _header_text(fields, w, h, None, encoding) + body.getvalue()


def mutations(valid: bytes):
    positions = st.integers(0, len(valid) - 1)
    return st.one_of(
        st.integers(0, len(valid)).map(lambda k: valid[:k]),
        st.lists(st.tuples(positions, st.integers(0, 255)), min_size=1, max_size=8).map(lambda e: _edit(valid, e)),
        st.tuples(positions, st.binary(max_size=40)).map(lambda p: valid[: p[0]] + p[1] + valid[p[0]:]),
        st.tuples(positions, st.integers(1, 40)).map(lambda p: valid[: p[0]] + valid[p[0] + p[1]:]),
    )


def _edit(data: bytes, edits) -> bytes:
    out = bytearray(data)
    for where, value in edits:
        out[where] = value
    return bytes(out)


@pytest.mark.parametrize("encoding", ["binary", "binary_compressed"])
def test_fuzzed_files_either_read_or_raise_scanmesh_errors(tmp_path_factory, encoding):
    valid = _valid(encoding)
    folder = tmp_path_factory.mktemp("fuzz")
    assert len(scanmesh.read(_write(folder, valid))) == 12

    @given(mutations(valid))
    @settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    def check(data):
        path = _write(folder, data)
        try:
            cloud = scanmesh.read(path)
        except ScanmeshError as exc:
            assert str(path) in str(exc) and "\n" not in str(exc)
            return
        assert np.isfinite(cloud.points).all()

    check()


def _write(folder, data):
    path = folder / "f.pcd"
    path.write_bytes(data)
    return path


def _with_viewpoint(tmp_path, viewpoint: str):
    f = tmp_path / "viewpoint.pcd"
    f.write_text(f"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT {viewpoint}\n"
                 "POINTS 3\nDATA ascii\n0 0 0\n1 0 0\n0 1 0\n", encoding="utf-8")
    return f


@pytest.mark.parametrize("viewpoint", ["nan 0 0 1 0 0 0", "1_0 0 0 1 0 0 0", "0 0 0 1e400 0 0 0",
                                       "0 0 0 infinity 0 0 0"])
def test_viewpoint_numbers_are_plain_finite_decimals(tmp_path, viewpoint):
    # found with the fuzz campaign's .conf findings (issue 17): float() gave a NaN viewpoint, '1_0' as 10
    f = _with_viewpoint(tmp_path, viewpoint)
    with pytest.raises(FormatError, match="line 8: VIEWPOINT needs") as exc:
        scanmesh.read(f)
    assert str(f) in str(exc.value)


def test_viewpoint_with_a_huge_quaternion_is_its_rotation(tmp_path):
    # its squared norm overflowed: a numpy warning, then a refusal
    import warnings

    huge = repr(2.0**700)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cloud = scanmesh.read(_with_viewpoint(tmp_path, f"1 2 3 {huge} {huge} 0 0"))
    expected = scanmesh.read(_with_viewpoint(tmp_path, "1 2 3 1 1 0 0")).viewpoint
    np.testing.assert_array_equal(cloud.viewpoint, expected)

"""Text point tables (.xyz .pts .txt .csv .asc) and the exact number parser every text format uses."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import scanmesh
from scanmesh.errors import FormatError, InvalidDataError, ScanmeshError
from scanmesh.geometry import PointCloud
from scanmesh.io import text as text_kernels
from scanmesh.io.text import BAD, OK, SLOW, parse_float, parse_int


def parse_token(text: str):
    """The value ``parse_float`` gives for a whole token (slow tokens go through exact_floats)."""
    buf = np.frombuffer(text.encode(), dtype=np.uint8).copy()
    value, end, status = parse_float(buf, 0, len(buf))
    if status == BAD or end != len(buf):
        return None
    if status == SLOW:
        return float(text_kernels.exact_floats(buf, np.array([[0, end, 0]]))[0])
    return value


decimal_tokens = st.builds(
    lambda sign, whole, frac, exp: f"{sign}{whole}{'.' + frac if frac is not None else ''}{'e' + str(exp) if exp is not None else ''}",
    st.sampled_from(["", "-", "+"]),
    st.text("0123456789", min_size=1, max_size=22),
    st.none() | st.text("0123456789", min_size=0, max_size=22),
    st.none() | st.integers(-340, 340),
)


@given(decimal_tokens)
@settings(max_examples=1000, deadline=None)
def test_parse_float_equals_python_float(token):
    assert parse_token(token) == float(token) or (np.isnan(float(token)) and np.isnan(parse_token(token)))
    assert np.signbit(parse_token(token)) == np.signbit(float(token))


@given(st.floats(allow_nan=False))
@settings(max_examples=500, deadline=None)
def test_repr_of_any_double_reads_back_exactly(value):
    assert parse_token(repr(value)) == value


def test_fast_path_covers_scanner_style_numbers():
    for token in ["0.031708", "-0.0054215998", "5403547.5", "1e-05", "9007199254740992"]:
        buf = np.frombuffer(token.encode(), dtype=np.uint8).copy()
        value, end, status = parse_float(buf, 0, len(buf))
        assert status == OK and end == len(buf) and value == float(token)


@pytest.mark.parametrize("token", ["nan", "NaN", "-inf", "Infinity", "inf"])
def test_special_values(token):
    value = parse_token(token)
    assert (np.isnan(value) and np.isnan(float(token))) or value == float(token)


@pytest.mark.parametrize("token", ["", "-", ".", "e5", "1e", "1e+", "--1", "x", "na", "0x10", "1_000"])
def test_not_numbers(token):
    assert parse_token(token) is None


def test_parse_int_rejects_overflow():
    buf = np.frombuffer(b"99999999999999999999", dtype=np.uint8).copy()
    assert parse_int(buf, 0, len(buf))[2] == BAD
    buf = np.frombuffer(b"-42", dtype=np.uint8).copy()
    assert parse_int(buf, 0, len(buf))[:3] == (-42, 3, OK)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_whitespace_comments_crlf_and_blank_lines(tmp_path):
    path = write(tmp_path, "a.xyz", "# scan\r\n1 2 3\r\n\r\n 4\t5  6 # tail\r\n7 8 9")
    cloud = scanmesh.read(path)
    assert cloud.points.tolist() == [[1, 2, 3], [4, 5, 6], [7, 8, 9]]
    assert cloud.metadata["format"] == "xyz" and cloud.metadata["encoding"] == "ascii"


def test_csv_with_header_names(tmp_path):
    path = write(tmp_path, "a.csv", "X,Y,Z,Intensity,red,green,blue\n1,2,3,40,255,0,0\n4, 5, 6, 50, 0, 128, 255\n")
    cloud = scanmesh.read(path)
    assert cloud.points.tolist() == [[1, 2, 3], [4, 5, 6]]
    assert cloud.colors.tolist() == [[255, 0, 0], [0, 128, 255]]
    assert cloud.attributes["intensity"].tolist() == [40, 50]
    assert cloud.metadata["columns"] == ["x", "y", "z", "intensity", "r", "g", "b"]
    assert cloud.metadata["format"] == "csv"


def test_cloudcompare_header_and_semicolons(tmp_path):
    path = write(tmp_path, "a.txt", "//X;Y;Z;Nx;Ny;Nz\n0;0;0;0;0;1\n1;0;0;1;0;0\n")
    cloud = scanmesh.read(path)
    assert cloud.normals.tolist() == [[0, 0, 1], [1, 0, 0]]


def test_guess_normals_then_colours_then_intensity(tmp_path):
    n = np.array([[0.6, 0.8, 0.0], [0.0, 0.0, -1.0]])
    rows = [f"{i} {i} {i} {a} {b} {c} {r} {g} {bb} {s}" for i, ((a, b, c), (r, g, bb), s) in
            enumerate(zip(n, [(10, 20, 30), (255, 0, 7)], [0.5, 0.25]))]
    cloud = scanmesh.read(write(tmp_path, "a.xyz", "\n".join(rows)))
    np.testing.assert_array_equal(cloud.normals, n)
    assert cloud.colors.tolist() == [[10, 20, 30], [255, 0, 7]]
    assert cloud.attributes["intensity"].tolist() == [0.5, 0.25]
    assert cloud.metadata["columns"] == ["x", "y", "z", "nx", "ny", "nz", "r", "g", "b", "intensity"]


def test_guess_colours_before_normals_and_float_colours(tmp_path):
    cloud = scanmesh.read(write(tmp_path, "a.asc", "0 0 0 1.0 0.5 0.0 0 0 1\n1 1 1 0.2 0.2 0.2 1 0 0\n"))
    assert cloud.colors.tolist() == [[255, 128, 0], [51, 51, 51]]
    assert cloud.normals.tolist() == [[0, 0, 1], [1, 0, 0]]


def test_six_columns_that_are_neither_become_attributes(tmp_path):
    cloud = scanmesh.read(write(tmp_path, "a.xyz", "0 0 0 -5 300 2\n1 1 1 7 8 9\n"))
    assert cloud.normals is None and cloud.colors is None
    assert sorted(cloud.attributes) == ["intensity", "scalar_1", "scalar_2"]


def test_pts_count_line_and_leica_columns(tmp_path):
    cloud = scanmesh.read(write(tmp_path, "a.pts", "2\n0 0 0 -120 10 20 30\n1 1 1 300 40 50 60\n"))
    assert len(cloud) == 2 and cloud.attributes["intensity"].tolist() == [-120, 300]
    assert cloud.colors.tolist() == [[10, 20, 30], [40, 50, 60]]


@pytest.mark.parametrize("text, match", [("3\n0 0 0\n1 1 1\n", "header claims 3 point rows"), ("1\n0 0 0\n1 1 1\n", "more rows follow")])
def test_pts_lying_count(tmp_path, text, match):
    with pytest.raises(FormatError, match=match):
        scanmesh.read(write(tmp_path, "a.pts", text))


def test_columns_option_overrides_the_guess(tmp_path):
    path = write(tmp_path, "a.xyz", "0.1 7 1 2 3\n0.2 8 4 5 6\n")
    cloud = scanmesh.read(path, columns=["time", "id", "x", "y", "z"])
    assert cloud.points.tolist() == [[1, 2, 3], [4, 5, 6]]
    assert cloud.attributes["id"].tolist() == [7, 8]
    with pytest.raises(FormatError, match="3 column names for rows of 5"):
        scanmesh.read(path, columns=["x", "y", "z"])
    with pytest.raises(FormatError, match="no x column"):
        scanmesh.read(path, columns=["a", "b", "c", "y", "z"])


def test_nan_rows_raise_unless_dropped(tmp_path):
    path = write(tmp_path, "a.xyz", "0 0 0\nnan 1 1\n2 2 2\n")
    with pytest.raises(InvalidDataError, match="NaN"):
        scanmesh.read(path)
    cloud = scanmesh.read(path, drop_invalid=True)
    assert cloud.points.tolist() == [[0, 0, 0], [2, 2, 2]] and cloud.metadata["kept"].tolist() == [0, 2]


@pytest.mark.parametrize(
    "text, error, match, line",
    [
        ("1 2 3\n4 5\n", FormatError, "2 numbers", 2),
        ("1 2 3\n4 five 6\n", FormatError, "'five'", 2),
        ("1 2 3x\n", FormatError, "'3x'", 1),
        ("1,,3\n", FormatError, "expected a number", 1),
        ("1 2\n3 4\n", FormatError, "need at least x y z", 1),
        ("", FormatError, "no data lines", None),
        ("# only a comment\n\n", FormatError, "no data lines", None),
        ("x y z\n", InvalidDataError, "no points", None),
    ],
)
def test_malformed_tables(tmp_path, text, error, match, line):
    path = write(tmp_path, "bad.xyz", text)
    with pytest.raises(error, match=match) as exc:
        scanmesh.read(path)
    assert str(path) in str(exc.value) and exc.value.line == line


@given(st.lists(st.tuples(*[st.floats(allow_nan=False, allow_infinity=False)] * 3), min_size=1, max_size=30),
       st.booleans())
@settings(max_examples=100, deadline=None)
def test_write_read_round_trip_is_exact(tmp_path_factory, rows, with_normals):
    points = np.array(rows)
    normals = np.tile([0.0, 0.6, 0.8], (len(points), 1)) if with_normals else None
    path = tmp_path_factory.mktemp("xyz") / "a.xyz"
    scanmesh.write(path, PointCloud(points, normals=normals))
    back = scanmesh.read(path)
    np.testing.assert_array_equal(back.points, points)
    assert (back.normals is None) == (normals is None)
    if normals is not None:
        np.testing.assert_array_equal(back.normals, normals)


def test_write_with_colours_reads_back(tmp_path):
    rng = np.random.default_rng(3)
    cloud = PointCloud(rng.normal(size=(40, 3)), colors=rng.integers(0, 256, (40, 3)))
    scanmesh.write(tmp_path / "c.xyz", cloud)
    back = scanmesh.read(tmp_path / "c.xyz")
    np.testing.assert_array_equal(back.points, cloud.points)
    np.testing.assert_array_equal(back.colors, cloud.colors)


def test_first_line_of_separators_only_is_one_error_not_index_error(tmp_path):
    # Found by the randomised reader test: a .pts whose first line is ";" raised IndexError.
    path = tmp_path / "semicolon.pts"
    path.write_bytes(b";\n")
    with pytest.raises(ScanmeshError) as info:
        scanmesh.read(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("text, line", [(b";\n0 0 0\n1 1 1\n", 1), (b"0 0 0\n;\n1 1 1\n", 2), (b",,\n0,0,0\n", 1),
                                        (b"# c\n\n ; \n1 2 3\n", 3)])
def test_a_row_of_separators_only_is_named_by_its_line_first_or_not(tmp_path, text, line):
    # issue 17: a first row ';' said "the file holds no points", a later one "line 2: expected a number, got ';'"
    path = tmp_path / "separators_only_row.pts"
    path.write_bytes(text)
    with pytest.raises(ScanmeshError, match=f"line {line}: expected a number, got '[;,]+'") as info:
        scanmesh.read(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("ext", [".xyz", ".pts", ".csv"])
def test_blank_and_comment_lines_before_the_first_row_are_counted_once(tmp_path, ext):
    # the table was parsed from byte 0 but numbered from the first row's line: "\n\n0 0 0\n;\n" said line 6, not 4
    path = tmp_path / f"leading_blank_lines{ext}"
    path.write_bytes(b"# comment\n\n0 0 0\n;\n" if ext != ".csv" else b"\n\n0,0,0\n1,x,2\n")
    with pytest.raises(ScanmeshError, match="line 4: expected a number"):
        scanmesh.read(path)
    path.write_bytes(b"\n\nx y z\n1 2 3\n;\n" if ext != ".csv" else b"\n\nx,y,z\n1,2,3\n,\n")
    with pytest.raises(ScanmeshError, match="line 5: expected a number"):
        scanmesh.read(path)


@pytest.mark.parametrize("ext", [".xyz", ".pts"])
def test_old_mac_line_ends_are_refused_not_misread(tmp_path, ext):
    # a lone CR was a blank to the table parser: "0 0 0\r1 0 0\r0 1 0\r" read as one point with 6 attributes,
    # "3\r0 0 0\r..." as one point (3, 0, 0)
    path = tmp_path / f"cr_line_ends{ext}"
    path.write_bytes(b"3\r0 0 0\r1 0 0\r0 1 0\r" if ext == ".pts" else b"0 0 0\r1 0 0\r0 1 0\r")
    with pytest.raises(ScanmeshError, match="line 1: a carriage return without a line feed"):
        scanmesh.read(path)
    path.write_bytes(b"0 0 0\r\n1 0 0\r\n0 1 0\r")  # CRLF, and a CR at the very end
    assert len(scanmesh.read(path)) == 3

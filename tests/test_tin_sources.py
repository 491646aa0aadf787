"""scanmesh.tiled_tin.sources: every kind read by range agrees bit for bit with the in-core reader;
counts, CRS, pickling, and one clear error for each kind of bad input."""

import os
import pickle
import sys

import numpy as np
import pytest

import scanmesh
from scanmesh.errors import FormatError, InvalidDataError, MissingDependencyError, ScanmeshError, UnsupportedFormatError
from scanmesh.geometry import PointCloud
from scanmesh.tiled_tin import sources
from scanmesh.tiled_tin.sources import open_sources

laspy = pytest.importorskip("laspy", reason="laspy (extra scanmesh[las]) is not installed")
lazrs = pytest.importorskip("lazrs", reason="lazrs (extra scanmesh[las]) is not installed")

N = 5003  # rows of the text and binary files: not a multiple of any index step
N_LAZ = 120_000  # three LAZ chunks of laspy's 50,000 points: 50,000, 50,000, 20,000
VARIABLE = (3000, 17, 4000, 2983)  # the chunks of a LAZ with variable-size chunks, as COPC writes


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype == np.float64 and np.array_equal(a.view(np.uint64), b.view(np.uint64))


def utm_points(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(512000, 513000, n), rng.uniform(5403000, 5404000, n), rng.uniform(-30, 400, n)])


def las_data(n: int, *, point_format: int = 3, version: str = "1.2", seed: int = 1):
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.scales = [0.001, 0.001, 0.01]
    header.offsets = [512000.0, 5403000.0, 0.0]
    data = laspy.LasData(header)
    xyz = utm_points(n, seed)
    data.x, data.y, data.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    return data


def write_variable_chunks(path, data, sizes) -> None:
    """A LAZ with variable-size chunks of ``sizes`` points (the chunking of COPC files), through
    laspy's writer with lazrs told to use variable chunks."""
    from laspy._compression import lazrsbackend

    original = lazrsbackend.LazrsPointWriter.__init__

    def variable(self, dest, point_format, parallel):
        original(self, dest, point_format, parallel)
        self.vlr = lazrs.LazVlr.new_for_compression(point_format.id, point_format.num_extra_bytes, True)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(lazrsbackend.LazrsPointWriter, "__init__", variable)
        with laspy.open(path, mode="w", header=data.header, laz_backend=laspy.LazBackend.Lazrs) as writer:
            at = 0
            for size in sizes:
                if at:
                    writer.point_writer.compressor.finish_current_chunk()
                writer.write_points(data.points[at:at + size])
                at += size


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Every kind and encoding, written by scanmesh's writers (LAS/LAZ by laspy), indexed with
    tiny text blocks and index so that text reads cross index entries and block ends."""
    folder = tmp_path_factory.mktemp("sources")
    cloud = PointCloud(utm_points(N, 0))
    paths = {}
    for name, options in (("le.ply", {}), ("be.ply", {"big_endian": True}), ("ascii.ply", {"ascii": True}),
                          ("table.xyz", {}), ("binary.pcd", {}), ("ascii.pcd", {"ascii": True}),
                          ("compressed.pcd", {"compressed": True})):
        paths[name] = folder / name
        scanmesh.write(paths[name], cloud, **options)
    for name, data in (("plain.las", las_data(N)), ("fixed.laz", las_data(N_LAZ)),
                       ("layered.laz", las_data(N_LAZ, point_format=6, version="1.4"))):
        paths[name] = folder / name
        data.write(paths[name])
    paths["copc_like.laz"] = folder / "copc_like.laz"
    write_variable_chunks(paths["copc_like.laz"], las_data(sum(VARIABLE), point_format=6, version="1.4"), VARIABLE)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sources, "INDEX_ROWS", 8)
        mp.setattr(sources, "_BLOCK", 4096)
        opened = dict(zip(paths, open_sources(list(paths.values()))))
    return paths, opened


KINDS = {"le.ply": "ply", "be.ply": "ply", "ascii.ply": "ply", "table.xyz": "xyz", "binary.pcd": "pcd",
         "ascii.pcd": "pcd", "compressed.pcd": "pcd", "plain.las": "las", "fixed.laz": "las", "layered.laz": "las",
         "copc_like.laz": "las"}


def boundaries(source) -> list[int]:
    """Points where the source's reading changes step: text index entries, LAZ chunks."""
    layout = source._layout
    if isinstance(layout, sources._Text):
        return [layout.every * k for k in range(len(layout.index))]
    if isinstance(layout, sources._Laz):
        return layout.table[:, 0].tolist()
    return [0, source.count]


@pytest.mark.parametrize("name", list(KINDS))
def test_ranges_agree_bit_for_bit_with_the_in_core_reader(files, name):
    paths, opened = files
    source = opened[name]
    expected = scanmesh.read(paths[name]).points
    assert source.kind == KINDS[name] and source.count == len(expected)
    n = source.count
    ranges = [(0, 1), (0, n), (n - 1, 1), (n // 3, n // 3)]
    for edge in boundaries(source)[1:-1]:
        ranges += [(edge - 1, 2), (edge, 1), (edge - 1, 1), (max(edge - 300, 0), 600)]
    for start, count in ranges:
        assert same_bits(source.read(start, count), expected[start:start + count]), (name, start, count)


@pytest.mark.parametrize("name", ["ascii.ply", "table.xyz", "fixed.laz", "copc_like.laz", "le.ply"])
def test_consecutive_ranges_with_a_partial_last_one_rebuild_the_file(files, name):
    paths, opened = files
    source = opened[name]
    step = 1777 if source.count < 20_000 else 33_333
    parts = [source.read(start, min(step, source.count - start)) for start in range(0, source.count, step)]
    assert len(parts[-1]) == source.count % step
    assert same_bits(np.concatenate(parts), scanmesh.read(paths[name]).points)


def test_the_text_index_stays_within_its_size(files):
    _, opened = files
    for name in ("ascii.ply", "table.xyz", "ascii.pcd"):
        layout = opened[name]._layout
        assert len(layout.index) <= 8 + 1 and layout.every * (len(layout.index) - 2) < N <= layout.every * (len(layout.index) - 1)
        assert layout.index[-1, 1] > layout.index[0, 1]  # line numbers


def test_las_header_fields(files):
    paths, opened = files
    header = laspy.read(paths["plain.las"]).header
    source = opened["plain.las"]
    assert source.bounds == (header.mins[0], header.mins[1], header.maxs[0], header.maxs[1])
    assert source.crs is None and opened["le.ply"].crs is None and opened["le.ply"].bounds is None


def test_sources_whose_reads_decode_say_so(files):
    """LAZ, text and binary_compressed PCD decode (a run keeps what it read of them); binary
    records and arrays are read where they lie."""
    from scanmesh.tiled_tin.array_source import ArraySource

    _, opened = files
    decoding = {name for name, source in opened.items() if source.decoding}
    assert decoding == {"ascii.ply", "table.xyz", "ascii.pcd", "compressed.pcd", "fixed.laz", "layered.laz", "copc_like.laz"}
    assert not ArraySource(np.zeros((3, 2))).decoding


@pytest.mark.parametrize("name", list(KINDS))
def test_a_source_pickles_small_and_reads_the_same_after(files, name):
    _, opened = files
    source = opened[name]
    blob = pickle.dumps(source)
    assert len(blob) < 4096  # index and chunk tables of a few entries here; 2049 text entries at most
    back = pickle.loads(blob)
    assert back == source and back.path == source.path
    assert same_bits(back.read(11, 1000), source.read(11, 1000))


def test_paths_are_absolute_and_order_is_kept(files, monkeypatch):
    paths, _ = files
    monkeypatch.chdir(paths["le.ply"].parent)
    opened = open_sources(["table.xyz", "le.ply"])
    assert [s.kind for s in opened] == ["xyz", "ply"]
    assert os.path.isabs(opened[0].path) and os.path.samefile(opened[0].path, paths["table.xyz"])
    assert open_sources(paths["le.ply"])[0].count == N  # one path


def test_a_range_outside_the_file_is_an_index_error(files):
    _, opened = files
    source = opened["le.ply"]
    assert source.read(N, 0).shape == (0, 3)
    for start, count in ((N - 1, 2), (-1, 1), (0, -1)):
        with pytest.raises(IndexError, match="outside 0 to 5,002"):
            source.read(start, count)


# --- text tables as scanmesh.io.xyz reads them ---------------------------------------------------


def test_column_names_comments_commas_and_pts_counts(tmp_path):
    (tmp_path / "named.csv").write_text("# survey\nz,y,x,i\n\n3,2,1,9\n# gap\n6,5,4,9\n9,8,7.5,9\n")
    (tmp_path / "counted.pts").write_text("3\n1 2 3 7\n4 5 6 7\n7 8 9 7\n")
    (tmp_path / "crlf.txt").write_bytes(b"1 2 3\r\n4 5 6\r\n")
    (tmp_path / "unended.xyz").write_bytes(b"1 2 3\n4 5 6")
    for name in ("named.csv", "counted.pts", "crlf.txt", "unended.xyz"):
        (source,) = open_sources([tmp_path / name])
        expected = scanmesh.read(tmp_path / name).points
        assert source.count == len(expected) and same_bits(source.read(0, source.count), expected), name
    assert open_sources([tmp_path / "named.csv"])[0].read(2, 1).tolist() == [[7.5, 8.0, 9.0]]


def test_a_bad_row_is_found_by_the_read_that_reaches_it(tmp_path):
    rows = [f"{k} {k} {k}" for k in range(100)]
    rows[70] = "70 70 seventy"
    (tmp_path / "bad.xyz").write_text("\n".join(rows) + "\n")
    (source,) = open_sources([tmp_path / "bad.xyz"])
    assert source.read(0, 70)[-1].tolist() == [69.0, 69.0, 69.0]
    with pytest.raises(FormatError, match=r"bad.xyz: line 71: expected a number, got 'seventy'"):
        source.read(60, 20)


def test_pts_count_line_disagreeing_and_old_mac_line_ends(tmp_path, monkeypatch):
    (tmp_path / "short.pts").write_text("4\n1 2 3\n4 5 6\n7 8 9\n")
    with pytest.raises(FormatError, match="the count line says 4 points but the file holds 3 rows"):
        open_sources([tmp_path / "short.pts"])
    (tmp_path / "mac.xyz").write_bytes(b"1 2 3\r4 5 6\r")
    with pytest.raises(FormatError, match="carriage return without a line feed"):
        open_sources([tmp_path / "mac.xyz"])
    (tmp_path / "long_mac.xyz").write_bytes(b"1 2 3\r" * 100)
    monkeypatch.setattr(sources, "_BLOCK", 64)
    monkeypatch.setattr(sources, "_LINE", 256)
    with pytest.raises(FormatError, match=r"bytes with carriage returns but no line feeds"):
        open_sources([tmp_path / "long_mac.xyz"])


def test_ply_with_an_element_before_the_vertices(tmp_path):
    header = ("ply\nformat {} 1.0\nelement camera 2\nproperty float view\nproperty list uchar int ids\n"
              "element vertex 3\nproperty double x\nproperty float y\nproperty uchar z\nend_header\n")
    (tmp_path / "ascii.ply").write_text(header.format("ascii") + "0.5 2 7 8\n1.5 0\n1.25 2 3\n4 5 6\n7 8 9\n")
    camera = np.array([0.5], "<f4").tobytes() + b"\x02" + np.array([7, 8], "<i4").tobytes()
    camera += np.array([1.5], "<f4").tobytes() + b"\x00"
    rows = np.array([(1.25, 2, 3), (4, 5, 6), (7, 8, 9)], [("x", "<f8"), ("y", "<f4"), ("z", "u1")]).tobytes()
    (tmp_path / "binary.ply").write_bytes(header.format("binary_little_endian").encode() + camera + rows)
    for name in ("ascii.ply", "binary.ply"):
        (source,) = open_sources([tmp_path / name])
        assert source.read(0, 3).tolist() == [[1.25, 2, 3], [4, 5, 6], [7, 8, 9]]
        assert same_bits(source.read(1, 2), scanmesh.read(tmp_path / name).points[1:])


# --- bad input -------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".las", ".laz", ".ply", ".xyz", ".pcd"])
def test_an_empty_file_holds_no_points(tmp_path, suffix):
    (tmp_path / f"empty{suffix}").write_bytes(b"")
    with pytest.raises(InvalidDataError, match="empty: no points"):
        open_sources([tmp_path / f"empty{suffix}"])


def test_files_of_zero_points(tmp_path):
    las_data(0).write(tmp_path / "none.las")
    (tmp_path / "none.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                                       "property float y\nproperty float z\nend_header\n")
    (tmp_path / "none.xyz").write_text("# nothing but a comment\n\n")
    (tmp_path / "header_only.xyz").write_text("x y z\n")
    (tmp_path / "none.pcd").write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                                       "WIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA ascii\n")
    for name in ("none.las", "none.ply", "none.xyz", "header_only.xyz", "none.pcd"):
        with pytest.raises(InvalidDataError, match="no points"):
            open_sources([tmp_path / name])


def test_a_file_that_is_not_what_its_suffix_says(files, tmp_path):
    paths, _ = files
    cases = {"ply.las": (paths["le.ply"], "not a LAS file"), "las.ply": (paths["plain.las"], "not a PLY file"),
             "las.xyz": (paths["plain.las"], "binary data"), "xyz.pcd": (paths["table.xyz"], "line 1: unknown header entry")}
    for name, (source, message) in cases.items():
        (tmp_path / name).write_bytes(source.read_bytes())
        with pytest.raises(FormatError, match=message):
            open_sources([tmp_path / name])


def test_unknown_and_unreadable_suffixes(tmp_path):
    (tmp_path / "a.foo").write_text("1 2 3\n")
    with pytest.raises(UnsupportedFormatError, match=r"unknown file extension '\.foo'"):
        open_sources([tmp_path / "a.foo"])
    scanmesh.write(tmp_path / "m.obj", PointCloud(utm_points(5, 1)))
    with pytest.raises(UnsupportedFormatError, match=r"cannot read \.obj files by range"):
        open_sources([tmp_path / "m.obj"])


def test_missing_file_nothing_given_and_a_file_given_twice(files, tmp_path):
    paths, _ = files
    with pytest.raises(ScanmeshError, match=r"nope\.laz: no such file"):
        open_sources([paths["le.ply"], tmp_path / "nope.laz"])
    with pytest.raises(ScanmeshError, match="no input files"):
        open_sources([])
    with pytest.raises(InvalidDataError, match="given twice"):
        open_sources([paths["le.ply"], paths["le.ply"].parent / "." / "le.ply"])


def test_nan_and_inf_are_found_at_read_naming_the_point(files, tmp_path):
    paths, opened = files
    raw = bytearray(paths["le.ply"].read_bytes())
    body = raw.index(b"end_header\n") + len(b"end_header\n")
    stride = opened["le.ply"]._layout.stride
    raw[body + 1234 * stride + 8:body + 1234 * stride + 16] = np.array([np.nan]).tobytes()  # y of point 1234
    (tmp_path / "nan.ply").write_bytes(bytes(raw))
    (source,) = open_sources([tmp_path / "nan.ply"])
    assert np.isfinite(source.read(0, 1234)).all()
    with pytest.raises(InvalidDataError, match=r"nan.ply: point 1,234 has NaN or Inf coordinates"):
        source.read(1000, 500)
    (tmp_path / "inf.xyz").write_text("1 2 3\n4 inf 6\n")
    with pytest.raises(InvalidDataError, match="point 1 has NaN or Inf"):
        open_sources([tmp_path / "inf.xyz"])[0].read(0, 2)


def test_uncompressed_las_whose_header_claims_more_points_than_the_file_holds(files, tmp_path):
    paths, _ = files
    raw = paths["plain.las"].read_bytes()
    (tmp_path / "short.las").write_bytes(raw[:-340])
    with pytest.raises(FormatError, match="header claims 5,003 points of 34 bytes"):
        open_sources([tmp_path / "short.las"])


@pytest.mark.parametrize("name", ["fixed.laz", "layered.laz"])
def test_laz_whose_header_lies_about_its_count(files, tmp_path, name):
    paths, _ = files
    raw = bytearray(paths[name].read_bytes())
    raw[107:111] = (N_LAZ + 10).to_bytes(4, "little")
    if raw[25] >= 4:
        raw[247:255] = (N_LAZ + 10).to_bytes(8, "little")
    (tmp_path / name).write_bytes(bytes(raw))
    (source,) = open_sources([tmp_path / name])  # within the last chunk's room: found when read
    assert source.count == N_LAZ + 10
    assert same_bits(source.read(0, 1000), scanmesh.read(paths[name]).points[:1000])
    with pytest.raises(FormatError, match="header claims 120,010 points but the file holds only 120,000"):
        source.read(N_LAZ - 5, 10)


def test_binary_compressed_pcd_beyond_the_limit(files, monkeypatch):
    paths, _ = files
    monkeypatch.setattr(sources, "MAX_COMPRESSED_POINTS", N - 1)
    with pytest.raises(UnsupportedFormatError, match="binary_compressed PCD of 5,003 points"):
        open_sources([paths["compressed.pcd"]])


def test_truncated_binary_ply_and_pcd(files, tmp_path):
    paths, _ = files
    for name in ("le.ply", "binary.pcd"):
        (tmp_path / name).write_bytes(paths[name].read_bytes()[:-30])
        with pytest.raises(FormatError, match="header claims 5,003"):
            open_sources([tmp_path / name])


# --- CRS ---------------------------------------------------------------------------------------


def with_wkt(path, wkt: str) -> None:
    data = las_data(10, point_format=6, version="1.4")
    data.header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(wkt))
    data.write(path)


def test_a_las_crs_without_pyproj_is_a_missing_dependency(tmp_path, monkeypatch):
    with_wkt(tmp_path / "w.las", 'PROJCS["WGS 84 / UTM zone 32N",AUTHORITY["EPSG","32632"]]')
    monkeypatch.setitem(sys.modules, "pyproj", None)
    with pytest.raises(MissingDependencyError, match=r"w\.las: the file has a CRS, and reading it needs pyproj"):
        open_sources([tmp_path / "w.las"])


@pytest.fixture
def pyproj():
    return pytest.importorskip("pyproj", reason="pyproj (for LAS CRSs) is not installed")


def crs_file(path, pyproj, epsg: int, *, version: str = "1.2"):
    data = las_data(10, point_format=3 if version == "1.2" else 6, version=version)
    data.header.add_crs(pyproj.CRS.from_epsg(epsg))
    data.write(path)
    return path


def test_crs_round_trip_and_one_crs_written_two_ways(tmp_path, pyproj):
    a = crs_file(tmp_path / "a.laz", pyproj, 32632)  # GeoTIFF keys
    b = crs_file(tmp_path / "b.las", pyproj, 32632, version="1.4")  # OGC WKT
    opened = open_sources([a, b])
    assert [pyproj.CRS.from_wkt(s.crs).to_epsg() for s in opened] == [32632, 32632]
    assert pyproj.CRS.from_wkt(opened[0].crs) == pyproj.CRS.from_epsg(32632)


def test_mixed_crs_are_refused(tmp_path, pyproj, monkeypatch):
    monkeypatch.chdir(tmp_path)
    crs_file(tmp_path / "a.laz", pyproj, 32632)
    crs_file(tmp_path / "b.laz", pyproj, 25832)
    las_data(10).write(tmp_path / "c.las")
    with pytest.raises(InvalidDataError, match=r"^a\.laz is EPSG:32632 but b\.laz is EPSG:25832 \(reproject them to one CRS first\)$"):
        open_sources(["a.laz", "b.laz"])
    with pytest.raises(InvalidDataError, match=r"a\.laz is EPSG:32632 but c\.las has no CRS"):
        open_sources(["c.las", "a.laz"])
    assert open_sources(["c.las"])[0].crs is None


# --- the shared real data ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["lidar_terrain/samp11-utm.pcd", "pcl_bunny/bun0.pcd", "horse/horse.ply",
                                  "bunny/reconstruction/bun_zipper_res2.ply", "igea/igea.ply"])
def test_shared_files_agree_with_the_in_core_reader(shared_data, name):
    (source,) = open_sources([shared_data / name])
    expected = scanmesh.read(shared_data / name).points
    assert source.count == len(expected)
    step = max(len(expected) // 7, 1)
    parts = [source.read(start, min(step, source.count - start)) for start in range(0, source.count, step)]
    assert same_bits(np.concatenate(parts), expected)


def test_an_organized_depth_frame_has_nan_pixels(shared_data):
    (source,) = open_sources([shared_data / "kinect_pairwise/capture0001.pcd"])
    assert source.count == 640 * 480
    with pytest.raises(InvalidDataError, match=r"capture0001.pcd: point \d[\d,]* has NaN or Inf coordinates"):
        source.read(0, source.count)

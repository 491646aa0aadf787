"""LAS / LAZ through laspy: scaled coordinates, attributes, colours, errors, and the missing-extra message."""

import sys

import numpy as np
import pytest

import scanmesh
from scanmesh.errors import FormatError, MissingDependencyError

laspy = pytest.importorskip("laspy", reason="laspy (extra scanmesh[las]) is not installed")

N = 500


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A small LAS and LAZ pair at UTM-like coordinates, and the values written into them."""
    rng = np.random.default_rng(4)
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = [0.001, 0.001, 0.01]
    header.offsets = [512000.0, 5403000.0, 0.0]
    data = laspy.LasData(header)
    data.x = rng.uniform(512700, 512835, N)
    data.y = rng.uniform(5403550, 5403850, N)
    data.z = rng.uniform(295, 404, N)
    data.intensity = rng.integers(0, 65535, N)
    data.classification = rng.integers(0, 12, N)
    data.return_number = rng.integers(1, 4, N)
    data.red, data.green, data.blue = (rng.integers(0, 65536, N) for _ in range(3))
    folder = tmp_path_factory.mktemp("las")
    paths = {}
    for ext in ("las", "laz"):
        paths[ext] = folder / f"sample.{ext}"
        data.write(paths[ext])
    return paths, data


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_points_are_scaled_integers_in_float64(written, ext):
    paths, data = written
    cloud = scanmesh.read(paths[ext])
    assert len(cloud) == N and cloud.points.dtype == np.float64
    expected = np.stack([np.asarray(data.X) * 0.001 + 512000.0, np.asarray(data.Y) * 0.001 + 5403000.0,
                         np.asarray(data.Z) * 0.01 + 0.0], axis=1)
    np.testing.assert_array_equal(cloud.points, expected)
    assert cloud.metadata["format"] == ext and cloud.metadata["encoding"] == ("laz" if ext == "laz" else "binary")
    assert cloud.metadata["scales"] == [0.001, 0.001, 0.01] and cloud.metadata["point_format"] == 3
    assert "origin" not in cloud.metadata


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_attributes_and_colours(written, ext):
    paths, data = written
    cloud = scanmesh.read(paths[ext])
    for name in ("intensity", "classification", "return_number"):
        np.testing.assert_array_equal(cloud.attributes[name], np.asarray(data[name]))
    red = np.asarray(data.red).astype(np.int64)
    np.testing.assert_array_equal(cloud.colors[:, 0], np.round(red * 255 / 65535).astype(np.uint8))
    assert cloud.colors.dtype == np.uint8 and cloud.colors.shape == (N, 3)


def test_eight_bit_values_in_sixteen_bit_fields_are_kept(tmp_path):
    header = laspy.LasHeader(point_format=2, version="1.2")
    data = laspy.LasData(header)
    data.x, data.y, data.z = [0.0, 1.0], [0.0, 1.0], [0.0, 1.0]
    data.red, data.green, data.blue = [255, 10], [0, 20], [7, 30]
    data.write(tmp_path / "c.las")
    assert scanmesh.read(tmp_path / "c.las").colors.tolist() == [[255, 0, 7], [10, 20, 30]]


def test_truncated_and_garbage_files(written, tmp_path):
    paths, _ = written
    raw = paths["las"].read_bytes()
    (tmp_path / "t.las").write_bytes(raw[:-100])
    with pytest.raises(FormatError, match="header claims 500 points") as exc:
        scanmesh.read(tmp_path / "t.las")
    assert "truncated" in str(exc.value)
    raw = paths["laz"].read_bytes()
    (tmp_path / "t.laz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FormatError, match=r"LAZ (chunk table|point data cannot be decompressed)"):
        scanmesh.read(tmp_path / "t.laz")
    (tmp_path / "g.las").write_bytes(b"not a las file at all" * 20)
    with pytest.raises(FormatError, match="LASF signature"):
        scanmesh.read(tmp_path / "g.las")
    (tmp_path / "h.las").write_bytes(b"LASF" + b"\0" * 50)
    with pytest.raises(FormatError, match="header truncated"):
        scanmesh.read(tmp_path / "h.las")


def test_missing_laspy_names_the_extra(written, monkeypatch):
    paths, _ = written
    monkeypatch.setitem(sys.modules, "laspy", None)  # makes "import laspy" fail
    with pytest.raises(MissingDependencyError, match="laspy") as exc:
        scanmesh.read(paths["las"])
    assert "pip install scanmesh[las]" in str(exc.value) and str(paths["las"]) in str(exc.value)


# --- damaged LAS/LAZ headers and chunk tables (found by the reader fuzz run, issue 17) ---------------------
# Each was an abort of the whole process (lazrs: "memory allocation of 30891082272 bytes failed",
# exit 134), a hang or a MemoryError; each must be one FormatError naming the file. The reads run in a
# child process so that a regression shows as a failed test, not as pytest itself aborting.

def _bun_like_laz(tmp_path, *, chunk_size=None):
    """A 361-point LAZ (bun4-sized) written by laspy; with ``chunk_size``, re-compressed in chunks of that many points."""
    import io
    import struct

    lazrs = pytest.importorskip("lazrs")
    rng = np.random.default_rng(361)
    las = laspy.create(point_format=0, file_version="1.2")
    las.x, las.y, las.z = (rng.uniform(-0.06, 0.09, 361) for _ in range(3))
    buffer = io.BytesIO()
    las.write(buffer, do_compress=True)
    data = bytearray(buffer.getvalue())
    offset = struct.unpack_from("<I", data, 96)[0]
    if chunk_size is not None:
        record = bytearray(lazrs.LazVlr.new_for_compression(0, 0).record_data())
        at = data.find(bytes(record[:12]))
        struct.pack_into("<I", record, 12, chunk_size)
        data[at:at + len(record)] = record
        points = bytearray(lazrs.compress_points(lazrs.LazVlr(bytes(record)), np.asarray(las.points.array).tobytes(), False))
        struct.pack_into("<q", points, 0, struct.unpack_from("<q", points, 0)[0] + offset)
        data[offset:] = points
    table = struct.unpack_from("<q", data, offset)[0]
    return data, offset, table


def _vlr_at(data):
    return bytes(data).find(b"laszip encoded") - 2 + 54  # the laszip VLR's record (after its 54-byte header)


def _damaged_files(tmp_path):
    import struct

    files = {}

    def put(name, data):
        files[name] = tmp_path / name
        files[name].write_bytes(bytes(data))

    base, offset, table = _bun_like_laz(tmp_path)
    d = bytearray(base)
    struct.pack_into("<I", d, table + 4, 0xFFFFFFF0)  # chunk count: lazrs reserved 16 bytes a chunk (64 GB)
    put("laz_chunk_count_4e9.laz", d)
    d = bytearray(base)
    struct.pack_into("<q", d, offset, offset + 40)  # chunk table offset into the compressed points
    put("laz_chunk_table_offset_into_points.laz", d)
    d = bytearray(base)
    struct.pack_into("<I", d, _vlr_at(d) + 12, 0xFFFFFFFE)  # chunk size: lazrs sized a buffer by it (80 GB)
    put("laz_chunk_size_4e9.laz", d)
    d = bytearray(base)
    d[table + 8:table + 12] = b"\xff\xff\xff\x7f"  # the coded entries: a chunk of ~2 GB
    put("laz_chunk_bytes_garbage.laz", d)
    d = bytearray(base)
    struct.pack_into("<I", d, 107, 4_000_000_000)  # more points than the chunks can hold
    put("laz_count_beyond_chunks.laz", d)
    many, _, _ = _bun_like_laz(tmp_path, chunk_size=50)
    d = bytearray(many)
    struct.pack_into("<I", d, 100, 0xFFFFFFFF)  # VLR count: laspy looped over 4e9 VLRs (a hang)
    put("laz_vlr_count_4e9.laz", d)
    header = laspy.LasHeader(point_format=6, version="1.4")
    las = laspy.LasData(header)
    las.x, las.y, las.z = [0.0, 1.0], [0.0, 1.0], [0.0, 1.0]
    plain = tmp_path / "plain.las"
    las.write(plain)
    las.write(tmp_path / "plain.laz")
    d = bytearray((tmp_path / "plain.laz").read_bytes())
    first_chunk = struct.unpack_from("<I", d, 96)[0] + 8
    struct.pack_into("<I", d, first_chunk + 30 + 4, 0xD0000000)  # a layer size: lazrs allocated 3.5 GB for it
    put("laz14_layer_size_3e9.laz", d)
    d = bytearray((tmp_path / "plain.laz").read_bytes())
    struct.pack_into("<H", d, _vlr_at(d) + 34, 11)  # item type Point14 -> RGB14 (6 bytes, not 30): lazrs misread the layers
    put("laz14_item_type_rgb_for_point.laz", d)
    d = bytearray(plain.read_bytes())
    struct.pack_into("<I", d, 243, 1_000_000)  # EVLR count: laspy read 1e6 EVLRs from byte 0
    put("las14_evlr_count_1e6.las", d)
    d = bytearray(plain.read_bytes())
    struct.pack_into("<I", d, 96, 0x7FFFFFFF)  # point offset 2 GB into a tiny file: laspy read it all
    put("las_point_offset_2e9.las", d)
    d = bytearray(plain.read_bytes())
    struct.pack_into("<Q", d, 247, 2**40)  # the 1.4 count is the one laspy takes
    put("las14_count_1e12.las", d)
    return files


def test_damaged_laz_chunk_tables_and_las_headers_are_one_error_each(tmp_path):
    import json
    import subprocess

    files = _damaged_files(tmp_path)
    script = (  # under an address-space bound of 1 GB more than the child maps: a bigger allocation fails (or aborts)
        "import json, resource, sys, scanmesh, scanmesh.io.las, laspy, lazrs\n"
        "mapped = int(open('/proc/self/statm').read().split()[0]) * resource.getpagesize()\n"
        "resource.setrlimit(resource.RLIMIT_AS, (mapped + 2**30, resource.getrlimit(resource.RLIMIT_AS)[1]))\n"
        "out = {}\n"
        "for path in sys.argv[1:]:\n"
        "    try:\n"
        "        scanmesh.read(path)\n"
        "        out[path] = 'read'\n"
        "    except Exception as exc:\n"
        "        out[path] = type(exc).__name__ + ': ' + str(exc)\n"
        "print(json.dumps(out))\n"
    )
    run = subprocess.run([sys.executable, "-c", script, *map(str, files.values())], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    results = json.loads(run.stdout)
    for name, path in files.items():
        text = results[str(path)]
        assert text.startswith("FormatError: ") and str(path) in text and "\n" not in text, (name, text)
    assert "chunks" in results[str(files["laz_chunk_count_4e9.laz"])]
    assert "its layers claim 3,489,660,9" in results[str(files["laz14_layer_size_3e9.laz"])]
    assert "(type 11) of 30 bytes; that type has 6" in results[str(files["laz14_item_type_rgb_for_point.laz"])]
    assert "chunk size 4,294,967,294" in results[str(files["laz_chunk_size_4e9.laz"])]
    assert "4,294,967,295 VLRs" in results[str(files["laz_vlr_count_4e9.laz"])]
    assert "1,000,000 extended VLRs" in results[str(files["las14_evlr_count_1e6.las"])]
    assert "1,099,511,627,776 points" in results[str(files["las14_count_1e12.las"])]


def test_a_multi_chunk_laz_still_reads(tmp_path):
    data, _, _ = _bun_like_laz(tmp_path, chunk_size=50)
    path = tmp_path / "chunks.laz"
    path.write_bytes(bytes(data))
    assert len(scanmesh.read(path)) == 361


def test_a_chunk_size_far_beyond_the_points_decodes_only_the_points(tmp_path):
    # fuzz finding: a chunk size of 3,261,264 for 361 points made lazrs's reader size a buffer by the chunk
    # size (98 MB for a 5 KB file); the chunks are now decoded with the header's exact count
    import struct

    data, _, _ = _bun_like_laz(tmp_path)
    reference = tmp_path / "reference.laz"
    reference.write_bytes(bytes(data))
    struct.pack_into("<I", data, _vlr_at(data) + 12, 800_000)
    path = tmp_path / "chunk_size_800000_for_361_points.laz"
    path.write_bytes(bytes(data))
    np.testing.assert_array_equal(scanmesh.read(path).points, scanmesh.read(reference).points)


@pytest.mark.parametrize("point_format, version", [(0, "1.2"), (1, "1.3"), (3, "1.2"), (6, "1.4"), (7, "1.4"), (8, "1.4")])
def test_laz_reads_as_its_las_in_every_point_format_with_extra_bytes(tmp_path, point_format, version):
    # the LAZ path decodes the checked chunk table itself: two chunks (50,000 + 1,000 points), pointwise and
    # layered items, laszip Byte items for the extra bytes
    pytest.importorskip("lazrs")
    rng = np.random.default_rng(point_format)
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.add_extra_dims([laspy.ExtraBytesParams("height", "f8"), laspy.ExtraBytesParams("flag", "u1")])
    las = laspy.LasData(header)
    n = 51_000
    las.x, las.y, las.z = rng.uniform(0, 100, n), rng.uniform(0, 100, n), rng.uniform(0, 10, n)
    las.intensity = rng.integers(0, 65535, n)
    las.write(tmp_path / "a.las")
    las.write(tmp_path / "a.laz")
    a, b = scanmesh.read(tmp_path / "a.laz"), scanmesh.read(tmp_path / "a.las")
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.attributes["intensity"], b.attributes["intensity"])
    assert len(a) == n and a.metadata["point_format"] == point_format

"""E57 (``scanmesh.io.e57``): the shared pump scan against pye57's own reader, multi-scan
files with known poses written here and read back, spherical coordinates and invalid
points, malformed files (truncated, bad XML, broken checksums, impossible counts) in one
line, and the verbs that take E57 (info, convert, reconstruct, align)."""

from __future__ import annotations

import struct
import sys

import numpy as np
import pytest

import scanmesh
from scanmesh.errors import FormatError, MissingDependencyError, ScanmeshError
from scanmesh.transforms import quaternion_to_matrix, rigid
from tests.conftest import SHARED_DATA

pye57 = pytest.importorskip("pye57", reason="E57 needs pye57 (pip install scanmesh[e57])")
from pye57 import libe57  # noqa: E402

PUMP = SHARED_DATA / "e57_pump" / "pumpAVisualReferenceImage.e57"
needs_pump = pytest.mark.skipif(not PUMP.exists(), reason=f"shared data absent: {PUMP}")


def _cli(argv):
    from scanmesh.cli.main import main

    return main(argv)


def _random_pose(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return rigid(quaternion_to_matrix(q / np.linalg.norm(q)), rng.uniform(-5, 5, 3))


def _organized_scan(rng, height=12, width=15, hole=0.2) -> scanmesh.PointCloud:
    """A small range image in its scanner's frame: a wavy wall in front of the sensor, some cells empty."""
    filled = rng.random((height, width)) > hole
    rows, cols = np.nonzero(filled)
    depth = 3.0 + 0.1 * np.sin(cols / 3.0) + 0.05 * rng.random(len(rows))
    points = np.stack([(cols - width / 2) * 0.01 * depth, (rows - height / 2) * 0.01 * depth, depth], axis=1)
    grid = np.full((height, width), -1, np.int32)
    grid[rows, cols] = np.arange(len(rows))
    colors = rng.integers(0, 256, (len(rows), 3), dtype=np.uint8)
    normals = rng.normal(size=(len(rows), 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    attributes = {"intensity": rng.random(len(rows)), "confidence": rng.random(len(rows)), "returnIndex": np.zeros(len(rows), np.int64)}
    return scanmesh.PointCloud(points, normals, colors, attributes, grid)


# --- the shared scan -------------------------------------------------------------------


@needs_pump
def test_pump_counts_grid_colours_match_pye57():
    cloud = scanmesh.read(PUMP)
    raw = pye57.E57(str(PUMP)).read_scan_raw(0)
    assert len(cloud.points) == 155_201
    assert cloud.metadata["scans"] == 1 and cloud.metadata["scan"] == 0 and cloud.metadata["name"] == "pumpA"
    assert cloud.grid.shape == (1074, 345) and int((cloud.grid >= 0).sum()) == 155_201
    for axis, name in enumerate(("cartesianX", "cartesianY", "cartesianZ")):
        np.testing.assert_array_equal(cloud.points[:, axis], raw[name])
    for channel, name in enumerate(("colorRed", "colorGreen", "colorBlue")):
        np.testing.assert_array_equal(cloud.colors[:, channel], raw[name])
    np.testing.assert_array_equal(cloud.attributes["intensity"].astype(np.float32), raw["intensity"])
    rows, cols = np.nonzero(cloud.grid >= 0)
    index = cloud.grid[rows, cols]
    np.testing.assert_array_equal(raw["rowIndex"][index], rows)
    np.testing.assert_array_equal(raw["columnIndex"][index], cols)
    np.testing.assert_array_equal(cloud.viewpoint, np.eye(4))
    np.testing.assert_array_equal(cloud.metadata["pose"], np.eye(4))


@needs_pump
def test_pump_reconstructs_through_its_grid():
    cloud = scanmesh.read(PUMP)
    mesh = scanmesh.reconstruct(cloud)
    assert mesh.metadata["method"] == "range" and mesh.metadata["connectivity"] == "grid"
    q = scanmesh.quality(mesh)
    assert q.nonmanifold_edges == 0
    assert len(mesh.faces) >= len(cloud.points)
    used = np.zeros(len(mesh.vertices), bool)
    used[mesh.faces.ravel()] = True
    assert int((~used).sum()) == mesh.metadata["unreferenced_vertices"]
    assert used.mean() > 0.97


@needs_pump
def test_pump_round_trip_is_exact(tmp_path):
    cloud = scanmesh.read(PUMP)
    out = tmp_path / "pump.e57"
    scanmesh.write(out, cloud)
    back = scanmesh.read(out)
    np.testing.assert_array_equal(back.points, cloud.points)
    np.testing.assert_array_equal(back.colors, cloud.colors)
    np.testing.assert_array_equal(back.grid, cloud.grid)
    np.testing.assert_array_equal(back.attributes["intensity"], cloud.attributes["intensity"])
    assert back.metadata["name"] == "pumpA"
    # its coordinates stay the scaled integers (1e-6 m) they were: the file does not grow
    assert cloud.metadata["coordinate_scales"] == [(1e-6, 0.0)] * 3 == back.metadata["coordinate_scales"]
    assert out.stat().st_size <= PUMP.stat().st_size
    moved = cloud.with_(points=cloud.points + 1e-7 * np.pi)  # off the grid: written as float64, still exact
    scanmesh.write(tmp_path / "moved.e57", moved)
    again = scanmesh.read(tmp_path / "moved.e57")
    np.testing.assert_array_equal(again.points, moved.points)
    assert "coordinate_scales" not in again.metadata


# --- several scans with known poses ----------------------------------------------------


def test_multi_scan_poses_grid_colours_normals_attributes(tmp_path):
    rng = np.random.default_rng(57)
    scans, poses = [], []
    for k in range(3):
        local, pose = _organized_scan(rng), _random_pose(rng)
        poses.append(pose)
        scans.append(local.with_(metadata={"pose": pose, "pose_applied": False, "name": f"station {k}"}))
    path = tmp_path / "site.e57"
    scanmesh.write_scans(path, scans)

    first = scanmesh.read(path)
    assert first.metadata["scans"] == 3 and first.metadata["name"] == "station 0"
    in_scanner = scanmesh.read_scans(path, apply_pose=False)
    in_common = scanmesh.read_scans(path)
    for local, pose, raw, posed in zip(scans, poses, in_scanner, in_common):
        np.testing.assert_array_equal(raw.points, local.points)
        np.testing.assert_allclose(raw.metadata["pose"], pose, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(raw.viewpoint, np.eye(4))
        np.testing.assert_allclose(posed.points, local.points @ pose[:3, :3].T + pose[:3, 3], rtol=0, atol=1e-13)
        np.testing.assert_allclose(posed.viewpoint, pose, rtol=0, atol=1e-15)
        np.testing.assert_allclose(posed.normals, local.normals @ pose[:3, :3].T, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(raw.normals, local.normals)
        np.testing.assert_array_equal(posed.grid, local.grid)
        np.testing.assert_array_equal(posed.colors, local.colors)
        for name in ("intensity", "confidence", "returnIndex"):
            np.testing.assert_array_equal(posed.attributes[name], local.attributes[name])
        assert "scanmesh:confidence" in raw.metadata["fields"] and "returnIndex" in raw.metadata["fields"]


def test_cloud_in_common_frame_goes_back_to_scanner_frame(tmp_path):
    """A cloud whose viewpoint is its scanner pose is stored in that scanner's frame (as E57 expects)."""
    rng = np.random.default_rng(3)
    local, pose = _organized_scan(rng), _random_pose(rng)
    common = local.with_(points=local.points @ pose[:3, :3].T + pose[:3, 3], normals=None, viewpoint=pose)
    scanmesh.write(tmp_path / "one.e57", common)
    raw = scanmesh.read(tmp_path / "one.e57", apply_pose=False)
    np.testing.assert_allclose(raw.points, local.points, rtol=0, atol=1e-13)
    np.testing.assert_allclose(raw.metadata["pose"], pose, rtol=0, atol=1e-15)
    np.testing.assert_allclose(scanmesh.read(tmp_path / "one.e57").points, common.points, rtol=0, atol=1e-13)


def test_read_scans_of_a_one_scan_format_is_that_scan(tmp_path):
    cloud = scanmesh.PointCloud(np.random.default_rng(0).random((20, 3)))
    scanmesh.write(tmp_path / "a.ply", cloud)
    [back] = scanmesh.read_scans(tmp_path / "a.ply")
    np.testing.assert_array_equal(back.points, cloud.points)
    with pytest.raises(ScanmeshError, match="hold one scan"):
        scanmesh.write_scans(tmp_path / "b.ply", [cloud, cloud])


def test_file_written_by_pye57_reads_with_its_pose(tmp_path):
    """Another writer (pye57's own, float32 coordinates): our common-frame points are pye57's ``transform=True`` read."""
    rng = np.random.default_rng(11)
    n = 500
    data = {"cartesianX": rng.random(n), "cartesianY": rng.random(n), "cartesianZ": rng.random(n),
            "intensity": rng.random(n).astype(np.float32)}
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    path = str(tmp_path / "pye57.e57")
    writer = pye57.E57(path, mode="w")
    writer.write_scan_raw(data, rotation=q, translation=np.array([1.0, -2.0, 0.5]), name="by pye57")
    writer.close()
    theirs = pye57.E57(path).read_scan(0, intensity=True, transform=True, ignore_missing_fields=True)
    ours = scanmesh.read(path)
    np.testing.assert_allclose(ours.points, np.stack([theirs[c] for c in ("cartesianX", "cartesianY", "cartesianZ")], axis=1),
                               rtol=0, atol=1e-12)
    assert ours.metadata["name"] == "by pye57"


def _raw_scan(e57, fields: dict, *, name="raw", pose=None):
    """Add a scan to the open pye57 writer ``e57`` through libE57Format: ``fields`` maps a field
    name to its values, doubles (with their range), integers (with theirs) or, for
    ``("float", values)``, a FloatNode of the default range (the whole double range)."""
    image = e57.image_file
    scan = libe57.StructureNode(image)
    scan.set("guid", libe57.StringNode(image, f"{{00000000-0000-0000-0000-{len(e57.data3d):012d}}}"))
    scan.set("name", libe57.StringNode(image, name))
    if pose is not None:  # (w, x, y, z), (tx, ty, tz) as written, unnormalized
        node, rotation, translation = libe57.StructureNode(image), libe57.StructureNode(image), libe57.StructureNode(image)
        for key, value in zip("wxyz", pose[0]):
            rotation.set(key, libe57.FloatNode(image, float(value)))
        for key, value in zip("xyz", pose[1]):
            translation.set(key, libe57.FloatNode(image, float(value)))
        node.set("rotation", rotation)
        node.set("translation", translation)
        scan.set("pose", node)
    prototype = libe57.StructureNode(image)
    arrays = {}
    for field, values in fields.items():
        default_range = isinstance(values, tuple)
        values = np.asarray(values[1] if default_range else values)
        if default_range:
            prototype.set(field, libe57.FloatNode(image, 0.0))
        elif values.dtype.kind == "f":
            lo = float(values.min(initial=0.0))
            hi = float(values.max(initial=0.0))
            prototype.set(field, libe57.FloatNode(image, lo, libe57.E57_DOUBLE, lo, hi))
        else:
            prototype.set(field, libe57.IntegerNode(image, 0, min(0, int(values.min(initial=0))), max(1, int(values.max(initial=0)))))
        arrays[field] = np.ascontiguousarray(values, np.float64 if values.dtype.kind == "f" else np.longlong)
    points = libe57.CompressedVectorNode(image, prototype, libe57.VectorNode(image, True))
    scan.set("points", points)
    e57.data3d.append(scan)
    n = len(next(iter(arrays.values())))
    if n:
        buffers = libe57.VectorSourceDestBuffer()
        for field, array in arrays.items():
            buffers.append(libe57.SourceDestBuffer(image, field, array, n, True, True))
        writer = points.writer(buffers)
        writer.write(n)
        writer.close()


def _write_raw(path, *scans):
    """An E57 file of ``scans``, each ``(fields, options)`` for :func:`_raw_scan`."""
    e57 = pye57.E57(str(path), mode="w")
    for fields, options in scans:
        _raw_scan(e57, fields, **options)
    e57.image_file.close()


def _write_spherical(path, r, azimuth, elevation, state, rows, cols):
    """A one-scan E57 in spherical coordinates with an invalid-state field and a grid."""
    _write_raw(path, ({"sphericalRange": r, "sphericalAzimuth": azimuth, "sphericalElevation": elevation,
                       "sphericalInvalidState": state, "rowIndex": rows, "columnIndex": cols}, {"name": "spherical"}))


def test_spherical_coordinates_and_invalid_points(tmp_path):
    rows, cols = np.divmod(np.arange(40), 8)
    azimuth, elevation = np.radians(cols * 45.0 - 170), np.radians(rows * 20.0 - 40)
    r = 2.0 + 0.1 * rows
    state = np.zeros(40, np.int64)
    state[[3, 17]] = 2  # no return
    state[25] = 1  # a direction without a range
    path = tmp_path / "sph.e57"
    _write_spherical(path, r, azimuth, elevation, state, rows, cols)
    cloud = scanmesh.read(path)
    keep = np.flatnonzero(state == 0)
    expected = np.stack([r * np.cos(elevation) * np.cos(azimuth), r * np.cos(elevation) * np.sin(azimuth), r * np.sin(elevation)], axis=1)
    np.testing.assert_allclose(cloud.points, expected[keep], rtol=0, atol=1e-15)
    assert cloud.metadata["invalid"] == 3
    np.testing.assert_array_equal(cloud.metadata["kept"], keep)
    assert cloud.grid.shape == (5, 8)
    assert (cloud.grid.ravel()[[3, 17, 25]] == -1).all()
    np.testing.assert_array_equal(cloud.grid.ravel()[keep], np.arange(len(keep)))


def test_grid_collisions_keep_the_first_point(tmp_path):
    rows = np.array([0, 0, 1, 1, 1])
    cols = np.array([0, 1, 0, 1, 1])  # two returns in cell (1, 1)
    path = tmp_path / "two_returns.e57"
    _write_spherical(path, np.full(5, 3.0), np.radians(cols * 1.0), np.radians(rows * 1.0), np.zeros(5, np.int64), rows, cols)
    cloud = scanmesh.read(path)
    assert cloud.metadata["grid_collisions"] == 1 and len(cloud.points) == 5
    np.testing.assert_array_equal(cloud.grid, [[0, 1], [2, 3]])


def test_multi_return_scan_written_back_keeps_every_row_and_column(tmp_path):
    rows, cols = np.array([0, 0, 1, 1, 1]), np.array([0, 1, 0, 1, 1])
    _write_spherical(tmp_path / "tr.e57", np.full(5, 3.0), np.radians(cols * 1.0), np.radians(rows * 1.0), np.zeros(5, np.int64), rows, cols)
    cloud = scanmesh.read(tmp_path / "tr.e57")
    np.testing.assert_array_equal(cloud.attributes["rowIndex"], rows)
    scanmesh.write(tmp_path / "again.e57", cloud)
    again = scanmesh.read(tmp_path / "again.e57")
    assert again.metadata["grid_collisions"] == 1
    np.testing.assert_array_equal(again.grid, cloud.grid)
    np.testing.assert_array_equal(again.attributes["columnIndex"], cols)


def _cartesian(n, seed=0):
    xyz = np.random.default_rng(seed).random((n, 3))
    return {"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1], "cartesianZ": xyz[:, 2]}


def test_empty_and_invalid_scans_are_left_out_of_a_site(tmp_path, capsys):
    path = tmp_path / "gaps.e57"
    invalid = {**_cartesian(20, 1), "cartesianInvalidState": np.full(20, 2)}
    empty = {"cartesianX": np.empty(0), "cartesianY": np.empty(0), "cartesianZ": np.empty(0)}
    _write_raw(path, (empty, {"name": "empty"}), (_cartesian(50), {"name": "a"}), (invalid, {"name": "invalid"}),
               (_cartesian(30, 2), {"name": "b"}))
    clouds = scanmesh.read_scans(path)
    assert [c.metadata["name"] for c in clouds] == ["a", "b"] and [c.metadata["scan"] for c in clouds] == [1, 3]
    assert clouds[0].metadata["empty_scans"] == [0, 2]
    assert scanmesh.read(path).metadata["name"] == "a"  # the first scan that holds points
    for k, reason in ((0, "holds no points"), (2, "every point is marked invalid")):
        with pytest.raises(ScanmeshError, match=reason):
            scanmesh.read(path, scan=k)
    assert len(scanmesh.read(path, scan=3).points) == 30
    assert _cli(["convert", str(path), str(tmp_path / "b.ply"), "--scan", "3", "-q"]) == 0
    assert _cli(["info", str(path), "--no-spacing"]) == 0
    out = capsys.readouterr().out
    assert "1: 'a' 50 points" in out and "3: 'b' 30 points" in out and "scans 0, 2 hold no valid point" in out
    with pytest.raises(ScanmeshError, match="none of the file's 2 scans"):
        p = tmp_path / "none.e57"
        _write_raw(p, (empty, {}), (invalid, {}))
        scanmesh.read_scans(p)


def test_float_colours_without_limits_and_a_four_digit_pose(tmp_path):
    """Colours stored as floats of the default range are scaled by their values (0..1 here);
    a pose written with 4 digits (norm 0.99999) reads, normalized, as pye57 reads it."""
    rgb = np.array([[0.0, 0.5, 1.0], [1.0, 0.25, 0.0]])
    fields = {**_cartesian(2), **{c: ("float", rgb[:, i]) for i, c in enumerate(("colorRed", "colorGreen", "colorBlue"))}}
    path = tmp_path / "float_rgb.e57"
    _write_raw(path, (fields, {"pose": ((0.7071, 0.0, 0.0, 0.7071), (1.0, 2.0, 3.0))}))
    cloud = scanmesh.read(path)
    np.testing.assert_array_equal(cloud.colors, np.rint(rgb * 255).astype(np.uint8))
    theirs = pye57.E57(str(path)).read_scan(0, transform=True, ignore_missing_fields=True)
    np.testing.assert_allclose(cloud.points[:, 0], theirs["cartesianX"], atol=1e-12)
    bad = tmp_path / "bad_pose.e57"
    _write_raw(bad, (_cartesian(2), {"pose": ((0.9, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))}))
    with pytest.raises(FormatError, match="no rotation"):
        scanmesh.read(bad)


def test_write_scans_refuses_a_mesh_with_faces(tmp_path):
    mesh = scanmesh.Mesh(np.eye(3), [[0, 1, 2]])
    with pytest.raises(ScanmeshError, match="points only"):
        scanmesh.write_scans(tmp_path / "m.e57", [mesh.to_cloud(), mesh])
    assert not (tmp_path / "m.e57").exists()


# --- malformed files -------------------------------------------------------------------


def _crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def _edit_xml(data: bytes, edit) -> bytes:
    """``data`` (an E57 file) with its XML section replaced by ``edit(xml)`` (same length), page checksums recomputed."""
    _, _, _, _, xml_offset, xml_length, page = struct.unpack("<8sIIQQQQ", data[:48])
    payload = page - 4
    logical = bytearray(b"".join(data[i:i + payload] for i in range(0, len(data), page)))
    start = (xml_offset // page) * payload + xml_offset % page
    new_xml = edit(bytes(logical[start:start + xml_length]))
    assert len(new_xml) == xml_length
    logical[start:start + xml_length] = new_xml
    out = bytearray(data)
    for p in range(start // payload, (start + xml_length) // payload + 1):
        chunk = bytes(logical[p * payload:(p + 1) * payload])
        out[p * page:p * page + payload] = chunk
        out[p * page + payload:(p + 1) * page] = _crc32c(chunk).to_bytes(4, "big")
    return bytes(out)


def _claims(count: bytes):
    def edit(xml: bytes) -> bytes:
        old = b'recordCount="155201"'
        at = xml.index(old)
        new = b'recordCount="' + count + b'"'
        grow = len(new) - len(old)
        if grow <= 0:  # pad inside the tag
            return xml[:at] + new + b" " * -grow + xml[at + len(old):]
        spaces = xml.index(b" " * (grow + 2), at)  # take the room from the next indentation
        return xml[:at] + new + xml[at + len(old):spaces] + xml[spaces + grow:]
    return edit


def _malformed(name: str) -> bytes:
    data = PUMP.read_bytes()
    if name == "truncated":
        return data[: len(data) // 2]
    if name == "truncated_header":
        return data[:30]
    if name == "not_e57":
        return b"ply\nformat ascii 1.0\n" + data[20:200]
    if name == "data_checksum":
        return data[:5000] + bytes([data[5000] ^ 0xFF]) + data[5001:]
    if name == "xml_checksum":
        at = struct.unpack("<Q", data[24:32])[0] + 100
        return data[:at] + bytes([data[at] ^ 0x01]) + data[at + 1:]
    if name == "bad_xml":
        return _edit_xml(data, lambda xml: xml.replace(b"</formatName>", b"</formatName<", 1))
    if name == "huge_count":
        return _edit_xml(data, _claims(b"99999999999999"))
    if name == "negative_count":  # found by the fuzzer: numpy's "negative dimensions" before
        return _edit_xml(data, _claims(b"-1"))
    raise ValueError(name)


MALFORMED = ("truncated", "truncated_header", "not_e57", "data_checksum", "xml_checksum", "bad_xml", "huge_count", "negative_count")


@needs_pump
@pytest.mark.parametrize("name", MALFORMED)
def test_malformed_file_is_one_clear_error(tmp_path, name):
    path = tmp_path / f"{name}.e57"
    path.write_bytes(_malformed(name))
    with pytest.raises(ScanmeshError) as caught:
        scanmesh.read(path)
    text = str(caught.value)
    assert "\n" not in text and str(path) in text


@needs_pump
def test_malformed_messages_say_what_is_wrong(tmp_path):
    reasons = {"truncated": "it has 2,055,168", "truncated_header": "header truncated", "data_checksum": "checksum",
               "bad_xml": "XML", "huge_count": "99,999,999,999,999 points", "negative_count": "claims -1 points",
               "not_e57": "signature"}
    for name, reason in reasons.items():
        path = tmp_path / f"{name}.e57"
        path.write_bytes(_malformed(name))
        with pytest.raises(FormatError, match=reason):
            scanmesh.read(path)


@needs_pump
def test_edited_xml_still_reads_when_the_edit_is_harmless(tmp_path):
    """The test's own XML editor keeps files valid: an edit that changes nothing of meaning reads as the original."""
    path = tmp_path / "same.e57"
    path.write_bytes(_edit_xml(PUMP.read_bytes(), lambda xml: xml.replace(b"pumpA", b"pumpB", 1)))
    cloud = scanmesh.read(path)
    assert cloud.metadata["name"] == "pumpB" and len(cloud.points) == 155_201


@needs_pump
@pytest.mark.parametrize("name", ("truncated", "bad_xml", "data_checksum"))
def test_cli_malformed_one_line_exit_1(tmp_path, capsys, name):
    path = tmp_path / f"{name}.e57"
    path.write_bytes(_malformed(name))
    assert _cli(["info", str(path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("scanmesh info: error:") and "Traceback" not in err


def test_missing_pye57_names_the_extra(tmp_path, monkeypatch):
    path = tmp_path / "x.e57"
    scanmesh.write(path, np.random.default_rng(0).random((10, 3)))
    monkeypatch.setitem(sys.modules, "pye57", None)
    with pytest.raises(MissingDependencyError, match=r"scanmesh\[e57\]"):
        scanmesh.read(path)


def test_write_refuses_faces_and_leaves_nothing_behind(tmp_path):
    mesh = scanmesh.Mesh(np.eye(3), [[0, 1, 2]])
    with pytest.raises(ScanmeshError, match="points only"):
        scanmesh.write(tmp_path / "m.e57", mesh)
    scanmesh.write(tmp_path / "m.e57", mesh.to_cloud())
    assert [p.name for p in tmp_path.iterdir()] == ["m.e57"]


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    from scanmesh.io import e57

    path = tmp_path / "keep.e57"
    scanmesh.write(path, np.random.default_rng(1).random((10, 3)))
    before = path.read_bytes()

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(e57, "_write_scan", broken)
    with pytest.raises(RuntimeError):
        scanmesh.write(path, np.random.default_rng(2).random((10, 3)))
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["keep.e57"]


# --- the verbs -------------------------------------------------------------------------


def _site(tmp_path, rng, n=3):
    scans, poses = [], []
    for k in range(n):
        local, pose = _organized_scan(rng), _random_pose(rng)
        poses.append(pose)
        scans.append(local.with_(metadata={"pose": pose, "pose_applied": False, "name": f"station {k}"}))
    path = tmp_path / "site.e57"
    scanmesh.write_scans(path, scans)
    return path, scans, poses


def test_cli_info_lists_every_scan(tmp_path, capsys):
    path, scans, poses = _site(tmp_path, np.random.default_rng(5))
    assert _cli(["info", str(path), "--no-spacing"]) == 0
    out = capsys.readouterr().out
    assert "3 scans" in out and "'station 2'" in out
    assert _cli(["info", str(path), "--json", "--no-spacing"]) == 0
    import json

    info = json.loads(capsys.readouterr().out)
    assert [s["points"] for s in info["scans"]] == [len(s.points) for s in scans]
    np.testing.assert_allclose([s["position"] for s in info["scans"]], [p[:3, 3] for p in poses], atol=1e-15)


def test_cli_convert_keeps_joins_or_picks_scans(tmp_path):
    path, scans, poses = _site(tmp_path, np.random.default_rng(6))
    assert _cli(["convert", str(path), str(tmp_path / "copy.e57"), "-q"]) == 0
    for a, b in zip(scanmesh.read_scans(tmp_path / "copy.e57", apply_pose=False), scans):
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_allclose(a.metadata["pose"], b.metadata["pose"], atol=1e-15)
        np.testing.assert_array_equal(a.grid, b.grid)
    assert _cli(["convert", str(path), str(tmp_path / "all.ply"), "-q"]) == 0
    joined = scanmesh.read(tmp_path / "all.ply")
    common = np.concatenate([s.points @ p[:3, :3].T + p[:3, 3] for s, p in zip(scans, poses)])
    np.testing.assert_allclose(joined.points, common, atol=1e-13)
    assert _cli(["convert", str(path), str(tmp_path / "one.xyz"), "--scan", "1", "-q"]) == 0
    assert len(scanmesh.read(tmp_path / "one.xyz").points) == len(scans[1].points)
    assert _cli(["convert", str(path), str(tmp_path / "bad.ply"), "--scan", "7", "-q"]) == 1


def test_cli_convert_organized_pcd_to_e57_keeps_the_grid(tmp_path):
    rng = np.random.default_rng(8)
    cloud = _organized_scan(rng)
    scanmesh.write(tmp_path / "frame.pcd", cloud.with_(normals=None, attributes={}))
    assert _cli(["convert", str(tmp_path / "frame.pcd"), str(tmp_path / "frame.e57"), "-q"]) == 0
    back = scanmesh.read(tmp_path / "frame.e57")
    original = scanmesh.read(tmp_path / "frame.pcd")
    np.testing.assert_array_equal(back.points, original.points)
    np.testing.assert_array_equal(back.grid, original.grid)


BUNNY = SHARED_DATA / "bunny" / "scans"
needs_bunny = pytest.mark.skipif(not (BUNNY / "bun.conf").exists(), reason=f"shared data absent: {BUNNY}")


def _bunny_site(tmp_path, names=("bun000.ply", "bun045.ply"), turn_deg=0.0):
    from scanmesh.io.conf import read_conf

    conf = read_conf(BUNNY / "bun.conf").scans
    scans = []
    for k, name in enumerate(names):
        pose = conf[name]
        if k and turn_deg:
            c, s = np.cos(np.radians(turn_deg)), np.sin(np.radians(turn_deg))
            pose = rigid(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), [0.0, 0.0, 0.0]) @ pose
        cloud = scanmesh.read(BUNNY / name)
        scans.append(cloud.with_(metadata={**cloud.metadata, "pose": pose, "pose_applied": False, "name": name}))
    path = tmp_path / "bunny.e57"
    scanmesh.write_scans(path, scans)
    return path, scans, conf


@needs_bunny
def test_cli_reconstruct_poses_scans_by_the_file(tmp_path, capsys):
    path, scans, conf = _bunny_site(tmp_path)
    assert _cli(["reconstruct", str(path), "-o", str(tmp_path / "from_e57.ply")]) == 0
    assert "posed by their files" in capsys.readouterr().out
    for name, scan in zip(("bun000.ply", "bun045.ply"), scans):
        scanmesh.write(tmp_path / name, scan)
    from scanmesh.io.conf import write_conf

    write_conf(tmp_path / "bun.conf", {n: conf[n] for n in ("bun000.ply", "bun045.ply")})
    assert _cli(["reconstruct", str(tmp_path / "bun000.ply"), str(tmp_path / "bun045.ply"), "--conf", str(tmp_path / "bun.conf"),
                 "-o", str(tmp_path / "from_ply.ply"), "-q"]) == 0
    a, b = scanmesh.read(tmp_path / "from_e57.ply"), scanmesh.read(tmp_path / "from_ply.ply")
    assert len(a.faces) == len(b.faces)
    np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-12)


@needs_bunny
def test_cli_align_starts_from_the_files_poses_and_writes_them_back(tmp_path, capsys):
    path, scans, conf = _bunny_site(tmp_path, turn_deg=1.0)
    out = tmp_path / "poses.conf"
    assert _cli(["align", str(path), "-o", str(out)]) == 0
    assert "from the files' poses" in capsys.readouterr().out
    from scanmesh.io.conf import read_conf
    from scanmesh.transforms import invert_rigid, rotation_angle_deg

    poses = read_conf(out).scans
    assert set(poses) == {"bunny.e57[0]", "bunny.e57[1]"}
    relative = invert_rigid(poses["bunny.e57[0]"]) @ poses["bunny.e57[1]"]
    known = invert_rigid(conf["bun000.ply"]) @ conf["bun045.ply"]
    assert rotation_angle_deg(invert_rigid(known) @ relative) < 0.5  # the 1-degree turn undone (bun.conf is no exact fit)
    assert _cli(["align", str(path), "-o", str(tmp_path / "aligned.e57"), "-q"]) == 0
    back = scanmesh.read_scans(tmp_path / "aligned.e57", apply_pose=False)
    assert [b.metadata["name"] for b in back] == ["bun000.ply", "bun045.ply"]
    for b, scan, key in zip(back, scans, ("bunny.e57[0]", "bunny.e57[1]")):
        np.testing.assert_array_equal(b.points, scan.points)
        np.testing.assert_allclose(b.metadata["pose"], poses[key], atol=1e-12)


@needs_pump
def test_cli_align_needs_two_scans(tmp_path, capsys):
    assert _cli(["align", str(PUMP), "-o", str(tmp_path / "p.conf")]) == 1
    assert "at least two scans" in capsys.readouterr().err


def test_attributes_of_other_formats_round_trip_and_nan_is_refused(tmp_path):
    """LAS-style attributes (integer intensity and classification, GPS time) come back with their values; RGBA loses alpha."""
    n = 12
    cloud = scanmesh.PointCloud(np.random.default_rng(4).random((n, 3)), colors=np.full((n, 4), 200, np.uint8),
                                attributes={"intensity": np.arange(n, dtype=np.uint16), "classification": np.arange(n, dtype=np.uint8),
                                            "gps_time": np.linspace(0, 1, n)})
    scanmesh.write(tmp_path / "las_like.e57", cloud)
    back = scanmesh.read(tmp_path / "las_like.e57")
    for name, values in cloud.attributes.items():
        np.testing.assert_array_equal(back.attributes[name], values)
    np.testing.assert_array_equal(back.colors, cloud.colors[:, :3])
    bad = cloud.with_(attributes={"confidence": np.r_[np.nan, np.ones(n - 1)]})
    with pytest.raises(ScanmeshError, match="'confidence' has NaN"):
        scanmesh.write(tmp_path / "nan.e57", bad)
    assert not (tmp_path / "nan.e57").exists()


def test_cli_view_shows_every_scan_of_a_site(tmp_path, capsys):
    path, scans, _ = _site(tmp_path, np.random.default_rng(9))
    assert _cli(["view", str(path), "--no-open", "-o", str(tmp_path / "site.html")]) == 0
    assert f"{sum(len(s.points) for s in scans):,} points" in capsys.readouterr().err

"""Stanford .conf scan poses: reading, writing, the convention, and the bunny scans' overlap."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

import scanmesh
from scanmesh.errors import FormatError, InvalidDataError, ScanmeshError
from scanmesh.io.conf import pose_to_transform, read_conf, transform_to_pose, write_conf
from scanmesh.transforms import apply_transform, quaternion_to_matrix, rigid

SCANS = ["bun000.ply", "bun045.ply", "bun090.ply", "bun180.ply", "bun270.ply",
         "top2.ply", "top3.ply", "bun315.ply", "chin.ply", "ear_back.ply"]

component = st.floats(-1.0, 1.0, allow_nan=False)
quaternions = st.tuples(component, component, component, component).filter(lambda q: np.linalg.norm(q) > 1e-3)
translations = st.tuples(*[st.floats(-1e3, 1e3, allow_nan=False)] * 3)


def test_transform_is_rotation_transposed_then_translation():
    q = [0.00548449, -0.294635, -0.0038555, 0.955586]
    t = [-0.0520211, -0.000383981, -0.0109223]
    T = pose_to_transform(t, q)
    np.testing.assert_array_equal(T[:3, :3], quaternion_to_matrix(q).T)
    np.testing.assert_array_equal(T[:3, 3], t)
    p = np.array([[0.01, 0.1, -0.02]])
    np.testing.assert_allclose(apply_transform(p, T), p @ quaternion_to_matrix(q) + t, atol=1e-16)


def test_read_bunny_conf(shared_data):
    conf = read_conf(shared_data / "bunny/scans/bun.conf")
    assert list(conf.scans) == SCANS
    np.testing.assert_array_equal(conf.scans["bun000.ply"], np.eye(4))
    assert conf.camera is not None and conf.camera.shape == (4, 4)
    np.testing.assert_allclose(conf.scans["bun045.ply"][:3, 3], [-0.0520211, -0.000383981, -0.0109223])
    assert not conf.scans["bun090.ply"].flags.writeable


@given(quaternions, translations, st.booleans())
@settings(max_examples=150, deadline=None)
def test_write_then_read_gives_the_same_transforms(tmp_path_factory, q, t, negate):
    q = np.asarray(q) * (-1 if negate else 1)  # q and -q are one rotation
    T = pose_to_transform(t, q)
    path = tmp_path_factory.mktemp("conf") / "a.conf"
    write_conf(path, {"a.ply": T, "b.ply": np.eye(4)}, camera=T)
    back = read_conf(path)
    assert list(back.scans) == ["a.ply", "b.ply"]
    np.testing.assert_allclose(back.scans["a.ply"], T, atol=1e-12)
    np.testing.assert_allclose(back.camera, T, atol=1e-12)
    np.testing.assert_array_equal(back.scans["b.ply"], np.eye(4))
    t_out, q_out = transform_to_pose(T)
    unit = q / np.linalg.norm(q)
    assert q_out[3] >= 0 and min(np.abs(q_out - unit).max(), np.abs(q_out + unit).max()) < 1e-12
    np.testing.assert_array_equal(t_out, t)


def test_bunny_conf_rewrites_to_the_same_poses(shared_data, tmp_path):
    conf = read_conf(shared_data / "bunny/scans/bun.conf")
    write_conf(tmp_path / "bun.conf", conf.scans, camera=conf.camera)
    again = read_conf(tmp_path / "bun.conf")
    assert list(again.scans) == list(conf.scans)
    for name, T in conf.scans.items():
        np.testing.assert_allclose(again.scans[name], T, atol=1e-15)
    text = (tmp_path / "bun.conf").read_text().splitlines()
    assert text[0].startswith("camera ") and text[1] == "bmesh bun000.ply 0.0 0.0 0.0 0.0 0.0 0.0 1.0"


@pytest.mark.parametrize(
    "text, match, line",
    [
        ("bmesh a.ply 0 0 0 0 0 0\n", "7 numbers", 1),
        ("bmesh a.ply 0 0 0 0 0 0 x\n", "expected numbers", 1),
        ("\n# c\nbmesh a.ply 0 0 0 0 0 0 0\n", "quaternion", 3),
        ("bmesh a.ply 0 0 0 0 0 0 1\nbmesh a.ply 0 0 0 0 0 0 1\n", "twice", 2),
        ("scan a.ply 0 0 0 0 0 0 1\n", "unknown line", 1),
        ("bmesh\n", "without a file name", 1),
        ("camera 0 0 0 0 0 0 1\ncamera 0 0 0 0 0 0 1\n", "second camera", 2),
    ],
)
def test_malformed_conf_names_file_and_line(tmp_path, text, match, line):
    path = tmp_path / "bad.conf"
    path.write_text(text)
    with pytest.raises(FormatError, match=match) as exc:
        read_conf(path)
    assert exc.value.line == line and str(path) in str(exc.value)


def test_unreadable_conf(tmp_path):
    with pytest.raises(ScanmeshError, match="cannot read"):
        read_conf(tmp_path / "missing.conf")
    (tmp_path / "bin.conf").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(FormatError, match="not a text file"):
        read_conf(tmp_path / "bin.conf")


@pytest.mark.parametrize(
    "scans, match",
    [
        ({"a b.ply": np.eye(4)}, "cannot be written"),
        ({"a.ply": rigid(2 * np.eye(3), [0, 0, 0])}, "not rigid"),
        ({"a.ply": np.eye(3)}, "4x4"),
    ],
)
def test_write_conf_refuses_bad_input_and_leaves_no_file(tmp_path, scans, match):
    path = tmp_path / "out.conf"
    with pytest.raises(InvalidDataError, match=match):
        write_conf(path, scans)
    assert list(tmp_path.iterdir()) == []


def _share_within(scans: dict, radius: float, per_scan: int, seed: int = 0) -> dict:
    """For each scan: the share of (subsampled) points within ``radius`` of another scan."""
    rng = np.random.default_rng(seed)
    trees = {name: cKDTree(p) for name, p in scans.items()}
    shares = {}
    for name, points in scans.items():
        query = points[rng.choice(len(points), min(per_scan, len(points)), replace=False)]
        nearest = np.full(len(query), np.inf)
        for other, tree in trees.items():
            if other != name:
                nearest = np.minimum(nearest, tree.query(query, distance_upper_bound=radius)[0])
        shares[name] = float((nearest <= radius).mean())
    return shares


def test_bunny_scans_overlap_only_under_the_conf_poses(shared_data):
    folder = shared_data / "bunny/scans"
    conf = read_conf(folder / "bun.conf")
    raw = {name: np.asarray(scanmesh.read(folder / name).points) for name in conf.scans}
    posed = {name: apply_transform(p, conf.scans[name]) for name, p in raw.items()}
    aligned = _share_within(posed, 0.0005, 5000)
    unaligned = _share_within(raw, 0.0005, 5000)
    # measured: 0.89 (bun270) .. 0.99, chin 0.62; without poses 0.01 .. 0.06
    for name, share in aligned.items():
        assert share >= (0.55 if name == "chin.ply" else 0.85), (name, share)
    assert max(unaligned.values()) <= 0.10, unaligned


# --- found by the reader fuzz campaign (issue 17) -----------------------------------------------------

@pytest.mark.parametrize("numbers, message", [
    ("nan 0 0 0 0 0 1", "expected numbers"),          # a NaN translation was accepted
    ("0 0 0 0 0 0 1_0", "expected numbers"),          # float() read '1_0' as 10
    ("0 0 0 0 0 0 \u0661", "expected numbers"),       # and an Arabic-Indic one as 1
    ("0 0 0 0 0 0 infinity", "expected numbers"),
    ("0 0 0 0 0 0 1e400", "expected numbers"),
    ("0 0 0 0 0 0 0", "quaternion is zero"),
])
def test_pose_numbers_are_plain_finite_decimals(tmp_path, numbers, message):
    f = tmp_path / "bad_number.conf"
    f.write_text(f"bmesh a.ply 0 0 0 0 0 0 1\nbmesh b.ply {numbers}\n", encoding="utf-8")
    with pytest.raises(FormatError, match=message) as exc:
        read_conf(f)
    assert str(exc.value).startswith(f"{f}: line 2: ")


@pytest.mark.parametrize("scale", [repr(2.0**700), repr(2.0**-700), repr(2.0**-1060)])
def test_huge_and_tiny_quaternions_are_the_rotation_they_describe(tmp_path, scale):
    # their squared norm overflowed (a numpy warning, then "zero or not finite") or underflowed to zero;
    # a power-of-two multiple of (0, 1, 0, 1) gives exactly its rotation
    f = tmp_path / "scaled_quaternion.conf"
    f.write_text(f"bmesh a.ply 1 2 3 0 {scale} 0 {scale}\n")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        T = read_conf(f).scans["a.ply"]
    np.testing.assert_array_equal(T, pose_to_transform([1, 2, 3], [0, 1, 0, 1]))


def test_byte_order_mark_and_form_feed(tmp_path):
    f = tmp_path / "bom.conf"
    f.write_bytes(b"\xef\xbb\xbfbmesh a.ply 0 0 0 0 0 0 1\n\x0c\nbmesh b.ply 0 0 0 0 0 0 x\n")
    with pytest.raises(FormatError, match="line 3: expected numbers"):  # the form feed does not end a line
        read_conf(f)
    f.write_bytes(b"\xef\xbb\xbfbmesh a.ply 0 0 0 0 0 0 1\n")
    assert list(read_conf(f).scans) == ["a.ply"]

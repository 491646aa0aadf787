"""Wavefront OBJ: statements, face forms, normals, errors, round trips and the MeshLab dragon files."""


import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import scanmesh
from scanmesh.errors import FormatError, InvalidDataError
from scanmesh.geometry import Mesh, PointCloud

SQUARE = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"


def read_text(tmp_path, text, **options):
    path = tmp_path / "a.obj"
    path.write_text(text)
    return scanmesh.read(path, **options)


def naive_obj(path):
    """The oracle: a plain Python reading of v / vn / triangle f lines."""
    V, N, F = [], [], []
    with open(path) as handle:
        lines = handle.read().splitlines()
    for line in lines:
        t = line.split()
        if t and t[0] == "v":
            V.append([float(x) for x in t[1:4]])
        elif t and t[0] == "vn":
            N.append([float(x) for x in t[1:4]])
        elif t and t[0] == "f":
            F.append([int(c.split("/")[0]) - 1 for c in t[1:]])
    return np.array(V), np.array(N), np.array(F)


@pytest.mark.parametrize("face", ["f 1 2 3", "f 1/1 2/2 3/3", "f 1/1/1 2/2/2 3/3/3", "f 1//1 2//2 3//3", "f -3 -2 -1",
                                  "f -3//-3 -2//-2 -1//-1", "fo 1 2 3", "f\t1  2\t3 # comment"])
def test_face_forms(tmp_path, face):
    mesh = read_text(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\nvn 0 0 1\nvn 0 0 1\n" + face + "\n")
    assert isinstance(mesh, Mesh) and mesh.faces.tolist() == [[0, 1, 2]]
    assert mesh.metadata["format"] == "obj" and mesh.metadata["encoding"] == "ascii"


def test_polygons_are_fan_triangulated(tmp_path):
    mesh = read_text(tmp_path, SQUARE + "v 0.5 2 0\nf 1 2 3 5 4\n")
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 4], [0, 4, 3]]
    assert mesh.metadata["polygons_split"] == 1


def test_relative_indices_count_back_from_the_line(tmp_path):
    mesh = read_text(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 1 1 0\nf -3 -2 -1\n")
    assert mesh.faces.tolist() == [[0, 1, 2], [1, 2, 3]]


def test_forward_references_and_skipped_statements(tmp_path):
    text = ("mtllib a.mtl\no thing\ng part\ns off\nusemtl red\nf 1 2 3\nl 1 2\np 1\n"
            "v 0 0 0\nv 1 0 0 1.0\nv 0 1 0\nvp 0.5\ncstype bezier\n")
    mesh = read_text(tmp_path, text)
    assert mesh.faces.tolist() == [[0, 1, 2]] and mesh.vertices.shape == (3, 3)


def test_vertex_colours(tmp_path):
    mesh = read_text(tmp_path, "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 0.5\nf 1 2 3\n")
    assert mesh.colors.tolist() == [[255, 0, 0], [0, 255, 0], [0, 0, 128]]
    mesh = read_text(tmp_path, "v 0 0 0 255 0 0\nv 1 0 0 0 255 0\nv 0 1 0 0 0 7\nf 1 2 3\n")
    assert mesh.colors.tolist() == [[255, 0, 0], [0, 255, 0], [0, 0, 7]]
    assert read_text(tmp_path, "v 0 0 0 1 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").colors is None


def test_normals_by_count_without_face_references(tmp_path):
    mesh = read_text(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvn 0 0.6 0.8\nvn 1 0 0\nf 1 2 3\n")
    assert mesh.normals.tolist() == [[0, 0, 1], [0, 0.6, 0.8], [1, 0, 0]]
    assert mesh.metadata["normals"] == "per-vertex"


def test_normals_follow_a_consistent_corner_mapping(tmp_path):
    mesh = read_text(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 1 0 0\nvn 0 1 0\nvn 0 0 1\nf 1//3 2//1 3//2\n")
    assert mesh.normals.tolist() == [[0, 0, 1], [1, 0, 0], [0, 1, 0]]


def test_per_corner_normals_are_not_taken_as_vertex_normals(tmp_path):
    text = SQUARE + "vn 0 0 1\nvn 0 0 -1\nf 1//1 2//1 3//1\nf 1//2 3//2 4//2\n"
    mesh = read_text(tmp_path, text)
    assert mesh.normals is None and mesh.metadata["normals"] == "per-corner (not kept)"


def test_points_only_obj_is_a_point_cloud(tmp_path):
    cloud = read_text(tmp_path, "v 0 0 0\nv 1 2 3\n")
    assert isinstance(cloud, PointCloud) and cloud.points.tolist() == [[0, 0, 0], [1, 2, 3]]


@pytest.mark.parametrize(
    "text, error, match, line",
    [
        ("v 0 0 0\nv 1 zz 0\n", FormatError, "bad token 'zz'", 2),
        ("v 0 0 0\nv 1 0\n", FormatError, "'v' has 2 numbers", 2),
        ("v 0 0 0 1 2 3 4 5\n", FormatError, "'v' has 8 numbers", 1),
        ("vn 0 0\n", FormatError, "'vn' has 2", 1),
        ("v 0 0 0\nwhatever 1 2\n", FormatError, "unknown statement 'whatever'", 2),
        ("\x00\x01\x02 garbage\n", FormatError, "unknown statement", 1),
        (SQUARE + "f 1 2\n", FormatError, "2 corner", 5),
        (SQUARE + "f 0 1 2\n", FormatError, "index 0", 5),
        (SQUARE + "f 1//0 2//1 3//1\n", FormatError, "index 0", 5),
        (SQUARE + "f 1 2 x\n", FormatError, "bad token", 5),
        (SQUARE + "f 1 2 3/\n", None, None, None),
        (SQUARE + "f 1 2 3//\n", FormatError, "bad token", 5),
        (SQUARE + "\nf 1 2 9\n", InvalidDataError, "vertex index 9", 6),
        (SQUARE + "f -5 1 2\n", InvalidDataError, "vertex index -5", 5),
        (SQUARE + "vn 0 0 1\nf 1//2 2//1 3//1\n", InvalidDataError, "normal index 2", 6),
        ("", InvalidDataError, "no points", None),
        ("# nothing\n\n", InvalidDataError, "no points", None),
        ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", InvalidDataError, "NaN", None),
    ],
)
def test_malformed_obj(tmp_path, text, error, match, line):
    if error is None:
        read_text(tmp_path, text)  # "3/" is an index with an empty texture slot
        return
    with pytest.raises(error, match=match) as exc:
        read_text(tmp_path, text)
    assert str(tmp_path / "a.obj") in str(exc.value) and exc.value.line == line


coordinates = st.floats(allow_nan=False, allow_infinity=False)


def assert_mesh_round_trip(path, mesh: Mesh) -> None:
    """Write ``mesh`` to ``path`` and check that reading gives the same arrays exactly (OBJ and OFF tests)."""
    scanmesh.write(path, mesh)
    back = scanmesh.read(path)
    np.testing.assert_array_equal(back.vertices, mesh.vertices)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    for got, want in ((back.normals, mesh.normals), (back.colors, mesh.colors)):
        assert (got is None and want is None) or np.array_equal(got, want)


@given(st.lists(st.tuples(coordinates, coordinates, coordinates), min_size=3, max_size=25), st.booleans(), st.booleans(),
       st.integers(0, 2**32 - 1))
@settings(max_examples=100, deadline=None)
def test_write_read_round_trip_is_exact(tmp_path_factory, rows, with_normals, with_colors, seed):
    rng = np.random.default_rng(seed)
    n = len(rows)
    normals = rng.normal(size=(n, 3)) if with_normals else None
    colors = rng.integers(0, 256, (n, 3)) if with_colors else None
    mesh = Mesh(np.array(rows), rng.integers(0, n, (2 * n, 3)), normals=normals, colors=colors)
    assert_mesh_round_trip(tmp_path_factory.mktemp("obj") / "m.obj", mesh)


@pytest.mark.parametrize("name, nv, nf", [("dragon_vrip_res4.obj", 5205, 11102), ("dragon_small.obj", 22998, 47794)])
def test_meshlab_dragons_match_the_manifest_and_a_plain_reader(shared_data, name, nv, nf):
    path = shared_data / "dragon" / name
    mesh = scanmesh.read(path)
    assert mesh.vertices.shape == (nv, 3) and mesh.faces.shape == (nf, 3)
    assert mesh.metadata["normals"] == "per-vertex"
    V, N, F = naive_obj(path)
    np.testing.assert_array_equal(mesh.vertices, V)
    np.testing.assert_array_equal(mesh.normals, N)
    np.testing.assert_array_equal(mesh.faces, F)

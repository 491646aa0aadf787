"""The data model: shapes and dtypes fixed at construction, arrays read-only, inputs untouched."""

import numpy as np
import pytest

from scanmesh.geometry import Mesh, PointCloud, points_of
from scanmesh.organized import grid_triangles


def test_point_cloud_converts_once_and_freezes():
    src = np.arange(12, dtype=np.float32).reshape(4, 3)
    cloud = PointCloud(src, attributes={"intensity": np.arange(4)})
    assert cloud.points.dtype == np.float64 and cloud.points.shape == (4, 3)
    assert not cloud.points.flags.writeable
    assert not cloud.attributes["intensity"].flags.writeable
    with pytest.raises(ValueError):
        cloud.points[0, 0] = 1.0
    assert src.flags.writeable  # the caller's array is not frozen
    np.testing.assert_array_equal(cloud.bounds, [[0, 1, 2], [9, 10, 11]])


def test_float64_input_is_not_copied_but_caller_keeps_write_access():
    src = np.zeros((3, 3))
    cloud = PointCloud(src)
    assert np.shares_memory(cloud.points, src)
    src[0, 0] = 5.0  # the caller may still write its own array
    assert src.flags.writeable


@pytest.mark.parametrize(
    "kwargs",
    [
        {"points": np.zeros((3, 2))},
        {"points": np.zeros((3, 3)), "normals": np.zeros((2, 3))},
        {"points": np.zeros((3, 3)), "colors": np.zeros((3, 5))},
        {"points": np.zeros((3, 3)), "attributes": {"a": np.zeros(4)}},
        {"points": np.zeros((3, 3)), "grid": np.array([[0, 1], [2, 3]])},
        {"points": np.zeros((3, 3)), "viewpoint": np.eye(3)},
    ],
)
def test_point_cloud_rejects_bad_shapes(kwargs):
    with pytest.raises(ValueError):
        PointCloud(**kwargs)


def test_orthographic_scans_are_told_apart_by_their_metadata():
    from scanmesh.synthetic import Sphere, iter_scans

    scan = next(iter_scans(Sphere(), 1, resolution=(16, 16), seed=0)).cloud
    assert scan.is_orthographic and scan.viewpoint is not None
    assert not PointCloud(np.zeros((3, 3)), viewpoint=np.eye(4)).is_orthographic
    assert not PointCloud(np.zeros((3, 3)), metadata={"camera": "pinhole"}).is_orthographic


def test_mesh_face_dtype_and_range():
    mesh = Mesh(np.zeros((4, 3)), np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64))
    assert mesh.faces.dtype == np.int32
    assert mesh.to_cloud().points.shape == (4, 3)
    np.testing.assert_array_equal(points_of(mesh), mesh.vertices)
    with pytest.raises(ValueError):
        Mesh(np.zeros((3, 3)), np.array([[0, 1, 3]]))
    with pytest.raises(ValueError):
        Mesh(np.zeros((3, 3)), np.array([[0.0, 1.0, 2.0]]))
    assert Mesh(np.zeros((3, 3)), np.empty(0, dtype=int)).faces.shape == (0, 3)


def _orient(p, q, r):
    return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])


def test_grid_triangles_full_block_and_holes():
    full = np.array([[0, 1], [2, 3]])
    tris = grid_triangles(full)
    assert len(tris) == 2
    assert sorted(map(tuple, np.sort(tris, axis=1))) == [(0, 1, 3), (0, 2, 3)]
    for missing in range(4):
        g = full.copy().ravel()
        g[missing] = -1
        tris = grid_triangles(g.reshape(2, 2))
        assert len(tris) == 1 and missing not in tris[0]
    assert len(grid_triangles(np.array([[0, -1], [-1, 1]]))) == 0


def test_grid_triangles_are_ccw_in_column_row_plane_and_cover_each_edge_once():
    rng = np.random.default_rng(3)
    h, w = 20, 30
    grid = np.arange(h * w).reshape(h, w)
    grid[rng.random((h, w)) < 0.2] = -1
    rows, cols = np.divmod(np.arange(h * w), w)
    xy = np.stack([cols, rows], axis=1)
    tris = grid_triangles(grid)
    for t in tris:
        assert _orient(xy[t[0]], xy[t[1]], xy[t[2]]) > 0
    directed = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)


def test_top_level_names_resolve_to_functions_and_classes():
    import scanmesh

    assert scanmesh.__all__ == sorted(scanmesh._EXPORTS)  # the literal list names every export
    for name in scanmesh.__all__:
        value = getattr(scanmesh, name)
        assert value is not None
    assert callable(scanmesh.delaunay) and callable(scanmesh.emst) and callable(scanmesh.voronoi)
    assert callable(scanmesh.convex_hull) and callable(scanmesh.render)
    assert scanmesh.synthetic.__name__ == "scanmesh.synthetic"


def test_reconstruct_stays_a_function_after_its_package_is_imported():
    # regression: a subpackage named like the function replaced scanmesh.reconstruct on import
    import scanmesh
    import scanmesh.reconstruction.merge

    assert callable(scanmesh.reconstruct) and scanmesh.reconstruct.__module__ == "scanmesh.reconstruction"

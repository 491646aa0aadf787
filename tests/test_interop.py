"""trimesh, Open3D and PyVista objects: conversions both ways and every public function taking them.

Each conversion keeps vertices and faces identical and in order (a mesh with a duplicate
vertex, an unreferenced one, a repeated and a degenerate face, which trimesh would
process away by default), and the normals, colours and attributes where the target has
a place for them; what is shared and what is copied is asserted with ``np.shares_memory``.
Every test needing a library skips, saying so, when it is not installed; the data are
drawn from fixed seeds.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import scanmesh
from scanmesh.errors import InvalidDataError, MissingDependencyError
from scanmesh.geometry import Mesh, PointCloud
from scanmesh.interop import coerce
from scanmesh.synthetic.shapes import make_shape

LIBRARIES = ("trimesh", "open3d", "pyvista")


def need(library: str):
    return pytest.importorskip(library, reason=f"{library} is not installed (pip install scanmesh[{library}])")


def tricky_mesh(channels: int = 3) -> Mesh:
    """7 vertices (5 repeats 0, 6 is in no face), a repeated face, a degenerate face, int32 faces."""
    rng = np.random.default_rng(18)
    V = rng.random((7, 3))
    V[5] = V[0]
    F = np.array([[0, 1, 2], [2, 1, 3], [0, 1, 2], [5, 1, 2], [4, 4, 1], [3, 4, 0]])
    N = rng.standard_normal((7, 3))
    N /= np.linalg.norm(N, axis=1)[:, None]
    C = rng.integers(0, 256, (7, channels)).astype(np.uint8)
    return Mesh(V, F, N, C, {"intensity": rng.random(7), "label": np.arange(7, dtype=np.int32)}, metadata={"units": "m"})


def _foreign(library: str, obj):
    need(library)
    return getattr(obj, f"to_{library}")()


def _back(library: str, foreign, kind):
    return getattr(kind, f"from_{library}")(foreign)


# --- round trips -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("channels", [3, 4])
@pytest.mark.parametrize("library", LIBRARIES)
def test_mesh_round_trip_keeps_vertices_faces_normals_colours(library, channels):
    mesh = tricky_mesh(channels)
    back = _back(library, _foreign(library, mesh), Mesh)
    assert np.array_equal(back.vertices, mesh.vertices) and back.vertices.dtype == np.float64
    assert np.array_equal(back.faces, mesh.faces) and back.faces.dtype == np.int32
    assert np.array_equal(back.normals, mesh.normals)
    # Open3D holds RGB only: the alpha channel is dropped
    assert np.array_equal(back.colors, mesh.colors[:, :3] if library == "open3d" else mesh.colors)
    if library == "open3d":
        assert dict(back.attributes) == {}
    else:
        assert sorted(back.attributes) == ["intensity", "label"]
        for name, values in mesh.attributes.items():
            assert np.array_equal(back.attributes[name], values) and back.attributes[name].dtype == values.dtype
    assert dict(back.metadata) == ({"units": "m"} if library == "trimesh" else {})


@pytest.mark.parametrize("channels", [3, 4])
@pytest.mark.parametrize("library", LIBRARIES)
def test_cloud_round_trip_keeps_points_normals_colours(library, channels):
    cloud = tricky_mesh(channels).to_cloud()
    back = _back(library, _foreign(library, cloud), PointCloud)
    assert np.array_equal(back.points, cloud.points)
    assert np.array_equal(back.colors, cloud.colors[:, :3] if library == "open3d" else cloud.colors)
    # trimesh.PointCloud has no place for normals or attributes
    assert back.normals is None if library == "trimesh" else np.array_equal(back.normals, cloud.normals)
    assert sorted(back.attributes) == (["intensity", "label"] if library == "pyvista" else [])


def test_trimesh_object_holds_the_mesh_unprocessed():
    trimesh = need("trimesh")
    mesh = tricky_mesh()
    tm = mesh.to_trimesh()
    assert np.array_equal(tm.vertices, mesh.vertices) and np.array_equal(tm.faces, mesh.faces)
    assert np.array_equal(tm.vertex_normals, mesh.normals)
    assert np.array_equal(tm.vertex_attributes["intensity"], mesh.attributes["intensity"])
    # the case is one trimesh processes by default: vertices merged and dropped, faces renumbered
    processed = trimesh.Trimesh(np.array(mesh.vertices), np.array(mesh.faces))
    assert len(processed.vertices) == 5 and not np.array_equal(processed.faces, mesh.faces)
    assert np.array_equal(Mesh.from_trimesh(tm).faces, mesh.faces)


def test_trimesh_normals_only_when_held():
    need("trimesh")
    mesh = tricky_mesh().with_(normals=None)
    assert Mesh.from_trimesh(mesh.to_trimesh()).normals is None


def test_open3d_and_pyvista_objects_hold_the_mesh():
    need("open3d")
    pv = need("pyvista")
    mesh = tricky_mesh(4)
    o3d_mesh = mesh.to_open3d()
    assert np.array_equal(np.asarray(o3d_mesh.vertices), mesh.vertices)
    assert np.array_equal(np.asarray(o3d_mesh.triangles), mesh.faces)
    assert np.array_equal(np.asarray(o3d_mesh.vertex_colors), mesh.colors[:, :3] / 255.0)
    poly = mesh.to_pyvista()
    assert isinstance(poly, pv.PolyData) and poly.n_points == 7
    assert np.array_equal(poly.regular_faces, mesh.faces) and np.array_equal(poly.points, mesh.vertices)
    assert poly.point_data.active_normals_name == "Normals" and poly.point_data["RGBA"].dtype == np.uint8
    cloud_poly = mesh.to_cloud().to_pyvista()
    assert cloud_poly.n_verts == 7 and cloud_poly.GetNumberOfPolys() == 0


def test_open3d_colours_every_byte_value_exactly():
    o3d = need("open3d")
    values = np.arange(256, dtype=np.uint8)
    cloud = PointCloud(np.random.default_rng(0).random((256, 3)), colors=np.stack([values, values[::-1], values], axis=1))
    assert np.array_equal(PointCloud.from_open3d(cloud.to_open3d()).colors, cloud.colors)
    # colours Open3D made itself: rounded, out-of-range ones clipped
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.zeros((3, 3))))
    pcd.colors = o3d.utility.Vector3dVector(np.array([[0.5, 0.2, 1.0], [-0.1, 1.2, 0.0], [0.0019, 0.998, 1 / 3]]))
    assert PointCloud.from_open3d(pcd).colors.tolist() == [[128, 51, 255], [0, 255, 0], [0, 254, 85]]


def test_opaque_rgba_from_trimesh_is_rgb():
    trimesh = need("trimesh")
    rgba = np.full((3, 4), 255, np.uint8)
    rgba[:, 0] = [1, 2, 3]
    tm = trimesh.Trimesh(np.eye(3), [[0, 1, 2]], vertex_colors=rgba, process=False)
    assert Mesh.from_trimesh(tm).colors.tolist() == [[1, 255, 255], [2, 255, 255], [3, 255, 255]]
    assert Mesh.from_trimesh(trimesh.Trimesh(np.eye(3), [[0, 1, 2]], process=False)).colors is None
    assert PointCloud.from_trimesh(trimesh.PointCloud(np.eye(3))).colors is None


def test_empty_objects_round_trip():
    need("trimesh"), need("open3d"), need("pyvista")
    for library in LIBRARIES:
        mesh = Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int32))
        back = _back(library, _foreign(library, mesh), Mesh)
        assert back.vertices.shape == (0, 3) and back.faces.shape == (0, 3)
        cloud = _back(library, _foreign(library, PointCloud(np.zeros((0, 3)))), PointCloud)
        assert cloud.points.shape == (0, 3)


def test_real_bunny_round_trips(shared_data):
    bunny = scanmesh.read(shared_data / "bunny" / "reconstruction" / "bun_zipper_res2.ply")
    assert sorted(bunny.attributes) == ["confidence", "intensity"]
    for library in LIBRARIES:
        back = _back(library, _foreign(library, bunny), Mesh)
        assert np.array_equal(back.vertices, bunny.vertices) and np.array_equal(back.faces, bunny.faces)
        if library != "open3d":
            assert all(np.array_equal(back.attributes[k], v) for k, v in bunny.attributes.items())


# --- PyVista cells -----------------------------------------------------------------------------------------


def test_pyvista_polygons_are_fans_like_the_ply_reader():
    pv = need("pyvista")
    plane = pv.Plane(i_resolution=3, j_resolution=2)  # 6 quads, float32 points
    mesh = Mesh.from_pyvista(plane)
    quads = plane.faces.reshape(-1, 5)[:, 1:]
    fans = np.stack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
    assert np.array_equal(mesh.faces, fans)
    assert np.array_equal(mesh.vertices, plane.points.astype(np.float64))
    assert dict(mesh.metadata) == {"polygons": 6, "triangulated_polygons": 6}


def test_pyvista_strips_decode_to_the_same_triangles():
    pv = need("pyvista")
    sphere = pv.Sphere(theta_resolution=12, phi_resolution=8)
    stripped = sphere.strip()
    assert stripped.GetNumberOfStrips() and not stripped.GetNumberOfPolys()
    mesh = Mesh.from_pyvista(stripped)

    def canonical(F):  # each triangle rotated to start at its smallest index, orientation kept
        F = np.asarray(F)
        rolled = np.stack([np.roll(f, -int(np.argmin(f))) for f in F])
        return rolled[np.lexsort(rolled.T[::-1])]

    assert np.array_equal(canonical(mesh.faces), canonical(sphere.regular_faces))
    assert mesh.metadata["strip_triangles"] == len(mesh.faces) + mesh.metadata["degenerate_dropped"]


def test_pyvista_lines_dropped_and_short_polygons_refused():
    pv = need("pyvista")
    points = np.random.default_rng(1).random((4, 3))
    poly = pv.PolyData(points, faces=[3, 0, 1, 2], lines=[2, 2, 3])
    assert Mesh.from_pyvista(poly).faces.tolist() == [[0, 1, 2]]
    with pytest.raises(InvalidDataError, match="polygon 1 has 2 points"):
        Mesh.from_pyvista(pv.PolyData(points, faces=[3, 0, 1, 2, 2, 2, 3]))
    with pytest.raises(TypeError, match="extract_surface"):
        Mesh.from_pyvista(pv.ImageData(dimensions=(2, 2, 2)))
    image = PointCloud.from_pyvista(pv.ImageData(dimensions=(2, 3, 1)))
    assert image.points.shape == (6, 3)


def test_conversion_of_the_wrong_type_is_a_type_error():
    need("trimesh"), need("open3d")
    with pytest.raises(TypeError, match=r"expects a trimesh\.Trimesh, got trimesh\.points\.PointCloud"):
        Mesh.from_trimesh(tricky_mesh().to_cloud().to_trimesh())
    with pytest.raises(TypeError, match=r"expects an open3d\.geometry\.PointCloud"):
        PointCloud.from_open3d(tricky_mesh().to_open3d())


# --- shared and copied arrays (the claims of the docstrings) -----------------------------------------------


def test_trimesh_shares_vertices_and_normals_read_only():
    trimesh = need("trimesh")
    mesh = tricky_mesh(4)
    tm = mesh.to_trimesh()
    assert np.shares_memory(tm.vertices, mesh.vertices) and np.shares_memory(tm.vertex_normals, mesh.normals)
    assert not np.shares_memory(tm.faces, mesh.faces) and tm.faces.dtype == np.int64
    assert not np.shares_memory(tm.visual.vertex_colors, mesh.colors)
    with pytest.raises(ValueError, match="read-only"):
        tm.vertices[0] = 1.0
    tm.apply_translation([1.0, 0.0, 0.0])  # trimesh's own edits assign new arrays
    assert np.array_equal(mesh.vertices, tricky_mesh(4).vertices)
    back = Mesh.from_trimesh(tm)
    assert np.shares_memory(back.vertices, tm.vertices) and not np.shares_memory(back.faces, tm.faces)
    assert np.shares_memory(back.colors, tm.visual.vertex_colors)  # RGBA, not all opaque
    pc = mesh.to_cloud().to_trimesh()
    assert np.shares_memory(pc.vertices, mesh.vertices)
    assert np.shares_memory(PointCloud.from_trimesh(pc).points, pc.vertices)
    assert isinstance(pc, trimesh.PointCloud)


def test_open3d_copies_both_ways():
    need("open3d")
    mesh = tricky_mesh()
    o3d_mesh = mesh.to_open3d()
    assert not np.shares_memory(np.asarray(o3d_mesh.vertices), mesh.vertices)
    back = Mesh.from_open3d(o3d_mesh)
    for ours, theirs in ((back.vertices, o3d_mesh.vertices), (back.faces, o3d_mesh.triangles), (back.normals, o3d_mesh.vertex_normals)):
        assert not np.shares_memory(ours, np.asarray(theirs))
    o3d_mesh.vertices.extend(np.zeros((100_000, 3)))  # reallocates Open3D's vector: our copy is unaffected
    assert np.array_equal(back.vertices, mesh.vertices)


def test_pyvista_copies_out_and_shares_float64_in():
    pv = need("pyvista")
    mesh = tricky_mesh()
    poly = mesh.to_pyvista()
    assert not np.shares_memory(poly.points, mesh.vertices) and not np.shares_memory(poly.regular_faces, mesh.faces)
    poly.points[0] = 9.0  # VTK ignores the read-only flag: with a shared array this would change the Mesh
    assert mesh.vertices[0, 0] != 9.0
    back = Mesh.from_pyvista(poly)
    assert np.shares_memory(back.vertices, poly.points) and np.shares_memory(back.faces, poly.regular_faces)
    assert np.shares_memory(back.normals, poly.point_data["Normals"])
    sphere = pv.Sphere()  # float32 points, int64 connectivity
    from_sphere = Mesh.from_pyvista(sphere)
    assert sphere.points.dtype == np.float32 and not np.shares_memory(from_sphere.vertices, sphere.points)
    assert np.array_equal(from_sphere.vertices, sphere.points.astype(np.float64))
    assert not np.shares_memory(from_sphere.faces, sphere.regular_faces) and from_sphere.faces.dtype == np.int32


# --- coercion and public functions -------------------------------------------------------------------------


def test_coerce_leaves_arrays_and_other_objects_alone():
    pv = need("pyvista")
    trimesh = need("trimesh")
    o3d = need("open3d")
    poly = pv.Sphere()
    tm = tricky_mesh().to_trimesh()
    vector = o3d.utility.Vector3dVector(np.zeros((3, 3)))
    for obj in (poly.points, tm.vertices, vector, [[0.0, 1.0, 2.0]], np.zeros((2, 3)), "text"):
        assert coerce(obj) is obj
    assert isinstance(coerce(poly), Mesh) and isinstance(coerce(pv.PolyData(np.zeros((3, 3)))), PointCloud)
    assert isinstance(coerce(tm), Mesh) and isinstance(coerce(trimesh.primitives.Box()), Mesh)

    class Subclass(pv.PolyData):  # defined here: found by its base class's module
        pass

    assert isinstance(coerce(Subclass(np.zeros((3, 3)))), PointCloud)


@pytest.fixture(scope="module")
def bunny_mesh() -> Mesh:
    """The bunny at res2 from the shared data (8,171 vertices, open), else the synthetic blob."""
    from conftest import SHARED_DATA

    path = SHARED_DATA / "bunny" / "reconstruction" / "bun_zipper_res2.ply"
    return scanmesh.read(path) if path.is_file() else make_shape("blob").truth_mesh(48)


def foreign_forms(obj):
    """``obj`` (Mesh or PointCloud) as each installed library's object."""
    forms = {}
    for library in LIBRARIES:
        try:
            __import__(library)
        except ImportError:
            continue
        forms[library] = getattr(obj, f"to_{library}")()
    if not forms:
        pytest.skip("none of trimesh, Open3D, PyVista is installed")
    return forms


def test_point_functions_take_foreign_objects(bunny_mesh):
    cloud = bunny_mesh.to_cloud()
    P = cloud.points
    hull = scanmesh.convex_hull_3d(P)
    tree = scanmesh.emst(P)
    normals = scanmesh.estimate_normals(P)
    oriented = scanmesh.orient_normals(P, normals)
    for library, obj in {**foreign_forms(cloud), **{f"{k} mesh": v for k, v in foreign_forms(bunny_mesh).items()}}.items():
        assert np.array_equal(scanmesh.convex_hull_3d(obj), hull), library
        got = scanmesh.emst(obj)
        assert np.array_equal(got.edges, tree.edges) and got.total == tree.total, library
        assert np.array_equal(scanmesh.estimate_normals(obj), normals), library
        assert np.array_equal(scanmesh.orient_normals(obj, normals), oriented), library


def test_planar_functions_keep_their_two_d_rule(bunny_mesh):
    P = bunny_mesh.vertices
    for name in ("delaunay", "convex_hull", "convex_layers"):
        function = getattr(scanmesh, name)
        with pytest.raises(ValueError) as expected:
            function(P)
        for library, obj in foreign_forms(bunny_mesh.to_cloud()).items():
            with pytest.raises(ValueError) as got:
                function(obj)
            assert str(got.value) == str(expected.value), (name, library)
    # the arrays these libraries hand out (pyvista_ndarray, trimesh's TrackedArray) are arrays, as before
    tri, hull = scanmesh.delaunay(P[:, :2]), scanmesh.convex_hull(P[:, :2])
    forms = foreign_forms(bunny_mesh)
    arrays = [forms["pyvista"].points] if "pyvista" in forms else []
    arrays += [forms["trimesh"].vertices] if "trimesh" in forms else []
    for points in arrays:
        assert np.array_equal(scanmesh.delaunay(points[:, :2]).triangles, tri.triangles)
        assert np.array_equal(scanmesh.convex_hull(points[:, :2]), hull)


def test_mesh_functions_take_foreign_meshes(bunny_mesh, tmp_path):
    mesh = bunny_mesh.with_(normals=None, attributes={}, metadata={})
    smooth = scanmesh.smooth(mesh, iterations=3)
    quality = scanmesh.quality(mesh).as_dict()
    picture = scanmesh.render(mesh, width=64, height=48)
    scanmesh.write(tmp_path / "ours.ply", mesh)
    faces, _ = scanmesh.make_manifold(mesh.vertices, mesh.faces)
    filled, _ = scanmesh.fill_holes(mesh.vertices, faces)
    forms = foreign_forms(mesh)
    for library, obj in forms.items():
        assert np.array_equal(scanmesh.smooth(obj, iterations=3).vertices, smooth.vertices), library
        assert scanmesh.quality(obj).as_dict() == quality, library
        assert np.array_equal(scanmesh.render(obj, width=64, height=48), picture), library
        scanmesh.write(tmp_path / f"{library}.ply", obj)
        assert (tmp_path / f"{library}.ply").read_bytes() == (tmp_path / "ours.ply").read_bytes(), library
        assert np.array_equal(scanmesh.make_manifold(obj, mesh.faces)[0], faces), library
        assert np.array_equal(scanmesh.fill_holes(obj, faces)[0], filled), library
    other = scanmesh.smooth(mesh, iterations=1)
    expected = scanmesh.compare(mesh, other, samples=2000).as_dict()
    others = foreign_forms(other)
    for library, obj in forms.items():
        for library2, obj2 in others.items():
            assert scanmesh.compare(obj, obj2, samples=2000).as_dict() == expected, (library, library2)
    from scanmesh.metrics import point_to_mesh_distance

    d, f, _ = point_to_mesh_distance(other.vertices, mesh)
    for library, obj in forms.items():
        d2, f2, _ = point_to_mesh_distance(others[library], obj)
        assert np.array_equal(d2, d) and np.array_equal(f2, f), library


def test_point_cloud_colours_render_the_same(bunny_mesh):
    rng = np.random.default_rng(3)
    cloud = bunny_mesh.to_cloud().with_(colors=rng.integers(0, 256, (len(bunny_mesh.vertices), 3)).astype(np.uint8), attributes={})
    picture = scanmesh.render(cloud, width=48, height=40)
    for library, obj in foreign_forms(cloud).items():
        assert np.array_equal(scanmesh.render(obj, width=48, height=40), picture), library


def test_reconstruct_and_merge_take_foreign_clouds(bunny_mesh):
    cloud = PointCloud(bunny_mesh.vertices)
    mesh = scanmesh.reconstruct(cloud, quiet=True)
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    pose = np.eye(4)
    pose[:3, :3] = R
    merged = scanmesh.merge_scans([cloud, cloud], [np.eye(4), pose])
    for library, obj in foreign_forms(cloud).items():
        got = scanmesh.reconstruct(obj, quiet=True)
        assert np.array_equal(got.vertices, mesh.vertices) and np.array_equal(got.faces, mesh.faces), library
        both = scanmesh.merge_scans([obj, obj], [np.eye(4), pose])
        assert np.array_equal(both.points, merged.points), library


def test_alignment_takes_foreign_clouds(bunny_mesh):
    target = PointCloud(bunny_mesh.vertices)
    angle = np.radians(4.0)
    R = np.array([[np.cos(angle), -np.sin(angle), 0.0], [np.sin(angle), np.cos(angle), 0.0], [0.0, 0.0, 1.0]])
    source = PointCloud(bunny_mesh.vertices @ R.T + [0.002, -0.001, 0.0])
    fine = scanmesh.align(source, target, init=np.eye(4))
    rough = scanmesh.register_global(source, target)
    views = scanmesh.align_scans([source, target])
    sources, targets = foreign_forms(source), foreign_forms(target)
    for library in sources:
        got = scanmesh.align(sources[library], targets[library], init=np.eye(4))
        assert np.array_equal(got.transform, fine.transform) and got.fitness == fine.fitness, library
        assert np.array_equal(scanmesh.register_global(sources[library], targets[library]).transform, rough.transform), library
    mixed = next(iter(sources.values())), target
    assert np.array_equal(scanmesh.align_scans(mixed).poses, views.poses)


# --- imports and missing libraries -------------------------------------------------------------------------


def test_import_scanmesh_imports_none_of_them():
    code = (
        "import sys, scanmesh, scanmesh.geometry, scanmesh.interop\n"
        "for name in scanmesh._EXPORTS: getattr(scanmesh, name)\n"
        f"print(sorted(m for m in {LIBRARIES!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("library", LIBRARIES)
def test_missing_library_names_the_extra(library, monkeypatch):
    monkeypatch.setitem(sys.modules, library, None)  # makes "import library" fail
    mesh = tricky_mesh()
    for call in (getattr(mesh, f"to_{library}"), getattr(mesh.to_cloud(), f"to_{library}"), lambda: getattr(Mesh, f"from_{library}")(object())):
        with pytest.raises(MissingDependencyError, match=rf"needs {library}") as exc:
            call()
        assert f"pip install scanmesh[{library}]" in str(exc.value)


def test_view_page_write_scans_and_point_functions_take_foreign_and_own_objects(tmp_path):
    """The entry points added with E57 and the viewer, and the array-only functions given scanmesh's own cloud."""
    o3d = pytest.importorskip("open3d")
    rng = np.random.default_rng(18)
    points = rng.random((200, 3))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    page = scanmesh.view_page(pcd, tmp_path / "pcd.html")
    assert page.kind == "points" and page.points == 200
    scanmesh.write_scans(tmp_path / "two.e57", [pcd, scanmesh.PointCloud(points)])
    back = scanmesh.read_scans(tmp_path / "two.e57")
    np.testing.assert_array_equal(back[0].points, points)
    np.testing.assert_array_equal(back[1].points, points)
    own = scanmesh.PointCloud(points)
    np.testing.assert_array_equal(scanmesh.estimate_normals(own), scanmesh.estimate_normals(points))
    np.testing.assert_array_equal(scanmesh.convex_hull_3d(own), scanmesh.convex_hull_3d(points))
    np.testing.assert_array_equal(scanmesh.emst(scanmesh.Mesh(points, np.empty((0, 3), int))).edges, scanmesh.emst(points).edges)


def test_scenes_tensor_geometry_and_meshes_alone_in_repair():
    """trimesh.Scene (what trimesh.load often gives), Open3D's tensor geometry, and
    make_manifold / fill_holes given one mesh object instead of vertices and faces."""
    trimesh = pytest.importorskip("trimesh")
    o3d = pytest.importorskip("open3d")
    box = trimesh.creation.box()
    scene = trimesh.Scene([box])
    np.testing.assert_array_equal(coerce(scene).faces, coerce(box).faces)
    legacy = o3d.geometry.TriangleMesh.create_box()
    tensor = o3d.t.geometry.TriangleMesh.from_legacy(legacy)
    np.testing.assert_array_equal(coerce(tensor).vertices, coerce(legacy).vertices)
    np.testing.assert_array_equal(coerce(tensor).faces, coerce(legacy).faces)
    assert scanmesh.quality(tensor).closed
    mesh = coerce(box)
    for given in (mesh, box, legacy):
        faces, _ = scanmesh.make_manifold(given)
        reference, _ = scanmesh.make_manifold(coerce(given).vertices, coerce(given).faces)
        np.testing.assert_array_equal(faces, reference)
    open_box = Mesh(mesh.vertices, mesh.faces[2:])
    filled, _ = scanmesh.fill_holes(open_box)
    np.testing.assert_array_equal(filled, scanmesh.fill_holes(open_box.vertices, open_box.faces)[0])
    with pytest.raises(TypeError, match="expects a mesh"):
        scanmesh.make_manifold(np.zeros((4, 3)))

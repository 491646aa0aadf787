"""Normals: PCA estimation against analytic normals and LAPACK, orientation by viewpoint and MST."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from scanmesh.errors import DegenerateInputError, InvalidDataError
from scanmesh.normals import LINE_SPREAD, estimate_normals, orient_normals
from scanmesh.synthetic import Blob, Sphere, Torus


def _abs_cos(a, b):
    return np.abs(np.einsum("ij,ij->i", a, b))


def test_plane_normals_are_the_plane_normal():
    rng = np.random.default_rng(1)
    uv = rng.uniform(-1, 1, size=(2000, 2))
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    pts = 1e6 + uv[:, :1] * e1 + uv[:, 1:] * e2  # far from the origin: centring must be local
    n = estimate_normals(pts, k=12)
    assert n.shape == (2000, 3) and n.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert _abs_cos(n, np.broadcast_to(axis, n.shape)).min() > 1 - 1e-9


def test_sphere_normals_match_the_analytic_ones():
    pts, truth = Sphere(2.0).sample_surface(20_000, seed=3)
    n = estimate_normals(pts)
    assert np.median(_abs_cos(n, truth)) > 0.9999
    assert _abs_cos(n, truth).min() > 0.99


@pytest.mark.parametrize("shape", [Torus(), Blob()])
def test_curved_shapes_normals_close_to_truth(shape):
    pts, truth = shape.sample_surface(30_000, seed=5)
    cos = _abs_cos(estimate_normals(pts, k=16), truth)
    assert np.median(cos) > 0.999
    assert np.quantile(cos, 0.01) > 0.95


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 40), st.integers(3, 20), st.integers(0, 2**31 - 1))
def test_matches_lapack_eigh(n, k, seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * rng.uniform(0.1, 10, size=3)
    got = estimate_normals(pts, k=k)
    _, nbr = cKDTree(pts).query(pts, k=min(k, n))
    nb = pts[nbr] - pts[nbr].mean(axis=1, keepdims=True)
    w, v = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb))
    ref = v[:, :, 0]
    well_posed = w[:, 1] - w[:, 0] > 1e-6 * w[:, 2]  # smallest eigenvalue not (nearly) repeated
    # neighbourhoods on a line (and those on the verge of it) are widened: not k's normals
    well_posed &= w[:, 1] > 1.01 * LINE_SPREAD * w[:, 2]
    assert (_abs_cos(got, ref)[well_posed] > 1 - 1e-8).all()


@pytest.mark.parametrize("ratio", [10, 20, 60])
def test_a_plane_sampled_along_lines_has_the_plane_normal(ratio):
    """Points along parallel lines ``ratio`` times farther apart than the points on each (a
    line scanner's sampling): a point's 16 nearest lie on its own line, which leaves the
    normal undetermined; the widened neighbourhood reaches the next lines."""
    rng = np.random.default_rng(ratio)
    step = 1.0 / ratio
    u, v = np.meshgrid(np.arange(0.0, 12.0, step), np.arange(0.0, 6.0, 1.0))
    uv = np.c_[u.ravel(), v.ravel()] + rng.normal(0.0, 0.02 * step, size=(u.size, 2))
    axis = np.array([2.0, -1.0, 2.0]) / 3.0
    e1 = np.cross(axis, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    pts = uv[:, :1] * e1 + uv[:, 1:] * e2
    _, nbr = cKDTree(pts).query(pts, k=16)
    assert np.mean(np.ptp(uv[nbr, 1], axis=1) < 0.5) > 0.9  # k=16 alone sees one line (but at the ends)
    n = estimate_normals(pts)
    assert _abs_cos(n, np.broadcast_to(axis, n.shape)).min() > np.cos(np.radians(1.0))


def test_a_line_scan_of_a_room_has_the_walls_normals():
    """A rotating line scanner (lines 4.5 degrees apart, points 0.3 degrees along them) in
    the synthetic room, 2 mm noise: k=16 normals were more than 10 degrees off the wall,
    floor or furniture face they lie on at 82% of the points (wrong about the line), the
    widened ones at 10% (at edges and corners; 7% for a 1 x 1 degree scanner)."""
    from scanmesh.synthetic import LineScanner, room, scan_scene

    scene = room()
    cloud = scan_scene(scene, LineScanner(4.5, 0.3), noise=0.002, seed=0, organized=False, parts=True)
    labels = [name.split()[-1] for name in scene.part_names]
    axis = np.array(["xyz".index(labels[p][0]) if len(labels[p]) == 2 and labels[p][0] in "xyz" else -1 for p in cloud.attributes["part"]])
    on_box = axis >= 0
    n = estimate_normals(cloud.points)
    off = np.degrees(np.arccos(np.clip(np.abs(n[on_box, axis[on_box]]), 0.0, 1.0)))
    assert np.median(off) < 2.0
    assert np.mean(off > 10.0) < 0.15


def test_tree_is_reused_and_inputs_untouched():
    pts, _ = Sphere().sample_surface(500, seed=0)
    pts.flags.writeable = False
    tree = cKDTree(pts)
    np.testing.assert_array_equal(estimate_normals(pts, tree=tree), estimate_normals(pts))
    with pytest.raises(ValueError, match="tree holds"):
        estimate_normals(pts[:100], tree=tree)


def test_bad_input():
    with pytest.raises(DegenerateInputError, match="at least 3 points"):
        estimate_normals(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="k >= 3"):
        estimate_normals(np.zeros((10, 3)), k=2)
    with pytest.raises(ValueError, match="shape"):
        estimate_normals(np.zeros((10, 2)))
    bad = np.zeros((10, 3))
    bad[4, 1] = np.nan
    with pytest.raises(InvalidDataError, match="point 4"):
        estimate_normals(bad)


def _scrambled(normals, seed):
    signs = np.where(np.random.default_rng(seed).random(len(normals)) < 0.5, -1.0, 1.0)
    return normals * signs[:, None]


@pytest.mark.parametrize("shape", [Sphere(), Torus(), Blob()], ids=lambda s: s.name)
def test_mst_orientation_points_outward_on_closed_shapes(shape):
    pts, truth = shape.sample_surface(20_000, seed=7)
    est = _scrambled(estimate_normals(pts), 1)
    est.flags.writeable = False
    out = orient_normals(pts, est)
    assert np.array_equal(np.abs(out), np.abs(est))  # only signs change
    assert (np.einsum("ij,ij->i", out, truth) > 0).all()
    inward = orient_normals(pts, est, outward=False)
    agree = np.einsum("ij,ij->i", inward, truth) > 0
    assert agree.all() or not agree.any()  # consistent, sign of the whole left as propagated


def test_noisy_sphere_orientation():
    # range noise of 0.4 spacings; orientation rules that trust the edge's elevation (a
    # circle through both points) left about 9,000 of these wrong: measured 2
    rng = np.random.default_rng(1)
    u = rng.normal(size=(20_000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts = u * (1 + 0.01 * rng.normal(size=(20_000, 1)))
    out = orient_normals(pts, estimate_normals(pts))
    assert (np.einsum("ij,ij->i", out, u) < 0).sum() <= 20


def test_each_component_oriented_on_its_own():
    a, na = Sphere(1.0).sample_surface(4000, seed=1)
    b, nb = Sphere(0.5).sample_surface(2000, seed=2)
    pts = np.concatenate([a, b + [5.0, 0.0, 0.0]])
    truth = np.concatenate([na, nb])
    out = orient_normals(pts, _scrambled(truth, 3))
    np.testing.assert_array_equal(out, truth)


def test_viewpoint_orientation():
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-1, 1, (500, 2)), np.zeros(500)]
    normals = _scrambled(np.tile([0.0, 0.0, 1.0], (500, 1)), 4)
    up = orient_normals(pts, normals, viewpoint=[0.0, 0.0, 10.0])
    down = orient_normals(pts, normals, viewpoint=[0.0, 0.0, -10.0])
    assert (up[:, 2] == 1.0).all() and (down[:, 2] == -1.0).all()


def test_orient_bad_input():
    pts = np.zeros((10, 3))
    with pytest.raises(ValueError, match="10 points but 9 normals"):
        orient_normals(pts, np.ones((9, 3)))
    with pytest.raises(ValueError, match="viewpoint"):
        orient_normals(pts, np.ones((10, 3)), viewpoint=[0.0, 1.0])


def test_bunny_orientation_agrees_with_the_reference_mesh(shared_data):
    from scanmesh import read

    mesh = read(shared_data / "bunny" / "reconstruction" / "bun_zipper.ply")
    used = np.unique(mesh.faces)
    v, f = mesh.vertices, mesh.faces
    face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    ref = np.zeros_like(v)
    for c in range(3):
        np.add.at(ref, f[:, c], face_n)
    pts = v[used]
    out = orient_normals(pts, estimate_normals(pts))
    assert (np.einsum("ij,ij->i", out, ref[used]) > 0).mean() > 0.999


@pytest.mark.parametrize("exponent", [-300, 300, 1000])
def test_far_out_units_give_the_same_normals(exponent):
    # covariances and squared distances of 1e160-sized coordinates overflowed
    pts, _ = Blob().sample_surface(3000, seed=4)
    base = orient_normals(pts, estimate_normals(pts))
    s = 2.0**exponent
    np.testing.assert_array_equal(orient_normals(pts * s, estimate_normals(pts * s)), base)

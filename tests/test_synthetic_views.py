"""The partial-view generator of scanmesh.synthetic.views: overlap, exact truth, noise,
outliers, determinism, the error measure and the oracle floor."""

import math

import numpy as np
import pytest

import scanmesh
from scanmesh import synthetic
from scanmesh.rendering import vertex_normals
from scanmesh.transforms import apply_transform, invert_rigid, is_rotation, rigid


def _model(mesh):
    return mesh.vertices, vertex_normals(mesh.vertices, mesh.faces)


@pytest.fixture(scope="module")
def blob():
    return _model(synthetic.Blob().truth_mesh(64))


@pytest.fixture(scope="module")
def real_models(shared_data):
    paths = ("bunny/reconstruction/bun_zipper.ply", "dragon/dragon_small.obj")
    return {p: _model(scanmesh.read(shared_data / p)) for p in paths}


def _rz(degrees):
    a = math.radians(degrees)
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("overlap", [0.3, 0.4, 0.5, 0.6, 0.7])
def test_overlap_achieved_on_the_blob(blob, overlap):
    for seed in range(3):
        pair = synthetic.view_pair(*blob, overlap, np.random.default_rng(seed))
        assert abs(pair.overlap - overlap) <= 0.02
        s, _ = pair.shared_rows()
        views = (pair.source_index >= 0).sum(), (pair.target_index >= 0).sum()
        assert len(s) / min(views) == pytest.approx(pair.overlap)


def test_overlap_achieved_on_real_models(real_models):
    for vertices, normals in real_models.values():
        spacing = synthetic.model_spacing(vertices)
        for k, overlap in enumerate((0.3, 0.5, 0.7)):
            pair = synthetic.view_pair(vertices, normals, overlap, np.random.default_rng(k), spacing=spacing)
            assert abs(pair.overlap - overlap) <= 0.02
            assert pair.spacing == spacing and pair.diagonal == pytest.approx(np.linalg.norm(np.ptp(vertices, axis=0)))


def test_views_are_the_vertices_facing_their_directions(blob):
    vertices, normals = blob
    pair = synthetic.view_pair(vertices, normals, 0.5, np.random.default_rng(4))
    for index, d in ((pair.target_index, pair.directions[0]), (pair.source_index, pair.directions[1])):
        assert np.array_equal(np.sort(index[index >= 0]), np.flatnonzero(normals @ d > 0))


def test_truth_is_rigid_and_maps_the_noiseless_source_onto_the_noiseless_target(blob):
    vertices, normals = blob
    for seed in range(5):
        pair = synthetic.view_pair(vertices, normals, 0.5, np.random.default_rng(seed), noise=0.0, outliers=0.0)
        assert is_rotation(pair.truth) and np.array_equal(pair.truth[3], [0, 0, 0, 1])
        assert np.array_equal(pair.target, vertices[pair.target_index])
        back = apply_transform(pair.source, pair.truth)
        np.testing.assert_allclose(back, vertices[pair.source_index], rtol=0, atol=1e-12 * pair.diagonal)
        s, t = pair.shared_rows()
        assert np.array_equal(pair.source_index[s], pair.target_index[t])
        np.testing.assert_allclose(back[s], pair.target[t], rtol=0, atol=1e-12 * pair.diagonal)
        assert synthetic.oracle_floor(pair) == pytest.approx((0.0, 0.0), abs=1e-6)


def test_the_motion_moves_the_source_view_centroid_by_at_most_max_translation(blob):
    vertices, normals = blob
    shifts = []
    for seed in range(20):
        pair = synthetic.view_pair(vertices, normals, 0.5, np.random.default_rng(seed), noise=0.0, outliers=0.0, max_translation=0.3)
        c = vertices[pair.source_index].mean(axis=0)
        moved = apply_transform(c[None], invert_rigid(pair.truth))[0]
        shifts.append(np.linalg.norm(moved - c) / pair.diagonal)
    assert max(shifts) <= 0.3 and min(shifts) < 0.15 < max(shifts)
    still = synthetic.view_pair(vertices, normals, 0.5, np.random.default_rng(0), noise=0.0, outliers=0.0, max_translation=0.0)
    c = vertices[still.source_index].mean(axis=0)
    np.testing.assert_allclose(apply_transform(c[None], still.truth)[0], c, atol=1e-12)


def test_outliers_count_and_lie_in_the_views_box(blob):
    vertices, normals = blob
    pair = synthetic.view_pair(vertices, normals, 0.4, np.random.default_rng(7), outliers=0.05)
    for points, index in ((pair.source, pair.source_index), (pair.target, pair.target_index)):
        inliers = index >= 0
        assert (~inliers).sum() == round(0.05 * inliers.sum())
        lo, hi = points[inliers].min(axis=0), points[inliers].max(axis=0)
        assert np.all(points[~inliers] >= lo) and np.all(points[~inliers] <= hi)
        assert not np.all(np.diff(np.flatnonzero(~inliers)) == 1)  # shuffled in, not a block at the end
    none = synthetic.view_pair(vertices, normals, 0.4, np.random.default_rng(7), outliers=0.0)
    assert np.all(none.source_index >= 0) and np.all(none.target_index >= 0)


@pytest.mark.parametrize("kind", synthetic.NOISE_KINDS)
def test_noise_scale(blob, kind):
    vertices, normals = blob
    pair = synthetic.view_pair(vertices, normals, 0.7, np.random.default_rng(3), noise=0.5, outliers=0.0, noise_kind=kind)
    e = pair.target - vertices[pair.target_index]
    sigma = 0.5 * pair.spacing
    if kind == "axis":
        np.testing.assert_allclose(e.std(axis=0), sigma, rtol=0.1)
    else:
        assert np.sqrt(np.mean(np.sum(e**2, axis=1))) == pytest.approx(sigma, rel=0.05)


def test_deterministic_for_a_seed(blob):
    a, b, c = (synthetic.view_pair(*blob, 0.5, np.random.default_rng(s)) for s in (11, 11, 12))
    for name in ("source", "target", "truth", "source_index", "target_index"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert a.overlap == b.overlap
    assert not np.array_equal(a.truth, c.truth)


def test_arrays_are_read_only(blob):
    pair = synthetic.view_pair(*blob, 0.5, np.random.default_rng(0))
    with pytest.raises(ValueError):
        pair.source[0, 0] = 0.0


def test_model_spacing_counts_duplicates_once():
    grid = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0), [0.0]), axis=-1).reshape(-1, 3)
    assert synthetic.model_spacing(grid) == 1.0
    assert synthetic.model_spacing(np.concatenate([grid, grid])) == 1.0


def test_registration_error_of_known_transforms():
    rng = np.random.default_rng(0)
    source = rng.normal(size=(50, 3)) + [3.0, -1.0, 2.0]
    truth = rigid(_rz(30.0), np.array([0.5, 0.2, -0.1]))
    assert synthetic.registration_error(truth, truth, source) == pytest.approx((0.0, 0.0), abs=1e-12)
    # off by a shift d after the truth: no rotation error, translation error |d|
    d = np.array([0.3, -0.4, 0.0])
    assert synthetic.registration_error(rigid(np.eye(3), d) @ truth, truth, source) == pytest.approx((0.0, 0.5))
    # off by 2 degrees about the source centroid: rotation error 2, centroid in place
    c = source.mean(axis=0)
    about_c = rigid(_rz(2.0), c - _rz(2.0) @ c)
    assert synthetic.registration_error(truth @ about_c, truth, source) == pytest.approx((2.0, 0.0), abs=1e-9)
    # about the origin instead: the centroid moves by |R c - c|
    rot, shift = synthetic.registration_error(truth @ rigid(_rz(2.0), np.zeros(3)), truth, source)
    assert rot == pytest.approx(2.0) and shift == pytest.approx(np.linalg.norm(_rz(2.0) @ c - c))
    assert synthetic.registration_error(truth @ rigid(_rz(180.0), np.zeros(3)), truth, source)[0] == pytest.approx(180.0)


def test_oracle_floor_is_small_but_positive_under_noise(blob):
    pair = synthetic.view_pair(*blob, 0.5, np.random.default_rng(1))
    rot, shift = synthetic.oracle_floor(pair)
    assert 0.0 < rot < 0.5 and 0.0 < shift < 1e-2 * pair.diagonal


@pytest.mark.parametrize(
    "kwargs",
    [
        {"overlap": 0.0},
        {"overlap": 1.0},
        {"overlap": -0.2},
        {"overlap": 1.5},
        {"overlap": float("nan")},
        {"noise": -0.1},
        {"noise": float("inf")},
        {"outliers": 1.0},
        {"outliers": -0.01},
        {"max_translation": -1.0},
        {"noise_kind": "gaussian"},
        {"spacing": 0.0},
        {"rng": 0},
    ],
)
def test_bad_arguments_raise(blob, kwargs):
    args = {"overlap": 0.5, "rng": np.random.default_rng(0), **kwargs}
    with pytest.raises(ValueError):
        synthetic.view_pair(*blob, args.pop("overlap"), args.pop("rng"), **args)


def test_mismatched_or_missing_normals_raise(blob):
    vertices, normals = blob
    with pytest.raises(ValueError, match="shape"):
        synthetic.view_pair(vertices, normals[:-1], 0.5, np.random.default_rng(0))
    with pytest.raises(ValueError, match="3 vertices"):
        synthetic.view_pair(vertices, np.zeros_like(normals), 0.5, np.random.default_rng(0))

"""Smoothing: planes stay planes, noise goes down, Taubin keeps the volume, boundaries stay put."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import scanmesh
from scanmesh.geometry import Mesh
from scanmesh.metrics.measures import corner_angles, signed_volume
from scanmesh.smoothing import smooth
from scanmesh.synthetic.tessellate import holed_square, icosphere

METHODS = ("taubin", "laplacian", "cotangent")


def _noisy_sphere(level=4, sigma=0.01, seed=0):
    V, F = icosphere(level)
    rng = np.random.default_rng(seed)
    return Mesh(V * (1.0 + sigma * rng.standard_normal(len(V)))[:, None], F), Mesh(V, F)


def _lattice(rows=14, cols=14, jitter=0.08, seed=1):
    """A jittered equilateral lattice in the plane: ``(P (n, 2), F (m, 3))``, every angle acute."""
    rng = np.random.default_rng(seed)
    j, i = np.mgrid[0:rows, 0:cols]
    P = np.column_stack([(i + 0.5 * (j % 2)).ravel(), (j * np.sqrt(3) / 2).ravel()]).astype(float)
    P += rng.uniform(-jitter, jitter, P.shape)
    at = np.arange(rows * cols).reshape(rows, cols)
    faces = []
    for r in range(rows - 1):
        a, b, c, d = at[r, :-1], at[r, 1:], at[r + 1, :-1], at[r + 1, 1:]  # c, d: the row above
        if r % 2 == 0:  # the row above is shifted right
            faces += [np.column_stack([a, b, c]), np.column_stack([b, d, c])]
        else:
            faces += [np.column_stack([a, d, c]), np.column_stack([a, b, d])]
    return P, np.concatenate(faces)


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def _boundary_vertices(faces):
    from scanmesh.mesh_topology import boundary_edges

    return np.unique(boundary_edges(faces))


def _scipy_steps(V, F, factors, *, fixed_boundary=True, cotangent=False):
    """The oracle: the steps with the operator as a scipy CSR matrix built from the faces.

    Rows hold their columns in ascending order, the order the kernel sums them in, so the
    uniform steps agree to the bit (``1.0 * x`` is exact); cotangent weights come from their
    own formula here, so they agree to rounding only.
    """
    import scipy.sparse as sp

    n = len(V)
    u, v = F.ravel(), np.roll(F, -1, axis=1).ravel()  # the half-edges a->b, b->c, c->a
    edges, counts = np.unique(np.sort(np.column_stack([u, v]), axis=1), axis=0, return_counts=True)
    if cotangent:  # the corner opposite each half-edge, (cot) / 2 per face on both directions
        w = np.roll(F, 1, axis=1).ravel()
        a, b = V[u] - V[w], V[v] - V[w]
        cot = np.einsum("ij,ij->i", a, b) / np.linalg.norm(np.cross(a, b), axis=1) / 2.0
        A = sp.coo_matrix((np.r_[cot, cot], (np.r_[u, v], np.r_[v, u])), shape=(n, n)).tocsr()
        A.data = np.maximum(A.data, 0.0)
    else:
        A = sp.coo_matrix((np.ones(2 * len(u)), (np.r_[u, v], np.r_[v, u])), shape=(n, n)).tocsr()
    A.sum_duplicates()
    A.sort_indices()
    degree = np.diff(A.indptr)
    if cotangent:
        row_sum = np.asarray(A.sum(axis=1)).ravel()
        rows = np.repeat(np.arange(n), degree)
        A.data = np.where(row_sum[rows] > 0, A.data / np.where(row_sum > 0, row_sum, 1.0)[rows], 1.0 / degree[rows])
        scale = np.ones(n)
    else:
        A.data[:] = 1.0
        scale = 1.0 / np.maximum(degree, 1)
    movable = degree > 0
    if fixed_boundary:
        movable[edges[counts == 1].ravel()] = False
    X = np.array(V, dtype=np.float64)
    for f in factors:
        avg = (A @ X) * scale[:, None]
        X[movable] = X[movable] + f * (avg[movable] - X[movable])
    return X


@pytest.mark.parametrize("fixed_boundary", [True, False])
@pytest.mark.parametrize("method", METHODS)
def test_steps_match_a_scipy_sparse_oracle(method, fixed_boundary):
    P, F = holed_square(1.0, (0.0, 0.0), 0.4, 10)
    V = np.column_stack([P, 0.05 * np.random.default_rng(4).standard_normal(len(P))])
    V = np.vstack([V, [[3.0, 3.0, 3.0]]])  # a vertex in no face
    out = smooth(Mesh(V, F), method=method, iterations=6, lam=0.6, mu=-0.65, fixed_boundary=fixed_boundary).vertices
    factors = [0.6, -0.65] * 6 if method == "taubin" else [0.6] * 6
    ref = _scipy_steps(V, F, factors, fixed_boundary=fixed_boundary, cotangent=method == "cotangent")
    tolerance = 1e-13 if method == "cotangent" else 1e-15
    assert np.abs(out - ref).max() <= tolerance * np.abs(V).max()


def test_bunny_taubin_matches_the_scipy_sparse_oracle(shared_data):
    bunny = scanmesh.read(shared_data / "bunny" / "reconstruction" / "bun_zipper.ply")
    out = smooth(bunny, iterations=100).vertices
    ref = _scipy_steps(bunny.vertices, np.asarray(bunny.faces), [0.5, -0.5] * 100)
    assert np.abs(out - ref).max() <= 1e-15 * np.abs(bunny.vertices).max()


def _brute_force_steps(V, F, factors, *, fixed_boundary=True, cotangent=False):
    """The oracle in plain Python over dicts, sharing nothing with the package: the edges of
    the faces that repeat no vertex, each row's neighbours summed in ascending order."""
    n = len(V)
    faces_on, cot = {}, {}
    for a, b, c in np.asarray(F).tolist():
        if len({a, b, c}) < 3:
            continue
        for u, v, o in ((a, b, c), (b, c, a), (c, a, b)):
            e = (min(u, v), max(u, v))
            faces_on[e] = faces_on.get(e, 0) + 1
            p, q = V[u] - V[o], V[v] - V[o]
            cot[e] = cot.get(e, 0.0) + float(p @ q) / float(np.linalg.norm(np.cross(p, q))) / 2.0
    rows = [[] for _ in range(n)]
    for i, j in sorted(faces_on):
        rows[i].append(j)
        rows[j].append(i)
    rows = [sorted(r) for r in rows]
    boundary = {i for e, count in faces_on.items() if count == 1 for i in e}
    weights = []
    for i, row in enumerate(rows):
        if not cotangent:
            weights.append(None)
            continue
        w = [max(cot[min(i, j), max(i, j)], 0.0) for j in row]
        total = sum(w)
        weights.append([x / total for x in w] if total > 0 else [1.0 / len(row)] * len(row) if row else [])
    X = [list(map(float, p)) for p in V]
    for f in factors:
        Y = [p[:] for p in X]
        for i, row in enumerate(rows):
            if not row or (fixed_boundary and i in boundary):
                continue
            for k in range(3):
                s = 0.0
                if weights[i] is None:
                    for j in row:
                        s += X[j][k]
                    s *= 1.0 / len(row)
                else:
                    for j, w in zip(row, weights[i]):
                        s += w * X[j][k]
                Y[i][k] = X[i][k] + f * (s - X[i][k])
        X = Y
    return np.array(X).reshape(-1, 3)


def _fan(spokes, seed):
    """A closed-fan disc: centre 0 in ``spokes`` faces (longer than the kernel's fixed-length
    rows), rim vertices 1..spokes, jittered off the plane."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0 * np.pi, spokes, endpoint=False)
    V = np.column_stack([np.r_[0.0, np.cos(t)], np.r_[0.0, np.sin(t)], 0.1 * rng.standard_normal(spokes + 1)])
    rim = np.arange(1, spokes + 1)
    return V, np.column_stack([np.zeros(spokes, int), rim, np.roll(rim, -1)])


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(4, 14),
    m=st.integers(1, 40),
    method=st.sampled_from(METHODS),
    fixed_boundary=st.booleans(),
)
def test_random_face_soups_match_a_brute_force_oracle(seed, n, m, method, fixed_boundary):
    # random triples: repeated and degenerate faces, edges in 3+ faces, rows longer than the
    # kernel's fixed-length ones, vertices in no face
    rng = np.random.default_rng(seed)
    V = rng.standard_normal((n, 3))
    F = rng.integers(0, n, (m, 3))
    factors = [0.6, -0.65] * 3 if method == "taubin" else [0.6] * 3
    out = smooth(Mesh(V, F), method=method, iterations=3, lam=0.6, mu=-0.65, fixed_boundary=fixed_boundary).vertices
    ref = _brute_force_steps(V, F, factors, fixed_boundary=fixed_boundary, cotangent=method == "cotangent")
    if method == "cotangent":
        # the cotangents come from their own formula here; a cotangent's rounding error grows
        # like 1 / sin^2 of its angle
        good = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
        a, b = V[F[good, 1]] - V[F[good, 0]], V[F[good, 2]] - V[F[good, 0]]
        sines = [np.linalg.norm(np.cross(u, v), axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1) for u, v in ((a, b), (-a, b - a), (a - b, -b))]
        worst = min((x.min() for x in sines if len(x)), default=1.0)
        assume(worst > 1e-4)
        assert np.abs(out - ref).max() <= 1e-13 / worst**2 * max(1.0, np.abs(ref).max())
    else:
        assert np.array_equal(out, ref)  # the same sums in the same order, to the bit


@pytest.mark.parametrize("spokes", [5, 7, 8, 40])
@pytest.mark.parametrize("method", METHODS)
def test_fans_short_and_long_rows_match_the_brute_force_oracle(method, spokes):
    V, F = _fan(spokes, seed=spokes)
    factors = [0.5, -0.53] * 4 if method == "taubin" else [0.5] * 4
    out = smooth(Mesh(V, F), method=method, iterations=4, mu=-0.53, fixed_boundary=False).vertices
    ref = _brute_force_steps(V, F, factors, fixed_boundary=False, cotangent=method == "cotangent")
    assert np.abs(out - ref).max() <= (1e-12 if method == "cotangent" else 0.0)
    assert np.abs(out[0] - V[0]).max() > 1e-3  # the centre (a long row past ROW_WIDTH = 7) moved


def test_repeated_calls_agree_to_the_bit():
    noisy, _ = _noisy_sphere(level=3)
    for method in METHODS:
        a, b = (smooth(noisy, method=method, iterations=7).vertices for _ in range(2))
        assert np.array_equal(a, b)


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(seed=st.integers(0, 2**31), n=st.integers(1, 14), m=st.integers(0, 40))
def test_neighbour_rows_agree_with_the_edge_table(seed, n, m):
    from scanmesh.mesh_topology import boundary_edges, edge_faces
    from scanmesh.smoothing import _vertex_neighbours

    F = np.random.default_rng(seed).integers(0, n, (m, 3))
    indptr, neighbours, on_boundary, closed = _vertex_neighbours(F, n)
    table = edge_faces(F, n)
    pairs = sorted({(i, int(j)) for i in range(n) for j in neighbours[indptr[i] : indptr[i + 1]]})
    both = sorted({(int(i), int(j)) for i, j in table.edges} | {(int(j), int(i)) for i, j in table.edges})
    assert pairs == both
    assert all(np.all(np.diff(neighbours[indptr[i] : indptr[i + 1]]) > 0) for i in range(n))  # ascending, no repeat
    expected = np.zeros(n, bool)
    expected[boundary_edges(F, edges=table).ravel()] = True
    assert np.array_equal(on_boundary, expected)
    assert closed == bool(np.all(table.counts == 2))


@pytest.mark.parametrize("method", METHODS)
def test_a_tilted_plane_stays_a_plane(method):
    P, F = holed_square(1.0, (0.2, 0.1), 0.3, 12)
    z = 0.3 * P[:, 0] - 0.7 * P[:, 1] + 2.0
    rng = np.random.default_rng(0)
    xy = P + rng.uniform(-0.01, 0.01, P.shape)  # irregular in the plane, still on it
    V = np.column_stack([xy, 0.3 * xy[:, 0] - 0.7 * xy[:, 1] + 2.0])
    out = smooth(Mesh(V, F), method=method, iterations=20)
    residual = out.vertices[:, 2] - (0.3 * out.vertices[:, 0] - 0.7 * out.vertices[:, 1] + 2.0)
    assert np.abs(residual).max() < 1e-12
    assert not np.allclose(out.vertices, V)  # it did move (tangentially)
    assert z.shape == (len(P),)


@pytest.mark.parametrize("method", METHODS)
def test_noise_on_a_sphere_goes_down(method):
    noisy, _ = _noisy_sphere()
    before = np.sqrt(np.mean((np.linalg.norm(noisy.vertices, axis=1) - 1.0) ** 2))
    out = smooth(noisy, method=method, iterations=10)
    r = np.linalg.norm(out.vertices, axis=1)
    # distance to the true sphere after removing the uniform shrink (Laplacian's bias)
    after = np.sqrt(np.mean((r / r.mean() - 1.0) ** 2))
    assert after < 0.5 * before


def test_taubin_keeps_the_volume_where_laplacian_shrinks():
    noisy, truth = _noisy_sphere()
    taubin = smooth(noisy, method="taubin", iterations=50).metadata["smoothing"]
    laplacian = smooth(noisy, method="laplacian", iterations=50).metadata["smoothing"]
    assert abs(taubin["volume_change"]) < 1e-3
    assert laplacian["volume_change"] < -0.05
    assert taubin["volume_before"] == pytest.approx(signed_volume(noisy.vertices, noisy.faces))
    assert abs(taubin["volume_after"] / signed_volume(truth.vertices, truth.faces) - 1.0) < 2e-3


def test_taubin_with_open3d_mu_inflates_as_documented():
    noisy, _ = _noisy_sphere()
    classic = smooth(noisy, iterations=50, mu=-0.53).metadata["smoothing"]["volume_change"]
    assert classic > 5e-3  # the pass band below 1/lam + 1/mu is amplified


def test_bunny_taubin_100_iterations_volume_within_a_thousandth(shared_data):
    bunny = scanmesh.read(shared_data / "bunny" / "reconstruction" / "bun_zipper.ply")
    out = smooth(bunny, iterations=100)
    change = signed_volume(out.vertices, out.faces) / signed_volume(bunny.vertices, bunny.faces) - 1.0
    assert abs(change) < 1e-3
    assert "volume_change" not in out.metadata["smoothing"]  # open mesh: not reported
    assert out.metadata["smoothing"]["fixed_vertices"] == 223


@pytest.mark.parametrize("method", METHODS)
def test_boundary_is_fixed_unless_asked(method):
    P, F = holed_square(1.0, (0.0, 0.0), 0.4, 10)
    rng = np.random.default_rng(2)
    V = np.column_stack([P, 0.05 * rng.standard_normal(len(P))])
    boundary = _boundary_vertices(F)
    assert len(boundary) > 0
    fixed = smooth(Mesh(V, F), method=method, iterations=5)
    assert np.array_equal(fixed.vertices[boundary], V[boundary])
    assert fixed.metadata["smoothing"]["fixed_vertices"] == len(boundary)
    free = smooth(Mesh(V, F), method=method, iterations=5, fixed_boundary=False)
    assert not np.allclose(free.vertices[boundary], V[boundary])
    assert free.metadata["smoothing"]["fixed_vertices"] == 0


def test_input_is_not_modified_and_other_fields_are_kept():
    noisy, _ = _noisy_sphere(level=2)
    V = noisy.vertices.copy()
    colored = noisy.with_(
        normals=V / np.linalg.norm(V, axis=1, keepdims=True),
        colors=np.full((len(V), 3), 7, np.uint8),
        metadata={"source": "test"},
    )
    out = smooth(colored, iterations=4)
    assert np.array_equal(colored.vertices, V)
    assert out.faces is colored.faces or np.array_equal(out.faces, colored.faces)
    assert np.array_equal(out.colors, colored.colors)
    assert out.normals is None  # stale after moving the vertices
    assert out.metadata["source"] == "test" and out.metadata["smoothing"]["method"] == "taubin"


def test_cotangent_does_not_move_a_flat_acute_mesh():
    P, F = _lattice()
    flat = np.column_stack([P, np.zeros(len(P))])
    assert np.degrees(corner_angles(flat, F)).max() < 90.0
    V = flat @ _rotation(3).T + np.array([5.0, -3.0, 1.0])
    interior = np.setdiff1d(np.arange(len(V)), _boundary_vertices(F))
    cot = smooth(Mesh(V, F), method="cotangent", iterations=10)
    # linear precision: with no clamped weight, the cotangent-weighted average of a flat star is its centre
    assert np.abs(cot.vertices - V).max() < 1e-12
    uniform = smooth(Mesh(V, F), method="laplacian", iterations=10)
    assert np.abs(uniform.vertices[interior] - V[interior]).max() > 1e-3


def test_cotangent_clamps_obtuse_weights():
    # a fan around vertex 0 with one very obtuse face pair: negative weight clamped at 0
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -0.05, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    out = smooth(Mesh(V, F), method="cotangent", iterations=1, fixed_boundary=True)
    assert np.array_equal(out.vertices, V)  # all vertices are on the boundary
    out = smooth(Mesh(V, F), method="cotangent", iterations=1, fixed_boundary=False, lam=1.0)
    assert np.isfinite(out.vertices).all()
    # vertex 0 moves to a convex combination of its neighbours: inside their box
    assert (out.vertices[0] >= V[1:].min(axis=0) - 1e-15).all() and (out.vertices[0] <= V[1:].max(axis=0) + 1e-15).all()


def test_vertices_in_no_face_stay_and_zero_iterations_is_identity():
    noisy, _ = _noisy_sphere(level=2)
    V = np.vstack([noisy.vertices, [[9.0, 9.0, 9.0]]])
    out = smooth(Mesh(V, noisy.faces), iterations=3)
    assert np.array_equal(out.vertices[-1], V[-1])
    assert np.array_equal(smooth(noisy, iterations=0).vertices, noisy.vertices)


def test_closed_mesh_reports_volume():
    noisy, _ = _noisy_sphere(level=2)
    info = smooth(noisy, method="laplacian", iterations=2).metadata["smoothing"]
    assert info["volume_after"] < info["volume_before"]
    assert info["volume_change"] == pytest.approx(info["volume_after"] / info["volume_before"] - 1.0)


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    seed=st.integers(0, 2**31),
    method=st.sampled_from(METHODS),
    offset=st.sampled_from([0.0, 1e3, 1e6]),
)
def test_smoothing_commutes_with_rigid_motions(seed, method, offset):
    noisy, _ = _noisy_sphere(level=2, seed=seed % 1000)
    R = _rotation(seed)
    t = np.array([offset, -offset, 0.5 * offset])
    moved = Mesh(noisy.vertices @ R.T + t, noisy.faces)
    a = smooth(noisy, method=method, iterations=3).vertices @ R.T + t
    b = smooth(moved, method=method, iterations=3).vertices
    assert np.abs(a - b).max() <= 1e-12 * max(1.0, offset) * 16


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"method": "bilateral"}, "method must be one of"),
        ({"iterations": -1}, "an integer in 0..1,000,000"),
        ({"iterations": 2.5}, "an integer in 0..1,000,000"),
        ({"iterations": 10**20}, "an integer in 0..1,000,000"),
        ({"lam": 0.0}, "lam must lie in"),
        ({"lam": 0.5, "mu": -0.4}, "mu <= -lam"),
    ],
)
def test_bad_options(kwargs, message):
    noisy, _ = _noisy_sphere(level=1)
    with pytest.raises(ValueError, match=message):
        smooth(noisy, **kwargs)


def test_non_finite_vertices_are_an_error():
    V, F = icosphere(1)
    V = V.copy()
    V[3, 1] = np.nan
    with pytest.raises(scanmesh.InvalidDataError, match="point 3"):
        smooth(Mesh(V, F))


@pytest.mark.parametrize("method", ["taubin", "laplacian", "cotangent"])
@pytest.mark.parametrize("exponent", [-300, 300])
def test_far_out_units_smooth_the_same(method, exponent):
    # cotangents and the volume multiply coordinates: 1e160 gave a NaN volume
    v, f = icosphere(2)
    base = smooth(Mesh(v * [1.0, 0.8, 1.3], f), method=method, iterations=5)
    s = 2.0**exponent
    out = smooth(Mesh(v * [1.0, 0.8, 1.3] * s, f), method=method, iterations=5)
    np.testing.assert_array_equal(out.vertices, base.vertices * s)
    info, ref = out.metadata["smoothing"], base.metadata["smoothing"]
    assert info["volume_change"] == ref["volume_change"]
    assert info["volume_before"] == ref["volume_before"] * s**3

"""In-circle ties (cocircular points) broken by the symbolic perturbation keyed on coordinates.

Each point's lift ``x² + y²`` is raised by ``eps^(1 + rank)``, ``rank`` its lexicographic
(x, then y) order, so the Delaunay triangulation is unique; every method must return it,
whatever the input order, and a triangle of DT(P) with its vertices in a subset S is one of
DT(S) (what the tiled engine relies on). The predicate is checked against two Fraction
oracles: the 4x4 determinant of the lifted points actually raised by a concrete small
eps, and the explicit cofactor expansion.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scanmesh.delaunay2d import delaunay
from scanmesh.errors import DegenerateInputError
from scanmesh.predicates import incircle_keyed_xy, incircle_perturbed, incircle_tie
from tests.oracles import check_delaunay, incircle_exact, orient2d_exact
from tests.strategies import CIRCLE_625, hard_point_sets
from tests.test_delaunay import _collinear_runs, _grid, _with_duplicates

METHODS = ("dnc", "incremental", "layers")
# eps = 2^-EPS_BITS. The 4-point cases below have coordinates that are multiples of 2^-34 with
# differences below 2^16, so a non-zero determinant is at least 2^-136, a non-zero lift
# cofactor at least 2^-68 and all four together below 2^35: eps * 2^35 is below both, so the
# sign at this eps is that of the perturbed predicate (the eps^(1 + key) terms are linear).
EPS_BITS = 300


# ---------------------------------------------------------------- Fraction oracles


def _fr(p):
    return Fraction(float(p[0])), Fraction(float(p[1]))


def _det(m):
    """Exact determinant of a small square matrix of Fractions (Laplace along the first row)."""
    if len(m) == 1:
        return m[0][0]
    return sum((-1) ** j * m[0][j] * _det([row[:j] + row[j + 1 :] for row in m[1:]]) for j in range(len(m)) if m[0][j])


def _sign(v) -> int:
    return (v > 0) - (v < 0)


def _lex_keys(pts):
    """Each point's rank in lexicographic (x, y) order among ``pts``, equal points sharing one."""
    return [sum(1 for q in pts if (float(q[0]), float(q[1])) < (float(p[0]), float(p[1]))) for p in pts]


def perturbed_sign_eps(pts, keys, bits=EPS_BITS) -> int:
    """Sign of ``det[x, y, x² + y² + eps^(1 + key), 1]`` over the four rows, eps = 2^-bits, in Fractions."""
    eps = Fraction(1, 2**bits)
    rows = []
    for p, k in zip(pts, keys):
        x, y = _fr(p)
        rows.append([x, y, x * x + y * y + eps ** (1 + k), Fraction(1)])
    return _sign(_det(rows))


def perturbed_sign_cofactors(pts, keys) -> int:
    """The same sign by the cofactor expansion: the determinant, else the lift cofactors
    ``(-1)^r orient(other three)`` in increasing key order; 0 for equal keys (the same point)."""
    a, b, c, d = pts
    s = incircle_exact(a, b, c, d)
    if s:
        return s
    if len(set(keys)) < 4:
        return 0
    for r in sorted(range(4), key=lambda r: keys[r]):
        others = [pts[i] for i in range(4) if i != r]
        m = (-1) ** r * orient2d_exact(*others)
        if m:
            return m
    return 0


def perturbed_delaunay_bruteforce(pts) -> set[tuple[int, int, int]]:
    """Every triangle (sorted indices) of distinct ``pts`` whose perturbed circle holds no other point."""

    def outside(a, b, c, m):
        four = [pts[a], pts[b], pts[c], pts[m]]
        return perturbed_sign_cofactors(four, _lex_keys(four)) < 0

    out = set()
    for i, j, k in itertools.combinations(range(len(pts)), 3):
        o = orient2d_exact(pts[i], pts[j], pts[k])
        if o == 0:
            continue
        a, b, c = (i, j, k) if o > 0 else (i, k, j)
        if all(outside(a, b, c, m) for m in range(len(pts)) if m not in (i, j, k)):
            out.add((i, j, k))
    return out


# ---------------------------------------------------------------- helpers


def sorted_triples(tri) -> set[tuple[int, int, int]]:
    return set(map(tuple, np.sort(np.asarray(tri.triangles), axis=1).tolist()))


def coordinate_triples(tri, pts) -> set:
    return {tuple(sorted(map(tuple, pts[t].tolist()))) for t in np.asarray(tri.triangles)}


def check_perturbed_delaunay(tri, pts):
    """Every interior edge locally Delaunay under the perturbed predicate, strictly (the far
    vertex strictly outside): with the hull convex (:func:`check_delaunay`) this makes ``tri``
    the unique Delaunay triangulation of the perturbed points."""
    T, N = np.asarray(tri.triangles), np.asarray(tri.neighbors)
    t, j = np.nonzero(N >= 0)
    u = N[t, j]
    opposite = T[u][np.arange(len(u)), np.argmax(N[u] == t[:, None], axis=1)]
    s = incircle_perturbed(pts[T[t, 0]], pts[T[t, 1]], pts[T[t, 2]], pts[opposite])
    assert (s < 0).all(), f"{int((s >= 0).sum())} edges not locally Delaunay under the perturbation"


def all_methods(pts):
    """The three methods' triangulations; asserts they hold the identical triangles and are
    the Delaunay triangulation of the perturbed points. None when the input is degenerate."""
    try:
        ref = delaunay(pts, method="dnc")
    except DegenerateInputError:
        for method in METHODS[1:]:
            with pytest.raises(DegenerateInputError):
                delaunay(pts, method=method)
        return None
    out = {"dnc": ref}
    for method in METHODS[1:]:
        out[method] = delaunay(pts, method=method)
    expected = sorted_triples(ref)
    for method, tri in out.items():
        assert sorted_triples(tri) == expected, method
        assert np.array_equal(tri.duplicates, ref.duplicates)
        assert np.array_equal(tri.hull, ref.hull), method
    check_delaunay(ref, pts)
    check_perturbed_delaunay(ref, pts)
    return out


def _circles():
    """Integer points on several circles: x² + y² = 625 about three centres and a concentric
    one of radius 25 / 2 scaled by 2 (Pythagorean triples), with the centres."""
    c = CIRCLE_625
    return np.vstack([c, c + [60.0, 0.0], c + [25.0, 40.0], c / 2.0 + [60.0, 0.0], [[0.0, 0.0], [60.0, 0.0], [25.0, 40.0]]])


def _las_grid(w, h):
    """A LAS-like tile: integer grid counts times 0.01 plus a UTM offset, as a reader computes them."""
    X, Y = np.meshgrid(np.arange(w), np.arange(h))
    return np.column_stack([X.ravel() * 0.01 + 512700.00, Y.ravel() * 0.01 + 5403000.00])


def _las_random(n, seed):
    rng = np.random.default_rng(seed)
    return rng.integers(0, 60, size=(n, 2)) * 0.01 + [512700.00, 5403000.00]


FIXED = {
    "square": lambda: np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
    "grid2x3": lambda: _grid(2, 3),
    "grid7x5": lambda: _grid(7, 5),
    "grid40x3": lambda: _grid(40, 3),
    "grid60": lambda: _grid(60),
    "grid_rotated": lambda: np.column_stack([_grid(30)[:, 0] - _grid(30)[:, 1], _grid(30)[:, 0] + _grid(30)[:, 1]]),
    "grid_holes": lambda: _grid(30)[np.random.default_rng(3).random(900) < 0.7],
    "circle625_centre": lambda: np.vstack([CIRCLE_625, [[0.0, 0.0]]]),
    "circles": _circles,
    "las_grid": lambda: _las_grid(40, 30),
    "las_random": lambda: _las_random(3000, 1),
    "grid_duplicates": lambda: _with_duplicates(_grid(25), 0.3, seed=4),
    "las_duplicates": lambda: _with_duplicates(_las_grid(20, 20), 0.5, seed=5),
    "collinear_runs": _collinear_runs,
    "line_and_grid": lambda: np.vstack([np.column_stack([np.arange(50.0), np.zeros(50)]), _grid(7) + [20.0, 1.0]]),
}


# ---------------------------------------------------------------- the predicate


def test_the_rule_on_a_unit_square():
    """The lexicographically smallest point's lift is raised most, which puts it outside the
    circle of the other three: the diagonal avoids it."""
    a, b, c, d = [0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]
    assert incircle_perturbed(a, b, c, d) > 0  # d inside the circle of a, b, c ...
    assert incircle_perturbed(b, c, d, a) < 0  # ... and a outside that of b, c, d
    tri = delaunay(np.array([a, b, c, d]))
    assert sorted_triples(tri) == {(0, 1, 3), (1, 2, 3)}


def test_predicate_is_the_plain_incircle_off_ties_and_never_zero_on_them():
    rng = np.random.default_rng(0)
    p = rng.random((2000, 4, 2))
    assert (np.sign(incircle_perturbed(p[:, 0], p[:, 1], p[:, 2], p[:, 3])) == np.sign(_incircle(p))).all()
    g = rng.integers(-3, 4, size=(20000, 4, 2)).astype(np.float64)
    plain = _incircle(g)
    pert = incircle_perturbed(g[:, 0], g[:, 1], g[:, 2], g[:, 3])
    assert (plain == 0).sum() > 1000
    off = plain != 0
    assert (np.sign(pert[off]) == np.sign(plain[off])).all()
    collinear_or_repeated = np.array([_collinear_or_repeated(q) for q in g[~off]])
    assert ((pert[~off] == 0) == collinear_or_repeated).all()


def _incircle(p):
    from scanmesh.predicates import incircle

    return incircle(p[:, 0], p[:, 1], p[:, 2], p[:, 3])


def _collinear_or_repeated(q) -> bool:
    if len({tuple(r) for r in q.tolist()}) < 4:
        return True
    return all(orient2d_exact(q[0], q[1], r) == 0 for r in q[2:]) and orient2d_exact(q[0], q[2], q[3]) == 0


# four points from small sets rich in cocircular quadruples, scaled and offset exactly
_SMALL_INT = st.integers(-4, 4).map(float)
_ON_CIRCLE = st.sampled_from([tuple(p) for p in CIRCLE_625.tolist()] + [(0.0, 0.0)])


@st.composite
def four_points(draw):
    kind = draw(st.sampled_from(["grid", "circle", "las"]))
    if kind == "grid":
        pts = [(draw(_SMALL_INT), draw(_SMALL_INT)) for _ in range(4)]
    elif kind == "circle":
        pts = [draw(_ON_CIRCLE) for _ in range(4)]
    else:
        pts = [(draw(st.integers(0, 5)) * 0.01 + 512700.00, draw(st.integers(0, 5)) * 0.01 + 5403000.00) for _ in range(4)]
    if kind != "las":
        scale = draw(st.sampled_from([1.0, 2.0**-20, 2.0**10]))
        offset = draw(st.sampled_from([0.0, 2.0**12, -(2.0**8) + 0.5]))
        pts = [(x * scale + offset, y * scale - offset) for x, y in pts]
    return [np.array(p, dtype=np.float64) for p in pts]


@settings(max_examples=400, deadline=None)
@given(pts=four_points())
def test_perturbed_predicate_matches_fraction_oracles(pts):
    keys = _lex_keys(pts)
    got = _sign(incircle_perturbed(*pts))
    assert got == perturbed_sign_cofactors(pts, keys)
    if len(set(keys)) == 4:
        assert got == perturbed_sign_eps(pts, keys)


@settings(max_examples=300, deadline=None)
@given(pts=four_points(), keys=st.permutations([0, 1, 2, 3]), shift=st.sampled_from([0, 7, 10**6]))
def test_integer_keyed_resolver_matches_fraction_oracles(pts, keys, shift):
    """The resolver tangent_delaunay uses (lowest key perturbed most), keys any distinct integers."""
    keys = [k + shift for k in keys]
    flat = [float(v) for p in pts for v in p]
    got = _sign(incircle_keyed_xy(*flat, *keys))
    assert got == perturbed_sign_cofactors(pts, keys)
    assert got == perturbed_sign_eps(pts, [k - shift for k in keys])
    if incircle_exact(*pts) == 0:
        assert _sign(incircle_tie(*flat, *keys)) == got


def test_every_four_points_of_a_4x4_grid_match_the_fraction_oracle():
    """Exhaustive: all 16^4 ordered 4-tuples of a 4x4 integer grid, repeated points included
    (ties, repeats and collinear quadruples everywhere). On each tie of four distinct points
    the keyed resolver with a repeated key, lowest or not, gaps or not, gives 0 like the
    oracle: equal keys name one point."""
    g = np.array([(x, y) for x in range(4) for y in range(4)], dtype=np.float64)
    q = g[np.array(list(itertools.product(range(16), repeat=4)))]
    pert = np.sign(incircle_perturbed(q[:, 0], q[:, 1], q[:, 2], q[:, 3]))
    plain = np.sign(_incircle(q))
    off = plain != 0
    assert (pert[off] == plain[off]).all()
    distinct_ties = 0
    for t in np.flatnonzero(~off):
        pts = list(q[t])
        assert pert[t] == perturbed_sign_cofactors(pts, _lex_keys(pts))
        if pert[t] == 0:
            continue
        distinct_ties += 1
        flat = q[t].reshape(-1).tolist()
        for keys in ((0, 0, 1, 2), (0, 2, 2, 5), (5, 0, 2, 2), (2, 5, 0, 5), (1, 3, 3, 3)):
            assert _sign(incircle_tie(*flat, *keys)) == perturbed_sign_cofactors(pts, keys) == 0
    assert distinct_ties > 1000


@settings(max_examples=200, deadline=None)
@given(pts=four_points(), perm=st.permutations([0, 1, 2, 3]))
def test_predicate_is_alternating_in_its_rows(pts, perm):
    """Like a determinant: permuting the four rows multiplies the sign by the permutation's sign."""
    parity = sum(1 for i in range(4) for j in range(i + 1, 4) if perm[i] > perm[j]) % 2
    assert _sign(incircle_perturbed(*[pts[i] for i in perm])) == (-1) ** parity * _sign(incircle_perturbed(*pts))


# ---------------------------------------------------------------- fixed inputs


@pytest.mark.parametrize("name", sorted(FIXED))
def test_fixed_inputs_every_method_gives_the_perturbed_delaunay(name):
    pts = FIXED[name]()
    assert all_methods(pts) is not None


@pytest.mark.parametrize(
    "pts",
    [
        FIXED["square"](),
        _grid(3),
        _grid(4, 3),
        np.vstack([CIRCLE_625[::2], [[0.0, 0.0]]]),
        _las_grid(4, 3),
        _grid(3) * 2.0**-30 + 1e6,
        np.vstack([_grid(3), [[1.0, 3.0], [-1.0, 1.0]]]),
    ],
    ids=["square", "grid3", "grid4x3", "circle_half_centre", "las4x3", "grid3_scaled_offset", "grid3_plus"],
)
def test_small_inputs_equal_the_bruteforce_perturbed_delaunay(pts):
    expected = perturbed_delaunay_bruteforce(pts)
    for method in METHODS:
        assert sorted_triples(delaunay(pts, method=method)) == expected, method


def test_grid_300_three_methods_identical():
    pts = _grid(300)
    tri = all_methods(pts)
    assert len(tri["dnc"].triangles) == 2 * 300**2 - 2 - 4 * 299


def test_duplicates_are_represented_by_their_first_occurrence():
    base = _grid(6)
    pts = np.vstack([base, base[::-1], base[::3]])
    perm = np.random.default_rng(6).permutation(len(pts))
    for p in (pts, pts[perm]):
        tri = all_methods(p)["dnc"]
        assert np.array_equal(tri.duplicates, _first_occurrences(p))
        assert np.array_equal(np.unique(tri.triangles), np.unique(_first_occurrences(p)))
    assert coordinate_triples(delaunay(pts), pts) == coordinate_triples(delaunay(pts[perm]), pts[perm])


def test_grid_tiles_agree_with_the_whole():
    """A tiled triangulation's view: each of four overlapping tiles of a LAS grid keeps every
    triangle of the whole that lies in it, whichever method triangulates the tile."""
    pts = _las_grid(30, 30)
    whole = coordinate_triples(delaunay(pts), pts)
    x, y = pts[:, 0], pts[:, 1]
    for xs in (x < 512700.17, x > 512700.12):
        for ys in (y < 5403000.20, y > 5403000.09):
            tile = pts[xs & ys]
            inside = _within(whole, tile)
            assert len(inside) > 100
            for method in METHODS:
                assert inside <= coordinate_triples(delaunay(tile, method=method), tile), method


def _as_set(p):
    return {tuple(q) for q in p.tolist()}


def _within(triples, sub):
    """The coordinate triangles of ``triples`` with all three vertices among the points ``sub``."""
    present = _as_set(sub)
    return {t for t in triples if all(q in present for q in t)}


def _first_occurrences(p):
    """For each row of ``p``, the first row with the same coordinates."""
    first = {}
    return np.array([first.setdefault(q, i) for i, q in enumerate(map(tuple, p.tolist()))])


# ---------------------------------------------------------------- properties


@st.composite
def tie_sets(draw):
    """Point sets with many exact ties: grid subsets, points on circles, quantised LAS tiles,
    small random integers (cocircular, collinear and repeated points), each shuffled."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kind = draw(st.sampled_from(["grid", "circles", "las", "ints"]))
    if kind == "grid":
        w, h = draw(st.integers(2, 12)), draw(st.integers(2, 12))
        pts = _grid(w, h)
        pts = pts[rng.random(len(pts)) < draw(st.sampled_from([1.0, 0.8, 0.5]))]
    elif kind == "circles":
        pts = _circles()
        pts = pts[rng.random(len(pts)) < 0.7]
    elif kind == "las":
        pts = rng.integers(0, draw(st.integers(3, 15)), size=(draw(st.integers(4, 120)), 2)) * 0.01 + [512700.00, 5403000.00]
    else:
        pts = rng.integers(-5, 6, size=(draw(st.integers(4, 80)), 2)).astype(np.float64)
    if draw(st.booleans()) and len(pts):
        pts = np.vstack([pts, pts[rng.integers(0, len(pts), max(1, len(pts) // 5))]])
    return np.ascontiguousarray(pts[rng.permutation(len(pts))])


_SETS = st.one_of(tie_sets(), hard_point_sets())


@settings(max_examples=400, deadline=None)
@given(pts=_SETS)
def test_three_methods_identical_and_perturbed_delaunay(pts):
    all_methods(pts)


@settings(max_examples=250, deadline=None)
@given(pts=_SETS, seed=st.integers(0, 2**32 - 1), method=st.sampled_from(METHODS))
def test_independent_of_input_order(pts, seed, method):
    """A permutation gives the same triangles up to renaming; duplicates keep the first occurrence."""
    perm = np.random.default_rng(seed).permutation(len(pts))
    try:
        a = delaunay(pts, method=method)
    except DegenerateInputError:
        return
    b = delaunay(pts[perm], method=method)
    # b's indices name rows of pts[perm]: back to pts' rows, then to a's representatives
    renamed = np.asarray(a.duplicates)[perm[np.asarray(b.triangles)]]
    assert set(map(tuple, np.sort(renamed, axis=1).tolist())) == sorted_triples(a)
    assert np.array_equal(a.duplicates, _first_occurrences(pts))
    assert np.array_equal(b.duplicates, _first_occurrences(pts[perm]))


@settings(max_examples=300, deadline=None)
@given(pts=_SETS, seed=st.integers(0, 2**32 - 1), keep=st.sampled_from([0.3, 0.6, 0.9]), method=st.sampled_from(METHODS))
def test_triangles_of_the_whole_within_a_subset_are_triangles_of_the_subset(pts, seed, keep, method):
    try:
        whole = delaunay(pts, method="dnc")
    except DegenerateInputError:
        return
    sub = pts[np.random.default_rng(seed).random(len(pts)) < keep]
    try:
        part = delaunay(sub, method=method)
    except DegenerateInputError:
        return
    assert _within(coordinate_triples(whole, pts), sub) <= coordinate_triples(part, sub)

"""make_manifold: the result is an oriented 2-manifold subset of the input, dropping little."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import scanmesh
from scanmesh import mesh_topology as mt
from scanmesh.errors import InvalidDataError
from scanmesh.reconstruction import repair
from scanmesh.reconstruction.repair import make_manifold
from tests.test_mesh_topology import closed_mesh, damaged_meshes, face_lists, torus_mesh


@st.composite
def random_meshes(draw):
    """Random face lists (over-shared edges, bowties, repeats) on random vertex positions."""
    faces, n = draw(face_lists())
    verts = np.random.default_rng(draw(st.integers(0, 2**32 - 1))).normal(size=(n, 3))
    return verts, faces


def _reference_repair(verts, faces, priority=None):
    """The rules of :mod:`~scanmesh.reconstruction.repair`'s docstring in plain Python over
    lists and sets (no slots, twins or union-find, full step-4 passes): ``(reason, flipped,
    component, components, closed components, rounds)``, flipped and component per kept face."""
    faces = [tuple(int(x) for x in f) for f in np.asarray(faces).reshape(-1, 3)]
    if not faces:
        return [], [], [], 0, 0, 0
    m, pts = len(faces), [tuple(float(c) for c in p) for p in np.asarray(verts, np.float64)]
    key = (
        repair.longest_edges_squared(np.asarray(verts, np.float64), np.array(faces, np.int64).reshape(-1, 3))
        if priority is None
        else -np.asarray(priority, np.float64)
    )
    order = np.argsort(key, kind="stable").tolist()
    rank = {f: i for i, f in enumerate(order)}
    edges = [[frozenset((f[k], f[(k + 1) % 3])) for k in range(3)] for f in faces]
    on_edge = defaultdict(list)
    for f in range(m):
        for e in edges[f]:
            on_edge[e].append(f)

    def kept_on(e, but=-1):
        return [g for g in on_edge[e] if reason[g] == 0 and g != but]

    def twin(f):
        return any(reason[g] == 0 and g != f and set(faces[g]) == set(faces[f]) for g in on_edge[edges[f][0]])

    reason = [-1] * m  # undecided
    for f in order:  # steps 1-3
        if len(set(faces[f])) < 3:
            reason[f] = 1
        elif twin(f):
            reason[f] = 2
        elif any(len(kept_on(e, f)) >= 2 for e in edges[f]):
            reason[f] = 3
        else:
            reason[f] = 0
    rounds = 0
    while True:
        rounds += 1
        while True:  # step 4: full passes until no vertex has several fans
            losers = set()
            for v in range(len(pts)):
                at = [f for f in range(m) if reason[f] == 0 and v in faces[f]]
                groups, seen = [], set()
                for f in at:  # the fans: faces joined through edges at v
                    if f in seen:
                        continue
                    group, stack = [], [f]
                    seen.add(f)
                    while stack:
                        g = stack.pop()
                        group.append(g)
                        for h in (h for e in edges[g] if v in e for h in kept_on(e, g)):
                            if h not in seen:
                                seen.add(h)
                                stack.append(h)
                    groups.append(group)
                if len(groups) > 1:
                    win = min(groups, key=lambda g: (-len(g), min(rank[f] for f in g)))
                    losers.update(f for g in groups if g is not win for f in g)
            for f in losers:
                reason[f] = 4
            if not losers:
                break
        for f in order:  # step 4b
            if reason[f] not in (3, 4):
                continue
            fits = all(len(kept_on(e)) <= 1 for e in edges[f]) and not twin(f)
            for k, v in enumerate(faces[f]):
                if any(reason[g] == 0 and v in faces[g] for g in range(m)) and not kept_on(edges[f][k]) and not kept_on(edges[f][k - 1]):
                    fits = False
            if fits:
                reason[f] = 0
        # steps 5-6: breadth-first orientation
        label, flip, turn, closed_of, dropped = [-1] * m, [False] * m, [], [], 0
        for s in order:
            if reason[s] != 0 or label[s] >= 0:
                continue
            c = len(turn)
            label[s], queue, head, o = c, [s], 0, pts[faces[s][0]]
            volume, flipped, closed = 0.0, 0, True
            while head < len(queue):
                f = queue[head]
                head += 1
                if reason[f] != 0:
                    continue
                flipped += flip[f]
                (ux, uy, uz), (vx, vy, vz), (wx, wy, wz) = ([p[i] - o[i] for i in range(3)] for p in (pts[x] for x in faces[f]))
                det = ux * (vy * wz - vz * wy) - uy * (vx * wz - vz * wx) + uz * (vx * wy - vy * wx)
                volume += -det if flip[f] else det
                for k in range(3):
                    others = kept_on(edges[f][k], f)
                    if not others:
                        closed = False
                        continue
                    g = others[0]
                    a, b = faces[f][k], faces[f][(k + 1) % 3]
                    same = any(faces[g][j] == a and faces[g][(j + 1) % 3] == b for j in range(3))
                    if label[g] < 0:
                        label[g], flip[g] = c, flip[f] ^ same
                        queue.append(g)
                    elif (flip[g] ^ flip[f]) != same:
                        reason[g] = 5
                        dropped += 1
            turn.append(volume < 0.0 if closed else 2 * flipped > len(queue))
            closed_of.append(closed)
        if not dropped:
            break
    kept = [f for f in range(m) if reason[f] == 0]
    return reason, [flip[f] ^ turn[label[f]] for f in kept], [label[f] for f in kept], len(turn), sum(closed_of), rounds


def _signed_volumes(verts, faces):
    labels, count = mt.face_components(faces)
    p = verts[faces]
    det = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2]))
    return labels, np.bincount(labels, weights=det, minlength=count) / 6


def _check_manifold(verts, faces, out, report):
    n = len(verts)
    assert mt.nonmanifold_edges(out).shape == (0, 2)
    assert mt.nonmanifold_vertices(out, n).size == 0
    assert not mt.degenerate_faces(out).any()
    assert len(np.unique(np.sort(out, axis=1), axis=0)) == len(out)  # no duplicates
    assert mt.is_consistently_oriented(out)
    # the output is the kept input faces, reversed where reported
    expected = np.asarray(faces)[report.kept].copy()
    expected[report.flipped] = expected[report.flipped][:, ::-1]
    assert np.array_equal(out, expected)
    assert np.all(np.diff(report.kept) > 0)
    assert np.all(report.reason[report.kept] == 0) and np.count_nonzero(report.reason) == report.dropped
    assert sum(v for k, v in report.counts().items() if k != "flipped") == report.dropped
    # closed components face outward
    labels, volumes = _signed_volumes(verts, out)
    table = mt.edge_faces(out)
    open_faces = (table.counts[table.face_edges] == 1).any(axis=1) if len(out) else np.zeros(0, bool)
    closed = np.bincount(labels, weights=open_faces, minlength=len(volumes)) == 0
    assert report.components == len(volumes) and report.closed_components == closed.sum()
    # the reported components are the edge-connected ones, numbered 0 .. components - 1
    assert report.component.shape == (len(out),) and set(report.component.tolist()) == set(range(report.components))
    pairs = set(zip(labels.tolist(), report.component.tolist()))
    assert len(pairs) == report.components == len({a for a, _ in pairs})
    assert np.all(volumes[closed] > 0)
    # open components keep their input majority orientation
    for c in np.flatnonzero(~closed):
        assert report.flipped[labels == c].mean() <= 0.5


@settings(max_examples=200, deadline=None)
@given(st.one_of(random_meshes(), damaged_meshes()))
def test_result_is_an_oriented_manifold(case):
    verts, faces = case
    out, report = make_manifold(verts, faces)
    _check_manifold(verts, faces, out, report)
    again, second = make_manifold(verts, out)  # idempotent
    assert np.array_equal(again, out) and second.dropped == 0 and not second.flipped.any()


@settings(max_examples=100, deadline=None)
@given(damaged_meshes())
def test_removing_faces_from_a_manifold_drops_nothing_else(case):
    """Faces taken out of a closed oriented surface, some flipped, with no duplicates: the rest
    stays (its vertices may be bowties only where the removal made them so)."""
    verts, faces = case
    faces = faces[np.unique(np.sort(faces, axis=1), axis=0, return_index=True)[1]]
    out, report = make_manifold(verts, faces)
    bowties = mt.nonmanifold_vertices(faces, len(verts))
    if bowties.size == 0:
        assert report.dropped == 0
    _check_manifold(verts, faces, out, report)


@pytest.mark.parametrize("kind", ["octahedron", "sphere", "torus"])
def test_flipped_faces_and_inside_out_surfaces_are_turned_outward(kind):
    verts, faces = closed_mesh(kind)
    _, volumes = _signed_volumes(verts, faces)
    assert volumes[0] > 0  # the fixtures are outward
    rng = np.random.default_rng(3)
    damaged = faces.copy()
    flip = rng.random(len(faces)) < 0.3
    damaged[flip] = damaged[flip][:, ::-1]
    out, report = make_manifold(verts, damaged)
    assert np.array_equal(out, faces) and np.array_equal(report.flipped, flip)
    out, report = make_manifold(verts, faces[:, ::-1])
    assert np.array_equal(out, faces) and report.flipped.all() and report.closed_components == 1


def test_bowtie_keeps_the_bigger_fan():
    verts = np.random.default_rng(0).normal(size=(7, 3))
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 4, 5], [0, 5, 6], [0, 6, 4]])[[2, 0, 3, 1, 4]]
    out, report = make_manifold(verts, faces)
    assert report.counts()["nonmanifold_vertex"] == 2
    assert sorted(map(sorted, out.tolist())) == [[0, 4, 5], [0, 4, 6], [0, 5, 6]]


def test_edge_in_three_faces_keeps_the_preferred_two():
    verts = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 3]], np.float64)
    faces = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    _, report = make_manifold(verts, faces)  # default: the long-edged face 2 goes
    assert report.kept.tolist() == [0, 1] and report.counts()["overshared_edge"] == 1
    _, report = make_manifold(verts, faces, priority=[0.0, 1.0, 2.0])
    assert report.kept.tolist() == [1, 2] and report.reason.tolist() == [3, 0, 0]


def test_face_refused_for_an_edge_comes_back_when_a_rival_goes():
    verts = np.random.default_rng(1).normal(size=(9, 3))
    # Y and Z take edge 1-2 first, so X is refused; Y then loses vertex 3 to a bigger fan
    faces = np.array([[1, 2, 3], [2, 1, 4], [3, 6, 7], [3, 7, 8], [1, 2, 5]])  # Y, Z, fan, fan, X
    _, report = make_manifold(verts, faces, priority=[4.0, 3.0, 2.0, 2.0, 0.0])
    assert report.kept.tolist() == [1, 2, 3, 4] and report.reason.tolist() == [4, 0, 0, 0, 0]
    assert report.counts()["overshared_edge"] == 0 and not report.flipped.any()


def test_duplicates_and_degenerate_faces():
    verts, faces = closed_mesh("octahedron")
    extra = np.array([[0, 0, 1], [4, 2, 0], [2, 4, 5], [5, 5, 5]])  # degenerate, duplicate (reversed), new
    out, report = make_manifold(verts, np.concatenate([faces, extra]), priority=np.r_[np.ones(8), np.zeros(4)])
    c = report.counts()
    assert c["degenerate"] == 2 and c["duplicate"] == 1 and c["overshared_edge"] == 1
    assert np.array_equal(out, faces)


def test_mobius_strip_is_cut_to_be_orientable():
    k = 7  # k quads along a strip with a half twist: bottom row 0..k-1, top row k..2k-1
    t = np.arange(k) * np.pi / k
    centre = np.stack([np.cos(2 * t), np.sin(2 * t), np.zeros(k)], 1)
    across = 0.2 * np.stack([np.cos(t) * np.cos(2 * t), np.cos(t) * np.sin(2 * t), np.sin(t)], 1)
    verts = np.concatenate([centre - across, centre + across])
    quads = [(i, i + 1, k + i + 1, k + i) for i in range(k - 1)] + [(k - 1, k, 0, 2 * k - 1)]
    faces = np.array([tri for a, b, c, d in quads for tri in ((a, b, c), (a, c, d))])
    assert not mt.nonmanifold_edges(faces).size and not mt.nonmanifold_vertices(faces, 2 * k).size
    assert len(mt.boundary_loops(faces)) == 1  # one boundary curve: a Moebius strip
    out, report = make_manifold(verts, faces)
    assert report.counts()["nonorientable"] >= 1 and report.dropped <= 2
    assert mt.is_consistently_oriented(out)


def test_empty_and_bad_input():
    out, report = make_manifold(np.zeros((3, 3)), np.empty((0, 3), np.int32))
    assert out.shape == (0, 3) and report.dropped == 0 and report.components == 0
    with pytest.raises(InvalidDataError, match="priority"):
        make_manifold(np.zeros((3, 3)), [[0, 1, 2]], priority=[1.0, 2.0])
    with pytest.raises(InvalidDataError, match="non-finite"):
        make_manifold(np.full((3, 3), np.nan), [[0, 1, 2]])
    with pytest.raises(InvalidDataError, match="only 3 vertices"):
        make_manifold(np.zeros((3, 3)), [[0, 1, 3]])


def test_inputs_are_not_modified():
    verts, faces = torus_mesh(5, 6)
    faces = faces[:, ::-1].astype(np.int32)
    keep_v, keep_f = verts.copy(), faces.copy()
    verts.flags.writeable = faces.flags.writeable = False
    out, _ = make_manifold(verts, faces)
    assert out.dtype == np.int32
    assert np.array_equal(verts, keep_v) and np.array_equal(faces, keep_f)


def test_report_summary():
    verts, faces = closed_mesh("sphere")
    _, report = make_manifold(verts, np.concatenate([faces, faces[:1]]))
    d = report.as_dict()
    assert d["faces_in"] == len(faces) + 1 and d["dropped"]["duplicate"] == 1 and d["closed_components"] == 1
    assert "dropped 1 duplicate" in report.summary_lines()[0]


def test_bunny_is_left_as_it_is(shared_data):
    mesh = scanmesh.read(shared_data / "bunny/reconstruction/bun_zipper.ply")
    out, report = make_manifold(mesh.vertices, mesh.faces)
    assert np.array_equal(out, mesh.faces) and report.dropped == 0 and not report.flipped.any()
    assert report.components == 1 and report.closed_components == 0


@settings(max_examples=100, deadline=None)
@given(st.one_of(random_meshes(), damaged_meshes()))
def test_rechecking_only_the_vertices_of_dropped_faces_changes_nothing(case):
    """After a pass of step 4 only the vertices of the faces just dropped are checked for
    split fans; a full pass every time gives the same result."""
    from scanmesh.reconstruction import repair

    verts, faces = case
    out, report = make_manifold(verts, faces)
    real = repair._several_fans
    try:
        repair._several_fans = lambda *args: True  # always another full pass
        full, full_report = make_manifold(verts, faces)
    finally:
        repair._several_fans = real
    assert np.array_equal(out, full) and np.array_equal(report.reason, full_report.reason)
    assert np.array_equal(report.flipped, full_report.flipped)


def test_a_fan_split_by_dropped_faces_is_pruned_again(monkeypatch):
    # vertex 0: fan A of three faces and fan B = (0, 5, 6), (5, 0, 8), which goes; at vertex 5
    # that leaves (6, 5, 7) and (5, 8, 9), joined only through B: a second pass drops one
    from scanmesh.reconstruction import repair

    verts = np.random.default_rng(2).normal(size=(10, 3))
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 5, 6], [5, 0, 8], [6, 5, 7], [5, 8, 9]])
    checks = []
    real = repair._several_fans
    monkeypatch.setattr(repair, "_several_fans", lambda *a: checks.append(real(*a)) or checks[-1])
    out, report = make_manifold(verts, faces)
    assert checks[0] is True  # vertex 5 found split after the first pass
    assert report.counts()["nonmanifold_vertex"] == 3 and report.kept[:3].tolist() == [0, 1, 2] and len(out) == 4
    _check_manifold(verts, faces, out, report)



@st.composite
def priorities(draw, m):
    """None (the default rule) or per-face priorities with many ties."""
    if draw(st.booleans()):
        return None
    return np.random.default_rng(draw(st.integers(0, 2**32 - 1))).integers(0, 4, m).astype(np.float64)


@settings(max_examples=150, deadline=None)
@given(st.one_of(random_meshes(), damaged_meshes()), st.data())
def test_matches_the_rules_in_plain_python(case, data):
    """The kernels (edge slots, twin half-edges, union-find and walked fans, restricted
    re-pruning) against the documented rules over plain sets, field by field."""
    verts, faces = case
    priority = data.draw(priorities(len(faces)))
    out, report = make_manifold(verts, faces, priority=priority)
    reason, flipped, label, count, closed, rounds = _reference_repair(verts, faces, priority)
    assert report.reason.tolist() == reason and report.flipped.tolist() == flipped
    assert report.component.tolist() == label and report.rounds == rounds
    assert (report.components, report.closed_components) == (count, closed)
    _check_manifold(verts, faces, out, report)


@settings(max_examples=100, deadline=None)
@given(damaged_meshes(), st.data())
def test_of_repeated_faces_the_preferred_one_stays(case, data):
    """Copies of a face (either orientation) compete: the one first in priority order (ties:
    input order) is kept, the others are dropped as duplicates."""
    verts, faces = case
    priority = data.draw(priorities(len(faces)))
    out, report = make_manifold(verts, faces, priority=priority)
    _check_manifold(verts, faces, out, report)
    key = -priority if priority is not None else repair.longest_edges_squared(verts, faces)
    order = np.argsort(key, kind="stable")
    first = {}
    for f in order.tolist():
        first.setdefault(tuple(sorted(faces[f].tolist())), f)
    for f in range(len(faces)):
        assert (report.reason[f] == repair.DUPLICATE) == (first[tuple(sorted(faces[f].tolist()))] != f)


def test_int32_and_int64_faces_give_the_same_result():
    verts, faces = closed_mesh("sphere")
    faces = np.concatenate([faces[5:], faces[:3, ::-1], faces[:2]])
    a, ra = make_manifold(verts, faces.astype(np.int64))
    b, rb = make_manifold(verts, faces.astype(np.int32))
    assert a.dtype == b.dtype == np.int32 and np.array_equal(a, b)
    assert np.array_equal(ra.reason, rb.reason) and np.array_equal(ra.component, rb.component) and ra.component.dtype == np.int64


def test_a_face_taken_back_is_not_its_own_neighbour():
    """Regression: face 0 takes the second slot of edge 0-1 after face 1; both go as
    non-manifold at vertex 1, face 0 comes back into the first slot, and its stale second
    slot made it its own neighbour across 0-1, so the orientation walk dropped it."""
    verts = np.random.default_rng(0).normal(size=(7, 3))
    faces = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 6], [1, 4, 6], [1, 5, 6], [2, 3, 6]])
    out, report = make_manifold(verts, faces, priority=[1.0, 2.0, 3.0, 3.0, 0.0, 0.0])
    assert report.reason.tolist() == [0, 4, 0, 4, 4, 0] and report.counts()["nonorientable"] == 0
    assert report.rounds == 1 and report.components == 1
    _check_manifold(verts, faces, out, report)

"""mesh_topology: every query against a brute-force pure-Python oracle, plus closed and broken examples."""

from __future__ import annotations

from collections import Counter, defaultdict
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import scanmesh
from scanmesh import mesh_topology as mt
from scanmesh.errors import InvalidDataError
from scanmesh.synthetic.tessellate import icosphere, periodic_grid

TETRAHEDRON = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
OCTAHEDRON = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])


# ----------------------------------------------------------------------------- oracles


def _good(face) -> bool:
    return len({int(v) for v in face}) == 3


def _half_edges(faces):
    """(face, k, u, v) of every half-edge of the non-degenerate faces."""
    for f, face in enumerate(faces):
        if _good(face):
            for k in range(3):
                yield f, k, int(face[k]), int(face[(k + 1) % 3])


def _oracle_edges(faces) -> dict[tuple[int, int], list[tuple[int, int]]]:
    table = defaultdict(list)
    for f, k, u, v in _half_edges(faces):
        table[(min(u, v), max(u, v))].append((f, k))
    return dict(sorted(table.items()))


def _oracle_boundary(faces) -> list[tuple[int, int]]:
    out = []
    for (f, k), *rest in _oracle_edges(faces).values():
        if not rest:
            out.append((int(faces[f][k]), int(faces[f][(k + 1) % 3])))
    return out


def _oracle_nonmanifold_vertices(faces, n) -> list[int]:
    """Vertices whose link (the opposite edges of their faces) is not one path or cycle."""
    bad = []
    for v in range(n):
        link = [tuple(int(x) for x in face if x != v) for face in faces if _good(face) and v in {int(x) for x in face}]
        if not link:
            continue
        degree = Counter(x for edge in link for x in edge)
        if max(degree.values()) > 2:
            bad.append(v)
            continue
        nodes = set(degree)
        seen, stack = set(), [next(iter(nodes))]
        while stack:
            x = stack.pop()
            if x in seen:
                continue
            seen.add(x)
            stack.extend(y for a, b in link for y in (a, b) if x in (a, b) and y != x)
        if seen != nodes:
            bad.append(v)
    return bad


def _oracle_face_components(faces) -> list[set[int]]:
    edges = _oracle_edges(faces)
    neighbours = defaultdict(set)
    for members in edges.values():
        for f, _ in members:
            neighbours[f].update(g for g, _ in members)
    comps, seen = [], set()
    for f, face in enumerate(faces):
        if not _good(face) or f in seen:
            continue
        comp, stack = set(), [f]
        while stack:
            g = stack.pop()
            if g not in comp:
                comp.add(g)
                stack.extend(neighbours[g] - comp)
        seen |= comp
        comps.append(comp)
    return comps


def _oracle_oriented(faces) -> bool:
    directed = Counter((u, v) for _, _, u, v in _half_edges(faces))
    return all(c == 1 for c in directed.values())


def _oracle_euler(faces) -> int:
    good = [face for face in faces if _good(face)]
    vertices = {int(x) for face in good for x in face}
    return len(vertices) - len(_oracle_edges(faces)) + len(good)


# ----------------------------------------------------------------------------- strategies


@st.composite
def face_lists(draw):
    """Small face lists on few vertices: many shared, over-shared and repeated indices."""
    n = draw(st.integers(3, 9))
    m = draw(st.integers(0, 16))
    faces = draw(st.lists(st.lists(st.integers(0, n - 1), min_size=3, max_size=3), min_size=m, max_size=m))
    return np.array(faces, dtype=np.int64).reshape(-1, 3), n


def torus_mesh(n_u: int, n_v: int, major: float = 1.0, minor: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """The periodic grid embedded as a torus: vertices ``(n_u n_v, 3)``, faces ``(2 n_u n_v, 3)``."""
    u, v = np.meshgrid(np.arange(n_u) * 2 * np.pi / n_u, np.arange(n_v) * 2 * np.pi / n_v, indexing="ij")
    ring = major + minor * np.cos(v)
    verts = np.stack([ring * np.cos(u), ring * np.sin(u), minor * np.sin(v)], axis=-1).reshape(-1, 3)
    return verts, periodic_grid(n_u, n_v).astype(np.int64)


def closed_mesh(kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a closed surface: ``"octahedron"``, ``"sphere"`` (icosphere 1), ``"torus"``."""
    if kind == "octahedron":
        return np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64), OCTAHEDRON.copy()
    if kind == "sphere":
        verts, faces = icosphere(1)
        return verts, faces.astype(np.int64)
    return torus_mesh(4, 5)


@st.composite
def damaged_meshes(draw):
    """A closed surface with faces removed, flipped and duplicated, shuffled: ``(vertices, faces)``."""
    verts, faces = closed_mesh(draw(st.sampled_from(["octahedron", "sphere", "torus"])))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    keep = rng.random(len(faces)) > draw(st.sampled_from([0.0, 0.1, 0.4]))
    faces = faces[keep]
    flip = rng.random(len(faces)) < draw(st.sampled_from([0.0, 0.2]))
    faces[flip] = faces[flip][:, ::-1]
    if draw(st.booleans()) and len(faces):
        faces = np.concatenate([faces, faces[rng.integers(0, len(faces), 2)]])
    return verts, faces[rng.permutation(len(faces))]


def damaged_surfaces():
    """:func:`damaged_meshes` as ``(faces, n_vertices)``."""
    return damaged_meshes().map(lambda vf: (vf[1], len(vf[0])))


any_faces = st.one_of(face_lists(), damaged_surfaces())


# ----------------------------------------------------------------------------- properties


@settings(max_examples=200, deadline=None)
@given(any_faces)
def test_edge_table_matches_brute_force(case):
    faces, n = case
    table = mt.edge_faces(faces, n)
    oracle = _oracle_edges(faces)
    assert table.edges.tolist() == [list(e) for e in oracle]
    assert table.counts.tolist() == [len(v) for v in oracle.values()]
    for t, members in enumerate(oracle.values()):
        got = list(zip(table.faces[table.indptr[t] : table.indptr[t + 1]].tolist(), table.corners[table.indptr[t] : table.indptr[t + 1]].tolist()))
        assert got == members
    for f, k, u, v in _half_edges(faces):
        assert tuple(table.edges[table.face_edges[f, k]]) == (min(u, v), max(u, v))
    assert np.all(table.face_edges[mt.degenerate_faces(faces)] == -1)


@settings(max_examples=200, deadline=None)
@given(any_faces)
def test_queries_match_brute_force(case):
    faces, n = case
    table = mt.edge_faces(faces, n)
    assert mt.boundary_edges(faces).tolist() == [list(e) for e in _oracle_boundary(faces)]
    over = [list(e) for e, members in _oracle_edges(faces).items() if len(members) > 2]
    assert mt.nonmanifold_edges(faces, edges=table).tolist() == over
    assert mt.nonmanifold_vertices(faces, n, edges=table).tolist() == _oracle_nonmanifold_vertices(faces, n)
    assert mt.is_consistently_oriented(faces) == _oracle_oriented(faces)
    assert mt.euler_characteristic(faces, n) == _oracle_euler(faces)


@settings(max_examples=200, deadline=None)
@given(any_faces)
def test_components_match_brute_force(case):
    faces, n = case
    face_labels, count = mt.face_components(faces)
    comps = _oracle_face_components(faces)
    assert count == len(comps)
    for label, comp in enumerate(comps):  # oracle components come in order of their first face
        assert set(np.flatnonzero(face_labels == label).tolist()) == comp
    labels, vcount = mt.components(faces, n)
    assert vcount == count
    for v in range(n):
        mine = [face_labels[f] for f, face in enumerate(faces) if _good(face) and v in face]
        assert labels[v] == (min(mine) if mine else -1)


@settings(max_examples=200, deadline=None)
@given(any_faces)
def test_boundary_loops_partition_the_boundary(case):
    faces, _ = case
    boundary = Counter(frozenset(e) for e in _oracle_boundary(faces))
    closed = not mt.nonmanifold_edges(faces).size  # only then must every walk close
    walked = Counter()
    for loop in mt.boundary_loops(faces):
        assert len(set(loop.tolist())) == len(loop)  # simple
        walked.update(frozenset((int(a), int(b))) for a, b in pairwise(loop))
        if closed:
            walked[frozenset((int(loop[-1]), int(loop[0])))] += 1
    assert all(walked[e] <= boundary[e] for e in walked)
    if closed:
        assert walked == boundary


@settings(max_examples=200, deadline=None)
@given(damaged_surfaces())
def test_boundary_loops_follow_face_direction_on_oriented_manifolds(case):
    faces, n = case
    if mt.nonmanifold_vertices(faces, n).size or not mt.is_consistently_oriented(faces):
        return
    directed = set(map(tuple, mt.boundary_edges(faces).tolist()))
    loops = mt.boundary_loops(faces)
    walked = [(int(a), int(b)) for loop in loops for a, b in zip(loop, np.roll(loop, -1))]
    assert sorted(walked) == sorted(directed)


# ----------------------------------------------------------------------------- examples


@pytest.mark.parametrize(
    ("faces", "chi"),
    [(TETRAHEDRON, 2), (OCTAHEDRON, 2), (icosphere(2)[1], 2), (periodic_grid(6, 7), 0)],
    ids=["tetrahedron", "octahedron", "icosphere", "torus"],
)
def test_closed_surfaces(faces, chi):
    n = int(faces.max()) + 1
    assert mt.euler_characteristic(faces, n) == chi
    assert mt.boundary_edges(faces).shape == (0, 2)
    assert mt.boundary_loops(faces) == []
    assert mt.nonmanifold_edges(faces).shape == (0, 2)
    assert mt.nonmanifold_vertices(faces, n).size == 0
    assert mt.is_consistently_oriented(faces)
    labels, count = mt.components(faces, n)
    assert count == 1 and np.all(labels == 0)
    assert np.all(mt.vertex_fans(faces, n) == 1)
    assert np.all(mt.edge_faces(faces).counts == 2)


def test_bowtie_vertex():
    faces = np.array([[0, 1, 2], [0, 3, 4]])
    assert mt.nonmanifold_vertices(faces, 5).tolist() == [0]
    assert mt.vertex_fans(faces, 5).tolist() == [2, 1, 1, 1, 1]
    assert mt.nonmanifold_edges(faces).shape == (0, 2)
    assert mt.face_components(faces) == (pytest.approx([0, 1]), 2)
    assert mt.components(faces, 5)[0].tolist() == [0, 0, 0, 1, 1]
    loops = mt.boundary_loops(faces)
    assert sorted(sorted(loop.tolist()) for loop in loops) == [[0, 1, 2], [0, 3, 4]]


def test_edge_in_three_faces():
    faces = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert mt.nonmanifold_edges(faces).tolist() == [[0, 1]]
    assert mt.nonmanifold_vertices(faces, 5).tolist() == [0, 1]
    assert not mt.is_consistently_oriented(faces)
    assert mt.face_components(faces)[1] == 1


def test_flipped_face():
    faces = OCTAHEDRON.copy()
    assert mt.is_consistently_oriented(faces)
    faces[3] = faces[3][::-1]
    assert not mt.is_consistently_oriented(faces)
    assert mt.euler_characteristic(faces, 6) == 2
    assert mt.nonmanifold_vertices(faces, 6).size == 0


def test_isolated_vertices_and_degenerate_faces():
    faces = np.array([[0, 1, 2], [3, 3, 4]])
    n = 7
    labels, count = mt.components(faces, n)
    assert count == 1 and labels.tolist() == [0, 0, 0, -1, -1, -1, -1]
    assert mt.euler_characteristic(faces, n) == 1
    assert mt.degenerate_faces(faces).tolist() == [False, True]
    assert mt.vertex_fans(faces, n).tolist() == [1, 1, 1, 0, 0, 0, 0]
    assert [sorted(loop.tolist()) for loop in mt.boundary_loops(faces)] == [[0, 1, 2]]


@pytest.mark.parametrize("empty", [np.empty((0, 3), np.int32), np.empty(0, np.int64), []])
def test_empty_input(empty):
    table = mt.edge_faces(empty, 4)
    assert table.edges.shape == (0, 2) and table.indptr.tolist() == [0] and table.face_edges.shape == (0, 3)
    assert mt.boundary_edges(empty).shape == (0, 2)
    assert mt.boundary_loops(empty) == []
    assert mt.nonmanifold_vertices(empty, 4).size == 0
    assert mt.components(empty, 4) == (pytest.approx([-1, -1, -1, -1]), 0)
    assert mt.is_consistently_oriented(empty)
    assert mt.euler_characteristic(empty, 4) == 0


def test_read_only_int32_input_is_not_modified():
    faces = periodic_grid(3, 4)
    before = faces.copy()
    faces.flags.writeable = False
    mt.boundary_loops(faces)
    mt.nonmanifold_vertices(faces, 12)
    assert np.array_equal(faces, before)


@pytest.mark.parametrize(
    ("faces", "n", "match"),
    [
        (np.zeros((2, 4), np.int64), None, "shape"),
        (np.zeros((2, 3), np.float64), None, "integer"),
        (np.array([[0, 1, -1]]), None, "negative"),
        (np.array([[0, 1, 5]]), 3, "only 3 vertices"),
    ],
)
def test_bad_input(faces, n, match):
    with pytest.raises(InvalidDataError, match=match):
        mt.edge_faces(faces, n)


def test_edges_table_for_other_faces_is_refused():
    with pytest.raises(InvalidDataError, match="built for"):
        mt.boundary_edges(OCTAHEDRON, edges=mt.edge_faces(TETRAHEDRON))


def test_bunny_reference(shared_data):
    mesh = scanmesh.read(shared_data / "bunny/reconstruction/bun_zipper.ply")
    faces, n = mesh.faces, len(mesh.vertices)
    # independent count with numpy: undirected edges used by exactly one face
    und = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2), axis=1)
    _, counts = np.unique(und, axis=0, return_counts=True)
    assert (counts == 1).sum() == 223 == len(mt.boundary_edges(faces))
    loops = mt.boundary_loops(faces)
    assert sum(map(len, loops)) == 223 and len(loops) == 5
    assert mt.nonmanifold_edges(faces).size == 0 and mt.nonmanifold_vertices(faces, n).size == 0
    assert mt.is_consistently_oriented(faces)
    assert mt.components(faces, n)[1] == 1
    assert mt.euler_characteristic(faces, n) == 2 - len(loops)  # a sphere with 5 holes

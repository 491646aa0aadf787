"""register_global on bare partial views of a real model, moved by any rigid motion, with
noise of 0.5 spacing per axis and 2% outliers (scanmesh.synthetic.view_pair): the exact
truth is known. The full 200-trial rates per model are benchmarks/bench_align_views.py's."""

from __future__ import annotations

import numpy as np
import pytest

import scanmesh
from scanmesh import synthetic
from scanmesh.rendering import vertex_normals
from scanmesh.transforms import apply_transform, invert_rigid, rigid


@pytest.fixture(scope="module")
def bunny(shared_data):
    mesh = scanmesh.read(shared_data / "bunny" / "reconstruction" / "bun_zipper.ply")
    return mesh.vertices, vertex_normals(mesh.vertices, mesh.faces), synthetic.model_spacing(mesh.vertices)


@pytest.mark.parametrize("seed", range(8))
def test_bunny_views_register_from_no_pose(bunny, seed):
    vertices, normals, spacing = bunny
    pair = synthetic.view_pair(vertices, normals, (0.4, 0.5, 0.6, 0.7)[seed % 4], np.random.default_rng(seed), spacing=spacing)
    result = scanmesh.register_global(pair.source, pair.target)
    rotation, shift = synthetic.registration_error(result.transform, pair.truth, pair.source)
    # the success: within 0.1 degrees and 1e-3 of the diagonal (measured 0.012-0.072 deg)
    assert rotation < 0.1 and shift < 1e-3 * pair.diagonal, (rotation, shift / pair.diagonal)
    assert not result.degenerate and result.uncertainty < 1e-4 * pair.diagonal


def test_a_view_turned_over_registers(bunny):
    # regression: without a viewpoint the normals faced +z, so a source turned upside down
    # got the opposite signs and its descriptors matched nothing (12 of 25 bunny pairs failed)
    vertices, normals, spacing = bunny
    pair = synthetic.view_pair(vertices, normals, 0.6, np.random.default_rng(11), spacing=spacing, max_translation=0.0)
    flip = rigid(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0])
    for turn in (np.eye(4), flip):
        source = apply_transform(pair.source, turn)
        result = scanmesh.register_global(source, pair.target)
        rotation, _ = synthetic.registration_error(result.transform, pair.truth @ invert_rigid(turn), source)
        assert rotation < 0.1, rotation


def test_forward_and_backward_compose_to_the_identity(bunny):
    vertices, normals, spacing = bunny
    pair = synthetic.view_pair(vertices, normals, 0.5, np.random.default_rng(3), spacing=spacing)
    forward = scanmesh.register_global(pair.source, pair.target)
    backward = scanmesh.register_global(pair.target, pair.source)
    rotation, shift = synthetic.registration_error(backward.transform @ forward.transform, np.eye(4), pair.source)
    assert rotation < 0.05 and shift < 0.1 * spacing, (rotation, shift / spacing)

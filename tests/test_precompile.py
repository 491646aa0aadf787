"""``scanmesh precompile`` fills the cache so that the verbs' first calls on real scans compile nothing.

The cache is a folder of the test's own (``NUMBA_CACHE_DIR``), empty at the start, so what
the verbs find there is what ``precompile`` put there, not what earlier runs left.
"""

import os
import subprocess
import sys

import pytest

from scanmesh.precompile import JOBS, LANES


def _scanmesh(*argv, env=None):
    return subprocess.run(
        [sys.executable, "-m", "scanmesh.cli.main", *map(str, argv)],
        capture_output=True, text=True, env={**os.environ, **(env or {})}, timeout=900,
    )


def test_every_job_is_in_one_lane():
    names = [name for lane in LANES for name in lane]
    assert sorted(names) == sorted(JOBS) and len(set(names)) == len(names)


def test_bad_worker_count_is_one_error_line():
    out = _scanmesh("precompile", "--workers", "0")
    assert out.returncode == 1 and out.stderr.strip().count("\n") == 0 and "--workers" in out.stderr


@pytest.fixture(scope="module")
def precompiled(tmp_path_factory):
    cache = {"NUMBA_CACHE_DIR": str(tmp_path_factory.mktemp("numba-cache"))}
    out = _scanmesh("precompile", env=cache)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f"precompile: {len(JOBS)} jobs on ") and "compiled " in out.stdout
    return cache


@pytest.mark.parametrize(
    "argv",
    [
        ["reconstruct", "{d}/horse/horse.ply", "-o", "{t}/horse.ply"],
        ["reconstruct", "{d}/kinect_pairwise/capture0001.pcd", "-o", "{t}/room.ply"],
        ["reconstruct", "{d}/bunny/scans/bun000.ply", "-o", "{t}/bun000.ply"],
        ["reconstruct", "{d}/e57_pump/pumpAVisualReferenceImage.e57", "-o", "{t}/pump.ply"],
        ["reconstruct", "{d}/e57_pump/pumpAVisualReferenceImage.e57", "--method", "spherical", "-o", "{t}/pump_sphere.ply"],
        ["view", "{d}/bunny/reconstruction/bun_zipper.ply", "-o", "{t}/bunny.html", "--no-open"],
        ["align", "{d}/bunny/scans/bun000.ply", "{d}/bunny/scans/bun045.ply", "-o", "{t}/poses.conf"],
        ["triangulate", "{d}/lidar_terrain/samp11-utm-ground.pcd", "-o", "{t}/terrain.ply"],
        ["hull", "{d}/bunny/scans/bun000.ply", "-o", "{t}/hull.csv"],
        ["emst", "{d}/bunny/reconstruction/bun_zipper_res2.ply", "-o", "{t}/tree.csv"],
        ["smooth", "{d}/bunny/reconstruction/bun_zipper_res2.ply", "-o", "{t}/smooth.ply"],
        ["compare", "{d}/bunny/reconstruction/bun_zipper_res3.ply", "{d}/bunny/reconstruction/bun_zipper_res2.ply"],
        ["info", "{d}/igea/igea.ply", "{d}/pcl_bunny/bun0.pcd", "{d}/dragon/dragon_vrip_res4.obj"],
        ["render", "{d}/bunny/reconstruction/bun_zipper_res2.ply", "-o", "{t}/bunny.png"],
        ["demo", "--out", "{t}/demo"],
        ["report", "--quick", "--no-open3d", "--data", "{d}", "--out", "{t}/report", "bunny-scan", "terrain"],
    ],
    ids=lambda argv: argv[0] + ":" + argv[-1].rsplit("/", 1)[-1],
)
def test_first_calls_on_real_scans_compile_nothing(precompiled, shared_data, tmp_path, argv):
    argv = [a.format(d=shared_data, t=tmp_path) for a in argv]
    out = _scanmesh(*argv, env={**precompiled, "SCANMESH_JIT_LOG": "1"})
    assert out.returncode == 0, out.stderr
    assert out.stderr.strip().splitlines()[-1] == f"scanmesh {argv[0]}: compiled nothing"

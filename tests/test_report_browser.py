"""The WebGL viewer in headless Chromium: the report's index.html and ``scanmesh view``'s page, from file://, draw on their canvas.

Skips when no Chromium is installed (Debian: ``apt-get install chromium``; ``.ci/run`` does it).
"""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
from png_oracle import decode_png

import scanmesh
from scanmesh.report import Settings, build_report, file_dataset
from scanmesh.report.view import view_page
from scanmesh.synthetic import Blob, iter_scans

BACKGROUND = (30, 34, 40)  # the viewer canvas's clear colour (viewer.js)
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no Chromium found (tried " + ", ".join(BROWSERS) + "); install Debian's chromium to run the viewer test")


def _screenshot(page, tmp_path) -> np.ndarray:
    """``page`` (a file) opened from its file:// URL in headless Chromium: the window's RGB pixels ``(h, w, 3) int64``."""
    browser = _browser()
    shot = tmp_path / "shot.png"
    command = [
        browser, "--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-gpu-sandbox",
        "--no-first-run", "--no-default-browser-check", f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=15000", "--window-size=900,800", f"--screenshot={shot}", page.as_uri(),
    ]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        command.insert(1, "--no-sandbox")  # Chromium refuses to run as root with its sandbox
    try:
        subprocess.run(command, capture_output=True, timeout=120, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail("headless Chromium did not finish within 120 s")
    assert shot.is_file(), "Chromium wrote no screenshot"
    return decode_png(shot.read_bytes())[:, :, :3].astype(np.int64)


def _drawn(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(canvas pixels, mask of those the viewer drew)``: the box of the canvas's clear colour, and what differs from it."""
    background = (image == BACKGROUND).all(axis=2)
    assert background.sum() > 10_000, "the viewer canvas (its clear colour) is not on the screenshot: WebGL did not run"
    rows, cols = np.flatnonzero(background.any(axis=1)), np.flatnonzero(background.any(axis=0))
    canvas = image[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    assert canvas.shape[0] > 200 and canvas.shape[1] > 300  # the 720 x 480 canvas, give or take the window
    drawn = ~(canvas == BACKGROUND).all(axis=2)
    assert 0.03 < drawn.mean() < 0.9, f"{drawn.mean():.1%} of the canvas differs from the background"
    return canvas, drawn


def test_viewer_draws_the_mesh_from_file_url(tmp_path):
    mesh_file = tmp_path / "blob.ply"
    scanmesh.write(mesh_file, Blob().truth_mesh(24))
    out = tmp_path / "report"
    build_report([file_dataset(mesh_file)], out, Settings(quick=True, open3d=False, quiet=True), argv=["report", "blob.ply"])
    canvas, mesh = _drawn(_screenshot(out / "index.html", tmp_path))
    lit = canvas[mesh]
    # lit steel blue: blue above red, and shading varies over the surface
    assert (lit[:, 2] > lit[:, 0]).mean() > 0.8 and lit.sum(axis=1).std() > 5


def test_view_page_draws_a_mesh(tmp_path):
    page = view_page(Blob().truth_mesh(24), tmp_path / "blob.html", title="blob")
    canvas, mesh = _drawn(_screenshot(page.path, tmp_path))
    lit = canvas[mesh]
    assert (lit[:, 2] > lit[:, 0]).mean() > 0.8 and lit.sum(axis=1).std() > 5


def test_view_page_draws_a_point_cloud_in_its_colours(tmp_path):
    scan = next(iter_scans(Blob(), 1, resolution=(120, 120), seed=0)).cloud
    green = np.tile(np.array([[40, 200, 60]], dtype=np.uint8), (len(scan), 1))
    page = view_page(scan.with_(colors=green, normals=None), tmp_path / "scan.html", title="scan")
    assert page.kind == "points"
    canvas, points = _drawn(_screenshot(page.path, tmp_path))
    lit = canvas[points]
    # green points, shaded by depth (no normals): green above red and blue, and not one flat shade
    assert (lit[:, 1] > lit[:, 0] + 20).mean() > 0.8 and (lit[:, 1] > lit[:, 2] + 20).mean() > 0.8
    assert lit.sum(axis=1).std() > 5

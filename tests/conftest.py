"""Shared fixtures: where the real scan data lives; the hypothesis profiles.

The test suite is deterministic: hypothesis draws its examples from a fixed derandomized
sequence (profile ``deterministic``), so ``./dev test`` and CI can never fail on a draw.
``./dev fuzz`` sets ``SCANMESH_HYPOTHESIS=explore`` to draw fresh random examples each run;
what it finds becomes a fixed regression case.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("SCANMESH_HYPOTHESIS", "deterministic"))

SHARED_DATA = Path(os.environ.get("SCANMESH_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder ``../shared/data`` beside the repository; skips the test when it is absent."""
    if not (SHARED_DATA / "MANIFEST.md").is_file():
        pytest.skip(f"real scan data not found at {SHARED_DATA} (set SCANMESH_SHARED_DATA or place shared/ beside the repo)")
    return SHARED_DATA

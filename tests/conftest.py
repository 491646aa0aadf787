"""Shared fixtures: where the real scan data lives; the hypothesis profiles.

The test suite is deterministic: hypothesis draws its examples from a fixed derandomized
sequence (profile ``deterministic``) with no deadline, so ``./dev test`` and CI can never
fail on a draw or on the machine's load.
``./dev fuzz`` sets ``SCANMESH_HYPOTHESIS=explore`` to draw fresh random examples each run;
what it finds becomes a fixed regression case.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# Nothing timed either: a loaded machine must not fail a test by a deadline or a too-slow check.
_UNTIMED = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}
settings.register_profile("deterministic", derandomize=True, database=None, print_blob=True, **_UNTIMED)
settings.register_profile("explore", derandomize=False, print_blob=True, **_UNTIMED)
settings.load_profile(os.environ.get("SCANMESH_HYPOTHESIS", "deterministic"))

SHARED_DATA = Path(os.environ.get("SCANMESH_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder ``../shared/data`` beside the repository; skips the test when it is absent."""
    if not (SHARED_DATA / "MANIFEST.md").is_file():
        pytest.skip(f"real scan data not found at {SHARED_DATA} (set SCANMESH_SHARED_DATA or place shared/ beside the repo)")
    return SHARED_DATA

"""Rigid alignment of scans.

Pairwise: :func:`align` (ICP, point-to-point or point-to-plane, from an initial pose) and
:func:`register_global` (FPFH features + RANSAC, then ICP, from no initial pose), both
returning an :class:`Alignment` whose ``transform`` maps source onto target.
Multi-view: :func:`align_scans` (pairwise registrations, then a robust pose graph).
"""

from __future__ import annotations

from .global_registration import register_global
from .icp import align
from .multiview import MultiAlignment, align_scans
from .result import Alignment

__all__ = ["Alignment", "MultiAlignment", "align", "align_scans", "register_global"]

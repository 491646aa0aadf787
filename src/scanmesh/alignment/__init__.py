"""Rigid alignment of scans.

Pairwise: :func:`align` (ICP, point-to-point or point-to-plane, from an initial pose) and
:func:`register_global` (FPFH features + RANSAC, then ICP, from no initial pose), both
returning an :class:`Alignment` whose ``transform`` maps source onto target.
"""

from __future__ import annotations

from .global_registration import register_global
from .icp import align
from .result import Alignment

__all__ = ["Alignment", "align", "register_global"]

"""One mesh or point cloud in the WebGL viewer, as one self-contained HTML page (``scanmesh view``).

The page inlines ``viewer.js`` and the object's buffers (:mod:`.meshdata`), so it is one
file that works from ``file://`` with no network and no ``fetch()``, and can be moved,
copied or mailed on its own.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from html import escape
from pathlib import Path

from ..errors import InvalidDataError, ScanmeshError
from ..geometry import Mesh, PointCloud, as_points, check_finite
from ..io.atomic import atomic_output
from .meshdata import receive_script, viewer_data, viewer_source

MAX_FACES = 500_000  # the page's default display budgets: a few tens of MB, drawn at once by any WebGL
MAX_POINTS = 1_000_000
# A budget's upper end: the base64 of the buffers is one JavaScript string, and browsers
# refuse strings of more than about 2**29 characters (16 characters per point shown).
BUDGET_LIMIT = 20_000_000

STYLE = """
html, body { margin: 0; height: 100%; background: #10131a; color: #e2e8f0; font-family: Helvetica, Arial, sans-serif; }
body { display: flex; flex-direction: column; }
header { padding: 6px 12px; font-size: 14px; }
header h1 { font-size: 16px; display: inline; margin-right: 1em; }
header span { margin-right: 1.5em; }
#viewer-status { color: #a0aec0; }
#viewer { flex: 1; min-height: 0; width: 100%; display: block; background: #1e2228; cursor: grab; }
"""


@dataclass(frozen=True)
class ViewPage:
    """What :func:`view_page` wrote: the page, what the object holds and what the page shows.

    ``kind``: ``"mesh"`` (drawn as triangles) or ``"points"``. ``points``, ``faces``: the
    object's counts (vertices of a mesh; 0 faces for a cloud). ``shown_points``,
    ``shown_faces``: what the page draws (vertices of the decimated mesh, or the points
    sampled from the cloud).
    """

    path: Path
    kind: str
    points: int
    faces: int
    shown_points: int
    shown_faces: int

    @property
    def reduced(self) -> bool:
        """Whether the page shows less than the object (decimated faces or sampled points)."""
        return self.shown_faces < self.faces if self.kind == "mesh" else self.shown_points < self.points


def check_budget(value: int, option: str) -> int:
    """``value`` as a display budget, or a :class:`ScanmeshError` naming ``option``."""
    if not 1 <= value <= BUDGET_LIMIT:
        raise ScanmeshError(f"{option} must be from 1 to {BUDGET_LIMIT:,}, got {value:,}",
                            hint="a browser holds at most about that many in one page")
    return value


def describe(obj: Mesh | PointCloud) -> str:
    """``"mesh: 35,947 vertices, 69,451 faces"`` or ``"point cloud: 40,256 points"`` (with its colours and normals)."""
    extras = [name for name, value in (("colours", obj.colors), ("normals", obj.normals)) if value is not None]
    if isinstance(obj, Mesh) and len(obj.faces):
        text = f"mesh: {len(obj.vertices):,} vertices, {len(obj.faces):,} faces"
    else:
        text = f"{'mesh without faces' if isinstance(obj, Mesh) else 'point cloud'}: {len(obj.points):,} points"
    return text + (f", with {' and '.join(extras)}" if extras else "")


def view_page(
    obj: Mesh | PointCloud,
    path: str | os.PathLike,
    *,
    title: str | None = None,
    max_faces: int = MAX_FACES,
    max_points: int = MAX_POINTS,
    up: str = "y",
    view: tuple[float, float] = (35.0, 25.0),
) -> ViewPage:
    """Write ``obj`` into the WebGL viewer as one self-contained HTML page at ``path`` (atomically).

    A :class:`Mesh` is drawn as triangles, decimated for display to at most
    ``max_faces`` (vertex clustering, colours averaged); a :class:`PointCloud` (or a mesh
    without faces) as points, at most about ``max_points`` of them (every s-th row and
    column of an organized scan, else a seeded random subset). Per-vertex colours and a
    cloud's normals are shown when there are; a cloud without normals is shaded by
    depth. ``title``: the page's heading (default "scanmesh view"); ``up``, ``view``:
    the object's up axis and the opening azimuth, elevation in degrees, as for
    :func:`scanmesh.render`. The data is not changed. Raises
    :class:`~scanmesh.errors.InvalidDataError` for an empty object or non-finite
    coordinates.
    """
    from ..interop import coerce

    check_budget(max_faces, "max_faces")
    check_budget(max_points, "max_points")
    obj = coerce(obj)  # trimesh, Open3D, PyVista objects
    if not isinstance(obj, (Mesh, PointCloud)):
        obj = PointCloud(as_points(obj))
    if up not in ("x", "y", "z"):
        raise ScanmeshError(f"up must be 'x', 'y' or 'z', got {up!r}")
    if len(obj.points) == 0:
        raise InvalidDataError("nothing to show: no points", path=str(path))
    check_finite(obj.points, "view_page")
    title = title or "scanmesh view"
    data = viewer_data(obj, "shown", max_faces=max_faces, max_points=max_points, up=up, view=view)
    mesh = data["kind"] == "mesh"
    page = ViewPage(Path(path), data["kind"], len(obj.points), len(obj.faces) if isinstance(obj, Mesh) else 0,
                    data["vertices"] if mesh else data["points"], data["faces"] if mesh else 0)
    html = "\n".join([
        "<!doctype html>",
        f'<html lang="en"><head><meta charset="utf-8"><title>{escape(title)}</title>',
        f"<style>{STYLE}</style></head><body>",
        f"<header><h1>{escape(title)}</h1><span>{escape(describe(obj))}</span>",
        '<span id="viewer-status">the 3-D viewer needs JavaScript and WebGL</span>',
        "<span>drag to orbit, wheel to zoom, double-click to reset</span></header>",
        '<canvas id="viewer" data-fill></canvas>',
        '<script>window.scanmeshMeshes = [{"key": "view", "src": ""}];</script>',
        f"<script>{viewer_source()}</script>",
        f"<script>{receive_script('view', data)}</script>",
        "</body></html>",
    ]) + "\n"
    with atomic_output(path) as handle:
        handle.write(html.encode("utf-8"))
    return page

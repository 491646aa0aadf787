"""scanmesh: 3-D scanning data (range scans, RGB-D and LiDAR point clouds) to polygon meshes.

The public API is a flat set of functions over numpy arrays and two frozen dataclasses:

>>> import scanmesh
>>> cloud = scanmesh.read("bun000.ply")          # PointCloud or Mesh, by file contents
>>> scanmesh.write("out.ply", cloud)              # atomic; format by extension

Submodules load on first use, so ``import scanmesh`` is cheap and compiles nothing.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> "module:attribute", or "module" for a submodule (imported on first access)
_EXPORTS = {
    "read": "scanmesh.io.registry:read",
    "write": "scanmesh.io.registry:write",
    "read_scans": "scanmesh.io.registry:read_scans",
    "write_scans": "scanmesh.io.registry:write_scans",
    "PointCloud": "scanmesh.geometry:PointCloud",
    "Mesh": "scanmesh.geometry:Mesh",
    "ScanmeshError": "scanmesh.errors:ScanmeshError",
    "FormatError": "scanmesh.errors:FormatError",
    "InvalidDataError": "scanmesh.errors:InvalidDataError",
    "DegenerateInputError": "scanmesh.errors:DegenerateInputError",
    "UnsupportedFormatError": "scanmesh.errors:UnsupportedFormatError",
    "read_conf": "scanmesh.io.conf:read_conf",
    "write_conf": "scanmesh.io.conf:write_conf",
    "delaunay": "scanmesh.delaunay2d:delaunay",
    "Triangulation": "scanmesh.delaunay2d:Triangulation",
    "voronoi": "scanmesh.delaunay2d.voronoi:voronoi",
    "emst": "scanmesh.spanning_tree:emst",
    "convex_hull": "scanmesh.hull:convex_hull",
    "convex_hull_3d": "scanmesh.hull:convex_hull_3d",
    "convex_layers": "scanmesh.hull:convex_layers",
    "orient2d": "scanmesh.predicates:orient2d",
    "incircle": "scanmesh.predicates:incircle",
    "orient3d": "scanmesh.predicates:orient3d",
    "synthetic": "scanmesh.synthetic",
    "render": "scanmesh.rendering:render",
    "view_page": "scanmesh.report.view:view_page",
    "estimate_normals": "scanmesh.normals:estimate_normals",
    "orient_normals": "scanmesh.normals:orient_normals",
    "reconstruct": "scanmesh.reconstruction:reconstruct",
    "merge_scans": "scanmesh.reconstruction.merge:merge_scans",
    "make_manifold": "scanmesh.reconstruction.repair:make_manifold",
    "fill_holes": "scanmesh.reconstruction.holes:fill_holes",
    "smooth": "scanmesh.smoothing:smooth",
    "quality": "scanmesh.metrics:quality",
    "compare": "scanmesh.metrics:compare",
    "Alignment": "scanmesh.alignment.result:Alignment",
    "align": "scanmesh.alignment.icp:align",
    "register_global": "scanmesh.alignment.global_registration:register_global",
    "align_scans": "scanmesh.alignment:align_scans",
    "tin": "scanmesh.tiled_tin:tin",
}

__all__ = [
    "Alignment",
    "DegenerateInputError",
    "FormatError",
    "InvalidDataError",
    "Mesh",
    "PointCloud",
    "ScanmeshError",
    "Triangulation",
    "UnsupportedFormatError",
    "align",
    "align_scans",
    "compare",
    "convex_hull",
    "convex_hull_3d",
    "convex_layers",
    "delaunay",
    "emst",
    "estimate_normals",
    "fill_holes",
    "incircle",
    "make_manifold",
    "merge_scans",
    "orient2d",
    "orient3d",
    "orient_normals",
    "quality",
    "read",
    "read_conf",
    "read_scans",
    "reconstruct",
    "register_global",
    "render",
    "smooth",
    "synthetic",
    "tin",
    "view_page",
    "voronoi",
    "write",
    "write_conf",
    "write_scans",
]


def __getattr__(name: str):
    target = _EXPORTS.get(name)
    if target is None:
        raise AttributeError(f"module 'scanmesh' has no attribute {name!r}")
    module_name, _, attribute = target.partition(":")
    module = importlib.import_module(module_name)
    value = getattr(module, attribute) if attribute else module
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))

"""Surface reconstruction: scan points in, a triangle mesh out.

``reconstruct(cloud, method=...)`` picks one of two pipelines:

- ``"range"`` — one range scan (2.5-D): project on the view plane, Delaunay-triangulate,
  lift, carve what is not surface (:mod:`.range_scan`);
- ``"surface"`` — points all around an object: oriented normals, localized tangent-plane
  Delaunay, manifold repair, hole filling (:mod:`.surface`);
- ``"spherical"`` — one scan taken from inside a scene (a terrestrial scanner, a rotating
  line scanner, a spinning LiDAR): triangulate on the sphere of directions about the
  sensor, lift, carve (:mod:`.spherical`);
- ``"auto"`` — ``"spherical"`` when the cloud is a range image of its sensor that no
  central projection holds (:func:`.spherical.surrounds_sensor`: a viewpoint, points more
  than 80 degrees off their mean direction, and almost none behind another on its ray);
  else ``"range"`` when the cloud is organized (a range grid: Stanford range scans,
  organized PCD frames, synthetic scans), else ``"surface"``. A viewpoint alone does not
  decide it: every PCD file carries one, closed objects too.
"""

from __future__ import annotations

METHODS = ("auto", "range", "spherical", "surface")


def reconstruct(cloud, *, method: str = "auto", quiet: bool = False, **options):
    """A :class:`~scanmesh.geometry.Mesh` reconstructed from ``cloud``.

    ``cloud`` is a PointCloud, a Mesh (its vertices are used), an ``(n, 3)`` array, or a
    trimesh, Open3D or PyVista object (:func:`scanmesh.interop.coerce`).
    ``options`` go to the chosen pipeline (see ``reconstruct_range`` and
    ``reconstruct_surface``); the result's ``metadata["method"]`` names the one used.
    """
    from ..geometry import Mesh, PointCloud, as_points
    from ..interop import coerce

    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    cloud = coerce(cloud)
    if isinstance(cloud, Mesh):
        cloud = cloud.to_cloud()
    elif not isinstance(cloud, PointCloud):
        cloud = PointCloud(as_points(cloud))
    if method == "auto":
        from .spherical import surrounds_sensor

        method = "spherical" if surrounds_sensor(cloud) else "range" if cloud.grid is not None else "surface"
    if method == "range":
        from .range_scan import reconstruct_range

        mesh = reconstruct_range(cloud, quiet=quiet, **options)
    elif method == "spherical":
        from .spherical import reconstruct_spherical

        mesh = reconstruct_spherical(cloud, quiet=quiet, **options)
    else:
        from .surface import reconstruct_surface

        mesh = reconstruct_surface(cloud, quiet=quiet, **options)
    return mesh.with_(metadata={**mesh.metadata, "method": method})

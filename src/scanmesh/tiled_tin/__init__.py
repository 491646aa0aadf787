"""Exact Delaunay TINs of surveys too large for one process, on Dask (extra ``scanmesh[tin]``).

``tin(sources, out, ...)`` triangulates tile by tile and writes tile PLYs and an index
(:mod:`scanmesh.tiled_tin.tile_files`); ``read_index`` / ``read_tile`` read them back; ``write_dem``
rasterises a finished TIN. Importing this package imports no Dask: the cluster starts
inside ``tin``.
"""

from __future__ import annotations

from .dem import write_dem
from .run import tin
from .tile_files import read_index, read_tile

__all__ = ["read_index", "read_tile", "tin", "write_dem"]

"""Elevation models read for maps (:func:`read_dem`): .npz, CSV or any raster rasterio reads, and the map's grid of
cell centres over them (:func:`grid`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import OptionError


@dataclass(frozen=True)
class Dem:
    """An elevation model: the heightmap and, for a GeoTIFF, its georeferencing (CRS as WKT, affine transform of
    the cell corners, GDAL order), to write the map's bands in the same place."""

    heightmap: object
    source: str
    sha256: str
    crs_wkt: str | None = None
    transform: tuple | None = None


def read_dem(path) -> Dem:
    """A DEM from ``.npz`` (x_m, y_m, z_m), a CSV x_m,y_m,z_m on a regular grid, or a GeoTIFF / PDS / any raster
    rasterio reads (the optional ``dem`` extra), in a projected CRS with metres. NaN and no-data cells are holes.

    Raises:
        TerrainError: A file that is missing, unreadable, not a grid, empty or all holes, or in degrees.
        InputError: A raster without rasterio installed.
    """
    import hashlib
    from pathlib import Path

    from .errors import TerrainError
    from .terrain import Heightmap

    path = Path(path)
    if not path.is_file():
        raise TerrainError(path, "DEM file not found; give an .npz (x_m, y_m, z_m), a CSV x_m,y_m,z_m or a GeoTIFF")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if path.suffix.lower() in (".npz", ".csv", ".txt"):
        return Dem(Heightmap.from_file(path), str(path), digest)
    return _read_raster(path, digest)


def _read_raster(path, digest: str) -> Dem:
    from .errors import InputError, TerrainError
    from .terrain import Heightmap

    try:
        import rasterio
    except ImportError:
        raise InputError(f"{path}: reading a raster DEM needs rasterio; install it with "
                         "pip install 'rover-pin[dem]', or give an .npz or CSV heightmap") from None
    try:
        with rasterio.open(path) as source:
            crs = source.crs
            if crs is not None and crs.is_geographic:
                raise TerrainError(path, "is in geographic coordinates (degrees); reproject it to a projected CRS "
                                   "in metres first (e.g. gdalwarp -t_srs EPSG:32633)")
            band = source.read(1, masked=True).astype(float)
            transform = source.transform
    except TerrainError:
        raise
    except Exception as e:  # noqa: BLE001 - rasterio raises many kinds of errors
        raise TerrainError(path, f"cannot be read as a raster DEM ({type(e).__name__}: {e})") from e
    z = np.ma.filled(band, np.nan)
    if transform.b != 0 or transform.d != 0:
        raise TerrainError(path, "is a rotated raster; warp it to a north-up grid first")
    ny, nx = z.shape
    x = transform.c + transform.a * (np.arange(nx) + 0.5)
    y = transform.f + transform.e * (np.arange(ny) + 0.5)
    if transform.e < 0:  # north-up rasters list rows from north to south: y increasing for the heightmap
        y, z = y[::-1], z[::-1]
    if transform.a < 0:
        x, z = x[::-1], z[:, ::-1]
    return Dem(Heightmap(x, y, z, source=str(path)), str(path), digest, crs.to_wkt() if crs is not None else None,
               tuple(transform)[:6])


def grid(dem: Dem, region=None, step_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The cell centres (x (nx,), y (ny,)) [m] of a region ((x0, x1), (y0, y1)) of the DEM (default all of it), at
    ``step_m`` (default the DEM's own spacing).

    Raises:
        OptionError: A region off the map or empty, or a step below a tenth of the DEM's spacing.
    """
    hm = dem.heightmap
    spacing = float(min(np.min(np.diff(hm.x_m)), np.min(np.diff(hm.y_m))))
    (bx0, bx1), (by0, by1) = hm.bounds_m()
    (x0, x1), (y0, y1) = region if region is not None else ((bx0, bx1), (by0, by1))
    if not (bx0 <= x0 < x1 <= bx1 and by0 <= y0 < y1 <= by1):
        raise OptionError("region", (x0, x1, y0, y1), f"must lie within the DEM, x in [{bx0:g}, {bx1:g}] m and y in "
                          f"[{by0:g}, {by1:g}] m, with X0 < X1 and Y0 < Y1")
    step = spacing if step_m is None else float(step_m)
    if not (math.isfinite(step) and step >= spacing / 10):
        raise OptionError("step_m", step_m, f"must be at least a tenth of the DEM's spacing ({spacing / 10:g} m)")
    x = np.arange(x0, x1 + 1e-9 * step, step)
    y = np.arange(y0, y1 + 1e-9 * step, step)
    return x, y



"""Elevation models read for maps (:func:`read_dem`): .npz, CSV or any raster rasterio reads, and the map's grid of
cell centres over them (:func:`grid`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import OptionError


SPLINE_HALO_CELLS = 32
"""Nodes kept beyond a map's reach when a raster is read by window: the interpolating bicubic spline's dependence on
a node decays by a factor 2 - sqrt(3) = 0.27 per node, so 32 more nodes change the heights inside by about 1e-18 of
the terrain's relief, below round-off."""


@dataclass(frozen=True)
class Dem:
    """An elevation model: the heightmap and, for a GeoTIFF, its georeferencing (CRS as WKT, affine transform of
    the cell corners, GDAL order), to write the map's bands in the same place.

    Attributes:
        bounds_m: ((x0, x1), (y0, y1)) of the whole file's cell centres [m] (the heightmap's may be a window's).
        window: (row offset, column offset, rows, columns) of the part of a raster that was read, in the file's
            pixel grid; None for the whole file.
    """

    heightmap: object
    source: str
    sha256: str
    crs_wkt: str | None = None
    transform: tuple | None = None
    bounds_m: tuple | None = None
    window: tuple | None = None


def read_dem(path, region=None, reach_m: float = 0.0, window=None) -> Dem:
    """A DEM from ``.npz`` (x_m, y_m, z_m), a CSV x_m,y_m,z_m on a regular grid, or a GeoTIFF / PDS / any raster
    rasterio reads (the optional ``dem`` extra), in a projected CRS with metres. NaN and no-data cells are holes.

    A raster with a ``region`` ((x0, x1), (y0, y1)) [m] is read by window: the region, ``reach_m`` around it (how far
    a rover at a cell reaches) and :data:`SPLINE_HALO_CELLS` more; ``window`` (as :attr:`Dem.window`) reads that
    window instead. Its memory then follows the region, not the raster. An .npz or CSV is read whole.

    Raises:
        TerrainError: A file that is missing, unreadable, not a grid, empty or all holes, or in degrees.
        InputError: A raster without rasterio installed.
    """
    from pathlib import Path

    from .errors import TerrainError
    from .terrain import Heightmap

    path = Path(path)
    if not path.is_file():
        raise TerrainError(path, "DEM file not found; give an .npz (x_m, y_m, z_m), a CSV x_m,y_m,z_m or a GeoTIFF")
    digest = file_sha256(path)
    if path.suffix.lower() in (".npz", ".csv", ".txt"):
        heightmap = Heightmap.from_file(path)
        return Dem(heightmap, str(path), digest, bounds_m=heightmap.bounds_m())
    return _read_raster(path, digest, region, reach_m, window)


def file_sha256(path, block: int = 1 << 22) -> str:
    """SHA-256 of a file, read in blocks of ``block`` bytes (a 10^8-post DTM is not held in memory for it)."""
    import hashlib

    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(block), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _window(transform, shape, region, reach_m: float) -> tuple:
    """(row offset, column offset, rows, columns) of the pixels whose centres cover ``region`` widened by
    ``reach_m`` [m], and :data:`SPLINE_HALO_CELLS` more, clipped to the raster."""
    (x0, x1), (y0, y1) = region
    rows, cols = shape
    halo = SPLINE_HALO_CELLS

    def span(lo, hi, origin, size, count):
        a, b = (lo - reach_m - origin) / size - 0.5, (hi + reach_m - origin) / size - 0.5
        first, last = math.floor(min(a, b)) - halo, math.ceil(max(a, b)) + halo
        first, last = max(first, 0), min(last, count - 1)
        return first, max(last - first + 1, 0)

    col, width = span(x0, x1, transform.c, transform.a, cols)
    row, height = span(y0, y1, transform.f, transform.e, rows)
    return (row, col, height, width)


def _read_raster(path, digest: str, region=None, reach_m: float = 0.0, window=None) -> Dem:
    from .errors import InputError, TerrainError
    from .terrain import Heightmap

    try:
        import rasterio
        from rasterio.windows import Window
    except ImportError:
        raise InputError(f"{path}: reading a raster DEM needs rasterio; install it with "
                         "pip install 'rover-pin[dem]', or give an .npz or CSV heightmap") from None
    try:
        with rasterio.open(path) as source:
            crs = source.crs
            if crs is not None and crs.is_geographic:
                raise TerrainError(path, "is in geographic coordinates (degrees); reproject it to a projected CRS "
                                   "in metres first (e.g. gdalwarp -t_srs EPSG:32633)")
            transform = source.transform
            if transform.b != 0 or transform.d != 0:
                raise TerrainError(path, "is a rotated raster; warp it to a north-up grid first")
            shape = (source.height, source.width)
            if window is None and region is not None:
                window = _window(transform, shape, region, reach_m)
            if window is not None and min(window[2], window[3]) >= 4:
                row, col, height, width = window
                band = source.read(1, masked=True, window=Window(col, row, width, height)).astype(float)
            else:
                window, (row, col) = None, (0, 0)
                band = source.read(1, masked=True).astype(float)
    except TerrainError:
        raise
    except Exception as e:  # noqa: BLE001 - rasterio raises many kinds of errors
        raise TerrainError(path, f"cannot be read as a raster DEM ({type(e).__name__}: {e})") from e
    z = np.ma.filled(band, np.nan)
    ny, nx = z.shape
    x = transform.c + transform.a * (col + np.arange(nx) + 0.5)
    y = transform.f + transform.e * (row + np.arange(ny) + 0.5)
    xs = transform.c + transform.a * (np.array([0, shape[1] - 1]) + 0.5)  # the whole file's first and last centres
    ys = transform.f + transform.e * (np.array([0, shape[0] - 1]) + 0.5)
    bounds = ((float(xs.min()), float(xs.max())), (float(ys.min()), float(ys.max())))
    if transform.e < 0:  # north-up rasters list rows from north to south: y increasing for the heightmap
        y, z = y[::-1], z[::-1]
    if transform.a < 0:
        x, z = x[::-1], z[:, ::-1]
    return Dem(Heightmap(x, y, z, source=str(path)), str(path), digest, crs.to_wkt() if crs is not None else None,
               tuple(transform)[:6], bounds, window)


def grid(dem: Dem, region=None, step_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The cell centres (x (nx,), y (ny,)) [m] of a region ((x0, x1), (y0, y1)) of the DEM (default all of it), at
    ``step_m`` (default the DEM's own spacing).

    Raises:
        OptionError: A region off the map or empty, or a step below a tenth of the DEM's spacing.
    """
    hm = dem.heightmap
    spacing = float(min(np.min(np.diff(hm.x_m)), np.min(np.diff(hm.y_m))))
    (bx0, bx1), (by0, by1) = dem.bounds_m if dem.bounds_m is not None else hm.bounds_m()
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



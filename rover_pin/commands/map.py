"""``map``: a traversability map of a rover over an elevation model (:mod:`rover_pin.maps`), its JSON summary, and
its files: the fields as .npz (MATLAB and numpy read it), as GeoTIFF bands, and a figure."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import OptionError
from .model import load_rover_for, model_options

FIGURE_SUFFIXES = (".png", ".svg", ".pdf")
PARALLEL_POSES = {True: 20_000, False: 2_000}
"""Above this many poses a map runs on every core unless --jobs says otherwise, for a rigid rover (True) and an
articulated one: a worker costs about 1 s to start (spawn, imports, the rover and the surface), the time of some
5 000 rigid poses or 1 500 articulated ones on a core."""


def headings_of(request) -> np.ndarray:
    """The headings [deg]: --heading-list, or --headings N evenly over 360 deg from 0."""
    if request.heading_list:
        return np.asarray(request.heading_list, dtype=float)
    return 360.0 * np.arange(request.headings) / request.headings


def run(request, load=load_rover_for, progress=None):
    """(the map, the ``map --json`` contract) of a request; writes --out, --geotiff and --plot when given."""
    from ..io import check_writable_target
    from ..maps import FIELDS, grid, read_dem, traversability_map
    from ..observative import split_weights

    for name in ("out", "geotiff", "plot", "costmap"):
        if getattr(request, name, None):
            check_writable_target(getattr(request, name))
    if getattr(request, "costmap", None) and not str(request.costmap).lower().endswith((".yaml", ".yml")):
        raise OptionError("--costmap", request.costmap, "must end in .yaml (the PGM is written beside it)")
    if request.plot and not request.plot.lower().endswith(FIGURE_SUFFIXES):
        raise OptionError("--plot", request.plot, "must end in .png, .svg or .pdf")
    if request.per_heading and not request.plot:
        raise OptionError("--per-heading", True, "needs --plot FILE")
    view = getattr(request, "view", None)
    if view is not None and len(view) != 2:
        raise OptionError("--view", view, "give the cell as X,Y [m]")
    if getattr(request, "view_html", None) and view is None:
        raise OptionError("--view-html", request.view_html, "needs --view X,Y")
    rover = None
    if request.region is not None:  # a raster is then read by window: the region and the rover's reach around it
        rover = load(request, spatial=True)
        # how far from the chassis origin a rim can reach [m], at any heading and tilt (the wheel centre's
        # distance in the chassis frame, its radius, and its depth below the origin swung out by a tilt)
        reach_m = max(math.hypot(w.x_in_chassis_m, w.y_in_chassis_m) + w.radius_m + abs(w.z_in_chassis_m)
                      for w in rover.wheels)
        dem = read_dem(request.heightmap, region=request.region, reach_m=reach_m)
    else:
        dem = read_dem(request.heightmap)
    if request.geotiff and dem.transform is None:
        raise OptionError("--geotiff", request.geotiff, "needs a georeferenced input DEM (a GeoTIFF); write --out "
                          "MAP.npz for an .npz or CSV heightmap")
    try:
        x, y = grid(dem, request.region, request.step)
    except OptionError as e:
        raise OptionError({"region": "--region", "step_m": "--step"}[e.option], e.value, e.reason) from None
    if view is not None and not (x[0] - 0.5 * _step(x) <= view[0] <= x[-1] + 0.5 * _step(x) and
                                 y[0] - 0.5 * _step(y) <= view[1] <= y[-1] + 0.5 * _step(y)):
        raise OptionError("--view", ",".join(f"{v:g}" for v in view), f"must lie on the map, x in [{x[0]:.10g}, {x[-1]:.10g}] m and y in "
                          f"[{y[0]:.10g}, {y[-1]:.10g}] m")
    rover = rover or load(request, spatial=True)
    if request.stiffness is not None and len(request.stiffness) != len(rover.wheels):
        raise OptionError("--stiffness", request.stiffness, f"give {len(rover.wheels)} relative stiffnesses > 0, one "
                          "per wheel (front to rear)")
    source = (request.urdf, getattr(request, "com_shift", None), model_options(request, spatial=True))
    headings = headings_of(request)
    jobs = request.jobs
    if jobs is None:  # worker processes cost a second or two to start: worth it for large maps only
        import os

        from ..poses import rigid

        jobs = (os.cpu_count() or 1) if x.size * y.size * headings.size > PARALLEL_POSES[rigid(rover)] else 1
    traction = getattr(request, "traction", "best") or "best"
    cache = cache_folder(request)
    try:
        result = traversability_map(rover, dem, x, y, headings, accel_m_s2=request.accel, mu=request.mu,
                                    weights=split_weights(rover), stiffness=request.stiffness, jobs=jobs,
                                    progress=progress, rover_source=source, traction=traction,
                                    tile_cells=getattr(request, "tile", None), cache=cache,
                                    fresh=bool(getattr(request, "fresh", False)),
                                    scheduler=getattr(request, "scheduler", None))
    except OptionError as e:
        flags = {"tile_cells": "--tile", "cache": "--cache", "scheduler": "--scheduler"}
        if e.option in flags:
            raise OptionError(flags[e.option], e.value, e.reason) from None
        raise
    summary = result.summary()
    payload = {"rover": rover.name, "heightmap": dem.source, "heightmap_sha256": dem.sha256, **summary,
               "fields": list(FIELDS), "aggregates": list(result.aggregates), "headings_deg": result.heading_deg.tolist(),
               "x_m": [float(x[0]), float(x[-1])], "y_m": [float(y[0]), float(y[-1])], "nx": int(x.size),
               "ny": int(y.size), "step_m": float(x[1] - x[0]) if x.size > 1 else None, "accel_m_s2": request.accel,
               "mu": request.mu, "seconds": result.seconds, "urdf_sha256": rover.digest, "traction": traction,
               "traction_note": TRACTION_NOTES[traction],
               "joint_roles": rover.joint_roles, "files": {}}
    if request.out:
        write_npz(request.out, result, payload)
        payload["files"]["npz"] = str(request.out)
    if request.geotiff:
        write_geotiff(request.geotiff, result, dem)
        payload["files"]["geotiff"] = str(request.geotiff)
    if getattr(request, "costmap", None):
        payload["costmap"] = write_costmap(request.costmap, result, request.costmap_heading)
        payload["files"]["costmap"] = str(request.costmap)
        payload["files"]["costmap_image"] = str(Path(request.costmap).with_suffix(".pgm"))
    if request.plot:
        from ..viz.maps import map_figure

        map_figure(result, dem, request.plot, per_heading=request.per_heading, title=f"{rover.name} on "
                   f"{dem.heightmap.name}")
        payload["files"]["plot"] = str(request.plot)
    if view is not None:  # after the files: a cell where the rover cannot stand must not lose the map
        payload["view"] = view_cell(result, *view)
    return result, payload


def cache_folder(request):
    """The folder of finished tiles: --cache, else beside --out (MAP.npz -> MAP.tiles), else none; --no-cache: none."""
    if getattr(request, "no_cache", False):
        return None
    if getattr(request, "cache", None):
        return Path(request.cache)
    if getattr(request, "out", None):
        return Path(request.out).with_suffix(".tiles")
    return None


TRACTION_NOTES = {
    "split": "traversable judges friction by the rover's own torque split (max_friction_ratio <= mu); "
             "min_required_friction is not computed (NaN): --traction best computes it",
    "best": "traversable judges friction by the best wheel torques (min_required_friction <= mu, Thueer's minimum "
            "friction requirement); max_friction_ratio is the rover's own split's"}
"""What the map's ``traversable`` used, said in its contract."""


def _step(values) -> float:
    return float(values[1] - values[0]) if len(values) > 1 else 0.0


def view_cell(result, x_m: float, y_m: float) -> dict:
    """The map's cell nearest (x_m, y_m) [m] and its best heading (the one needing the least of the friction the
    map judged, :attr:`rover_pin.maps.TraversabilityMap.judged_friction`, among those that place the rover):
    {"x_m", "y_m", "heading_deg", "max_friction_ratio" (the split's), "min_required_friction" (the best torques';
    None where not computed), "traversable"}.

    Raises:
        OptionError: The rover is placed at no heading there (with the reasons).
    """
    from ..maps import REASONS

    i, j = int(np.argmin(np.abs(result.x_m - x_m))), int(np.argmin(np.abs(result.y_m - y_m)))
    placed = result.fields["placed"][:, j, i]
    cell = {"x_m": float(result.x_m[i]), "y_m": float(result.y_m[j])}
    if not placed.any():
        why = sorted({REASONS[int(r)] for r in result.fields["reason"][:, j, i]})
        anywhere = result.fields["placed"].any(axis=0)  # (ny, nx): cells where the rover stands at some heading
        if anywhere.any():
            jj, ii = np.nonzero(anywhere)
            k = int(np.argmin((result.x_m[ii] - x_m) ** 2 + (result.y_m[jj] - y_m) ** 2))
            other = (f"the nearest cell where it stands is x = {result.x_m[ii[k]]:.10g} m, y = "
                     f"{result.y_m[jj[k]]:.10g} m")
        else:
            other = "it stands at no cell of this map"
        raise OptionError("--view", f"{x_m:g},{y_m:g}", f"the rover stands at no heading at the nearest cell (x = "
                          f"{cell['x_m']:.10g} m, y = {cell['y_m']:.10g} m): {', '.join(why)}; {other} (the map's "
                          "files are written)")
    k = int(np.argmin(np.where(placed, result.judged_friction[:, j, i], np.inf)))
    best = float(result.fields["min_required_friction"][k, j, i])
    return {**cell, "heading_deg": float(result.heading_deg[k]),
            "max_friction_ratio": float(result.fields["max_friction_ratio"][k, j, i]),
            "min_required_friction": best if math.isfinite(best) else None,
            "traversable": bool(result.fields["traversable"][k, j, i])}


def view_request(request, cell: dict):
    """The 'view --3d' request of a map request's cell (:func:`view_cell`): the same rover and model options, the
    DEM, the cell's position and heading, the map's acceleration and stiffness."""
    from .specs import COMMANDS

    command = COMMANDS["view"]
    shared = {o.dest: getattr(request, o.dest) for o in command.options if hasattr(request, o.dest)}
    shared.update(three_d=True, heightmap=request.heightmap, x=cell["x_m"], y=cell["y_m"],
                  heading=cell["heading_deg"], html=request.view_html, commands=None,
                  accel=request.accel, torque=None)
    return command.request(**shared)


def map_command(request, load=load_rover_for) -> dict:
    """The ``map --json`` contract of a request."""
    return run(request, load)[1]


def write_npz(path, result, payload) -> None:
    """x_m (nx), y_m (ny), heading_deg (nh), each field (nh, ny, nx), each aggregate (ny, nx), and the provenance
    (``meta_json``: the summary with the rover, the DEM's SHA-256, rover-pin's version and the options)."""
    import io
    import json

    from .. import __version__
    from ..io import atomic_write_bytes, json_safe
    from ..maps import REASONS

    arrays = {"x_m": result.x_m, "y_m": result.y_m, "heading_deg": result.heading_deg,
              **{k: np.asarray(v) for k, v in result.fields.items()}, **result.aggregates}
    meta = {**payload, "rover_pin_version": __version__, "reason_codes": {str(k): v for k, v in REASONS.items()}}
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays, meta_json=np.array(json.dumps(json_safe(meta))))
    atomic_write_bytes(path, buffer.getvalue())


def write_geotiff(path, result, dem) -> None:
    """One band per field (the best heading's, where headings differ: see the band descriptions) and aggregate,
    float32 with NaN as no-data, in the input DEM's CRS; the map's cells on its own grid (north up)."""
    from ..errors import InputError

    try:
        import rasterio
        from rasterio.io import MemoryFile
        from rasterio.transform import from_origin
    except ImportError:
        raise InputError("writing a GeoTIFF needs rasterio; install it with pip install 'rover-pin[dem]'") from None
    bands, names = [], []
    best = np.nanargmin(np.where(result.fields["placed"], result.judged_friction, np.inf), axis=0)
    for name, values in result.fields.items():
        values = np.asarray(values, dtype=float)
        bands.append(np.take_along_axis(values, best[None], axis=0)[0])
        names.append(f"{name} (best heading)")
    for name, values in result.aggregates.items():
        bands.append(np.asarray(values, dtype=float))
        names.append(name)
    x, y = result.x_m, result.y_m
    dx = float(x[1] - x[0]) if x.size > 1 else 1.0
    dy = float(y[1] - y[0]) if y.size > 1 else 1.0
    transform = from_origin(float(x[0]) - dx / 2, float(y[-1]) + dy / 2, dx, dy)
    profile = {"driver": "GTiff", "height": y.size, "width": x.size, "count": len(bands), "dtype": "float32",
               "crs": rasterio.crs.CRS.from_wkt(dem.crs_wkt) if dem.crs_wkt else None, "transform": transform,
               "nodata": np.nan}
    import os
    import tempfile

    from rasterio.shutil import copy as raster_copy

    target_path = Path(path)
    with MemoryFile() as memory:
        with memory.open(**profile) as target:
            for k, (band, name) in enumerate(zip(bands, names), start=1):
                target.write(band[::-1].astype("float32"), k)  # north up: the first row is the largest y
                target.set_band_description(k, name)
        # a Cloud-Optimized GeoTIFF: GDAL's COG driver (tiled, compressed, overviews where the size calls for them)
        # writes a copy; into a temporary file beside the target, renamed once whole
        handle, temporary = tempfile.mkstemp(prefix=f".{target_path.name}.", suffix=".tmp.tif",
                                             dir=target_path.parent)
        os.close(handle)
        try:
            with memory.open() as source:
                raster_copy(source, temporary, driver="COG", COMPRESS="DEFLATE", PREDICTOR="YES", BLOCKSIZE=256,
                            OVERVIEWS="AUTO")
            os.replace(temporary, target_path)
        finally:
            if os.path.exists(temporary):
                os.unlink(temporary)


COSTMAP_HEADINGS = ("best", "all")
"""How a costmap cell is judged from its headings: "best" free where the rover can go at some heading, "all"
free only where it can at every heading."""
COSTMAP_FREE, COSTMAP_OCCUPIED, COSTMAP_UNKNOWN = 254, 0, 205
"""PGM values of a ROS map_server map with negate 0 (occupancy p = (255 - value) / 255): free (p = 0.004),
occupied (p = 1) and unknown (p = 0.196, between the thresholds, as map_saver writes it)."""
OCCUPIED_THRESH, FREE_THRESH = 0.65, 0.196


def write_costmap(path, result, heading_rule: str = "best") -> dict:
    """A ROS ``map_server`` occupancy map of the map's grid: ``path`` (YAML) and the PGM beside it (same stem).

    A cell is occupied where the rover is not traversable at any heading (``heading_rule`` "best") or not at every
    heading ("all"), free elsewhere, and unknown where nothing is known: the rover is placed at no heading for want of
    data (a hole, or a wheel off the DEM). The YAML gives ``image``, ``resolution`` (the cell size [m]), ``origin``
    (the lower-left corner of the lower-left cell [m], yaw 0: the DEM's frame), ``negate`` 0, ``occupied_thresh``
    0.65, ``free_thresh`` 0.196 and ``mode`` trinary; ROS 1's map_server and Nav2's load the same files. Returns the
    counts of free, occupied and unknown cells.

    Raises:
        OptionError: ``heading_rule`` is not one of :data:`COSTMAP_HEADINGS`; the grid is not square.
    """
    from ..io import atomic_write_bytes, atomic_write_text

    if heading_rule not in COSTMAP_HEADINGS:
        raise OptionError("costmap_heading", heading_rule, f"choose one of {', '.join(COSTMAP_HEADINGS)}")
    x, y = result.x_m, result.y_m
    dx = float(x[1] - x[0]) if x.size > 1 else 1.0
    dy = float(y[1] - y[0]) if y.size > 1 else dx
    if abs(dx - dy) > 1e-9 * max(dx, dy):
        raise OptionError("costmap", str(path), f"a ROS map has square cells; this map's are {dx:g} x {dy:g} m")
    traversable, reason = result.fields["traversable"], result.fields["reason"]
    free = traversable.any(axis=0) if heading_rule == "best" else traversable.all(axis=0)
    unknown = ~result.fields["placed"].any(axis=0) & np.all((reason == 1) | (reason == 2), axis=0)
    pixels = np.where(unknown, COSTMAP_UNKNOWN, np.where(free, COSTMAP_FREE, COSTMAP_OCCUPIED)).astype(np.uint8)
    image = Path(path).with_suffix(".pgm")
    header = f"P5\n# rover-pin map ({heading_rule} heading)\n{x.size} {y.size}\n255\n".encode("ascii")
    atomic_write_bytes(image, header + pixels[::-1].tobytes())  # the first row is the top (largest y)
    origin = [float(x[0]) - dx / 2, float(y[0]) - dy / 2, 0.0]
    atomic_write_text(path, f"image: {image.name}\nmode: trinary\nresolution: {dx!r}\norigin: [{origin[0]!r}, "
                      f"{origin[1]!r}, 0.0]\nnegate: 0\noccupied_thresh: {OCCUPIED_THRESH}\n"
                      f"free_thresh: {FREE_THRESH}\n")
    return {"free": int((pixels == COSTMAP_FREE).sum()), "occupied": int((pixels == COSTMAP_OCCUPIED).sum()),
            "unknown": int((pixels == COSTMAP_UNKNOWN).sum()), "heading_rule": heading_rule}

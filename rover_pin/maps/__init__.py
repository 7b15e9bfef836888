"""Traversability maps: the 3-D observative indicators at every cell of an elevation model and every heading.

**Poses.** At each cell centre (x, y) and heading (the chassis yaw from world +x about +z, :mod:`rover_pin.terrain`)
the chassis origin is placed at (x, y) and the rover rests as ``analyze --3d`` rests it: a rigid rover by
:class:`rover_pin.poses.RigidPoses`, vectorised; an articulated one pose by pose (:class:`rover_pin.observative.
ObservativeProblem`). The reactions are those of :class:`~rover_pin.observative.ObservativeProblem` at that pose, with the
forward acceleration ``accel_m_s2`` and the rover at rest otherwise (speed 0), solved for all poses at once: the
same KKT system, the same equal-stiffness resolution, the same unilateral stance (a wheel the ground would have to
pull down lifts). A cell's numbers therefore equal ``analyze --3d --heightmap DEM --x X --y Y --heading H``'s.

**Fields** (arrays (headings, ny, nx)): ``placed`` (the rover stands there), ``reason`` (:data:`REASONS`),
``wheels_in_contact``, ``min_normal_N`` [N], ``max_drive_torque_Nm`` [N·m] (the largest wheel torque, in magnitude),
``max_friction_ratio`` [-] (the largest |tangential| / normal over the stance: what the soil must supply),
``stability_margin_m`` [m] (:func:`rover_pin.stability.support_margin`), ``tip_over_margin_deg`` [deg] (how much
the rover may tilt about its nearest support edge before its COM passes over it) and ``traversable`` (placed, the
friction ratio within ``mu`` when it is given, and both margins > 0). Where a pose is not placed every number is NaN.

**The local frame.** The poses are solved in the DEM's local frame (:meth:`rover_pin.terrain.Heightmap.
local_frame`), as ``analyze --3d`` solves them: the indicators do not change under a translation (gravity is
uniform), and in a UTM grid's own coordinates Newton would stall on round-off (three times slower, with 1e-10 m of
noise in the gaps).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..dem import Dem, grid, read_dem  # noqa: F401 - the maps' DEMs, where they were read before
from ..errors import OptionError
from .fields import _INDICATOR_NAMES, FIELDS, REASONS, TRACTIONS, PoseIndicators, _concatenate, _empty  # noqa: F401
from .reactions import RestingReactions, _least_squares, _weighted_solutions  # noqa: F401
from .solver import _off_map, _rest_margins, _Solver  # noqa: F401


@dataclass(frozen=True)
class TraversabilityMap:
    """A map's fields (arrays (headings, ny, nx), :data:`FIELDS`) and aggregates per cell (ny, nx)."""

    x_m: np.ndarray
    y_m: np.ndarray
    heading_deg: np.ndarray
    fields: dict
    aggregates: dict
    mu: float | None
    seconds: float
    solver: str
    workers: int = 0
    """Worker processes that solved the poses (0: this process)."""
    traction: str = "best"
    """What ``traversable`` judged friction by (:data:`TRACTIONS`)."""
    tiles: int = 1
    """The tiles the map was cut into (:mod:`rover_pin.maps.tiles`)."""
    tiles_from_cache: int = 0
    """Of them, those read from the cache (finished by an earlier run)."""
    tile_cells: int = 0
    """A tile's side [cells]."""
    cache: str | None = None
    """The cache folder of finished tiles (None: none)."""

    @property
    def poses(self) -> int:
        return int(self.fields["placed"].size)

    @property
    def judged_friction(self) -> np.ndarray:
        """(headings, ny, nx) the friction ``traversable`` judged [-]: min_required_friction under the best
        torques, else the split's max_friction_ratio; the best heading of a cell is the one needing least."""
        return self.fields["min_required_friction" if self.traction == "best" else "max_friction_ratio"]

    def summary(self) -> dict:
        """The counts and the worst poses (the ``map --json`` contract's numbers)."""
        f = self.fields
        placed, traversable = f["placed"], f["traversable"]
        ratio = np.where(placed, f["max_friction_ratio"], -np.inf)
        worst = None
        if placed.any():
            k = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            worst = {"heading_deg": float(self.heading_deg[k[0]]), "x_m": float(self.x_m[k[2]]),
                     "y_m": float(self.y_m[k[1]]), "max_friction_ratio": float(ratio[k])}
        reasons = {name: int(np.sum(f["reason"] == code)) for code, name in REASONS.items()}
        return {"cells": int(placed[0].size), "poses": self.poses, "placed": int(placed.sum()),
                "traversable": int(traversable.sum()), "reasons": reasons,
                "poses_per_s": self.poses / max(self.seconds, 1e-9), "worst": worst, "solver": self.solver,
                "workers": self.workers, "tiles": self.tiles, "tiles_from_cache": self.tiles_from_cache,
                "tile_cells": self.tile_cells, "cache": self.cache}



def traversability_map(rover, dem: Dem, x_m, y_m, headings_deg, accel_m_s2: float = 0.0, mu: float | None = None,
                       weights=None, stiffness=None, jobs: int = 1, progress=None, rover_source=None,
                       traction: str = "best", tile_cells: int | None = None, cache=None, fresh: bool = False,
                       scheduler: str | None = None) -> TraversabilityMap:
    """The map of a rover over ``dem`` at the cell centres x_m × y_m [m] and headings [deg] (see the module
    docstring), solved tile by tile (:mod:`rover_pin.maps.tiles`).

    Args:
        progress: ``progress(done, total)`` as tiles end (poses).
        jobs: Local worker processes sharing the tiles (``rover_source``: (urdf, com_shift_m, options) to rebuild
            the rover in each).
        traction: :data:`TRACTIONS`: whether ``traversable`` judges friction by the rover's own split or by the best
            torques.
        tile_cells: A tile's side [cells] (default :func:`~rover_pin.maps.tiles.default_tile_cells`).
        cache: A folder of finished tiles (None: none), reused where their key matches; ``fresh`` ignores it (and
            writes it anew).
        scheduler: A Dask scheduler's address: the tiles run there instead (``rover_source`` needed).

    Raises:
        OptionError: ``traction`` is not one of :data:`TRACTIONS`, a tile size below 1, a cache folder that is a
            file, a scheduler without ``rover_source``.
        InputError: A scheduler that does not answer.
    """
    import time

    from ..poses import rigid
    from .executors import SolverSpec, portable_source, solve_tiles
    from .tiles import TileCache, check_tile_cells, default_tile_cells, plan, tile_poses

    if traction not in TRACTIONS:
        raise OptionError("traction", traction, f"choose one of {', '.join(TRACTIONS)}")
    if scheduler and rover_source is None:
        raise OptionError("scheduler", scheduler, "needs rover_source, the rover's (urdf, com_shift_m, options), to "
                          "build the rover on the cluster's workers")
    started = time.perf_counter()
    x_m, y_m, headings = (np.asarray(a, dtype=float) for a in (x_m, y_m, headings_deg))
    nh, ny, nx = headings.size, y_m.size, x_m.size
    is_rigid = rigid(rover)
    cells = default_tile_cells(nx, ny, is_rigid) if tile_cells is None else check_tile_cells(tile_cells)
    tiles = plan(nx, ny, cells)
    weights = None if weights is None else np.asarray(weights, dtype=float)
    identity = {"rover_pin": __version__, "rover": rover_identity(rover, rover_source), "dem": dem.sha256,
                "dem_window": None if dem.window is None else list(dem.window),
                "x_m": x_m, "y_m": y_m, "headings_deg": headings, "accel_m_s2": float(accel_m_s2),
                "weights": weights, "stiffness": None if stiffness is None else np.asarray(stiffness, dtype=float),
                "traction": traction, "tile_cells": cells}
    store = TileCache(cache, identity, fresh)
    local = dem.heightmap.local_frame()
    spec = SolverSpec(None if rover_source is None else portable_source(rover_source),
                      str(Path(dem.source).resolve()), dem.sha256, float(accel_m_s2), weights, stiffness, is_rigid,
                      traction, dem.heightmap.bounds_m(), tuple(float(v) for v in local.origin_m),
                      (local.x_m, local.y_m, local.z_m, local.source, local.origin_m), dem.window)
    nw = len(rover.wheels)
    full = _empty(nh * ny * nx, nw, np.zeros(nh * ny * nx))
    grid_index = np.arange(nh * ny * nx).reshape(nh, ny, nx)
    done, total, from_cache = 0, full.placed.size, 0

    def put(tile, indicators: PoseIndicators) -> None:
        nonlocal done
        where = grid_index[:, tile.iy, tile.ix].ravel()
        for name in _INDICATOR_NAMES:
            getattr(full, name)[where] = getattr(indicators, name)
        done += where.size
        if progress:
            progress(done, total)

    tasks = []
    for tile in tiles:
        count = nh * tile.cells
        cached = store.get(tile, count, nw)
        if cached is not None:
            from_cache += 1
            put(tile, cached)
        else:
            tasks.append((tile, *tile_poses(tile, x_m, y_m, np.radians(headings))))

    def finished(tile, indicators: PoseIndicators) -> None:
        store.put(tile, indicators)  # streamed to the cache as each ends: a kill keeps what is done
        put(tile, indicators)

    workers = solve_tiles(tasks, spec, rover, local, jobs=jobs, scheduler=scheduler, on_done=finished)
    fields = {}
    for name in FIELDS:
        value = full.traversable(mu, traction) if name == "traversable" else getattr(full, name)
        fields[name] = value.reshape(nh, ny, nx)
    placed, ratio = fields["placed"], fields["max_friction_ratio"]
    import warnings

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a cell where no heading places the rover: NaN
        aggregates = {"best_friction_ratio": np.where(placed.any(axis=0), np.nanmin(np.where(placed, ratio, np.nan),
                                                                                     axis=0), np.nan),
                      "worst_friction_ratio": np.where(placed.any(axis=0), np.nanmax(np.where(placed, ratio, np.nan),
                                                                                      axis=0), np.nan),
                      "traversable_fraction": fields["traversable"].mean(axis=0),
                      "best_min_required_friction": np.nanmin(np.where(placed, fields["min_required_friction"], np.nan),
                                                              axis=0)}
    from .solver import articulated_batch

    solver = ("batched (rigid rover)" if is_rigid else
              "batched (articulated rover; pose by pose where the batch does not settle)" if articulated_batch(rover)
              else "per pose (articulated rover)")
    return TraversabilityMap(x_m, y_m, headings, fields, aggregates, mu, time.perf_counter() - started, solver,
                             workers, traction, tiles=len(tiles), tiles_from_cache=from_cache, tile_cells=cells,
                             cache=None if store.folder is None else str(store.folder))


def rover_identity(rover, rover_source=None) -> dict:
    """What a map's tiles depend on of the rover: its URDF's SHA-256, the options that built it, and its model's
    masses, wheels and joints (an API caller's rover may have been changed after loading)."""
    model = rover.model
    return {"urdf_sha256": rover.digest, "source": None if rover_source is None else repr(rover_source[1:]),
            "mass_kg": float(rover.total_mass_kg),
            "inertias": [np.asarray(model.inertias[k].toDynamicParameters(), dtype=float) for k in range(model.njoints)],
            "placements": [np.asarray(model.jointPlacements[k].homogeneous, dtype=float) for k in range(model.njoints)],
            "wheels": [(w.joint, float(w.radius_m), int(w.axis_sign)) + (() if w.driven else ("undriven",))
                       for w in rover.wheels],
            "passive": list(rover.passive_joints)}

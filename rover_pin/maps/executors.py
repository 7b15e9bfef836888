"""Where a map's tiles are solved: in this process, on local worker processes (``jobs``), or on a Dask cluster
(``scheduler``). Each tile is one task and reports as it ends (:func:`solve_tiles`). A worker builds the rover and
the DEM's surface once, not once per tile: local workers from the arrays the pool's initializer gets, Dask workers
from the files themselves (their paths are sent, and the DEM's SHA-256 is checked there), so a cluster's workers
must see the same files (one machine, or a shared file system)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, RoverPinError
from .fields import PoseIndicators, _concatenate, _empty
from .solver import _off_map, _Solver

CHUNK_POSES = {True: 4096, False: 2048}
"""Poses per batched solve within a tile, rigid (True) and articulated rovers: fixed, so a tile's chunks, and its
numbers, are the same wherever it runs. An articulated rover's chunk was 256 while it went pose by pose; a 15 416-pose
rocker-bogie map of rough bumps on one core runs at 2 420 poses/s with 2 048 (1 700 to 1 900 with 256; 4 096 is no
faster and needs 400 MB instead of 280)."""


@dataclass(frozen=True)
class SolverSpec:
    """What a worker needs to solve tiles: the rover's source (urdf, com shift, loader options), the DEM (its path
    and SHA-256; its arrays for local workers), the solve's options, and the world bounds and local origin of the
    DEM (poses arrive in world coordinates; they are solved in the local frame, :mod:`rover_pin.maps`)."""

    rover_source: tuple
    dem_path: str
    dem_sha256: str
    accel: float
    weights: object
    stiffness: object
    is_rigid: bool
    traction: str
    bounds_m: tuple
    origin_m: tuple
    dem_arrays: tuple | None = None
    dem_window: tuple | None = None
    """The part of a raster the map read (:attr:`rover_pin.dem.Dem.window`): a Dask worker reads the same."""

    def without_arrays(self) -> "SolverSpec":
        return dataclasses.replace(self, dem_arrays=None)


class TileAbandoned(Exception):
    """A tile left unfinished: the map it was for has ended (an interrupt, or another tile's error)."""


class TileSolver:
    """The solver of one worker: (x, y, yaw) of a tile (world frame) -> its :class:`PoseIndicators`."""

    def __init__(self, rover, local_heightmap, spec: SolverSpec):
        self.rover, self.spec = rover, spec
        self.solver = _Solver(rover, local_heightmap, spec.accel, spec.weights, spec.stiffness, spec.is_rigid,
                              spec.traction)

    def __call__(self, x, y, yaw, stop=None) -> PoseIndicators:
        """``stop`` (a threading.Event, optional): checked between chunks; once set, the tile is abandoned
        (:class:`TileAbandoned`)."""
        nw = len(self.rover.wheels)
        reason = _off_map(self.rover, self.spec.bounds_m, x, y, yaw)
        full = _empty(x.size, nw, reason)
        todo = np.flatnonzero(reason == 0)
        ox, oy = self.spec.origin_m[:2]
        lx, ly, lyaw = x[todo] - ox, y[todo] - oy, yaw[todo]
        chunk = CHUNK_POSES[bool(self.spec.is_rigid)]
        pieces = []
        for k in range(0, todo.size, chunk):
            if stop is not None and stop.is_set():
                raise TileAbandoned()
            pieces.append(self.solver(lx[k:k + chunk], ly[k:k + chunk], lyaw[k:k + chunk]))
        if pieces:
            solved = _concatenate(pieces, nw)
            for field in dataclasses.fields(PoseIndicators):
                getattr(full, field.name)[todo] = getattr(solved, field.name)
        return full


def _build(spec: SolverSpec, rover=None) -> TileSolver:
    from ..commands.model import load_rover
    from ..terrain import Heightmap

    if spec.dem_arrays is not None:
        heightmap = Heightmap(*spec.dem_arrays)
    else:
        from ..dem import read_dem
        from ..errors import InputError

        dem = read_dem(spec.dem_path, window=spec.dem_window)
        if dem.sha256 != spec.dem_sha256:
            raise InputError(f"{spec.dem_path}: this worker's copy of the DEM differs from the one mapped (SHA-256 "
                             f"{dem.sha256[:12]}..., expected {spec.dem_sha256[:12]}...); give every worker the same "
                             "file")
        heightmap = dem.heightmap.local_frame()
    if rover is None:
        urdf, shift, options = spec.rover_source
        rover = load_rover(urdf, shift, **options)
    return TileSolver(rover, heightmap, spec)


def solve_tiles(tasks: list, spec: SolverSpec, rover, local_heightmap, jobs: int = 1, scheduler: str | None = None,
                on_done=None) -> int:
    """Solve tiles: ``tasks`` [(tile, x, y, yaw)], in this process (``jobs`` 1, no scheduler), on ``jobs`` local
    worker processes, or on the Dask scheduler at ``scheduler``; ``on_done(tile, indicators)`` as each ends.
    Returns the processes that solved tiles: 0 for this process alone, ``jobs`` with local workers (this one among
    them), the cluster's workers on Dask. A process that solves tiles keeps the memory it frees
    (:func:`rover_pin.processes.keep_freed_memory`, process-wide: up to 512 MB held for reuse)."""
    from ..processes import keep_freed_memory

    if not tasks:
        return 0
    if scheduler:
        return _on_dask(scheduler, tasks, spec, on_done)
    keep_freed_memory()
    solver = TileSolver(rover, local_heightmap, spec)
    if jobs > 1 and len(tasks) > 1 and spec.rover_source is not None:
        return _on_pool(jobs, tasks, spec, on_done, solver)
    for tile, x, y, yaw in tasks:
        on_done(tile, solver(x, y, yaw))
    return 0


_WORKER = None


def _worker_start(parent_pid, spec):
    global _WORKER
    from ..processes import die_with_parent, keep_freed_memory, pool_worker_signals

    die_with_parent(parent_pid)
    pool_worker_signals()
    # once the pool lets it go, the worker ends at once, after multiprocessing's own finalizers, with nothing left to
    # flush (its results went through the pool's result pipe): the interpreter's teardown of Pinocchio's models and
    # a 500 MB heap took 0.2 s, which the pool's shutdown waited for
    import os
    from multiprocessing.util import Finalize

    Finalize(None, os._exit, args=(0,), exitpriority=-100)
    keep_freed_memory()
    _WORKER = _build(spec)


def _worker_run(x, y, yaw):
    return _WORKER(x, y, yaw)


def _on_pool(jobs: int, tasks: list, spec: SolverSpec, on_done, own_solver: TileSolver) -> int:
    """The tiles on ``jobs`` processes: ``jobs`` - 1 pool workers and this one (``own_solver``, on a thread), which
    has its rover and surface built and so starts at once while the workers start (about 1 s each: imports, the
    rover, the DEM's spline). The workers take tiles from the front of the list, one each in flight (so none waits
    in a worker's queue while another process is idle at the end); this process takes them from the back. This
    thread collects every result (``on_done``) and feeds the workers. Returns the processes that solved tiles."""
    import multiprocessing
    import os
    import threading
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait

    from ..processes import deferred_signals, quiet_resource_tracker
    from ..studies.execution import ended_on_interrupt

    context = multiprocessing.get_context("spawn")  # no fork of a process that holds Pinocchio data
    processes = min(jobs, len(tasks))
    with quiet_resource_tracker():  # the pool's queues start the tracker
        pool = ProcessPoolExecutor(max_workers=processes - 1, mp_context=context, initializer=_worker_start,
                                   initargs=(os.getpid(), spec))
    pending = list(tasks)
    in_flight: dict = {}  # future -> (tile, on this process)
    stop = threading.Event()
    own = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rover-pin-tiles")

    def feed():
        with deferred_signals():  # every worker registered with the pool before an interrupt is taken
            while pending and sum(not mine for _, mine in in_flight.values()) < processes - 1:
                tile, x, y, yaw = pending.pop(0)
                in_flight[pool.submit(_worker_run, x, y, yaw)] = (tile, False)
        if pending and not any(mine for _, mine in in_flight.values()):
            tile, x, y, yaw = pending.pop()
            in_flight[own.submit(own_solver, x, y, yaw, stop)] = (tile, True)

    try:
        with pool, ended_on_interrupt(pool):
            feed()
            while in_flight:
                done, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
                for future in done:
                    on_done(in_flight.pop(future)[0], future.result())
                feed()
    finally:
        stop.set()  # this process's tile ends at its next chunk
        own.shutdown(wait=True, cancel_futures=True)
    return processes


_DASK_SOLVERS: dict = {}
"""On a Dask worker: the tile solvers built there, by their spec (one rover and surface per map, not per task)."""


def _dask_tile(x, y, yaw, spec: SolverSpec):
    key = (spec.rover_source[0], repr(spec.rover_source[1:]), spec.dem_sha256, spec.dem_window, spec.accel,
           repr(spec.weights), repr(spec.stiffness), spec.traction)
    solver = _DASK_SOLVERS.get(key)
    if solver is None:
        _DASK_SOLVERS.clear()  # one map at a time per worker: the last one's rover and surface go
        from ..processes import keep_freed_memory

        keep_freed_memory()
        solver = _DASK_SOLVERS[key] = _build(spec)
    return solver(x, y, yaw)


def _on_dask(scheduler: str, tasks: list, spec: SolverSpec, on_done) -> int:
    from ..studies.execution import dask_client

    client = dask_client(scheduler)
    try:
        light = client.scatter(spec.without_arrays(), broadcast=True)  # sent once, not with every task
        futures = [client.submit(_dask_tile, x, y, yaw, light, pure=False) for _, x, y, yaw in tasks]
        tiles = {f.key: tile for f, (tile, *_rest) in zip(futures, tasks)}
        from distributed import as_completed

        for future in as_completed(futures):
            try:
                indicators = future.result()
            except RoverPinError:
                raise
            except Exception as e:  # noqa: BLE001 - what a worker raised, in one line
                raise InputError(f"a Dask worker failed on a tile ({type(e).__name__}: {e}); check that every "
                                 "worker has rover-pin and its dependencies installed, and reads the same URDF and "
                                 "DEM files") from None
            on_done(tiles[future.key], indicators)
        return len(client.nthreads())
    finally:
        client.close()


def portable_source(rover_source: tuple) -> tuple:
    """The rover's source with its URDF as an absolute path where it is a file (a worker's folder may differ)."""
    urdf, shift, options = rover_source
    if urdf is not None and Path(str(urdf)).is_file():
        urdf = str(Path(str(urdf)).resolve())
    return (urdf, shift, options)



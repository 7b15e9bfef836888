"""Running many study tasks: an on-disk cache of finished points, local worker processes or a Dask scheduler.

Points that share a rover and set-up (:func:`.engine.run_points_batched`) go to the workers as large lockstep batches,
about one per worker: a batch's cost per point falls as it grows, and its slowest member's tail (a rover bogged down
in soft soil takes 5 to 10 times the steps of the others) is paid once per batch. The other points go in smaller
batches, which balance the workers. Local workers report their batches' progress as they run (a queue the pool's
processes inherit), so the study's progress moves while its batches run; Dask tasks report as they end.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path

from ..errors import InputError, OptionError
from .engine import _batch_key, run_point, run_points_batched, task_key

BATCHES_PER_WORKER = 1
"""Lockstep batches per worker for the points that batch. On 2000 Monte Carlo samples on 2 cores: 33 s with one
batch of 1000 per worker against 41 s with two of 500 (the slowest members' tails)."""

MAX_BATCH = 1000
"""Most points per lockstep batch. Their series stay in memory until the batch ends: a worker running 1000 Monte
Carlo points peaks at 0.45 GB resident (0.22 GB with 100)."""

ALONE_BATCHES_PER_WORKER = 4
"""Batches per worker for the points that run one by one (a point alone in its set-up, or another runner's):
small enough to balance the workers."""

PROGRESS_S = 0.5
"""Least time between two progress reports of a running batch [s]."""


class Cache:
    """Finished points on disk, one JSON file per task key (written atomically)."""

    def __init__(self, folder):
        self.folder = Path(folder) if folder else None
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)

    def get(self, task: dict):
        if self.folder is None:
            return None
        path = self.folder / f"{task_key(task)}.json"
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            return None

    def put(self, task: dict, result: dict) -> None:
        if self.folder is None:
            return
        from ..io import atomic_write_text

        atomic_write_text(self.folder / f"{task_key(task)}.json", json.dumps(result))


def execute(tasks: list[dict], jobs: int | None = None, scheduler: str | None = None, cache: Cache | None = None,
            progress=None, runner=run_point) -> list[dict]:
    """Run tasks (cached ones are reused), on local processes or a Dask scheduler; results in task order.

    ``progress(done, total)``, if given, is called with the points done so far (running batches count by their
    members' simulated time) and the number of tasks.
    """
    cache = cache or Cache(None)
    results: list = [cache.get(t) for t in tasks]
    todo = [k for k, r in enumerate(results) if r is None]
    done = len(tasks) - len(todo)
    running: dict = {}  # batch number -> (its size, its fraction done as last reported)

    def report():
        if progress:
            partial = sum(size * min(fraction, 0.99) for size, fraction in running.values())
            progress(min(int(done + partial), len(tasks) - (1 if running else 0)), len(tasks))

    def finish(batch: list, batch_results: list) -> None:
        nonlocal done
        for k, result in zip(batch, batch_results):
            results[k] = result
            cache.put(tasks[k], result)
        done += len(batch)
        report()

    report()
    if not todo:
        return results
    if scheduler:
        return _on_dask(scheduler, tasks, todo, jobs, runner, finish, results)
    jobs = max(1, jobs or os.cpu_count() or 1)
    batches = _batches(tasks, todo, jobs, batched=runner is run_point)
    if jobs == 1 or len(todo) == 1:
        for n, batch in enumerate(batches):
            running[n] = (len(batch), 0.0)
            batch_results = run_batch([tasks[k] for k in batch], runner, _Throttled(_updater(running, n, report)))
            running.pop(n)
            finish(batch, batch_results)
        return results
    _on_pool(jobs, tasks, batches, runner, running, finish, report)
    return results


def _on_pool(jobs: int, tasks: list, batches: list, runner, running: dict, finish, report) -> None:
    """The batches on local worker processes; their progress reports (on a queue the workers inherit) go into
    ``running`` (batch number -> (size, fraction)) before each ``report()``, and each batch ends with ``finish``."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from queue import Empty

    from ..processes import deferred_signals, quiet_resource_tracker

    context = multiprocessing.get_context("spawn")  # no fork of a process that holds Pinocchio data
    with quiet_resource_tracker():  # the first queue starts the tracker
        queue = context.Queue()
        pool = ProcessPoolExecutor(max_workers=min(jobs, len(batches)), mp_context=context,
                                   initializer=_worker_start, initargs=(queue, os.getpid()))
    with pool, ended_on_interrupt(pool):
        with deferred_signals():  # every worker registered with the pool before an interrupt is taken
            futures = {pool.submit(_run_reported, [tasks[k] for k in batch], runner, n): n for n, batch in
                       enumerate(batches)}
        pending, ended = set(futures), set()
        while pending:
            finished, pending = wait(pending, timeout=PROGRESS_S, return_when=FIRST_COMPLETED)
            while True:  # the running batches' reports
                try:
                    n, fraction = queue.get_nowait()
                except Empty:
                    break
                if n not in ended:
                    running[n] = (len(batches[n]), fraction)
            for future in finished:
                n = futures[future]
                ended.add(n)
                running.pop(n, None)
                finish(batches[n], future.result())
            report()


@contextlib.contextmanager
def ended_on_interrupt(pool):
    """On Ctrl-C, SIGTERM or an error, kill the pool's workers at once: the pool's own exit would wait for the
    running batches (minutes) to finish. A worker that ended abruptly (the pool broken) is a WorkerError."""
    from concurrent.futures.process import BrokenProcessPool

    from ..errors import WorkerError

    try:
        yield
    except BaseException as e:
        for process in list(getattr(pool, "_processes", {}).values()):
            process.kill()
        call_queue = getattr(pool, "_call_queue", None)
        if call_queue is not None:  # its feeder may be blocked sending a task to a worker just killed: never join it
            call_queue.cancel_join_thread()
        pool.shutdown(wait=False, cancel_futures=True)
        if isinstance(e, BrokenProcessPool):
            raise WorkerError() from None
        raise


def _batches(tasks: list, todo: list, jobs: int, batched: bool = True) -> list[list[int]]:
    """The task indices in batches, largest first: each group of points that batch together cut into about
    BATCHES_PER_WORKER per worker (at most MAX_BATCH), the points that run alone (all of them, unless ``batched``)
    into ALONE_BATCHES_PER_WORKER per worker. A batch's points reach the cache when it ends."""
    groups: dict = {}
    for k in todo:
        groups.setdefault(_batch_key(tasks[k]) if batched else None, []).append(k)
    batches = []
    for key, members in groups.items():
        per_worker = ALONE_BATCHES_PER_WORKER if key is None or len(members) == 1 else BATCHES_PER_WORKER
        size = max(1, min(MAX_BATCH, -(-len(members) // (jobs * per_worker))))
        batches += [members[k:k + size] for k in range(0, len(members), size)]
    return sorted(batches, key=len, reverse=True)


def run_batch(tasks: list, runner=run_point, progress=None) -> list:
    """Run a batch of points in this process (one task of the pool or of Dask): study points together in lockstep
    (:func:`.engine.run_points_batched`), any other runner one after the other. ``progress(fraction)`` as there."""
    if runner is run_point:
        return run_points_batched(tasks, progress)
    out = []
    for task in tasks:
        out.append(runner(task))
        if progress is not None:
            progress(len(out) / len(tasks))
    return out


_QUEUE = None
"""In a pool's worker: the queue its batches report their progress on ((batch number, fraction))."""


def _worker_start(queue, parent_pid: int) -> None:
    """A pool worker's start: it dies with the study's process (even one killed with SIGKILL), and keeps the
    progress queue."""
    global _QUEUE
    from ..processes import die_with_parent, pool_worker_signals

    die_with_parent(parent_pid)
    pool_worker_signals()
    _QUEUE = queue


def _run_reported(tasks: list, runner, number: int) -> list:
    """:func:`run_batch` in a pool's worker, reporting its progress on the queue."""
    return run_batch(tasks, runner, _Throttled(lambda fraction: _QUEUE.put((number, fraction))))


def _updater(running: dict, number: int, report):
    """A batch's progress callback in this process: its fraction into ``running``, then ``report()``."""
    size = running[number][0]

    def update(fraction: float) -> None:
        running[number] = (size, fraction)
        report()

    return update


class _Throttled:
    """A progress callback called at most every PROGRESS_S (the first report and the last, 1.0, always pass)."""

    def __init__(self, callback):
        self.callback, self.last = callback, None

    def __call__(self, fraction: float) -> None:
        now = time.monotonic()
        if self.last is None or fraction >= 1.0 or now - self.last >= PROGRESS_S:
            self.last = now
            self.callback(fraction)


def _on_dask(scheduler: str, tasks: list, todo: list, jobs: int | None, runner, finish, results: list) -> list:
    """The points as Dask tasks, each a batch of many points (not one run per task), cut for ``jobs`` workers (by
    default the cluster's threads, not this machine's cores); each batch reports as it ends."""
    client = dask_client(scheduler)
    try:
        jobs = max(1, jobs or sum(client.nthreads().values()))
        batches = _batches(tasks, todo, jobs, batched=runner is run_point)
        futures = client.map(run_batch, [[tasks[k] for k in batch] for batch in batches], [runner] * len(batches),
                             pure=False)
        index = {f.key: batch for f, batch in zip(futures, batches)}
        from distributed import as_completed

        for future in as_completed(futures):
            finish(index[future.key], future.result())
    finally:
        client.close()
    return results


SCHEDULER_TIMEOUT_S = 10.0
"""How long a study waits for its Dask scheduler to answer [s] before it says it cannot reach it (distributed
retries a refused connection until then)."""


def dask_client(address: str):
    try:
        from distributed import Client
    except ImportError as e:
        raise OptionError("scheduler", address, "needs dask.distributed: pip install 'rover-pin[dask]'") from e
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as e:
        raise InputError(f"cannot reach the Dask scheduler at {address} ({type(e).__name__}); start one with "
                         "'dask scheduler' or check the address") from e

"""Processes that rover-pin starts die with the process that started them.

rover-pin starts three kinds of child process: the worker pools of the studies (``multiprocessing``, spawn), the
service's job processes (``python -m rover_pin COMMAND``) and Meshcat's server. A parent killed with SIGKILL (by the
OOM killer, ``kill -9``, a CI time-out) runs no clean-up code, so each child arranges its own death:

- on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (through ``ctypes``): the kernel kills the child when the thread
  that started it ends. rover-pin starts children only from a thread that outlives them (the main thread, or the
  service thread that waits for its job);
- elsewhere, or where ``prctl`` fails, a daemon thread that polls the parent's pid and ends the process when the
  parent is gone (:data:`WATCH_S`).

A child started as a separate program learns its parent's pid from the environment variable :data:`PARENT_ENV`
(:func:`child_env`), so that a parent that died before the child armed its signal is noticed too.

:func:`kill_group` ends a whole process group (a service job and its pool workers), after checking that it is
still one of rover-pin's.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

PARENT_ENV = "ROVER_PIN_PARENT_PID"
"""Environment variable: the pid of the rover-pin process a child program must not outlive."""

WATCH_S = 1.0
"""Period of the parent-pid watch where ``prctl`` is not available [s]."""

PR_SET_PDEATHSIG = 1
"""``prctl`` option number (linux/prctl.h)."""


def die_with_parent(parent_pid: int | None = None) -> str:
    """End this process when ``parent_pid`` (default: the current parent) ends; returns how: "prctl" or "watch".

    Call it first thing in a child. If the parent is already gone, this process exits at once (status 1)."""
    parent = os.getppid() if parent_pid is None else int(parent_pid)
    how = "prctl" if _pdeathsig(signal.SIGKILL) else "watch"
    if os.getppid() != parent:  # the parent died before the signal was armed (we were re-parented)
        os._exit(1)
    if how == "watch":
        threading.Thread(target=_watch, args=(parent,), name="rover-pin-parent-watch", daemon=True).start()
    return how


MALLOC_KEEP_BYTES = 512 << 20
"""What a map's process keeps of the memory it frees [bytes] (:func:`keep_freed_memory`): a 2 048-pose articulated
chunk allocates about 280 MB at its peak."""


def keep_freed_memory() -> bool:
    """In a process that solves map tiles (:func:`rover_pin.maps.executors.solve_tiles`, its pool workers, a Dask
    worker): glibc's malloc keeps the large blocks it frees (mmap threshold and trim threshold at
    :data:`MALLOC_KEEP_BYTES`, ``mallopt``) instead of handing them back to the kernel, which the next chunk's arrays
    of the same sizes then fault back in page by page (17 000 to 20 000 minor page faults per 2 048-pose
    rocker-bogie chunk with glibc's defaults, none from the third chunk on with these; 4 to 6 % of a chunk's CPU
    time, measured with both runs side by side on the two cores). False where the C library has no ``mallopt``
    (not glibc) or refuses the values: then nothing changes."""
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # malloc.h
    return bool(mallopt(m_mmap_threshold, MALLOC_KEEP_BYTES)) & bool(mallopt(m_trim_threshold, MALLOC_KEEP_BYTES))


def pool_worker_signals() -> None:
    """In a pool's worker process: ignore SIGINT, and take SIGTERM again (:func:`deferred_signals` may have started
    it with the signals blocked). Ctrl-C (or ``timeout -s INT``, which signals the whole process group) reaches the
    workers too, and each would print a KeyboardInterrupt traceback from whatever it was doing; the parent handles the
    interrupt and kills its workers (``ended_on_interrupt``)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})


@contextlib.contextmanager
def deferred_signals():
    """SIGINT and SIGTERM held back while the block runs (where the platform can), then delivered: for starting a
    pool's workers. An interrupt in the middle of starting one leaves a child the pool does not know yet, which then
    prints a traceback when the pool it was started for is gone; delivered after the block, it finds every worker
    registered, and they are killed before they say anything."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextlib.contextmanager
def quiet_resource_tracker():
    """Around a worker pool's creation: multiprocessing's resource tracker, started with the pool's first lock, keeps
    quiet about the locks it cleans up itself. When an interrupt kills a pool's workers, the pool's queues can be
    left for the tracker, which then printed "leaked semaphore" warnings after the command's last line, though
    nothing is left behind (it unlinks them: that is its job). The environment is restored after (the tracker, once
    started, keeps what it had; a tracker started before is left as it is)."""
    import os

    quiet = "ignore::UserWarning:multiprocessing.resource_tracker"
    current = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = f"{current},{quiet}" if current else quiet
    try:
        yield
    finally:
        if current is None:
            os.environ.pop("PYTHONWARNINGS", None)
        else:
            os.environ["PYTHONWARNINGS"] = current


def die_with_parent_from_env() -> None:
    """:func:`die_with_parent` for a child program started with :func:`child_env`; nothing if the variable is unset.
    The variable is removed, so this program's own children do not inherit a pid that is not their parent's."""
    value = os.environ.pop(PARENT_ENV, None)
    if value:
        try:
            parent = int(value)
        except ValueError:
            return
        die_with_parent(parent)


def child_env(env: dict | None = None) -> dict:
    """``env`` (default: this process's environment) with :data:`PARENT_ENV` set to this process's pid."""
    return {**(os.environ if env is None else env), PARENT_ENV: str(os.getpid())}


def _pdeathsig(signum: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    import time

    while True:
        time.sleep(WATCH_S)
        if os.getppid() != parent:
            os._exit(1)


def group_members(pgid: int) -> list[int]:
    """The pids of the live processes in process group ``pgid`` (Linux: read from /proc; elsewhere empty)."""
    members = []
    try:
        entries = os.listdir("/proc")
    except OSError:
        return members
    for entry in entries:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat[stat.rfind(b")") + 2:].split()  # after "pid (comm) ": state, ppid, pgrp, ...
        if len(fields) > 2 and fields[1] != b"Z" and int(fields[2]) == pgid:
            members.append(int(entry))
    return members


def is_rover_pin_process(pid: int) -> bool:
    """Whether ``pid`` runs rover-pin: ``python -m rover_pin``, one of its pool workers or its Meshcat server."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            command = f.read()
    except OSError:
        return False
    return b"rover_pin" in command or b"multiprocessing" in command or b"meshcat" in command


def kill_group(pgid: int | None) -> bool:
    """SIGKILL the process group ``pgid`` if one of its live members is a rover-pin process (a group id can be
    reused by an unrelated program after a reboot); returns whether a signal was sent."""
    if not pgid or pgid <= 1:
        return False
    members = group_members(pgid)
    if members and not any(is_rover_pin_process(pid) for pid in members):
        return False
    if not members and sys.platform.startswith("linux"):
        return False  # nothing left of it
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        return False
    return True

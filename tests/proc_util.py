"""Counting processes for the tests, read straight from /proc (independently of rover_pin.processes).

A process's session and process group survive its re-parenting to init, so they name every process a command left
behind, whatever it runs; names would miss a renamed interpreter and catch an unrelated one.
"""

from __future__ import annotations

import os
import signal
import sys
import time

import pytest

LINUX = sys.platform.startswith("linux")
needs_proc = pytest.mark.skipif(not LINUX, reason="counts processes through /proc (Linux)")


def _stats():
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat[stat.rfind(b")") + 2:].split()  # state, ppid, pgrp, session, ...
        if fields[0] == b"Z":
            continue
        yield int(entry), int(fields[1]), int(fields[2]), int(fields[3])


def in_session(sid: int) -> list[int]:
    """Live processes of session ``sid``."""
    return [pid for pid, _, _, session in _stats() if session == sid]


def in_group(pgid: int) -> list[int]:
    """Live processes of process group ``pgid``."""
    return [pid for pid, _, group, _ in _stats() if group == pgid]


def command(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode("utf-8", "replace").strip()
    except OSError:
        return "?"


def wait_until_gone(find, timeout_s: float = 10.0) -> list[str]:
    """Poll ``find()`` (a list of pids) until it is empty or ``timeout_s`` passes; returns what is left ("pid:
    command"), after killing it (so that a failing test leaves nothing behind either)."""
    deadline = time.monotonic() + timeout_s
    left = find()
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = find()
    described = [f"{pid}: {command(pid)[:120]}" for pid in left]
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    return described


def _environment_has(pid: int, marker: bytes) -> bool:
    try:
        with open(f"/proc/{pid}/environ", "rb") as f:
            return marker in f.read().split(b"\0")
    except OSError:
        return False


def orphans_of_run(marker: str) -> list[int]:
    """Processes whose environment holds ``marker`` (NAME=VALUE) and whose parent is neither this process nor
    another such process: what a test run left behind while it still runs."""
    me = os.getpid()
    marked = {pid: ppid for pid, ppid, _, _ in _stats() if pid != me and _environment_has(pid, marker.encode())}
    return [pid for pid, ppid in marked.items() if ppid != me and ppid not in marked]

"""List the processes a run left behind, and fail if there are any: ``.ci/run`` calls it at its end.

A process counts as left behind when it is in the given session (its session id survives its adoption by init),
or when its environment carries the given marker (a variable that ``.ci/run`` exports, so every process it starts
inherits it, even one that started a session of its own). This process and its ancestors are never counted.

    python tools/leftover_processes.py --session SID --env NAME=VALUE [--wait 10] [--kill]

Exit status 0 when nothing is left, 1 when something is (listed, one line each, on stdout); with --kill the
leftovers are also killed (SIGKILL).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time


def _stat(pid: int):
    with open(f"/proc/{pid}/stat", "rb") as f:
        stat = f.read()
    fields = stat[stat.rfind(b")") + 2:].split()  # state, ppid, pgrp, session, ...
    return fields[0].decode(), int(fields[1]), int(fields[3])


def _ancestors() -> set[int]:
    out, pid = set(), os.getpid()
    while pid > 1:
        out.add(pid)
        try:
            pid = _stat(pid)[1]
        except OSError:
            break
    return out


def _has_env(pid: int, marker: bytes) -> bool:
    try:
        with open(f"/proc/{pid}/environ", "rb") as f:
            return marker in f.read().split(b"\0")
    except OSError:
        return False


def _command(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode("utf-8", "replace").strip()[:160]
    except OSError:
        return "?"


def leftovers(session: int | None, marker: str | None) -> list[int]:
    mine = _ancestors()
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) in mine:
            continue
        pid = int(entry)
        try:
            state, _, sid = _stat(pid)
        except OSError:
            continue
        if state == "Z":
            continue
        if (session is not None and sid == session) or (marker and _has_env(pid, marker.encode())):
            found.append(pid)
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--session", type=int, default=None, help="session id whose processes count")
    parser.add_argument("--env", default=None, metavar="NAME=VALUE", help="environment marker that counts")
    parser.add_argument("--wait", type=float, default=10.0, help="seconds to let processes finish exiting")
    parser.add_argument("--kill", action="store_true", help="SIGKILL what is left")
    args = parser.parse_args(argv)
    if not sys.platform.startswith("linux"):
        print("leftover_processes: needs /proc (Linux); nothing checked")
        return 0
    deadline = time.monotonic() + args.wait
    left = leftovers(args.session, args.env)
    while left and time.monotonic() < deadline:
        time.sleep(0.2)
        left = leftovers(args.session, args.env)
    for pid in left:
        print(f"left behind: {pid}: {_command(pid)}")
    if args.kill:
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    print(f"leftover_processes {len(left)}")
    return 1 if left else 0


if __name__ == "__main__":
    sys.exit(main())

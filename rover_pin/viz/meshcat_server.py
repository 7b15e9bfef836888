"""Meshcat's server as a child of rover-pin that dies with it: ``python -m rover_pin.viz.meshcat_server``.

``meshcat.Visualizer()`` starts its server in a session of its own and stops it only at the interpreter's normal
exit, so a rover-pin killed by a signal left it running. :func:`start_server` starts the same server
(``meshcat.servers.zmqserver``) in rover-pin's process group, and the server arms its parent-death signal before
it serves (:mod:`rover_pin.processes`): it ends with the process that started it, however that process ends.
"""

from __future__ import annotations

import subprocess
import sys

STARTUP_LINES = 200
"""Most lines read from the server's output while waiting for its two address lines."""


def start_server():
    """Start a Meshcat server; returns (the process, its ZeroMQ URL, its web URL)."""
    from meshcat.servers.zmqserver import match_web_url, match_zmq_url

    from ..processes import child_env

    proc = subprocess.Popen([sys.executable, "-u", "-m", "rover_pin.viz.meshcat_server"], stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=child_env())
    zmq_url = web_url = None
    try:
        for _ in range(STARTUP_LINES):
            line = proc.stdout.readline().decode("utf-8", "replace").strip()
            if not line and proc.poll() is not None:
                break
            if line.startswith("zmq_url="):
                zmq_url = match_zmq_url(line)
            elif line.startswith("web_url="):
                web_url = match_web_url(line)
            if zmq_url and web_url:
                return proc, zmq_url, web_url
    except BaseException:
        stop_server(proc)
        raise
    status = proc.poll()
    stop_server(proc)
    last = (proc.stderr.read().decode("utf-8", "replace").strip().splitlines() or [""])[-1]
    raise RuntimeError(f"the Meshcat server stopped before it served (status {status}): {last}".rstrip(": "))


def stop_server(proc) -> None:
    """Stop a server that :func:`start_server` started (and reap it)."""
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


if __name__ == "__main__":
    from rover_pin.processes import die_with_parent_from_env

    die_with_parent_from_env()
    from meshcat.servers.zmqserver import main

    sys.argv = sys.argv[:1]
    main()

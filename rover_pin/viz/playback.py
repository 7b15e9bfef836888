"""Serve Meshcat scenes on 127.0.0.1 (a server that dies with this process), record a run as an animation, and
stop cleanly; the scenes themselves are built by :mod:`.views`."""

from __future__ import annotations

import signal
import sys
import time

import numpy as np

from ..errors import InputError


def open_visualizer(quiet: bool = False):
    """A Meshcat visualizer with its own server on 127.0.0.1 (the next free port if the default is taken), a child
    that dies with this process (:mod:`.meshcat_server`); ``quiet`` keeps Meshcat's "open the visualizer at
    http://..." line off stdout (when only a file is written). :func:`close_visualizer` stops the server."""
    import contextlib
    import io

    import meshcat

    from .meshcat_server import start_server, stop_server

    try:
        proc, zmq_url, _ = start_server()
    except Exception as e:  # noqa: BLE001 - the server subprocess may fail in many ways
        raise InputError(f"cannot start the Meshcat server ({e})") from e
    # redirect_stdout swaps sys.stdout for every thread; under the service, whose stdout already keeps each
    # thread's output apart (service.bridge), that would swallow other requests' output: leave it alone there
    isolated = getattr(sys.stdout, "thread_local", False)
    try:
        with contextlib.redirect_stdout(io.StringIO()) if quiet and not isolated else contextlib.nullcontext():
            vis = meshcat.Visualizer(zmq_url=zmq_url)
        vis.window.server_proc = proc
        vis.delete()
    except BaseException:
        stop_server(proc)
        raise
    return vis


def close_visualizer(vis) -> None:
    """Stop the Meshcat server subprocess (no orphans)."""
    from .meshcat_server import stop_server

    proc = getattr(vis.window, "server_proc", None)
    if proc is not None:
        stop_server(proc)
        vis.window.server_proc = None
    close = getattr(getattr(vis.window, "zmq_socket", None), "close", None)
    if close is not None:
        close(linger=0)


def animate(root, run, follow, apply, fps: float, speed: float) -> int:
    """Record the run as Meshcat animation frames at ``fps`` (played at ``speed`` times real time): per frame the
    world node's offset ``follow(k)`` and the scene ``apply(target, k)`` of the run's sample k at or after the
    frame's time. Returns the number of frames."""
    from meshcat.animation import Animation

    times = np.arange(run.t[0], run.t[-1] + 1e-9, 1.0 / fps)
    animation = Animation(default_framerate=fps * speed)
    for frame, t in enumerate(times):
        k = min(int(np.searchsorted(run.t, t)), run.t.size - 1)
        with animation.at_frame(root, frame) as f:
            f["world"].set_transform(follow(k))
            apply(f["world"], k)
    root.set_animation(animation, play=False)
    return len(times)


def serve_until_interrupted(vis) -> int:
    """Keep the server up until Ctrl-C (or SIGTERM); then stop it cleanly."""
    def stop(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        print(f"Meshcat scene at {vis.url()} (Ctrl-C to stop)", flush=True)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        close_visualizer(vis)

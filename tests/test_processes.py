"""Crash and restart without leftovers: every process rover-pin starts dies with its parent, and the service keeps
its port across a kill -9.

Each command runs in a session of its own (``start_new_session``), and the tests count the processes of that
session (and of the service job's process group) through /proc, not by name: a pool worker or Meshcat server left
behind keeps its session after init adopts it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from tests.proc_util import in_group, in_session, needs_proc, wait_until_gone

pytestmark = needs_proc


def _start(argv, cwd):
    return subprocess.Popen([sys.executable, "-m", "rover_pin", *map(str, argv)], cwd=cwd, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(condition, timeout_s: float, what: str, poll_s: float = 0.1):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def _kill9(proc) -> None:
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    for stream in (proc.stdout, proc.stderr):
        stream.close()


def test_a_study_killed_with_sigkill_leaves_no_worker(tmp_path):
    proc = _start(["study", "montecarlo", "rover2d", "--samples", 400, "--jobs", 2, "--out", tmp_path / "mc"],
                  tmp_path)
    try:
        # the pool is up: the study, multiprocessing's resource tracker and two workers
        _wait_for(lambda: len(in_session(proc.pid)) >= 4, 120, "the study's pool workers")
    finally:
        _kill9(proc)
    left = wait_until_gone(lambda: in_session(proc.pid), 10)
    assert not left, f"processes of the killed study still running: {left}"


def _serve(data, port, cwd):
    proc = _start(["serve", "--data", data, "--port", port, "--workers", 1], cwd)
    line = proc.stdout.readline()
    if " serving on " not in line:
        proc.kill()
        raise AssertionError(f"serve did not start: {line!r} {proc.stderr.read()!r}")
    url = line.split(" serving on ")[1].split()[0].rstrip("/")
    return proc, url


def _answers(url) -> bool:
    import httpx

    try:
        return httpx.get(url + "/rovers", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False


def test_a_service_killed_mid_job_leaves_nothing_and_restarts_on_its_port(tmp_path):
    import httpx

    data = tmp_path / "data"
    proc, url = _serve(data, 0, tmp_path)  # --port 0: a free port, printed on the first line
    port = int(url.rsplit(":", 1)[1])
    assert port > 0
    job_group = None
    try:
        _wait_for(lambda: _answers(url), 60, "the server")
        with httpx.Client(timeout=10) as keep_alive:  # connections open at the kill: TIME_WAIT on the server's side
            job = keep_alive.post(url + "/jobs", json={"command": "study", "kind": "montecarlo", "rover": "rover2d",
                                                       "samples": 400}).json()
            state = _wait_for(lambda: (lambda s: s if s["worker_pgid"] else None)(
                keep_alive.get(f"{url}/jobs/{job['id']}").json()), 60, "the job to start")
            job_group = state["worker_pgid"]
            assert job_group == state["worker_pid"]  # the job leads a process group of its own
            _wait_for(lambda: len(in_group(job_group)) >= 3, 120, "the job's pool workers")
            _kill9(proc)
        left = wait_until_gone(lambda: in_session(proc.pid) + in_group(job_group), 10)
        assert not left, f"processes of the killed server or its job still running: {left}"
    finally:
        if proc.poll() is None:
            _kill9(proc)
        if job_group:
            wait_until_gone(lambda: in_group(job_group), 0)

    started = time.monotonic()
    proc, url2 = _serve(data, port, tmp_path)  # at once, on the same port
    try:
        assert url2 == url
        _wait_for(lambda: _answers(url), 30, "the restarted server", poll_s=0.05)
        restart_s = time.monotonic() - started
        assert restart_s < 30, restart_s
        state = httpx.get(f"{url}/jobs/{job['id']}").json()
        assert state["status"] == "failed" and "interrupted" in state["error"]["message"]
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
        proc.stdout.close()
        proc.stderr.close()
    assert not wait_until_gone(lambda: in_session(proc.pid), 10)


def test_serve_refuses_a_port_another_process_holds(tmp_path):
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        result = subprocess.run([sys.executable, "-m", "rover_pin", "serve", "--data", tmp_path / "data", "--port",
                                 str(port)], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "--port" in result.stderr and "in use" in result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""


@pytest.mark.parametrize("port", ["-1", "65536", "http"])
def test_serve_refuses_a_port_that_is_not_one(cli, port):
    result = cli("serve", "--port", port)
    assert result.status == 2 and "--port" in result.stderr


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_view_stops_its_meshcat_server_on_a_signal(tmp_path, signum):
    proc = _start(["view", "rover2d"], tmp_path)
    try:
        line = ""
        while "Meshcat scene at" not in line:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, proc.stderr.read()
        assert len(in_session(proc.pid)) >= 2  # view and its Meshcat server
        proc.send_signal(signum)
        status = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            _kill9(proc)
    assert status == 0, proc.stderr.read()
    left = wait_until_gone(lambda: in_session(proc.pid), 10)
    assert not left, f"the Meshcat server outlived view: {left}"


def test_view_killed_with_sigkill_takes_its_meshcat_server_along(tmp_path):
    proc = _start(["view", "rover2d"], tmp_path)
    try:
        while "Meshcat scene at" not in proc.stdout.readline():
            assert proc.poll() is None, proc.stderr.read()
    finally:
        _kill9(proc)
    left = wait_until_gone(lambda: in_session(proc.pid), 10)
    assert not left, f"the Meshcat server outlived view: {left}"


def test_a_child_dies_with_its_parent_through_the_environment(tmp_path):
    """processes.child_env + die_with_parent_from_env, as a service job uses them: a grandchild whose parent is
    killed ends too."""
    script = ("import os, subprocess, sys, time\n"
              "from rover_pin.processes import child_env\n"
              "child = subprocess.Popen([sys.executable, '-c', 'from rover_pin.processes import "
              "die_with_parent_from_env as d; d(); import time; time.sleep(600)'], env=child_env())\n"
              "print(child.pid, flush=True)\n"
              "time.sleep(600)\n")
    parent = subprocess.Popen([sys.executable, "-c", script], cwd=tmp_path, start_new_session=True,
                              stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert child in in_session(parent.pid)
    finally:
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=10)
        parent.stdout.close()
    assert not wait_until_gone(lambda: in_session(parent.pid), 10)


def test_the_resource_tracker_of_a_pool_keeps_quiet_about_what_it_cleans():
    """An interrupt that kills a pool's workers can leave the pool's locks to multiprocessing's resource tracker,
    which cleans them up and used to print "leaked semaphore" warnings after the command's last line (an
    interrupted map, now and then). After rover_pin.processes.quiet_resource_tracker it says nothing; without it, it
    does (the same script, as the control)."""
    import subprocess
    import sys

    import os

    script = ("import contextlib, multiprocessing, os, sys\n"
              "from rover_pin.processes import quiet_resource_tracker\n"
              "with quiet_resource_tracker() if sys.argv[1] == 'quiet' else contextlib.nullcontext():\n"
              "    queue = multiprocessing.get_context('spawn').Queue()\n"
              "assert 'PYTHONWARNINGS' not in os.environ  # restored\n"
              "from multiprocessing import resource_tracker\n"
              "resource_tracker.register('/mp-rover-pin-test', 'semaphore')\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    loud = subprocess.run([sys.executable, "-c", script, "loud"], capture_output=True, text=True, timeout=60, env=env)
    quiet = subprocess.run([sys.executable, "-c", script, "quiet"], capture_output=True, text=True, timeout=60,
                           env=env)
    assert "leaked semaphore" in loud.stderr
    assert quiet.returncode == 0 and quiet.stderr == ""


def test_a_script_that_starts_a_map_pool_unguarded_gets_one_error_and_leaves_no_process(tmp_path):
    """A script that calls traversability_map with two workers at its top level, with no __main__ guard: each
    spawned worker runs the script again and dies starting a pool of its own. The pool is broken: a WorkerError
    that says why (not concurrent.futures' BrokenProcessPool), and no process left in the script's session."""
    import subprocess
    import sys

    script = tmp_path / "unguarded.py"
    script.write_text(
        "import numpy as np\n"
        "from rover_pin.commands.model import load_rover\n"
        "from rover_pin.maps import grid, read_dem, traversability_map\n"
        f"path = {str(tmp_path / 'd.npz')!r}\n"
        "x = np.arange(0, 20, 0.5)\n"
        "np.savez(path, x_m=x, y_m=x, z_m=0.05 * np.meshgrid(x, x)[0])\n"
        "dem = read_dem(path)\n"
        "gx, gy = grid(dem)\n"
        "traversability_map(load_rover('juno', spatial=True), dem, gx, gy, np.array([0.0, 90.0]), jobs=2,\n"
        "                   rover_source=('juno', None, {'spatial': True}))\n")
    process = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, start_new_session=True, cwd=tmp_path)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode != 0
    assert "WorkerError" in stderr and "__main__" in stderr and "BrokenProcessPool" not in stderr
    rows = subprocess.run(["ps", "-eo", "sid=,stat="], capture_output=True, text=True).stdout.splitlines()
    alive = [row for row in rows if row.split()[0] == str(process.pid) and not row.split()[1].startswith("Z")]
    assert not alive  # the script's session (its workers with it) is gone; a killed worker's zombie init reaps


def test_a_map_process_keeps_the_memory_it_frees():
    """processes.keep_freed_memory: after it, a second 64 MB array (an articulated chunk allocates some 280 MB)
    reuses the first's pages instead of faulting fresh ones in from the kernel (glibc's default maps any block above
    32 MB on its own and hands it back when freed: some 800 faults here, most of them 2 MB pages, against none)."""
    import resource

    import numpy as np

    from rover_pin.processes import keep_freed_memory

    if not keep_freed_memory():
        pytest.skip("the C library has no mallopt (not glibc)")
    block = np.ones(8_000_000)
    del block
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    block = np.ones(8_000_000)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    del block
    assert faults < 100, faults

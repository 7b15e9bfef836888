"""Jobs: long subcommands (simulate, study, report, fit) run as worker processes, as many as cores (settable).

A dispatcher thread claims queued jobs from the store and starts each as ``python -m rover_pin COMMAND ... --json``
in the job's folder, in a session (and process group) of its own, so a job is the CLI run exactly (the same contracts, files and exit statuses). Its stdout (the
JSON contract) becomes the result; exit status 2 or 3 a failure with the CLI's one-line message; its progress comes
from the file that the CLI's progress writes when ``ROVER_PIN_PROGRESS_FILE`` is set. The result is written to the
store only after the process has exited, so a crash leaves the job "running" in the store, which
:meth:`.store.Store.recover` turns into "failed: interrupted" at the next start.

A job's process tree (the job and its study's pool workers) ends with it: cancel, a clean stop and the recovery
after a crash each kill the job's whole process group (its id is stored with the job), and every process in it
also dies with its parent (:mod:`rover_pin.processes`), so a server killed with SIGKILL leaves no worker running.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import threading
import time

from ..processes import child_env, kill_group

LOG = logging.getLogger("rover_pin.service")
JOB_COMMANDS = ("simulate", "study", "report", "fit", "map")


class Dispatcher:
    """Runs queued jobs on up to ``workers`` processes; :meth:`cancel` stops one; :meth:`stop` stops them all."""

    def __init__(self, store, workers: int | None = None, poll_s: float = 0.2):
        self.store = store
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.poll_s = poll_s
        self._running: dict[str, subprocess.Popen] = {}
        self._cancelled: set[str] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="rover-pin-jobs", daemon=True)
        self._runners: list[threading.Thread] = []

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Stop dispatching and the running workers; their jobs go back to the queue, to run at the next start."""
        self._stop.set()
        with self._lock:
            procs = list(self._running.values())
        for proc in procs:
            _kill_tree(proc)
        self._thread.join(timeout=10)
        with self._lock:
            runners = list(self._runners)
        for runner in runners:  # each puts its job back in the queue before the server exits
            runner.join(timeout=10)

    def cancel(self, job_id: str) -> bool:
        """Cancel a queued or running job; False if it already finished."""
        job = self.store.job(job_id)
        if job is None or job["status"] in ("done", "failed", "cancelled"):
            return False
        with self._lock:
            self._cancelled.add(job_id)
            proc = self._running.get(job_id)
        if proc is not None:
            _kill_tree(proc)
        self.store.update_job(job_id, status="cancelled", finished=time.time())
        return True

    def _loop(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                free = self.workers - len(self._running)
            job = self.store.claim_next() if free > 0 else None
            if job is None:
                self._stop.wait(self.poll_s)
                continue
            if job["id"] in self._cancelled:
                continue
            runner = threading.Thread(target=self._run, args=(job,), daemon=True)
            with self._lock:
                self._runners = [r for r in self._runners if r.is_alive()] + [runner]
            runner.start()

    def _run(self, job: dict) -> None:
        folder = self.store.job_folder(job["id"])
        progress = folder / "progress"
        env = dict(os.environ, ROVER_PIN_PROGRESS_FILE=str(progress), MPLBACKEND="Agg")
        argv = [sys.executable, "-m", "rover_pin", *job["body"]["argv"]]
        with open(folder / "stdout.json.part", "w") as out, open(folder / "stderr.txt", "w") as err:
            # this thread waits for the job, so the job's parent-death signal (armed on this thread) fires only
            # when the server dies
            proc = subprocess.Popen(argv, cwd=folder, stdout=out, stderr=err, env=child_env(env),
                                    start_new_session=True)
            with self._lock:
                self._running[job["id"]] = proc
            self.store.update_job(job["id"], pid=proc.pid, pgid=proc.pid)  # a session leader leads its group
            while proc.poll() is None:
                time.sleep(0.2)
                if progress.exists():
                    try:
                        self.store.update_job(job["id"], progress=float(progress.read_text() or 0.0))
                    except ValueError:
                        pass
        kill_group(proc.pid)  # anything the job left in its group (a pool worker) ends with it
        with self._lock:
            self._running.pop(job["id"], None)
            cancelled = job["id"] in self._cancelled
        if cancelled:
            return
        if self._stop.is_set() and proc.returncode != 0:  # stopped by a clean shutdown: run it again next time
            self.store.update_job(job["id"], status="queued", progress=0.0, started=None, pid=None, pgid=None)
            return
        self._finish(job, proc.returncode, folder)

    def _finish(self, job: dict, status: int, folder) -> None:
        part = folder / "stdout.json.part"
        text = part.read_text()
        message = (folder / "stderr.txt").read_text().strip().splitlines()
        error_line = next((line for line in reversed(message) if ": error: " in line), message[-1] if message else "")
        result = None
        if text.strip():
            try:
                result = json.loads(text)
            except ValueError:
                result = None
        if result is not None:
            part.replace(folder / "result.json")  # the result is in place before the job is marked done
        if status == 0 and result is not None:
            self.store.update_job(job["id"], status="done", progress=1.0, result=result, finished=time.time(),
                                  pgid=None)
        else:
            kind = "SimulationError" if status == 3 else "InputError" if status == 2 else "JobError"
            message = error_line.split(": error: ", 1)[-1] if ": error: " in error_line else (
                f"the worker was killed (signal {-status}); POST /jobs/ID/retry runs it again" if status < 0
                else f"the worker stopped with exit status {status}: {error_line}".rstrip(": "))
            self.store.update_job(job["id"], status="failed", result=result, finished=time.time(), pid=None,
                                  pgid=None, error={"type": kind, "message": message})
        LOG.info("job %s (%s) finished with status %s", job["id"], job["kind"], status)


def _kill_tree(proc: subprocess.Popen) -> None:
    """SIGKILL a job's process and its process group (its pool workers), whichever is still there."""
    kill_group(proc.pid)
    if proc.poll() is None:
        proc.kill()

"""Soak the HTTP service: N mixed requests from M threads against one server, then its latency and memory.

    python tools/soak_service.py [--requests 400] [--threads 8] [--url http://127.0.0.1:PORT]

Without --url it starts ``rover-pin serve --port 0`` on loopback in a temporary folder (its own session, stopped
at the end, with SIGKILL if SIGTERM does not stop it). The mix, in turn: POST /analyze (a random acceleration and
slope), /wheel, /stability, an upload of a URDF (POST /rovers, a new chassis mass each time, so each one is
stored), and a short simulate job (POST /jobs, 1 s simulated; the tool waits for the jobs at the end). Every
request is bounded by a timeout, and the run by the request count.

Prints p50/p99 latency per kind and overall, the error count, the server's resident memory (VmRSS) at the start
and at the end, and last the throughput: ``soak_requests_per_s N``.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
URDF = (ROOT / "urdf" / "rover2d.urdf").read_bytes()
KINDS = ("analyze", "wheel", "stability", "upload", "job")


def _rss_mb(pid: int | None) -> float | None:
    if pid is None:
        return None
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _start_server(folder: Path):
    proc = subprocess.Popen([sys.executable, "-m", "rover_pin", "serve", "--port", "0", "--data",
                             str(folder / "data"), "--workers", "2"], cwd=folder, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    line = proc.stdout.readline()
    if " serving on " not in line:
        proc.kill()
        raise SystemExit(f"soak_service: the server did not start: {line.strip()} {proc.stderr.read().strip()}")
    return proc, line.split(" serving on ")[1].split()[0].rstrip("/")


def _stop_server(proc) -> None:
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


def _request(client, url: str, kind: str, k: int, rng: random.Random):
    if kind == "analyze":
        return client.post(url + "/analyze", json={"rover": rng.choice(["rover2d", "juno"]),
                                                   "accel": rng.uniform(-0.3, 0.3), "slope": rng.uniform(-15, 15)})
    if kind == "wheel":
        return client.post(url + "/wheel", json={"soil": "dry-sand", "radius": 0.1, "width": 0.1,
                                                 "load": rng.uniform(20, 200), "slip": rng.uniform(0, 0.6)})
    if kind == "stability":
        return client.post(url + "/stability", json={"rover": "juno", "headings": "0:360:13"})
    if kind == "upload":
        data = URDF.replace(b"24.0", f"{24.0 + k * 1e-3:.3f}".encode(), 1)
        return client.post(url + "/rovers", content=data, headers={"Content-Type": "application/xml"})
    return client.post(url + "/jobs", json={"command": "simulate", "rover": "rover2d", "soil": "paper-table1",
                                            "duration": 1})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--requests", type=int, default=400, help="requests in all")
    parser.add_argument("--threads", type=int, default=8, help="client threads")
    parser.add_argument("--url", default=None, help="a running server (default: start one on loopback)")
    parser.add_argument("--timeout", type=float, default=120.0, help="per-request timeout [s]")
    parser.add_argument("--seed", type=int, default=0, help="seed of the request parameters")
    args = parser.parse_args(argv)
    if args.requests < 1 or args.threads < 1:
        parser.error("--requests and --threads must be >= 1")
    import httpx

    with tempfile.TemporaryDirectory() as tmp:
        proc, url = (None, args.url.rstrip("/")) if args.url else _start_server(Path(tmp))
        pid = proc.pid if proc else None
        try:
            with httpx.Client(timeout=args.timeout) as probe:
                deadline = time.monotonic() + 60
                while True:
                    try:
                        probe.get(url + "/rovers").raise_for_status()
                        break
                    except httpx.HTTPError:
                        if time.monotonic() > deadline:
                            raise SystemExit(f"soak_service: {url} does not answer") from None
                        time.sleep(0.2)
            rss_start = _rss_mb(pid)
            latencies: dict = {kind: [] for kind in KINDS}
            errors: list = []
            jobs: list = []
            lock = threading.Lock()
            local = threading.local()

            def one(k: int) -> None:
                if not hasattr(local, "client"):
                    local.client = httpx.Client(timeout=args.timeout)
                kind = KINDS[k % len(KINDS)]
                rng = random.Random(args.seed * 1_000_003 + k)
                start = time.perf_counter()
                try:
                    response = _request(local.client, url, kind, k, rng)
                    ok = response.status_code == 200
                    detail = "" if ok else f"{response.status_code} {response.text[:120]}"
                except httpx.HTTPError as e:
                    ok, detail, response = False, f"{type(e).__name__}: {e}", None
                elapsed = time.perf_counter() - start
                with lock:
                    latencies[kind].append(elapsed)
                    if not ok:
                        errors.append(f"{kind}: {detail}")
                    elif kind == "job":
                        jobs.append(response.json()["id"])

            started = time.perf_counter()
            with ThreadPoolExecutor(max_workers=args.threads) as pool:
                list(pool.map(one, range(args.requests)))
            wall_s = time.perf_counter() - started
            with httpx.Client(timeout=args.timeout) as client:
                deadline = time.monotonic() + 600
                pending = list(jobs)
                while pending and time.monotonic() < deadline:
                    states = {j: client.get(f"{url}/jobs/{j}").json()["status"] for j in pending}
                    errors += [f"job {j}: {s}" for j, s in states.items() if s in ("failed", "cancelled")]
                    pending = [j for j, s in states.items() if s in ("queued", "running")]
                    time.sleep(0.5)
                errors += [f"job {j}: unfinished" for j in pending]
            rss_end = _rss_mb(pid)
        finally:
            if proc is not None:
                _stop_server(proc)

    def ms(values, q):
        return 1e3 * statistics.quantiles(values, n=100)[q - 1] if len(values) >= 2 else 1e3 * values[0]

    print(f"{'kind':<10} {'requests':>8} {'p50 [ms]':>9} {'p99 [ms]':>9}")
    every = [v for values in latencies.values() for v in values]
    for kind, values in [*latencies.items(), ("all", every)]:
        if values:
            print(f"{kind:<10} {len(values):>8} {ms(values, 50):>9.1f} {ms(values, 99):>9.1f}")
    print(f"errors {len(errors)}" + "".join(f"\n  {e}" for e in errors[:10]))
    if rss_start is not None:
        print(f"server resident memory: {rss_start:.0f} MB at the start, {rss_end:.0f} MB at the end")
    print(f"soak_requests_per_s {args.requests / wall_s:.1f}")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())

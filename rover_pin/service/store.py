"""The service's store: SQLite (the standard library's sqlite3, WAL journal) under the data folder, with the uploaded
rovers and soils as files beside it and one folder per job.

Tables: ``rovers(id, name, sha256, wheels, path, created)``, ``soils(id, name, path, created)``,
``heightmaps(id, name, sha256, path, created)``,
``jobs(id, kind, body, status, progress, result, error, created, started, finished, pid, pgid)`` (``pgid``: the
process group of a running job's process tree). Job status is one of
queued, running, done, failed, cancelled. After a crash the jobs left ``running`` are marked failed with the reason
"interrupted" (:meth:`Store.recover`); ``retry`` puts a job back in the queue. Results and files are written to a
temporary name and renamed, and a job is marked done only after its result is in place, so a reader never sees a
half-written result.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
import uuid
from pathlib import Path

from ..io import atomic_write_bytes
from ..processes import kill_group

STATUSES = ("queued", "running", "done", "failed", "cancelled")

SCHEMA = """
CREATE TABLE IF NOT EXISTS rovers (id TEXT PRIMARY KEY, name TEXT, sha256 TEXT, wheels TEXT, path TEXT, created REAL);
CREATE TABLE IF NOT EXISTS soils (id TEXT PRIMARY KEY, name TEXT, path TEXT, created REAL);
CREATE TABLE IF NOT EXISTS heightmaps (id TEXT PRIMARY KEY, name TEXT, sha256 TEXT, path TEXT, created REAL);
CREATE TABLE IF NOT EXISTS jobs (id TEXT PRIMARY KEY, kind TEXT, body TEXT, status TEXT, progress REAL,
                                 result TEXT, error TEXT, created REAL, started REAL, finished REAL, pid INTEGER,
                                 pgid INTEGER);
"""


class Store:
    """The service's data folder: the database, ``rovers/``, ``soils/`` and ``jobs/<id>/``."""

    def __init__(self, folder):
        # absolute: jobs run in their own folders, and a relative data folder would be read from there (issue 37)
        self.folder = Path(folder).expanduser().resolve()
        for sub in ("rovers", "soils", "heightmaps", "jobs"):
            (self.folder / sub).mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.folder / "rover-pin.sqlite", check_same_thread=False, isolation_level=None)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.executescript(SCHEMA)
        columns = {row["name"] for row in self._db.execute("PRAGMA table_info(jobs)")}
        if "pgid" not in columns:  # a store written before jobs ran in their own process group
            self._db.execute("ALTER TABLE jobs ADD COLUMN pgid INTEGER")

    def _execute(self, sql: str, args=()):
        with self._lock:
            return self._db.execute(sql, args).fetchall()

    # rovers and soils
    def add_rover(self, name: str, sha256: str, wheels: list, text: str) -> dict:
        """Store an uploaded URDF (already validated) once per SHA-256; returns its record."""
        found = self._execute("SELECT * FROM rovers WHERE sha256 = ?", (sha256,))
        if found:
            return _rover(found[0])
        rover_id = sha256[:12]
        path = self.folder / "rovers" / f"{rover_id}.urdf"
        _atomic_write(path, text)
        self._execute("INSERT INTO rovers VALUES (?, ?, ?, ?, ?, ?)",
                      (rover_id, name, sha256, json.dumps(wheels), str(path), time.time()))
        return _rover(self._execute("SELECT * FROM rovers WHERE id = ?", (rover_id,))[0])

    def rovers(self) -> list[dict]:
        return [_rover(row) for row in self._execute("SELECT * FROM rovers ORDER BY created")]

    def rover(self, rover_id: str) -> dict | None:
        rows = self._execute("SELECT * FROM rovers WHERE id = ?", (rover_id,))
        return _rover(rows[0]) if rows else None

    def add_soil(self, name: str, toml_text: str) -> dict:
        soil_id = uuid.uuid5(uuid.NAMESPACE_OID, toml_text).hex[:12]
        path = self.folder / "soils" / f"{soil_id}.toml"
        if not self._execute("SELECT id FROM soils WHERE id = ?", (soil_id,)):
            _atomic_write(path, toml_text)
            self._execute("INSERT INTO soils VALUES (?, ?, ?, ?)", (soil_id, name, str(path), time.time()))
        return {"id": soil_id, "name": name, "path": str(path)}

    def soils(self) -> list[dict]:
        return [dict(row) for row in self._execute("SELECT * FROM soils ORDER BY created")]

    def soil(self, soil_id: str) -> dict | None:
        rows = self._execute("SELECT * FROM soils WHERE id = ?", (soil_id,))
        return dict(rows[0]) if rows else None

    def add_heightmap(self, name: str, sha256: str, suffix: str, data: bytes) -> dict:
        """Store an uploaded DEM (already validated) once per SHA-256; returns its record."""
        found = self._execute("SELECT * FROM heightmaps WHERE sha256 = ?", (sha256,))
        if found:
            return dict(found[0])
        heightmap_id = sha256[:12]
        path = self.folder / "heightmaps" / f"{heightmap_id}{suffix}"
        atomic_write_bytes(path, data)
        self._execute("INSERT INTO heightmaps VALUES (?, ?, ?, ?, ?)", (heightmap_id, name, sha256, str(path),
                                                                        time.time()))
        return {"id": heightmap_id, "name": name, "sha256": sha256, "path": str(path)}

    def heightmaps(self) -> list[dict]:
        return [dict(row) for row in self._execute("SELECT * FROM heightmaps ORDER BY created")]

    def heightmap(self, heightmap_id: str) -> dict | None:
        rows = self._execute("SELECT * FROM heightmaps WHERE id = ?", (heightmap_id,))
        return dict(rows[0]) if rows else None

    # jobs
    def add_job(self, kind: str, body: dict, files: dict | None = None) -> str:
        """Queue a job; ``files`` {name: text} are written into its folder before it can be claimed."""
        job_id = uuid.uuid4().hex[:16]
        (self.folder / "jobs" / job_id).mkdir()
        for name, text in (files or {}).items():
            _atomic_write(self.folder / "jobs" / job_id / name, text)
        self._execute("INSERT INTO jobs (id, kind, body, status, progress, created) VALUES (?, ?, ?, 'queued', 0, ?)",
                      (job_id, kind, json.dumps(body), time.time()))
        return job_id

    def job(self, job_id: str) -> dict | None:
        rows = self._execute("SELECT * FROM jobs WHERE id = ?", (job_id,))
        return _job(rows[0]) if rows else None

    def jobs(self, status: str | None = None) -> list[dict]:
        if status is None:
            return [_job(row) for row in self._execute("SELECT * FROM jobs ORDER BY created")]
        return [_job(row) for row in self._execute("SELECT * FROM jobs WHERE status = ? ORDER BY created", (status,))]

    def claim_next(self) -> dict | None:
        """The oldest queued job, marked running (atomically: two dispatchers never take the same job)."""
        with self._lock:
            row = self._db.execute("SELECT * FROM jobs WHERE status = 'queued' ORDER BY created LIMIT 1").fetchone()
            if row is None:
                return None
            self._db.execute("UPDATE jobs SET status = 'running', started = ? WHERE id = ? AND status = 'queued'",
                             (time.time(), row["id"]))
            return _job(self._db.execute("SELECT * FROM jobs WHERE id = ?", (row["id"],)).fetchone())

    def update_job(self, job_id: str, **fields) -> None:
        for key in ("result", "error"):
            if key in fields and fields[key] is not None:
                fields[key] = json.dumps(fields[key])
        assignments = ", ".join(f"{key} = ?" for key in fields)
        self._execute(f"UPDATE jobs SET {assignments} WHERE id = ?", (*fields.values(), job_id))  # noqa: S608

    def recover(self) -> int:
        """Jobs left running by a crash become failed ("interrupted"); returns how many."""
        rows = self._execute("SELECT id, pid, pgid FROM jobs WHERE status = 'running'")
        for row in rows:
            # a job of the stopped server, and its pool workers, must not write into the job's folder again
            kill_group(row["pgid"])
            _kill_orphan(row["pid"])
            self.update_job(row["id"], status="failed", finished=time.time(), pid=None, pgid=None,
                            error={"type": "Interrupted", "message": "interrupted: the server stopped while the job "
                                   "ran; POST /jobs/ID/retry runs it again"})
        return len(rows)

    def job_folder(self, job_id: str) -> Path:
        return self.folder / "jobs" / job_id


def _kill_orphan(pid) -> None:
    """Kill a job's worker left over from a crashed server: only a live rover-pin process with that pid."""
    import os
    import signal

    if not pid:
        return
    try:
        command = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return  # gone (or not Linux: nothing to check it against, so leave it)
    if b"rover_pin" in command:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


def _rover(row) -> dict:
    out = dict(row)
    out["wheels"] = json.loads(out["wheels"])
    return out


def _job(row) -> dict:
    out = dict(row)
    out["body"] = json.loads(out["body"])
    for key in ("result", "error"):
        out[key] = json.loads(out[key]) if out[key] else None
    return out


def _atomic_write(path: Path, text: str) -> None:
    from ..io import atomic_write_text

    atomic_write_text(path, text)

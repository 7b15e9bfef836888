"""Shared fixtures: repository paths, the shipped rovers, and a CLI runner.

The suite tests the *installed* rover_pin (``pip install .``), not the checkout beside it: pytest runs with
``--import-mode=importlib`` (pyproject.toml), and the check below stops the run if the checkout shadows the
installed package anyway (``python -m pytest`` puts the current folder first on sys.path). Developers who want to run
against the checkout set ROVER_PIN_TEST_CHECKOUT=1.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
URDF_DIR = ROOT / "urdf"


TEST_RUN_ENV = "ROVER_PIN_TEST_RUN"
"""A marker every process the tests start inherits, so that a process left behind is found by it (see below)."""


def _git_status():
    """The checkout's ``git status --porcelain`` (untracked files included), or None outside a git checkout."""
    try:
        done = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=all"],
                              capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return None
    return set(done.stdout.splitlines()) if done.returncode == 0 else None


_STATUS_BEFORE = None

FIGURE_ENV = "ROVER_PIN_FIGURE_CHECK"
"""rover_pin.viz.style.CHECK_ENV: every figure the run saves (here or in a process it starts) reports its layout
collisions to this file, and a collision fails the run (see pytest_sessionfinish)."""


def pytest_configure(config):
    import uuid

    global _STATUS_BEFORE
    os.environ.setdefault(TEST_RUN_ENV, f"{os.getpid()}-{uuid.uuid4().hex[:8]}")
    os.environ[FIGURE_ENV] = str(Path(tempfile.gettempdir()) / f"rover-pin-figures-{os.environ[TEST_RUN_ENV]}.jsonl")
    _STATUS_BEFORE = _git_status()
    import rover_pin

    where = Path(rover_pin.__file__).resolve()
    if where.parent == ROOT / "rover_pin" and os.environ.get("ROVER_PIN_TEST_CHECKOUT") != "1":
        pytest.exit(f"the tests would import rover_pin from the checkout ({where}), not the installed package; run "
                    "'.venv-test/bin/pytest' (not 'python -m pytest'), or set ROVER_PIN_TEST_CHECKOUT=1", returncode=4)


def pytest_sessionfinish(session, exitstatus):
    """Fail the run if a process it started outlived its parent: one that carries this run's marker and whose
    parent is neither this process nor another of the run's (an orphan adopted by init or a subreaper)."""
    import time

    from tests.proc_util import LINUX, orphans_of_run

    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    overlaps = figure_collisions()
    if overlaps:
        if reporter is not None:
            reporter.ensure_newline()
            reporter.write_line("figures with overlapping parts: " + "; ".join(overlaps), red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    with contextlib.suppress(OSError):
        os.unlink(os.environ[FIGURE_ENV])
    after = _git_status()
    # the tests write only to temporary folders: a file they leave in the checkout fails the run (new untracked
    # files only, so that a developer's own edits during a run do not count)
    stray = sorted(line for line in (after or set()) - (_STATUS_BEFORE or set()) if line.startswith("??"))
    if _STATUS_BEFORE is not None and stray:
        if reporter is not None:
            reporter.ensure_newline()
            reporter.write_line("the tests left files in the checkout (git status): " + "; ".join(stray), red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    if not LINUX:
        return
    marker = f"{TEST_RUN_ENV}={os.environ[TEST_RUN_ENV]}"
    deadline = time.monotonic() + 5.0
    left = orphans_of_run(marker)
    while left and time.monotonic() < deadline:
        time.sleep(0.2)
        left = orphans_of_run(marker)
    if left:
        from tests.proc_util import command

        described = [f"{pid}: {command(pid)[:120]}" for pid in left]
        for pid in left:
            with contextlib.suppress(OSError):
                os.kill(pid, 9)
        if reporter is not None:
            reporter.ensure_newline()
            reporter.write_line("processes left behind by the tests (now killed): " + "; ".join(described), red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def figure_reports() -> list[dict]:
    """The layout reports of every figure saved so far in this run ({"figure", "collisions"} each)."""
    import json

    try:
        with open(os.environ[FIGURE_ENV], encoding="utf-8") as f:
            return [json.loads(line) for line in f if line.strip()]
    except (OSError, KeyError):
        return []


def figure_collisions() -> list[str]:
    """'FIGURE: collision' for every collision reported so far."""
    return [f"{Path(r['figure']).name}: {c}" for r in figure_reports() for c in r["collisions"]]


@pytest.fixture(scope="session")
def rover2d():
    from rover_pin.model import load_rover

    return load_rover(URDF_DIR / "rover2d.urdf")


@pytest.fixture(scope="session")
def juno():
    from rover_pin.model import load_rover

    return load_rover(URDF_DIR / "juno.urdf")


@pytest.fixture(scope="session")
def juno_b():
    from rover_pin.model import load_rover

    return load_rover(URDF_DIR / "juno_b.urdf")


class CliResult:
    def __init__(self, status, stdout, stderr):
        self.status, self.stdout, self.stderr = status, stdout, stderr


def run_cli(*argv) -> CliResult:
    """Run ``rover-pin`` in-process and capture its exit status and output."""
    from rover_pin.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main([str(a) for a in argv])
        except SystemExit as e:  # argparse exits
            status = e.code
    return CliResult(status, out.getvalue(), err.getvalue())


def run_cli_subprocess(*argv, cwd=None, timeout=300) -> CliResult:
    """Run ``python -m rover_pin`` in a subprocess (to see exactly what a user sees).

    It runs in ``cwd``, by default an empty temporary folder, so that ``-m`` imports the installed package and
    relative paths cannot find the checkout's files.
    """
    with tempfile.TemporaryDirectory() as empty:
        proc = subprocess.run([sys.executable, "-m", "rover_pin", *map(str, argv)], capture_output=True, text=True,
                              cwd=cwd or empty, timeout=timeout)
    return CliResult(proc.returncode, proc.stdout, proc.stderr)


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def cli_subprocess():
    return run_cli_subprocess


def wait_in_page(js, check, what: str, timeout: float = 30, shown=lambda: "") -> None:
    """Poll ``check()`` every 0.1 s until it holds, in a browser test; else fail with ``what``, the page's error line
    (``js`` runs a script in the page) and whatever ``shown()`` adds."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        if check():
            return
        time.sleep(0.1)
    error = js("return $('error').textContent")
    raise AssertionError(f"{what}: {shown()}error {error!r}")

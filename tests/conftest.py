"""Shared fixtures: repository paths, the shipped rovers, and a CLI runner."""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
URDF_DIR = ROOT / "urdf"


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


def run_cli_subprocess(*argv, cwd=None) -> CliResult:
    """Run ``python -m rover_pin`` in a subprocess (to see exactly what a user sees)."""
    proc = subprocess.run([sys.executable, "-m", "rover_pin", *map(str, argv)], capture_output=True, text=True,
                          cwd=cwd or ROOT, timeout=300)
    return CliResult(proc.returncode, proc.stdout, proc.stderr)


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def cli_subprocess():
    return run_cli_subprocess

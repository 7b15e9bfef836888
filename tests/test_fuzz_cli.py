"""Property-based fuzzing of the command line with malformed URDFs, soils, profiles, run files and options.

Every case keeps the rule of :mod:`tests.fuzz_cases`: exit 0, 2 or 3 within 20 s, at most 3 stderr lines, no
traceback, nothing written on exit 2. About 300 examples here (seeded, so CI is repeatable); tools/fuzz_cli.py runs
as many as you like.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fuzz_cases import (analyze_options, check, mutated_urdf, profile_csv, run_case, run_file_bytes,
                              soil_toml, wheel_options)

SCALE = float(os.environ.get("ROVER_PIN_FUZZ_SCALE", "1"))
"""tools/fuzz_cli.py scales the example counts (300 in all by default) and turns the seed off."""


def fuzz(examples: int):
    """Seeded (derandomized) settings without deadlines: a case may simulate for a second or two."""
    return settings(max_examples=max(1, int(examples * SCALE)), deadline=None,
                    derandomize=os.environ.get("ROVER_PIN_FUZZ_RANDOM") != "1",
                    suppress_health_check=list(HealthCheck), database=None)


def _in_fresh_folder(files: dict, argv_of) -> None:
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        for name, data in files.items():
            (folder / name).write_bytes(data if isinstance(data, bytes) else data.encode("utf-8", "surrogateescape"))
        check(run_case(argv_of(folder), folder))


@fuzz(140)
@given(urdf=mutated_urdf(), extra=st.sampled_from([[], ["--accel", "0.3"], ["--lock-passive"], ["--json"]]))
def test_fuzz_malformed_urdfs(urdf, extra):
    _in_fresh_folder({"rover.urdf": urdf}, lambda folder: ["analyze", "rover.urdf", *extra])


@fuzz(40)
@given(soil=soil_toml(), options=wheel_options())
def test_fuzz_soils_and_wheel_options(soil, options):
    _in_fresh_folder({"soil.toml": soil}, lambda folder: ["wheel", "--soil", "soil.toml", *options])


@fuzz(40)
@given(profile=profile_csv(), x=st.sampled_from(["0", "2", "-50"]))
def test_fuzz_profiles(profile, x):
    _in_fresh_folder({"terrain.csv": profile}, lambda folder: ["analyze", "rover2d", "--terrain-profile", "terrain.csv",
                                                               "--x", x])


@fuzz(50)
@given(options=analyze_options())
def test_fuzz_analyze_options(options):
    _in_fresh_folder({}, lambda folder: ["analyze", *options])


@pytest.fixture(scope="module")
def valid_run(tmp_path_factory):
    from tests.conftest import run_cli

    path = tmp_path_factory.mktemp("run") / "r.npz"
    assert run_cli("simulate", "rover2d", "--soil", "paper-table1", "--duration", "1.5", "--out", path).status == 0
    return path.read_bytes()


@fuzz(30)
@given(data=st.binary(min_size=1, max_size=64), mode=st.sampled_from(["truncate", "flip", "garbage"]))
def test_fuzz_run_files(valid_run, data, mode):
    _in_fresh_folder({"run.npz": run_file_bytes(data, valid_run, mode)},
                     lambda folder: ["playback", "run.npz", "--html", "out.html"])


EXTREME_BASES = {
    "analyze": ["analyze", "rover2d"],
    "analyze --3d": ["analyze", "juno", "--3d"],
    "stability": ["stability", "juno"],
    "wheel": ["wheel", "--soil", "dry-sand", "--radius", "0.1", "--width", "0.1", "--load", "50"],
    "simulate": ["simulate", "rover2d", "--soil", "paper-table1", "--duration", "0.5", "--out", "run.npz"],
    "simulate --3d": ["simulate", "juno", "--3d", "--soil", "paper-table1", "--duration", "0.5", "--out", "run.npz"],
}
HUGE = ("1e308", "-1e308")
TINY = ("1e-308", "-5e-324")  # subnormals: numbers like any other, inside every range that holds zero
SAME_AS = {"--yaw": "--heading"}
"""Options documented as another one, whose messages name that one."""
RATIOS = {"--alpha", "--split"}
"""Options whose every finite value is meaningful: a torque ratio of 1e308 puts all the torque on the rear."""


def _numeric_options(argv0):
    import argparse

    from rover_pin.cli import get_argument_parser

    parser = get_argument_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[argv0[0]]
    numeric = ("finite_float", "positive_float", "float_list", "positive_int", "int", "float")
    return [a.option_strings for a in sub._actions
            if a.option_strings and getattr(a.type, "__name__", "") in numeric]


@pytest.mark.parametrize("name", list(EXTREME_BASES))
def test_extreme_finite_values_get_one_line(name):
    """Every numeric option at +-1e308 is refused before any solve (one line, exit 2, nothing written), and at a
    subnormal keeps the fuzz rule; the options are read off the parser, so a new one is covered too."""
    argv0 = EXTREME_BASES[name]
    options = _numeric_options(argv0)
    assert len(options) >= 2, options
    tiny = TINY[1:] if argv0[0] == "simulate" else TINY  # one subnormal for the runs (each simulates 0.5 s)
    for aliases in options:
        option = aliases[0]
        aliases = [*aliases, *(SAME_AS[a] for a in aliases if a in SAME_AS)]
        for value in HUGE + tiny:
            argv = list(argv0)
            if option in argv:
                argv[argv.index(option) + 1] = value
            else:
                argv += [option, value]
            if option == "--torque" and "--accel" in argv:
                continue
            with tempfile.TemporaryDirectory() as folder:
                outcome = run_case(argv, Path(folder))
            check(outcome)
            if value in HUGE and option not in RATIOS:
                lines = [line for line in outcome.stderr.splitlines() if line.strip()]
                assert outcome.status == 2 and len(lines) == 1, (argv, outcome.status, outcome.stderr)
                assert any(a in lines[0] for a in aliases) or "=" in lines[0], (argv, lines[0])  # the flag, or
                # the quantity named

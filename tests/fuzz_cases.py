"""Malformed inputs for the command line, as hypothesis strategies, and the rule every case must keep.

The rule: exit status 0, 2 or 3; within 20 s; at most 3 lines on stderr (file descriptor 2, so that what a C++
library prints counts too); no traceback; and on exit 2 no file written. Used by tests/test_fuzz_cli.py (about 300
examples in CI) and tools/fuzz_cli.py (long runs).
"""

from __future__ import annotations

import contextlib
import io
import os
import time
from dataclasses import dataclass
from pathlib import Path

from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent.parent
SECONDS_LIMIT = 20.0


@dataclass
class Outcome:
    argv: list
    status: int
    stdout: str
    stderr: str
    seconds: float
    new_files: list


def run_case(argv, workdir: Path) -> Outcome:
    """Run ``rover-pin ARGV`` in-process in ``workdir``, capturing fd 2 and the files it creates."""
    from rover_pin.cli import main
    from rover_pin.io import CapturedStderr

    before = {p for p in workdir.rglob("*")}
    out, err = io.StringIO(), io.StringIO()  # Python's stderr, and (captured) what C++ writes to fd 2
    captured = CapturedStderr()
    start = time.perf_counter()
    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        with captured, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = main([str(a) for a in argv])
            except SystemExit as e:
                status = e.code if isinstance(e.code, int) else 2
            except BaseException:  # noqa: BLE001 - an escaping exception is exactly what the fuzz looks for
                import traceback

                traceback.print_exc()
                status = -1
    finally:
        os.chdir(cwd)
    seconds = time.perf_counter() - start
    new = sorted(str(p.relative_to(workdir)) for p in workdir.rglob("*") if p not in before)
    return Outcome(list(map(str, argv)), status, out.getvalue(), err.getvalue() + captured.text, seconds, new)


def check(outcome: Outcome) -> None:
    """Raise AssertionError with the case if the outcome breaks the rule."""
    lines = [line for line in outcome.stderr.splitlines() if line.strip()]
    problems = []
    if outcome.status not in (0, 2, 3):
        problems.append(f"exit status {outcome.status}")
    if outcome.seconds > SECONDS_LIMIT:
        problems.append(f"took {outcome.seconds:.1f} s")
    if len(lines) > 3:
        problems.append(f"{len(lines)} stderr lines")
    if "Traceback" in outcome.stderr:
        problems.append("a traceback")
    if outcome.status == 2 and outcome.new_files:
        problems.append(f"files written on exit 2: {outcome.new_files}")
    if problems:
        raise AssertionError(f"rover-pin {' '.join(outcome.argv)}: {', '.join(problems)}\n{outcome.stderr[-2000:]}")


# --- URDFs ------------------------------------------------------------------------------------------------------

def _base_urdfs() -> list[str]:
    from tests.rocker_bogie import rocker_bogie_urdf

    return [(ROOT / "urdf" / "rover2d.urdf").read_text(), (ROOT / "urdf" / "juno.urdf").read_text(),
            rocker_bogie_urdf(), rocker_bogie_urdf(cad=True, mesh_name="../../../../etc/passwd")]


GARBAGE = st.sampled_from(["", "nan", "inf", "-1", "1e400", "abc", "0 0", "1 2 3 4", "0 0 0", "-0", "1e-300",
                           "package://nowhere/x.stl", "/etc/passwd", "../../secret.stl", "😀", "1,2,3", "<", "&amp;"])


@st.composite
def mutated_urdf(draw) -> bytes:
    import re

    text = draw(st.sampled_from(_base_urdfs()))
    kind = draw(st.sampled_from(["attribute", "drop-attribute", "duplicate", "truncate", "flip", "axis", "mimic",
                                 "mesh", "drop-element"]))
    attributes = list(re.finditer(r'(\w+)="([^"]*)"', text))
    if kind == "attribute":
        m = draw(st.sampled_from(attributes))
        text = text[:m.start(2)] + draw(GARBAGE) + text[m.end(2):]
    elif kind == "drop-attribute":
        m = draw(st.sampled_from(attributes))
        text = text[:m.start()] + text[m.end():]
    elif kind in ("duplicate", "drop-element"):
        elements = list(re.finditer(r"<(link|joint|inertial|collision|mimic|axis|origin|limit)\b.*?(/>|</\1>)", text,
                                    re.S))
        m = draw(st.sampled_from(elements))
        text = text[:m.end()] + m.group(0) + text[m.end():] if kind == "duplicate" else text[:m.start()] + text[
            m.end():]
    elif kind == "truncate":
        text = text[:draw(st.integers(0, len(text)))]
    elif kind == "flip":
        data = bytearray(text.encode())
        for _ in range(draw(st.integers(1, 4))):
            k = draw(st.integers(0, len(data) - 1))
            data[k] ^= 1 << draw(st.integers(0, 7))
        return bytes(data)
    elif kind == "axis":
        axes = list(re.finditer(r'<axis xyz="([^"]*)"', text))
        m = draw(st.sampled_from(axes))
        text = text[:m.start(1)] + draw(st.sampled_from(["0 0 0", "1 1 0", "0 0 1", "0 -1 0", "nan 1 0", "0 1"])) + \
            text[m.end(1):]
    elif kind == "mimic":
        text = text.replace("</joint>", '<mimic joint="nowhere_joint" multiplier="2"/></joint>', 1)
    else:
        text = text.replace("<cylinder", '<mesh filename="' + draw(GARBAGE) + '"/><cylinder', 1)
    return text.encode("utf-8", errors="surrogateescape")


# --- soils, profiles, run files, options ------------------------------------------------------------------------

SOIL_FIELDS = ("n", "c_Pa", "phi_deg", "kc_N_m_n1", "kphi_N_m_n2", "K_m", "c1", "c2", "rear_ratio",
               "pressure_form", "name", "bogus")
VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                   st.sampled_from(['"bekker"', '"reece"', '"x"', "true", "[1, 2]", "{a = 1}"]))


@st.composite
def soil_toml(draw) -> str:
    base = {"n": 1.1, "c_Pa": 1040.0, "phi_deg": 28.0, "kc_N_m_n1": 990.0, "kphi_N_m_n2": 1528430.0, "K_m": 0.025}
    for field in draw(st.lists(st.sampled_from(SOIL_FIELDS), max_size=4)):
        base[field] = draw(VALUES)
    for field in draw(st.lists(st.sampled_from(list(base)), max_size=2)):
        base.pop(field, None)

    def toml(v):
        if isinstance(v, float):
            return "nan" if v != v else ("inf" if v == float("inf") else ("-inf" if v == -float("inf") else repr(v)))
        return str(v)

    body = "\n".join(f"{k} = {toml(v)}" for k, v in base.items())
    return draw(st.sampled_from(["[soil]\n", "", "[other]\n"])) + body + draw(st.sampled_from(["", "\n= broken"]))


@st.composite
def profile_csv(draw) -> str:
    rows = draw(st.lists(st.tuples(st.one_of(st.floats(-10, 10), st.just(float("nan"))),
                                   st.one_of(st.floats(-1, 1), st.just(float("inf")))), max_size=12))
    header = draw(st.sampled_from(["x_m,z_m\n", "", "# comment\n", "a;b\n"]))
    body = "\n".join(f"{x},{z}" for x, z in rows)
    return header + body + draw(st.sampled_from(["", "\n1,2,3", "\nfoo,bar"]))


NUMBERS = st.sampled_from(["0", "0.3", "-0.3", "1e9", "-1e9", "nan", "inf", "abc", "1e-12", "88", "-89.5", "0:1:3",
                           "1e308", "-1e308", "1e-308", "5e-324", "-2.2e-310",
                           "1,2", "1,-1", "-1"])


@st.composite
def analyze_options(draw) -> list:
    argv = [draw(st.sampled_from(["rover2d", "juno", "rocker_bogie"]))]
    if draw(st.booleans()):
        argv.append("--3d")
    for flag in draw(st.lists(st.sampled_from(["--accel", "--torque", "--slope", "--speed", "--x", "--alpha",
                                               "--split", "--drawbar", "--drawbar-height", "--forward", "--wheel",
                                               "--heading", "--y", "--steer", "--stiffness", "--curvature"]),
                              max_size=3, unique=True)):
        value = draw(st.sampled_from(["+y", "-x", "up"])) if flag == "--forward" else (
            draw(st.sampled_from(["front_wheel_joint=0.1", "x=1", "nowhere=0.1,0.1", "=", "front_wheel_joint=-1"]))
            if flag == "--wheel" else draw(st.sampled_from(["left_rocker_joint=5", "x=1", "=", "a=b"]))
            if flag == "--steer" else draw(NUMBERS))
        argv += [flag, value]
    return argv


@st.composite
def wheel_options(draw) -> list:
    argv = ["--radius", draw(st.sampled_from(["0.15", "0", "-0.1", "nan", "5"])),
            "--width", draw(st.sampled_from(["0.1", "0", "1e-9", "inf"]))]
    given = draw(st.sampled_from([["--load", draw(NUMBERS)], ["--sinkage", draw(NUMBERS)], []]))
    slip = draw(st.sampled_from([["--slip", draw(NUMBERS)], ["--slip-range", draw(st.sampled_from(
        ["0:0.6:5", "0.6:0:5", "-1:1:3", "0:2:3", "a:b:c", "0:1:0"]))], []]))
    model = draw(st.sampled_from([[], ["--model", "wong-reece"], ["--model", "nope"]]))
    return argv + given + slip + model


def run_file_bytes(draw_bytes: bytes, valid_run: bytes, mode: str) -> bytes:
    """A corrupted run file: truncated, with flipped bytes, or garbage."""
    if mode == "truncate":
        return valid_run[:len(draw_bytes) * 97 % max(len(valid_run), 1)]
    if mode == "flip":
        data = bytearray(valid_run)
        for k, b in enumerate(draw_bytes[:8]):
            data[(k * 7919 + b * 104729) % len(data)] ^= 0xFF
        return bytes(data)
    return draw_bytes

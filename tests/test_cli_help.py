"""Help a new user can read: each study's own options with defaults and an example, consistent option names
(units in every help, deprecated aliases that warn once), and view with analyze's options."""

from __future__ import annotations

import re

import pytest

from tests.conftest import ROOT

URDF_DIR = ROOT / "urdf"

OWN = {
    "alpha": {"--values", "--soils"}, "radius": {"--values"},
    "com": {"--values", "--wheel-speed", "--drawbar", "--condition", "--slips"},
    "soil": {"--field", "--alphas", "--values"}, "juno": {"--condition"},
    "montecarlo": {"--samples", "--soil-ranges", "--seed"}, "traverse": {"--cross-slopes", "--wheel-speed"},
}
ALL_OWN = set().union(*OWN.values())


@pytest.mark.parametrize("kind", sorted(OWN))
def test_each_study_shows_only_its_own_options(cli, kind):
    result = cli("study", kind, "--help")
    assert result.status == 0
    text = result.stdout
    shown = set(re.findall(r"(--[a-z][a-z-]+)", text))
    assert OWN[kind] <= shown
    shared = {"--values", "--condition"}  # options of several studies (com and juno both compare conditions)
    forbidden = (ALL_OWN - OWN[kind] - shared) | ({"--values"} if kind in ("juno", "montecarlo") else set())
    assert not forbidden & shown, forbidden & shown
    assert "example: rover-pin study " + kind in text
    assert "default" in text


def test_study_alpha_help_reads_like_a_manual(cli):
    text = cli("study", "alpha", "--help").stdout
    flat = " ".join(text.split())
    assert "(default 0:2:15)" in flat and "(default: paper-table1)" in flat and "(default: study-alpha)" in flat
    assert "--values -0.3:0.3:7" in flat  # the negative form, shown in the help
    assert "--samples" not in text and "--condition" not in text


def test_study_without_a_kind_lists_them(cli):
    result = cli("study")
    assert result.status == 2 and "KIND" in result.stderr and len(result.stderr.splitlines()) == 1


def test_negative_values_work_without_equals(cli, tmp_path):
    result = cli("study", "com", "rover2d", "--values", "-0.05:0.05:3", "--duration", "3", "--jobs", "1",
                 "--out", tmp_path / "com", "--json")
    assert result.status == 0, result.stderr


def test_every_numeric_option_states_its_unit(cli):
    # A value option whose metavar is a quantity says its unit in brackets, [-] for ratios.
    from rover_pin.cli import get_argument_parser

    parser = get_argument_parser()
    missing = []
    for command, sub in parser._subparsers._group_actions[0].choices.items():
        parsers = [(command, sub)]
        if command == "study":
            parsers = [(f"study {k}", p) for k, p in sub._subparsers._group_actions[0].choices.items()]
        for name, p in parsers:
            for action in p._actions:
                if action.type is None or not action.option_strings or action.type in (int,):
                    continue
                if getattr(action.type, "__name__", "") in ("finite_float", "positive_float", "window_range"):
                    if "[" not in (action.help or ""):
                        missing.append(f"{name} {action.option_strings[0]}")
    assert not missing, missing


def test_deprecated_aliases_work_and_warn_once(cli, tmp_path):
    profile = tmp_path / "terrain.csv"
    profile.write_text("x_m,z_m\n-5,0\n0,0\n2,0.1\n5,0.2\n")
    old = cli("analyze", URDF_DIR / "rover2d.urdf", "--profile", profile, "--json")
    new = cli("analyze", URDF_DIR / "rover2d.urdf", "--terrain-profile", profile, "--json")
    assert old.status == new.status == 0 and old.stdout == new.stdout
    assert "--profile is deprecated" in old.stderr and "--terrain-profile" in old.stderr
    assert "deprecated" not in new.stderr
    from rover_pin.cli import main

    # once per process: the second use of an alias is quiet
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        main(["analyze", str(URDF_DIR / "rover2d.urdf"), "--profile", str(profile)])
    assert "deprecated" not in err.getvalue()


def test_view_accepts_analyzes_options(cli, tmp_path):
    out = tmp_path / "view.html"
    result = cli("view", URDF_DIR / "juno.urdf", "--alpha", "2", "--ignore-mimic", "--accel", "0.2", "--html", out)
    assert result.status == 0, result.stderr
    assert out.stat().st_size > 1000
    result = cli("view", URDF_DIR / "juno.urdf", "--split", "1,1,2,2", "--3d", "--slope", "5", "--html", out)
    assert result.status == 0, result.stderr


def _in_a_terminal(argv, cwd) -> str:
    """Run ``python -m rover_pin ARGV`` with stdout and stderr on a pseudo-terminal; returns what it showed."""
    import os
    import pty
    import subprocess
    import sys

    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "rover_pin", *map(str, argv)], stdout=follower, stderr=follower,
                            cwd=cwd)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:  # the terminal closed with the process
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=120)
    os.close(leader)
    return b"".join(chunks).decode("utf-8", "replace")


def test_long_commands_show_progress_on_a_terminal_only(tmp_path, cli):
    args = ["study", "com", "rover2d", "--condition", "equal-slip", "--values", "-0.05:0.05:2", "--slips", "0.2"]
    shown = _in_a_terminal([*args, "--out", tmp_path / "a"], tmp_path)
    assert "study com [" in shown and "2/2" in shown
    quiet = _in_a_terminal([*args, "--out", tmp_path / "b", "--json"], tmp_path)
    assert "study com [" not in quiet and quiet.lstrip().startswith("{")
    piped = cli(*args, "--out", tmp_path / "c")  # not a terminal: no progress
    assert "[" not in piped.stderr


def _all_parsers():
    from rover_pin.cli import get_argument_parser

    parser = get_argument_parser()
    out = [("rover-pin", parser)]
    for command, sub in parser._subparsers._group_actions[0].choices.items():
        out.append((command, sub))
        if command == "study":
            out += [(f"study {k}", p) for k, p in sub._subparsers._group_actions[0].choices.items()]
    return out


def test_no_parser_takes_an_abbreviation(cli, tmp_path):
    assert all(not p.allow_abbrev for _, p in _all_parsers())
    # --slop was silently --slope, and --sample --samples
    result = cli("analyze", "rover2d", "--slop", "10")
    assert result.status == 2 and result.stdout == ""
    assert result.stderr.startswith("rover-pin analyze: error: unknown option --slop; did you mean --slope?")
    result = cli("study", "montecarlo", "rover2d", "--sample", "10", "--out", tmp_path / "mc")
    assert result.status == 2 and "rover-pin study montecarlo: error: unknown option --sample; did you mean " \
                                  "--samples?" in result.stderr
    assert not (tmp_path / "mc").exists()


@pytest.mark.parametrize("argv, command, option, suggestion", [
    (["simulate", "rover2d", "--soil", "paper-table1", "--wheelspeed", "1", "--out", "x.npz"], "simulate",
     "--wheelspeed", "--wheel-speed"),
    (["analyze", "juno", "--3d", "--heding=30"], "analyze", "--heding", "--heading"),
    (["wheel", "--soil", "dry-sand", "--radius", "0.1", "--width", "0.1", "--lod", "50"], "wheel", "--lod", "--load"),
    (["analyze", "juno", "--frobnicate", "3"], "analyze", "--frobnicate", None),
])
def test_an_unknown_option_names_the_subcommand_and_the_closest_options(cli, argv, command, option, suggestion):
    result = cli(*argv)
    lines = result.stderr.strip().splitlines()
    assert result.status == 2 and len(lines) == 1, result.stderr
    assert lines[0].startswith(f"rover-pin {command}: error: unknown option {option}")
    if suggestion:
        assert f"did you mean {suggestion}" in lines[0]
    else:
        assert "did you mean" not in lines[0]


def test_negative_axes_parse_without_equals(cli):
    # --forward -y used to be read as an option; the model is then turned, and rover2d (wheels about URDF y)
    # has no wheel about the turned y axis: the message says so, not "expected one argument"
    result = cli("analyze", "rover2d", "--forward", "-y")
    assert result.status == 2 and "expected one argument" not in result.stderr and "no wheels found" in result.stderr
    assert cli("analyze", "rover2d", "--forward", "-x", "--json").status == 0


def test_stability_writes_a_figure_only_when_asked(cli, tmp_path, monkeypatch):
    import json

    monkeypatch.chdir(tmp_path)
    result = cli("stability", "juno", "--headings", "0:90:3", "--json")
    assert result.status == 0, result.stderr
    assert json.loads(result.stdout)["figure"] is None and list(tmp_path.iterdir()) == []
    result = cli("stability", "juno", "--headings", "0:90:3", "--plot", "env.svg", "--json")
    assert json.loads(result.stdout)["figure"] == "env.svg" and (tmp_path / "env.svg").stat().st_size > 0


def test_no_help_shows_a_stray_default_or_a_doubled_percent():
    """Every parser's help, as printed: no "(default: None)" or "(default: False)", no option with two defaults,
    and no "%%" (argparse prints a description's text as written)."""
    from rover_pin.cli import get_argument_parser

    parser = get_argument_parser()
    found = []
    stack = [("rover-pin", parser)]
    while stack:
        name, p = stack.pop()
        text = p.format_help()
        flat = " ".join(text.split())
        for bad in ("(default: None)", "(default: False)", "%%"):
            if bad in flat:
                found.append(f"{name}: {bad}")
        formatter = p._get_formatter()
        for action in p._actions:
            authored = action.help or ""
            shown = formatter._get_help_string(action) if action.help else ""
            if "default" in authored and shown != authored:  # a default appended to help that states one
                found.append(f"{name} {action.option_strings}: two defaults")
        if p._subparsers is not None:
            for action in p._subparsers._group_actions:
                stack += [(f"{name} {k}", sub) for k, sub in getattr(action, "choices", {}).items()]
    assert not found, found

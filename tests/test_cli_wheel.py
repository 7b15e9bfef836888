"""``rover-pin wheel`` and ``rover-pin soils``: JSON contracts, the plot, bad input."""

from __future__ import annotations

import json
import os

import pytest

KEYS = {"soil", "model", "radius_m", "width_m", "load_N", "slip", "sinkage_m", "theta1_rad", "theta2_rad",
        "compaction_resistance_N", "traction_N", "normal_N", "drawbar_pull_N", "resisting_torque_Nm"}
BASE = ["wheel", "--soil", "paper-table1", "--radius", "0.15", "--width", "0.1"]


def test_wheel_json_contract(cli):
    out = cli(*BASE, "--load", "147", "--slip", "0.1", "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    assert KEYS <= set(data)
    assert data["normal_N"] == pytest.approx(147.0, rel=1e-9)
    assert data["drawbar_pull_N"] == pytest.approx(data["traction_N"] - data["compaction_resistance_N"], rel=1e-12)
    assert 0 < data["sinkage_m"] < 0.15 and data["theta2_rad"] == 0.0


def test_wheel_slip_range_and_plot(cli, tmp_path):
    plot = tmp_path / "curve.svg"
    out = cli(*BASE, "--sinkage", "0.02", "--slip-range", "0:0.8:5", "--plot", plot, "--json")
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    assert len(data["points"]) == 5 and all(KEYS <= set(p) for p in data["points"])
    assert all(p["sinkage_m"] == 0.02 for p in data["points"])
    assert plot.read_text().lstrip().startswith("<?xml") and "<svg" in plot.read_text()
    assert sorted(os.listdir(tmp_path)) == ["curve.svg"]


def test_wheel_table_and_soils(cli):
    out = cli(*BASE, "--load", "147", "--slip-range", "0:0.5:3")
    assert out.status == 0 and "DP [N]" in out.stdout
    soils = cli("soils")
    assert soils.status == 0 and "paper-table1" in soils.stdout and "heavy-clay-wes-25" in soils.stdout
    assert "paper-table1" in json.loads(cli("soils", "--json").stdout)


@pytest.mark.parametrize("args, fragment", [
    (["--radius", "0"], "radius"), (["--width", "-1"], "width"), (["--sinkage", "0.15"], "sinkage"),
    (["--sinkage", "-0.01"], "sinkage"), (["--slip", "1.2"], "slip"), (["--soil", "nope"], "known soils"),
    (["--slip", "nan"], "not a finite number"), (["--load", "nan"], "not a finite number"),
    (["--slip-range", "0.5:0.1:4"], "START < STOP"), (["--load", "1e7"], "cannot carry"),
])
def test_wheel_bad_input(cli, tmp_path, args, fragment):
    argv = list(BASE)
    for flag, value in zip(args[::2], args[1::2]):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    if "--load" not in argv and "--sinkage" not in argv:
        argv += ["--load", "100"]
    out = cli(*argv)
    assert out.status == 2, (out.stdout, out.stderr)
    assert len(out.stderr.strip().splitlines()) == 1 and fragment in out.stderr, out.stderr
    assert "Traceback" not in out.stderr


def test_wheel_bad_toml(cli, tmp_path):
    bad = tmp_path / "soil.toml"
    bad.write_text("[soil]\nn = 1\n")
    out = cli("wheel", "--soil", bad, "--radius", "0.15", "--width", "0.1", "--load", "100")
    assert out.status == 2 and "missing" in out.stderr

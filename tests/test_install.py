"""A plain ``pip install .`` works from any folder: package data, shipped rovers by name, report and study juno."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli_subprocess


def test_the_suite_tests_the_installed_package_not_the_checkout():
    import os

    import rover_pin

    if os.environ.get("ROVER_PIN_TEST_CHECKOUT") == "1":
        pytest.skip("ROVER_PIN_TEST_CHECKOUT=1: running against the checkout on purpose")
    assert Path(rover_pin.__file__).resolve().parent != ROOT / "rover_pin"  # (a venv may sit inside the checkout)
    assert "site-packages" in Path(rover_pin.__file__).resolve().parts


def test_shipped_urdfs_are_package_data():
    import rover_pin
    from rover_pin.shipped import SHIPPED_ROVERS, shipped_urdf

    package = Path(rover_pin.__file__).resolve().parent
    for name in SHIPPED_ROVERS:
        path = shipped_urdf(name)
        assert path.is_file(), name
        assert package in path.resolve().parents


def test_rovers_lists_mass_wheels_and_source_from_an_empty_folder():
    out = run_cli_subprocess("rovers", "--json")
    assert out.status == 0, out.stderr
    listing = {r["name"]: r for r in json.loads(out.stdout)}
    assert set(listing) == {"rover2d", "juno", "juno_b", "rocker_bogie"}
    assert listing["rocker_bogie"]["wheels"] == 6
    # rover2d: 24 kg body + 2 x 3 kg wheels; Juno: 317.5 kg bare + 111.4 kg payload (juno.md)
    assert listing["rover2d"]["total_mass_kg"] == pytest.approx(30.0, rel=1e-12)
    assert listing["juno"]["total_mass_kg"] == pytest.approx(317.5 + 111.4, rel=1e-9)
    assert listing["rover2d"]["wheels"] == 2 and listing["juno"]["wheels"] == 4
    assert all(r["source"] for r in listing.values())


def test_analyze_by_name_matches_the_file_and_a_path_wins(tmp_path):
    by_name = run_cli_subprocess("analyze", "juno", "--json")
    assert by_name.status == 0, by_name.stderr
    by_path = run_cli_subprocess("analyze", ROOT / "urdf" / "juno.urdf", "--json")
    a, b = json.loads(by_name.stdout), json.loads(by_path.stdout)
    assert a["urdf_sha256"] == b["urdf_sha256"]
    front = sum(w["normal_N"] for w in a["wheels"][:2])
    rear = sum(w["normal_N"] for w in a["wheels"][2:])
    assert front - rear == pytest.approx(1571.6, abs=0.05)  # the paper's configuration A
    # A file called "juno" in the working folder wins over the shipped name.
    (tmp_path / "juno").write_text((ROOT / "urdf" / "rover2d.urdf").read_text())
    local = run_cli_subprocess("analyze", "juno", "--json", cwd=tmp_path)
    assert local.status == 0, local.stderr
    assert json.loads(local.stdout)["rover"] == "rover2d"


def test_unknown_rover_name_lists_the_shipped_ones():
    out = run_cli_subprocess("analyze", "curiosity")
    assert out.status == 2
    assert "rover2d, juno, juno_b" in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_study_juno_runs_from_an_empty_folder(tmp_path):
    study = run_cli_subprocess("study", "juno", "--json", "--out", "juno", cwd=tmp_path)
    assert study.status == 0, study.stderr
    configs = {c["name"]: c for c in json.loads(study.stdout)["configurations"]}
    assert configs["A"]["normal_difference_N"] == pytest.approx(1571.6, abs=0.05)
    assert configs["B"]["normal_difference_N"] == pytest.approx(-812.3, abs=0.05)
    assert (tmp_path / "juno" / "juno.json").is_file()
    # the report runs from an empty folder in tests/test_studies.py::test_report_writes_a_self_contained_html

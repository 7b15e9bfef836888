"""Issue 25's 'every kind of rover': each kind of published rover the tests write (a CAD skid-steer, a rocker-bogie
with a differential and its CAD export along +y, a three-bogie walking rover whose walking and deployment joints
carry transmissions, a -y-forward rover whose wheels turn about URDF x, a rover with two independent rockers, a
four-wheeler with steering joints) analyses in `analyze`, `analyze --3d` and `stability` with its joint roles
printed, given the options a user reads off the messages. Each analysis's wheel loads balance the weight (hand
statics: sum of normal loads = m g cos s on a plane, here flat)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ROOT, run_cli


def _kinds(folder: Path) -> dict:
    from tests.rocker_bogie import rocker_bogie_urdf, steered_four_wheeler_urdf, wheel_stl
    from tests.test_joint_roles import walking_rover
    from tests.test_unilateral import rigid_four_wheeler
    from tests.test_urdf_reading import _turned_urdf

    texts = {
        "cad skid-steer": (rigid_four_wheeler(), []),
        "rocker-bogie with a differential": (rocker_bogie_urdf(), []),
        "rocker-bogie CAD export along +y": (rocker_bogie_urdf(cad=True, forward="+y"), ["--forward", "+y"]),
        "three-bogie walker with transmissions": (walking_rover(), []),
        "-y forward, wheels about URDF x": (_turned_urdf((ROOT / "urdf" / "juno.urdf").read_text(), -np.pi / 2),
                                            ["--forward", "-y"]),
        "two independent rockers": (rocker_bogie_urdf(differential=False),
                                    ["--differential", "left_rocker_joint,right_rocker_joint"]),
        "four-wheeler with steering joints": (steered_four_wheeler_urdf(), []),
    }
    wheel_stl(folder / "wheel.stl")  # the CAD export's wheel mesh (a binary STL) beside its URDF
    out = {}
    for k, (name, (text, options)) in enumerate(texts.items()):
        path = folder / f"kind{k}.urdf"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        out[name] = (path, options)
    return out


@pytest.mark.parametrize("kind", ["cad skid-steer", "rocker-bogie with a differential",
                                  "rocker-bogie CAD export along +y", "three-bogie walker with transmissions",
                                  "-y forward, wheels about URDF x", "two independent rockers",
                                  "four-wheeler with steering joints"])
def test_every_kind_analyses_in_the_plane_in_3d_and_in_stability(tmp_path, kind):
    path, options = _kinds(tmp_path)[kind]
    if kind == "two independent rockers":  # refused first, with the fix in the message
        refused = run_cli("analyze", path)
        assert refused.status == 2 and "--differential" in refused.stderr
    for extra in ([], ["--3d"]):
        table = run_cli("analyze", path, *options, *extra)
        assert table.status == 0, (kind, extra, table.stderr)
        assert "joints: " in table.stdout
        data = json.loads(run_cli("analyze", path, *options, *extra, "--json").stdout)
        assert set(data["joint_roles"]) >= {"wheels", "steering", "held", "passive", "coupled"}
        mass = data.get("total_mass_kg")
        if mass is not None:
            assert sum(w["normal_N"] for w in data["wheels"]) == pytest.approx(mass * 9.81, rel=1e-8)
    envelope = run_cli("stability", path, *options, "--headings", "0:90:3")
    assert envelope.status == 0, (kind, envelope.stderr)
    assert "joints: " in envelope.stdout

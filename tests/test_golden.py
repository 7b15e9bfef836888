"""The numbers main gave before the one-geometry redesign (issue 24), field for field, to 1e-9 relative (with an
absolute floor of 1e-9 of the largest wheel load for forces): the floating point of a KKT solve whose condition
number is 1e3-1e4, across BLAS kernels, not one machine's last bits (issue 37; ``golden_cases.TOLERANCE``). ``tools/gen_golden.py``
recorded them on 3179b97; the cases are in ``tests/golden_cases.py``.

Two amendments where rounding, not physics, made the record, and one where physics did:
* A 3-D force that is zero by symmetry is compared with 1e-10 of the largest normal load, not with 1e-12 N. The
  settle with finite-difference Jacobians left Juno's lateral reactions on an extruded profile at 4e-10 N (of 1338 N
  loads); the exact Jacobian leaves 1e-10 N, of the other sign.
* Where mirror-image wheels tie (to 1e-9) for the largest friction ratio or the smallest load, the indicator names
  the first of them in the rover's wheel order (and lists them all); the record had named whichever rounding made
  larger. Four records were amended so, from their own per-wheel numbers (rear_right -> rear_left on Juno,
  right_front -> left_front on the rocker-bogie). The stability envelope follows the same rule since issue 37 (the
  front wheels of Juno tie at headings 0 and 360, and OpenBLAS's kernels chose either): front_right -> front_left.
* rocker_bogie_3d_heightmap was recorded again (its own fields, the new values) when the rest pose began to move
  the differential's follower rocker with its leader (README, erratum "rest poses with a differential"): its numbers
  moved by up to 1e-6 relative, the right rocker from 0 to minus the left one's angle.

This is a regression fence, not a physics check: the physics is checked against hand statics, closed forms and
finite differences elsewhere. It makes sure that moving the code moved no number.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from .golden_cases import TOLERANCE, cases, differences, load_scale_N, substitute, write_terrain_files

GOLDEN = json.loads((Path(__file__).parent / "data" / "golden.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def terrain_files(tmp_path_factory):
    return write_terrain_files(tmp_path_factory.mktemp("golden"))


def test_every_case_has_a_recorded_answer():
    assert sorted(GOLDEN) == sorted(name for name, _, _ in cases())


@pytest.mark.parametrize("name,kind,argv", cases(), ids=[c[0] for c in cases()])
def test_the_numbers_are_those_recorded_before_the_redesign(cli, terrain_files, name, kind, argv):
    out = cli(*substitute(argv, terrain_files), "--json")
    assert out.status == 0, out.stderr
    recorded = GOLDEN[name]["json"]
    force_atol_N = TOLERANCE[kind] * load_scale_N(recorded)
    found = differences(recorded, json.loads(out.stdout), rtol=TOLERANCE[kind], force_atol_N=force_atol_N)
    assert not found, f"{name}: " + "; ".join(found[:10])


def test_the_comparison_sees_a_change_beyond_the_tolerance():
    recorded = GOLDEN["juno_accel"]["json"]
    moved = json.loads(json.dumps(recorded))
    moved["wheels"][0]["normal_N"] *= 1 + 1e-7
    assert differences(recorded, moved, rtol=TOLERANCE["planar"])
    moved["wheels"][0]["normal_N"] = recorded["wheels"][0]["normal_N"] * (1 + 1e-11)
    assert not differences(recorded, moved, rtol=TOLERANCE["planar"])

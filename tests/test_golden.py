"""The numbers main gave before the one-geometry redesign (issue 24), field for field: planar analyses to 1e-12
and 3-D ones to 1e-10 (relative, with 1e-12 N absolute for reactions that are zero). ``tools/gen_golden.py``
recorded them on 3179b97; the cases are in ``tests/golden_cases.py``.

This is a regression fence, not a physics check: the physics is checked against hand statics, closed forms and
finite differences elsewhere. It makes sure that moving the code moved no number.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from .golden_cases import TOLERANCE, cases, differences, substitute, write_terrain_files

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
    found = differences(GOLDEN[name]["json"], json.loads(out.stdout), rtol=TOLERANCE[kind])
    assert not found, f"{name}: " + "; ".join(found[:10])


def test_the_comparison_sees_a_change_beyond_the_tolerance():
    recorded = GOLDEN["juno_accel"]["json"]
    moved = json.loads(json.dumps(recorded))
    moved["wheels"][0]["normal_N"] *= 1 + 1e-11
    assert differences(recorded, moved, rtol=TOLERANCE["planar"])
    assert not differences(recorded, moved, rtol=TOLERANCE["spatial"])

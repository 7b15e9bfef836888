"""Record the golden answers of ``tests/golden_cases.py`` from this checkout's code into ``tests/data/golden.json``.

Run it only on a main whose numbers are the reference (it was run on 3179b97, before the one-geometry redesign):

    python tools/gen_golden.py
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rover_pin.cli import main  # noqa: E402
from tests.golden_cases import cases, substitute, write_terrain_files  # noqa: E402


def main_() -> None:
    out = {}
    with tempfile.TemporaryDirectory() as folder:
        files = write_terrain_files(Path(folder))
        for name, kind, argv in cases():
            buffer = io.StringIO()
            with contextlib.redirect_stdout(buffer):
                status = main([*substitute(argv, files), "--json"])
            if status != 0:
                raise SystemExit(f"{name}: exit {status}")
            out[name] = {"kind": kind, "argv": argv, "json": json.loads(buffer.getvalue())}
    target = ROOT / "tests" / "data" / "golden.json"
    target.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"{len(out)} golden cases written to {target.relative_to(ROOT)}")


if __name__ == "__main__":
    main_()

"""Long fuzz runs of the command line: the cases of tests/test_fuzz_cli.py, unseeded, as many as you ask.

Usage: python tools/fuzz_cli.py [--examples N]   (default 3000; CI runs 300 seeded ones in the test suite)

Runs pytest on tests/test_fuzz_cli.py against the installed rover-pin. Hypothesis prints the smallest failing case
of each kind it finds. The last line is ``fuzz_examples N failed_kinds K``.
"""

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_TOTAL = 300  # the examples of the test module at scale 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=3000, help="examples in all (default 3000)")
    args = parser.parse_args(argv)
    env = dict(os.environ, ROVER_PIN_FUZZ_SCALE=str(args.examples / DEFAULT_TOTAL), ROVER_PIN_FUZZ_RANDOM="1")
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--import-mode=importlib",
                           str(ROOT / "tests" / "test_fuzz_cli.py")], cwd=ROOT.parent, env=env, text=True,
                          capture_output=True)
    print(proc.stdout[-20000:], proc.stderr[-2000:], sep="\n")
    failed = re.search(r"(\d+) failed", proc.stdout)
    print(f"fuzz_examples {args.examples} failed_kinds {int(failed.group(1)) if failed else 0}")
    return proc.returncode


if __name__ == "__main__":
    raise SystemExit(main())

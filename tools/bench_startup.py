"""Start-up time of ``rover-pin analyze juno`` as a whole process, against ``python -c "import pinocchio"``.

Both run as fresh processes from an empty folder (so that the installed rover-pin is measured), best of 7 each,
in the same run. The target is a ratio within 2.5. The last line is ``startup_ratio N``.
"""

import subprocess
import sys
import tempfile
import time

REPEATS = 7


def best_seconds(argv, cwd) -> float:
    best = float("inf")
    for _ in range(REPEATS):
        start = time.perf_counter()
        subprocess.run(argv, cwd=cwd, check=True, stdout=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - start)
    return best


def main():
    with tempfile.TemporaryDirectory() as empty:
        reference = best_seconds([sys.executable, "-c", "import pinocchio"], empty)
        analyze = best_seconds([sys.executable, "-m", "rover_pin", "analyze", "juno"], empty)
    print(f"python -c 'import pinocchio': {reference:.3f} s; rover-pin analyze juno: {analyze:.3f} s "
          f"(best of {REPEATS})")
    print(f"startup_ratio {analyze / reference:.2f}")


if __name__ == "__main__":
    main()

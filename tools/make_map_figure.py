"""Draw the README's traversability map (docs/map.png): Juno on a synthetic site made here (seeded), 8 headings,
mu = 0.6, through the ``rover-pin map`` command line.

    python tools/make_map_figure.py [--out docs/map.png]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def site(path: Path) -> None:
    """120 m x 90 m at 1 m: swells, a few craters with raised rims, and a scarp across the north-east."""
    x, y = np.arange(0.0, 120.0, 1.0), np.arange(0.0, 90.0, 1.0)
    X, Y = np.meshgrid(x, y)
    z = 1.2 * np.sin(X / 17.0) + 0.8 * np.cos(Y / 13.0) + 0.04 * X
    rng = np.random.default_rng(3)
    for cx, cy, r in zip(rng.uniform(10, 110, 7), rng.uniform(10, 80, 7), rng.uniform(3, 9, 7)):
        d2 = ((X - cx) ** 2 + (Y - cy) ** 2) / r**2
        z -= 0.5 * r * np.exp(-d2) * (1 - d2)
    z += 3.0 / (1.0 + np.exp(-(X + Y - 165.0) / 1.2))
    np.savez(path, x_m=x, y_m=y, z_m=z)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "map.png"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        dem = Path(folder) / "site.npz"
        site(dem)
        subprocess.run([sys.executable, "-m", "rover_pin", "map", "juno", "--heightmap", str(dem), "--headings",
                        "8", "--mu", "0.6", "--jobs", "2", "--plot", args.out], check=True)


if __name__ == "__main__":
    main()

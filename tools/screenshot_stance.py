"""Make the README's three-wheel stance figure: Juno on a small heightmap with a 12 cm mound under its front-right
wheel, shown by 'rover-pin view --3d' (the rover rests on three wheels; the fourth is lifted, drawn grey with its
gap, and named with the gap in the legend), rendered in headless Chromium and saved as docs/stance.png, refused
if the legend overlay covers the rover. Needs chromium, chromedriver and selenium.

Usage: python tools/screenshot_stance.py [OUT.png]
"""

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rover_pin.io import atomic_write_bytes
from rover_pin.viz.browser import legend_overlap_px, open_page, screenshot_stats

ROOT = Path(__file__).resolve().parent.parent


def mound(path: Path) -> None:
    """A flat 6 m x 6 m patch at 5 cm spacing with a 12 cm Gaussian mound (sigma 0.3 m) under Juno's front-right
    wheel (x = 0.40 m, y = -0.70 m with the chassis origin at 0, heading 0): the camera's side."""
    x = np.arange(-3.0, 3.0001, 0.05)
    X, Y = np.meshgrid(x, x)
    z = 0.12 * np.exp(-((X - 0.40) ** 2 + (Y + 0.70) ** 2) / (2 * 0.3**2))
    np.savez(path, x_m=x, y_m=x, z_m=z)


def main(out: Path) -> None:
    with tempfile.TemporaryDirectory() as folder:
        terrain, page = Path(folder) / "mound.npz", Path(folder) / "stance.html"
        mound(terrain)
        cli = [sys.executable, "-m", "rover_pin"]
        analysis = json.loads(subprocess.run([*cli, "analyze", "juno", "--3d", "--heightmap", str(terrain), "--json"],
                                             check=True, capture_output=True, text=True).stdout)
        subprocess.run([*cli, "view", "juno", "--3d", "--heightmap", str(terrain), "--html", str(page)], check=True,
                       capture_output=True)
        driver = open_page(page.resolve().as_uri(), settle_s=4.0)
        try:
            driver.set_window_size(1200, 900)
            time.sleep(1.0)  # view's own camera: it frames the rover from its right (the lifted wheel's) side
            overlap = legend_overlap_px(driver, "world", "rover")
            if overlap:
                raise SystemExit(f"the legend covers {overlap:.0f} px^2 of the rover: not saved")
            png = driver.get_screenshot_as_png()
        finally:
            driver.quit()
    atomic_write_bytes(out, png)
    lifted = [(w["joint"], w["gap_m"]) for w in analysis["wheels"] if not w["in_contact"]]
    stats = screenshot_stats(png)
    print(f"stance {analysis['stance']}, lifted {lifted}")
    print(f"wrote {out} ({stats['colours']} colours)")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "stance.png")

"""Make the README's playback screenshot: simulate rover2d (the paper's manoeuvre), export the playback HTML,
render it in headless Chromium at t = 7 s, and save docs/playback.png (refused if the legend overlay covers the
rover). Needs chromium, chromedriver, selenium.

Usage: python tools/screenshot_playback.py [OUT.png]
"""

import subprocess
import sys
import tempfile
from pathlib import Path

from rover_pin.io import atomic_write_bytes
from rover_pin.viz.browser import legend_overlap_px, open_page, screenshot_stats, seek

ROOT = Path(__file__).resolve().parent.parent


def main(out: Path) -> None:
    with tempfile.TemporaryDirectory() as folder:
        run, page = Path(folder) / "run.npz", Path(folder) / "playback.html"
        cli = [sys.executable, "-m", "rover_pin"]
        subprocess.run([*cli, "simulate", str(ROOT / "urdf" / "rover2d.urdf"), "--soil", "paper-table1", "--out",
                        str(run)], check=True, capture_output=True)
        subprocess.run([*cli, "playback", str(run), "--html", str(page)], check=True, capture_output=True)
        driver = open_page(page.resolve().as_uri())
        try:
            seek(driver, 7.0)
            overlap = legend_overlap_px(driver, "world", "rover")
            if overlap:
                raise SystemExit(f"the legend covers {overlap:.0f} px^2 of the rover: not saved")
            png = driver.get_screenshot_as_png()
        finally:
            driver.quit()
    atomic_write_bytes(out, png)
    stats = screenshot_stats(png)
    print(f"wrote {out} ({stats['colours']} colours)")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "playback.png")

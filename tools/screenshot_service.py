"""Make the README's screenshot of the design page: start 'rover-pin serve' on a temporary store, load the page in
headless Chromium (Juno at 0.3 m/s^2 on a 10 deg slope, with its Meshcat scene), and save docs/service.png (refused
if the scene's legend overlay covers the rover). Needs chromium, chromedriver,
selenium and the serve extra.

Usage: python tools/screenshot_service.py [OUT.png]
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rover_pin.io import atomic_write_bytes
from rover_pin.viz.browser import chrome_driver, legend_overlap_px, screenshot_stats

ROOT = Path(__file__).resolve().parent.parent


def main(out: Path) -> None:
    with tempfile.TemporaryDirectory() as folder:
        proc = subprocess.Popen([sys.executable, "-m", "rover_pin", "serve", "--data", folder, "--port", "8871"],
                                stdout=subprocess.PIPE, text=True)
        url = proc.stdout.readline().split(" serving on ")[1].split()[0]
        try:
            driver = chrome_driver()
            try:
                driver.set_window_size(1250, 1800)
                for _ in range(100):
                    try:
                        driver.get(url)
                        break
                    except Exception:  # noqa: BLE001 - the server may still be starting
                        time.sleep(0.2)
                time.sleep(1.5)
                driver.execute_script("const s = document.getElementById('slope'); s.value = 10; "
                                      "s.dispatchEvent(new Event('input'));")
                for _ in range(100):  # the scene loads with the page (a Meshcat server starts), then follows
                    if driver.execute_script("const w = document.getElementById('view').contentWindow; "
                                             "return !!(w && w.viewer) && window.sceneMs !== undefined;"):
                        break
                    time.sleep(0.2)
                time.sleep(1.0)
                driver.switch_to.frame(driver.find_element("id", "view"))
                overlap = legend_overlap_px(driver, "world", "rover")
                driver.switch_to.default_content()
                if overlap:
                    raise SystemExit(f"the scene's legend covers {overlap:.0f} px^2 of the rover: not saved")
                png = driver.get_screenshot_as_png()
            finally:
                driver.quit()
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    atomic_write_bytes(out, png)
    print(f"wrote {out} ({screenshot_stats(png)['colours']} colours)")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "service.png")

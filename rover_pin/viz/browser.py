"""Headless Chromium (Debian's chromium + chromedriver, through selenium) for page checks and screenshots.

Used by the real-browser tests and ``tools/screenshot_playback.py``. Chromium runs with the flags a closed
network needs (no background networking, no component updates) and software WebGL (SwiftShader): no display.
"""

from __future__ import annotations

import shutil
import time

FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--allow-file-access-from-files", "--window-size=1200,800")


def chromium_paths() -> tuple[str | None, str | None]:
    return (shutil.which("chromium") or shutil.which("chromium-browser"), shutil.which("chromedriver"))


def chrome_driver():
    """A selenium driver of headless Chromium with :data:`FLAGS` (the caller quits it)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    binary, driver_path = chromium_paths()
    options = Options()
    for flag in FLAGS:
        options.add_argument(flag)
    options.binary_location = binary
    return webdriver.Chrome(service=Service(driver_path), options=options)


def open_page(url: str, settle_s: float = 3.0):
    """A selenium driver with ``url`` loaded and Meshcat's ``viewer`` ready."""
    driver = chrome_driver()
    driver.get(url)
    deadline = time.time() + 60
    while time.time() < deadline:
        if driver.execute_script("return typeof viewer !== 'undefined' && viewer.scene_tree !== undefined"):
            break
        time.sleep(0.2)
    time.sleep(settle_s)
    return driver


def scene_children(driver, *path) -> list[str]:
    """Names of the children of a Meshcat scene node (path below the 'meshcat' root)."""
    script = ("var n = viewer.scene_tree.find(arguments[0]); "
              "return n ? Object.keys(n.children) : null;")
    return driver.execute_script(script, ["meshcat", *path]) or []


def animation_info(driver) -> dict:
    return driver.execute_script("var a = viewer.animator; return {duration: a.duration, "
                                 "actions: a.actions.length};")


def seek(driver, time_s: float) -> None:
    # actions loaded with play=False are not active: activate (play, pause), then seek
    driver.execute_script("var a = viewer.animator; a.play(); a.pause(); a.seek(arguments[0]);", time_s)
    time.sleep(1.0)


def screenshot_stats(png_bytes: bytes) -> dict:
    """Colour statistics of a screenshot: a blank canvas has almost no distinct colours and no variance."""
    import io

    import numpy as np
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png_bytes)).convert("RGB")).astype(float)
    return {"std": float(image.std()), "colours": int(len(np.unique(image.reshape(-1, 3), axis=0)))}


_BOX = """
var scene = viewer.scene; scene.updateMatrixWorld(true);
var cam = viewer.camera; cam.updateMatrixWorld(true); cam.updateProjectionMatrix();
var node = viewer.scene_tree.find(arguments[0]);
if (!node) { return null; }
var obj = node.object; var V = obj.position.constructor;
var xs = [], ys = [];
obj.traverse(function (o) {
  if (!o.geometry) { return; }
  o.geometry.computeBoundingBox(); var b = o.geometry.boundingBox;
  for (var i = 0; i < 8; i++) {
    var v = new V(i & 1 ? b.max.x : b.min.x, i & 2 ? b.max.y : b.min.y, i & 4 ? b.max.z : b.min.z);
    v.applyMatrix4(o.matrixWorld); v.project(cam); xs.push(v.x); ys.push(v.y);
  }
});
return xs.length ? [Math.min.apply(null, xs), Math.max.apply(null, xs), Math.min.apply(null, ys),
                    Math.max.apply(null, ys)] : null;
"""


def projected_box(driver, *path) -> list[float] | None:
    """[x_min, x_max, y_min, y_max] of a scene node's geometry projected by the viewer's camera, in normalised
    device coordinates (the canvas spans -1..1 both ways); None without the node or its geometry."""
    return driver.execute_script(_BOX, ["meshcat", *path])


_LEGEND_AND_CANVAS = """
var b = document.getElementById(arguments[0]);
var c = viewer.renderer ? viewer.renderer.domElement.getBoundingClientRect()
                        : {left: 0, top: 0, width: window.innerWidth, height: window.innerHeight};
if (!b) { return null; }
var r = b.getBoundingClientRect();
return [[r.left, r.right, r.top, r.bottom], [c.left, c.top, c.width, c.height]];
"""


def legend_overlap_px(driver, *path) -> float | None:
    """The area [px^2] where a page's legend overlay (:data:`.scene.LEGEND_ID`) covers the bounding box of a scene
    node's geometry projected on the canvas (``path`` below the 'meshcat' root: ``"world", "rover"``); 0 when the
    legend leaves it clear, None without the overlay or the node."""
    from .scene import LEGEND_ID

    found = driver.execute_script(_LEGEND_AND_CANVAS, LEGEND_ID)
    box = projected_box(driver, *path)
    if found is None or box is None:
        return None
    (left, right, top, bottom), (c_left, c_top, width, height) = found
    x0, x1 = (c_left + (box[0] + 1) / 2 * width, c_left + (box[1] + 1) / 2 * width)
    y0, y1 = (c_top + (1 - box[3]) / 2 * height, c_top + (1 - box[2]) / 2 * height)  # NDC y is up, pixels down
    return max(0.0, min(right, x1) - max(left, x0)) * max(0.0, min(bottom, y1) - max(top, y0))

"""Meshcat scenes in a real browser (Debian's headless Chromium through selenium), and the viz CLIs' bad input.

The browser tests fail on an empty scene (they look for the rover's links, the terrain and the force arrows) and on
a blank canvas (a screenshot with almost no colours). The screenshot is kept in test-artifacts/.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from rover_pin.viz.browser import (animation_info, chromium_paths, legend_overlap_px, open_page, projected_box,
                                  scene_children, screenshot_stats, seek)
from tests.conftest import ROOT, URDF_DIR

ARTIFACTS = ROOT / "test-artifacts"


def _browser_or_skip():
    binary, driver = chromium_paths()
    try:
        import selenium  # noqa: F401
    except ImportError:
        binary = None
    if not (binary and driver):
        if os.environ.get("CI"):
            pytest.fail("CI must install chromium, chromium-driver and selenium (.ci/run does)")
        pytest.skip("chromium, chromedriver or selenium missing")


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("viz")
    run = folder / "run.npz"
    subprocess.run([sys.executable, "-m", "rover_pin", "simulate", str(URDF_DIR / "rover2d.urdf"), "--soil",
                    "paper-table1", "--duration", "5", "--out", str(run)], check=True, capture_output=True)
    return run


def _check_canvas(driver, name):
    png = driver.get_screenshot_as_png()
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / name).write_bytes(png)
    stats = screenshot_stats(png)
    assert stats["colours"] > 200 and stats["std"] > 10, f"blank canvas? {stats}"
    return stats


def test_playback_html_in_a_real_browser(run_file, tmp_path):
    _browser_or_skip()
    page = tmp_path / "playback.html"
    out = subprocess.run([sys.executable, "-m", "rover_pin", "playback", str(run_file), "--html", str(page)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "http" not in out.stdout and out.stdout.startswith("wrote ")  # a file is written: no server URL
    assert "<script" in page.read_text() and "http://" not in re.sub(r"<script.*?</script>", "", page.read_text(),
                                                                          flags=re.S)
    driver = open_page(page.resolve().as_uri())
    try:
        assert set(scene_children(driver, "world", "rover")) == {"chassis", "front_wheel", "rear_wheel"}
        assert scene_children(driver, "world", "terrain") is not None
        assert set(scene_children(driver, "world", "forces")) == {"front_wheel_joint", "rear_wheel_joint"}
        info = animation_info(driver)
        assert info["duration"] == pytest.approx(5.0, abs=0.1) and info["actions"] > 10
        before = _check_canvas(driver, "playback_t0.png")
        seek(driver, 4.0)
        after = _check_canvas(driver, "playback_t4.png")
        assert before != after  # the animation moved the rover
        _assert_framed(driver, (0.0, 2.5, 5.0))
    finally:
        driver.quit()


def test_live_view_server_page_and_clean_shutdown(tmp_path):
    _browser_or_skip()
    proc = subprocess.Popen([sys.executable, "-m", "rover_pin", "view", str(URDF_DIR / "juno.urdf"), "--accel", "0.2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    url = None
    try:
        deadline = time.time() + 60
        while time.time() < deadline and url is None:
            line = proc.stdout.readline()
            match = re.search(r"Meshcat scene at (http://127\.0\.0\.1:\d+/static/)", line)
            url = match.group(1) if match else None
        assert url, "view did not print its URL"
        driver = open_page(url)
        try:
            assert {"chassis", "front_left_wheel", "rear_right_wheel", "payload"} <= set(
                scene_children(driver, "world", "rover"))
            assert len(scene_children(driver, "world", "contacts")) == 4
            _check_canvas(driver, "view_juno.png")
        finally:
            driver.quit()
        port = int(url.split(":")[2].split("/")[0])
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
        import socket

        with socket.socket() as s:  # the Meshcat server went down with it: no orphan holds the port
            assert s.connect_ex(("127.0.0.1", port)) != 0
    finally:
        if proc.poll() is None:
            proc.kill()


def test_view_3d_html_in_a_real_browser(tmp_path):
    """The 3-D scene: the terrain surface, the rover in its settled pose, three arrows per wheel."""
    _browser_or_skip()
    page = tmp_path / "view3d.html"
    out = subprocess.run([sys.executable, "-m", "rover_pin", "view", "juno", "--3d", "--slope", "10", "--heading",
                          "90", "--html", str(page)], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    driver = open_page(page.resolve().as_uri())
    try:
        assert "chassis" in scene_children(driver, "world", "rover")
        assert scene_children(driver, "world", "terrain") is not None
        forces = scene_children(driver, "world", "forces")
        assert set(forces) == {"front_left_wheel_joint", "front_right_wheel_joint", "rear_left_wheel_joint",
                               "rear_right_wheel_joint"}
        for joint in forces:
            assert set(scene_children(driver, "world", "forces", joint)) == {"longitudinal", "lateral", "normal"}
        # the legend: an overlay fixed on the screen (it reads at any zoom), not a card in the scene
        assert "legend" not in scene_children(driver)
        legend = driver.execute_script("const b = document.getElementById('rover-pin-legend'); const r = "
                                       "b.getBoundingClientRect(); return [b.innerText, getComputedStyle(b).position,"
                                       " r.left, r.top, r.width > 150];")
        assert legend[1:] == ["fixed", 8, 8, True] and "heading 90 deg" in legend[0] and "arrow " in legend[0]
        # the camera frames the rover: inside the canvas, a quarter of its width at least
        x_min, x_max, y_min, y_max = projected_box(driver, "world", "rover")
        assert -1 < x_min < x_max < 1 and -1 < y_min < y_max < 1
        assert (x_max - x_min) / 2 >= 0.25, (x_min, x_max)
        assert legend_overlap_px(driver, "world", "rover") == 0.0  # the legend leaves the rover clear
        _check_canvas(driver, "view3d.png")
    finally:
        driver.quit()


def test_view_takes_the_next_free_port_when_the_default_is_taken():
    import meshcat

    first = meshcat.Visualizer()
    second = meshcat.Visualizer()
    try:
        assert first.url() != second.url() and "127.0.0.1" in second.url()
    finally:
        for vis in (first, second):
            vis.window.server_proc.kill()
            vis.window.server_proc.wait()


def test_playback_bad_input(cli, run_file, tmp_path):
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    other = tmp_path / "other.urdf"
    other.write_text((URDF_DIR / "rover2d.urdf").read_text().replace("24.0", "25.0", 1))
    cases = [([corrupt, "--html", tmp_path / "a.html"], "corrupt"),
             ([run_file, "--urdf", other, "--html", tmp_path / "b.html"], "another URDF"),
             ([run_file, "--html", tmp_path / "missing" / "c.html"], "does not exist")]
    for args, fragment in cases:
        result = cli("playback", *args)
        assert result.status == 2 and fragment in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
    assert not list(tmp_path.glob("*.html"))
    old = tmp_path / "old.npz"
    with np.load(run_file) as data:
        contents = {k: data[k] for k in data.files}
    contents["meta"] = np.array(str(contents["meta"]).replace('"format_version": 1', '"format_version": 0'))
    np.savez(old, **contents)
    result = cli("playback", old, "--html", tmp_path / "d.html")
    assert result.status == 2 and "format version 0" in result.stderr


def _assert_framed(driver, times) -> None:
    """At each time [s] the rover's projected bounding box is inside the canvas and spans 10 % of its width, and
    the page's legend is an overlay on the screen that leaves the rover clear."""
    assert "legend" not in scene_children(driver)  # not a card in the scene, drawn in perspective
    for t in times:
        seek(driver, t)
        x_min, x_max, y_min, y_max = projected_box(driver, "world", "rover")
        assert -1 < x_min < x_max < 1 and -1 < y_min < y_max < 1, (t, x_min, x_max, y_min, y_max)
        assert (x_max - x_min) / 2 >= 0.10, (t, x_max - x_min)
        assert legend_overlap_px(driver, "world", "rover") == 0.0, t


def test_playback_3d_keeps_the_rover_framed(tmp_path):
    _browser_or_skip()
    run, page = tmp_path / "run3d.npz", tmp_path / "playback3d.html"
    subprocess.run([sys.executable, "-m", "rover_pin", "simulate", "juno", "--3d", "--soil", "dry-sand", "--slope", "10",
                    "--heading", "60", "--wheel-speed", "1", "--duration", "4", "--out", str(run)], check=True,
                   capture_output=True, cwd=tmp_path)
    out = subprocess.run([sys.executable, "-m", "rover_pin", "playback", str(run), "--html", str(page)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    driver = open_page(page.resolve().as_uri())
    try:
        _assert_framed(driver, (0.0, 2.0, 4.0))
    finally:
        driver.quit()


def _mesh_rover(tmp_path, filename: str):
    text = (URDF_DIR / "rover2d.urdf").read_text()
    visual = f'<visual><geometry><mesh filename="{filename}" scale="0.5 0.5 0.5"/></geometry></visual><collision'
    path = tmp_path / "mesh_rover.urdf"
    path.write_text(text.replace("<collision", visual, 1))  # a second visual of the chassis, a mesh
    return path


def test_example_robot_data_meshes_resolve_from_the_share_folder(tmp_path):
    from rover_pin.meshes import resolve_mesh, share_folders

    name = "package://example-robot-data/robots/solo_description/meshes/obj/with_foot/solo_body.obj"
    found = resolve_mesh(name, None, None)
    assert found is not None and found.is_file() and any(str(found).startswith(str(s)) for s in share_folders())


def test_a_missing_mesh_is_reported_once(cli, tmp_path):
    urdf = _mesh_rover(tmp_path, "package://no_such_package/meshes/body.stl")
    result = cli("view", urdf, "--html", tmp_path / "v.html")
    assert result.status == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if "not found" in line]
    assert len(warnings) == 1 and "package://no_such_package/meshes/body.stl" in warnings[0]
    assert "--package-dir" in warnings[0]
    folder = tmp_path / "pkg" / "no_such_package" / "meshes"
    folder.mkdir(parents=True)
    import trimesh

    trimesh.creation.box((0.1, 0.1, 0.1)).export(folder / "body.stl")
    found = cli("view", urdf, "--package-dir", f"no_such_package={tmp_path / 'pkg' / 'no_such_package'}", "--html",
                tmp_path / "w.html")
    assert found.status == 0 and "not found" not in found.stderr


@pytest.mark.parametrize("spatial", [False, True], ids=["planar", "3d"])
def test_the_animated_arrows_have_the_lengths_of_the_forces(spatial):
    """The one playback builder on both roots: at every animation frame each force arrow's length is the force of
    the run's sample at or after the frame's time, times the legend's scale (the largest force drawn 0.5 m planar,
    0.6 m in 3-D), and its orientation a unit quaternion. An animation records a node's position and quaternion
    from its 4x4, so a length written into the 4x4 would be lost (every frame as long as the first) and would bend
    the quaternion: the 3-D playback did that before the two builders were one (erratum)."""
    from rover_pin.model import load_rover
    from rover_pin.predictive.drive import SpeedDrive
    from rover_pin.predictive.dynamics import PredictiveModel
    from rover_pin.predictive.dynamics3d import PredictiveModel3D
    from rover_pin.predictive.simulate import run_simulation
    from rover_pin.terrain import Plane
    from rover_pin.terramechanics import load_soil
    from rover_pin.viz.commands import scene_commands
    from rover_pin.viz.views import build_playback

    rover, soil, fps = load_rover("juno", spatial=spatial), load_soil("paper-table1"), 10.0
    surface = Plane(5.0)
    model = (PredictiveModel3D(rover, surface, soil, SpeedDrive(1.0), yaw_deg=90.0) if spatial
             else PredictiveModel(rover, surface, soil, SpeedDrive(1.0)))
    run = run_simulation(model, 2.0)
    commands = scene_commands(lambda vis: build_playback(vis, rover, surface, run, fps=fps, card=False))
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {entry["path"].split("/world/")[-1]: entry["clip"] for entry in animation["animations"]}
    net = run.traction_N - run.compaction_resistance_N
    parts = [net, run.lateral_N, run.normal_N] if spatial else [net, run.normal_N]
    largest = max(max(np.abs(p).max() for p in parts), 1.0)
    metres_per_N = (0.6 if spatial else 0.5) / largest
    names = ("longitudinal", "lateral", "normal") if spatial else ("tangential", "normal")
    frame_times = np.arange(run.t[0], run.t[-1] + 1e-9, 1.0 / fps)
    samples = np.minimum(np.searchsorted(run.t, frame_times), run.t.size - 1)
    for w, wheel in enumerate(rover.wheels):
        for name, part in zip(names, parts):
            tracks = {t["name"]: t["keys"] for t in clips[f"forces/{wheel.joint}/{name}"]["tracks"]}
            lengths = np.array([key["value"][2] for key in tracks[".scale"]])
            np.testing.assert_allclose(lengths, np.maximum(np.abs(part[samples, w]) * metres_per_N, 1e-6),
                                       rtol=1e-12, atol=1e-12)
            quaternions = np.array([key["value"] for key in tracks[".quaternion"]])
            np.testing.assert_allclose(np.linalg.norm(quaternions, axis=1), 1.0, rtol=0, atol=1e-12)
    assert np.ptp(run.normal_N[samples, 0]) > 0.0  # the loads do change over the run

"""What a new rover engineer hit on a first day with rover-pin (issue 37), one test per fault.

Each test failed on the main of issue 37's filing and states the behaviour a user expects: the service's relative
data folder, a clean stop that puts running jobs back in the queue, the address as the first line printed, steering
messages in degrees and within the URDF's limits, a notice for degree values that read like radians, and the
planar message that names the wheel that finds no ground.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import wait_in_page
from tests.proc_util import in_session, needs_proc, wait_until_gone

ROOT = Path(__file__).resolve().parent.parent


def _serve_in(cwd: Path, data: str, port: int = 0):
    """``rover-pin serve --data DATA`` started in ``cwd`` (its own session); (process, url, first line)."""
    import httpx

    proc = subprocess.Popen([sys.executable, "-m", "rover_pin", "serve", "--data", data, "--port", str(port),
                             "--workers", "1"], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    line = proc.stdout.readline()
    if " serving on " not in line:
        proc.kill()
        raise AssertionError(f"the first line is not the address: {line!r} {proc.stderr.read()!r}")
    url = line.split(" serving on ")[1].split()[0].rstrip("/")
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            httpx.get(url + "/rovers", timeout=2)
            return proc, url, line
        except httpx.HTTPError:
            time.sleep(0.3)
    proc.kill()
    raise AssertionError("the server did not come up")


def _stop(proc) -> int:
    proc.send_signal(signal.SIGTERM)
    status = proc.wait(timeout=60)
    proc.stdout.close()
    proc.stderr.close()
    return status


def _wait_job(url, job_id, timeout_s=180, until=("done", "failed", "cancelled")):
    import httpx

    deadline = time.time() + timeout_s
    while time.time() < deadline:
        state = httpx.get(f"{url}/jobs/{job_id}", timeout=10).json()
        if state["status"] in until:
            return state
        time.sleep(0.3)
    raise AssertionError(f"job {job_id} still {state['status']}")


@needs_proc
def test_the_readme_service_example_runs_jobs_with_a_relative_data_folder(tmp_path):
    """``rover-pin serve --data ./rp-data`` from the user's folder: a simulate job, a job on an uploaded rover and
    a map job on an uploaded DEM all finish, and their files are under ./rp-data."""
    import httpx

    work = tmp_path / "work"
    work.mkdir()
    proc, url, line = _serve_in(work, "./rp-data")
    try:
        assert str(work / "rp-data") in line  # the folder it uses, said absolute
        job = httpx.post(url + "/jobs", json={"command": "simulate", "rover": "rover2d", "soil": "paper-table1",
                                              "duration": 2}).json()
        rover = httpx.post(url + "/rovers", content=(ROOT / "urdf" / "rover2d.urdf").read_bytes(),
                           headers={"Content-Type": "application/xml"}).json()
        uploaded = httpx.post(url + "/jobs", json={"command": "simulate", "rover": rover["id"],
                                                   "soil": "paper-table1", "duration": 2}).json()
        x, y = np.arange(0.0, 4.0, 0.5), np.arange(0.0, 3.0, 0.5)
        buffer = io.BytesIO()
        np.savez(buffer, x_m=x, y_m=y, z_m=0.05 * np.sin(np.meshgrid(x, y)[0]))
        dem = httpx.post(url + "/heightmaps", content=buffer.getvalue(),
                         headers={"Content-Type": "application/x-npz"}).json()
        mapped = httpx.post(url + "/jobs", json={"command": "map", "rover": "juno", "heightmap": dem["id"],
                                                 "headings": 2, "step": 1.0}).json()
        for submitted in (job, uploaded, mapped):
            state = _wait_job(url, submitted["id"])
            assert state["status"] == "done", state["error"]
        assert (work / "rp-data" / "jobs" / job["id"] / "run.npz").is_file()
        assert (work / "rp-data" / "jobs" / mapped["id"] / "map.npz").is_file()
        # the map's tile cache (map.tiles beside map.npz, for a resume) is not among the job's files
        assert (work / "rp-data" / "jobs" / mapped["id"] / "map.tiles").is_dir()
        listed = _wait_job(url, mapped["id"])["files"]
        assert "map.npz" in listed and not any(".tiles" in name for name in listed)
    finally:
        assert _stop(proc) == 0


@needs_proc
def test_a_clean_stop_puts_the_running_job_back_in_the_queue_and_the_address_stays_first(tmp_path):
    """SIGTERM with a job running: the job goes back to the queue (as the README says), the restart runs it to the
    end, and the restart's first line is still its address."""
    import httpx

    proc, url, _ = _serve_in(tmp_path, str(tmp_path / "data"))
    sessions = [proc.pid]
    try:
        job = httpx.post(url + "/jobs", json={"command": "study", "kind": "montecarlo", "rover": "rover2d",
                                              "samples": 4, "duration": 13}).json()
        _wait_job(url, job["id"], 60, until=("running",))
    finally:
        assert _stop(proc) == 0
    proc, url, first = _serve_in(tmp_path, str(tmp_path / "data"))
    sessions.append(proc.pid)
    try:
        assert " serving on " in first
        state = httpx.get(f"{url}/jobs/{job['id']}").json()
        assert state["status"] in ("queued", "running"), state  # not "failed: interrupted"
        assert _wait_job(url, job["id"], 240)["status"] == "done"
    finally:
        assert _stop(proc) == 0
    left = wait_until_gone(lambda: [pid for sid in sessions for pid in in_session(sid)], 10)
    assert not left, f"processes left behind: {left}"


def test_steering_messages_speak_degrees_and_the_urdf_limits(cli, tmp_path):
    from tests.rocker_bogie import steered_four_wheeler_urdf

    urdf = tmp_path / "steered.urdf"
    urdf.write_text(steered_four_wheeler_urdf())  # steering limits ±1 rad = ±57.3 deg
    planar = cli("analyze", urdf, "--steer", "fl_steer_joint=0.3")
    assert planar.status == 2
    assert "--steer 'fl_steer_joint=0.3': needs --3d" in planar.stderr and "{" not in planar.stderr
    beyond = cli("analyze", urdf, "--3d", "--steer", "fl_steer_joint=700")
    assert beyond.status == 2 and len(beyond.stderr.strip().splitlines()) == 1
    assert "fl_steer_joint=700" in beyond.stderr and "-57.2958 to 57.2958 deg" in beyond.stderr
    within = cli("analyze", urdf, "--3d", "--steer", "fl_steer_joint=57", "--json")
    assert within.status == 0, within.stderr


@pytest.mark.parametrize("argv,named", [
    (("analyze", "juno", "--slope", "0.35"), "--slope 0.35"),
    (("analyze", "juno", "--3d", "--heading", "1.57"), "--heading 1.57"),
    (("stability", "juno", "--headings", "0:6.28:13"), "--headings 0:6.28:13"),
])
def test_a_degree_value_that_reads_like_radians_gets_a_one_line_notice(cli, argv, named):
    out = cli(*argv, "--json")
    assert out.status == 0, out.stderr  # a notice, not a refusal: 0.35 deg is a valid slope
    notes = [line for line in out.stderr.splitlines() if "in degrees" in line]
    assert len(notes) == 1 and named in notes[0]
    degrees = float(named.split()[1].split(":")[-2 if ":" in named else 0])
    assert f"{np.degrees(degrees):.4g} deg" in notes[0]  # the value the user may have meant
    json.loads(out.stdout)  # the contract on stdout is untouched


@pytest.mark.parametrize("argv", [("analyze", "juno", "--slope", "5"), ("analyze", "juno", "--slope", "12.5"),
                                  ("stability", "juno", "--headings", "0:360:9")])
def test_ordinary_degree_values_get_no_notice(cli, argv):
    out = cli(*argv, "--json")
    assert out.status == 0 and "in degrees" not in out.stderr


def test_the_planar_message_names_the_wheel_that_finds_no_single_ground_point(cli, tmp_path):
    """A rocker-bogie's front wheel over a pit narrower than the wheel rests on both edges: the planar model cannot
    place it; the message says which wheel."""
    x = np.linspace(-3.0, 3.0, 1201)
    z = np.where(np.abs(x - 0.55) < 0.08, -0.3, 0.0)
    profile = tmp_path / "pit.csv"
    profile.write_text("x_m,z_m\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(x, z)))
    out = cli("analyze", "rocker_bogie", "--terrain-profile", profile, "--x", "0.1")
    assert out.status == 2 and len(out.stderr.strip().splitlines()) == 1
    assert "wheel left_front_wheel_joint" in out.stderr and "x = 0.500 m" in out.stderr


# --- published rovers as they are ----------------------------------------------------------------------------------


def test_a_missing_wheel_mesh_is_named_as_missing(cli, tmp_path):
    """A rocker-bogie whose wheels' collisions are ``meshes/wheel.stl`` (millimetres), with the file absent: the
    message names the mesh, the link and where it looked, not "no wheels" or "cannot stand"."""
    import re

    from tests.rocker_bogie import rocker_bogie_urdf

    text = re.sub(r'<cylinder radius="[0-9.]+" length="[0-9.]+"/>',
                  '<mesh filename="meshes/wheel.stl" scale="0.001 0.001 0.001"/>', rocker_bogie_urdf())
    urdf = tmp_path / "rover.urdf"
    urdf.write_text(text)
    out = cli("analyze", urdf)
    assert out.status == 2 and len(out.stderr.strip().splitlines()) == 1
    assert "mesh 'meshes/wheel.stl' of link" in out.stderr and "_wheel_link not found" in out.stderr
    assert str(tmp_path / "meshes") in out.stderr and "--package-dir NAME=DIR" in out.stderr
    assert "no wheels" not in out.stderr and "do not hold" not in out.stderr


@pytest.mark.parametrize("tilt", [0.0019, -0.03])
def test_a_cambered_wheel_is_a_wheel_and_its_contact_follows_its_true_axis(cli, tmp_path, tilt):
    """Juno with every wheel axis at (0, 1, tilt) in the chassis frame (a camber of 0.11 deg, or 1.7 deg): still
    four wheels. Derivation: the rim's lowest point on flat ground is the centre plus r (0, sin c, -cos c) for an
    axis (0, cos c, sin c), so every contact point lies r sin c to the left of its wheel centre; a left wheel's
    camber is -c and a right wheel's +c (top outward > 0)."""
    import math

    text = (ROOT / "urdf" / "juno.urdf").read_text().replace('<axis xyz="0.0 1.0 0.0"/>',
                                                             f'<axis xyz="0.0 1.0 {tilt}"/>')
    urdf = tmp_path / "juno_camber.urdf"
    urdf.write_text(text)
    out = cli("analyze", urdf, "--3d", "--json")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    c = math.atan(tilt)
    roles = {w["joint"]: w for w in payload["joint_roles"]["wheels"]}
    assert len(roles) == 4
    for joint, role in roles.items():
        side = 1.0 if "left" in joint else -1.0
        assert role["camber_deg"] == pytest.approx(-side * math.degrees(c), rel=1e-9)
        assert role["toe_deg"] == pytest.approx(0.0, abs=1e-12) and "camber" in role["reason"]
    from rover_pin.model import load_rover

    rover = load_rover(urdf, spatial=True)
    radius = {w.joint: w.radius_m for w in rover.wheels}
    weight = 9.81 * payload["total_mass_kg"]
    assert sum(w["normal_N"] for w in payload["wheels"]) == pytest.approx(weight, rel=1e-9)
    ys = {w["joint"]: w["contact_point_in_world_m"][1] for w in payload["wheels"]}
    flat = json.loads(cli("analyze", "juno", "--3d", "--json").stdout)
    for w in flat["wheels"]:  # the untilted rover's contacts lie under its wheel centres
        assert ys[w["joint"]] - w["contact_point_in_world_m"][1] == pytest.approx(
            radius[w["joint"]] * math.sin(c), abs=1e-6 * radius[w["joint"]])


def test_a_differential_given_overrides_the_rockers_transmissions(cli, tmp_path):
    """A ROS package's rocker-bogie whose rockers carry <transmission> blocks (a simulator's position controller):
    --differential makes them passive and couples them, with a note in the joint roles; the reactions equal those of
    the same rover with its differential written as a <mimic>, and the normals carry the weight."""
    from tests.rocker_bogie import rocker_bogie_urdf

    blocks = "".join(
        f'<transmission name="{j}_trans"><type>transmission_interface/SimpleTransmission</type><joint name="{j}">'
        '<hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface></joint>'
        f'<actuator name="{j}_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>'
        for j in ("left_rocker_joint", "right_rocker_joint"))
    urdf, mimic = tmp_path / "rb_trans.urdf", tmp_path / "rb_mimic.urdf"
    urdf.write_text(rocker_bogie_urdf(differential=False).replace("</robot>", blocks + "</robot>"))
    mimic.write_text(rocker_bogie_urdf(differential=True))
    given = cli("analyze", urdf, "--differential", "left_rocker_joint,right_rocker_joint", "--json")
    assert given.status == 0, given.stderr
    ours, theirs = json.loads(given.stdout), json.loads(cli("analyze", mimic, "--json").stdout)
    np.testing.assert_allclose([w["normal_N"] for w in ours["wheels"]], [w["normal_N"] for w in theirs["wheels"]],
                               rtol=1e-9)
    assert sum(w["normal_N"] for w in ours["wheels"]) == pytest.approx(9.81 * ours["total_mass_kg"], rel=1e-9)
    reasons = {r["joint"]: r["reason"] for kind in ("passive", "coupled") for r in ours["joint_roles"][kind]}
    assert "transmission would hold it, overridden" in reasons["left_rocker_joint"]
    assert "transmission would hold it, overridden" in reasons["right_rocker_joint"]


def test_the_tables_show_a_lifted_wheel_as_lifted_with_its_gap_and_one_wording_for_not_determined(cli, tmp_path):
    """A rigid four-wheeler (Juno, its wheels driven apart) on a twisted surface z = 0.1 x y stands on three
    wheels: the 3-D table says "lifted, gap N mm" as the JSON's in_contact and gap_m do, never "inf"; what the model
    leaves open is "not determined: ..." on both tables, as on the design page."""
    x = np.linspace(-3.0, 3.0, 61)
    X, Y = np.meshgrid(x, x)
    dem = tmp_path / "twist.npz"
    np.savez(dem, x_m=x, y_m=x, z_m=0.1 * X * Y)
    table = cli("analyze", "juno", "--3d", "--heightmap", dem, "--ignore-mimic")
    payload = json.loads(cli("analyze", "juno", "--3d", "--heightmap", dem, "--ignore-mimic", "--json").stdout)
    lifted = [w for w in payload["wheels"] if not w["in_contact"]]
    assert len(lifted) == 1 and lifted[0]["friction_ratio"] is None
    row = next(line for line in table.stdout.splitlines() if line.startswith(lifted[0]["joint"]))
    assert f"lifted, gap {1e3 * lifted[0]['gap_m']:.3g} mm" in row and "inf" not in row and "n/n/n" not in row
    assert "not determined: longitudinal, lateral, normal" in table.stdout
    # the two stability margins each say what they measure, on lines of their own
    margin = next(line for line in table.stdout.splitlines() if line.startswith("static stability margin"))
    assert "seen along gravity and inertia" in margin and "ground's plane" not in margin
    assert any(line.strip().startswith("the same in the ground's plane") and "projected along the ground's normal"
               in line for line in table.stdout.splitlines())
    planar = cli("analyze", "juno", "--slope", "5")
    assert "not determined: tangential, normal" in planar.stdout and "tangential only" not in planar.stdout


# --- studies take the rover options of analyze --------------------------------------------------------------------


@pytest.fixture()
def free_rockers(tmp_path):
    """The test rocker-bogie with two independent rockers (no differential written), as many models ship."""
    from tests.rocker_bogie import rocker_bogie_urdf

    path = tmp_path / "rb_free.urdf"
    path.write_text(rocker_bogie_urdf(differential=False))
    return path


def test_a_study_refuses_what_analyze_refuses_in_the_same_words(cli, free_rockers, tmp_path):
    analyze = cli("analyze", free_rockers)
    study = cli("study", "com", free_rockers, "--condition", "equal-slip", "--out", tmp_path / "s")
    assert analyze.status == study.status == 2
    said = analyze.stderr.split("error: ", 1)[1].split("; --allow-moving")[0].strip()
    assert said in study.stderr and "--differential LEFT,RIGHT" in study.stderr
    assert not (tmp_path / "s").exists()  # nothing written for a rover that cannot stand


def test_a_study_takes_the_differential_and_its_loads_follow_the_com(cli, free_rockers, tmp_path):
    """With --differential the equal-slip study's front load share rises as the COM moves forward, and equals the
    front wheels' share of the normal load that analyze --com-shift gives for the same rover and shift."""
    pair = "left_rocker_joint,right_rocker_joint"
    out = cli("study", "com", free_rockers, "--differential", pair, "--condition", "equal-slip", "--values",
              "-0.1:0.1:3", "--slips", "0.1", "--out", tmp_path / "s", "--json")
    assert out.status == 0, out.stderr
    shares = {p["com_x_m"]: p["front_load_share"] for p in json.loads(out.stdout)["points"]}
    assert shares[-0.1] < shares[0.0] < shares[0.1]
    for shift, share in shares.items():
        wheels = json.loads(cli("analyze", free_rockers, "--differential", pair, "--com-shift", str(shift),
                                "--json").stdout)["wheels"]
        front = [w["normal_N"] for w in wheels if "front" in w["joint"]]
        assert share == pytest.approx(sum(front) / sum(w["normal_N"] for w in wheels), rel=1e-9)


def test_a_study_whose_every_point_fails_exits_3_with_the_first_reason(cli, tmp_path):
    soil = tmp_path / "mud.toml"  # far too soft for Juno: every wheel would sink to its radius
    soil.write_text("[soil]\nn = 1.0\nc_Pa = 10\nphi_deg = 20\nkc_N_m_n1 = 1\nkphi_N_m_n2 = 50\nK_m = 0.02\n")
    out = cli("study", "com", "juno", "--condition", "equal-slip", "--values", "-0.1:0.1:3", "--soil", soil,
              "--out", tmp_path / "s")
    assert out.status == 3 and len(out.stderr.strip().splitlines()) == 1
    assert "every point of the study failed" in out.stderr and "sink to its radius" in out.stderr
    assert "=" not in out.stderr.split("failed;")[0]  # no Python API words such as lock_passive=True


# --- maps ------------------------------------------------------------------------------------------------------------


def test_map_view_on_a_hole_keeps_the_maps_files_and_names_the_nearest_placed_cell(cli, tmp_path):
    x, y = np.arange(0.0, 8.0, 0.5), np.arange(0.0, 6.0, 0.5)
    z = 0.05 * np.sin(np.meshgrid(x, y)[0])
    z[4:9, 7:12] = np.nan  # a hole larger than Juno around (4.5, 3.0)
    dem = tmp_path / "hole.npz"
    np.savez(dem, x_m=x, y_m=y, z_m=z)
    out = cli("map", "juno", "--heightmap", dem, "--headings", "2", "--out", tmp_path / "map.npz", "--view", "4.5,3")
    assert out.status == 2 and "[4.5" not in out.stderr and "--view '4.5,3'" in out.stderr
    assert "the nearest cell where it stands is x = " in out.stderr and "files are written" in out.stderr
    assert (tmp_path / "map.npz").is_file()  # the map it computed is kept
    said = out.stderr.split("where it stands is x = ")[1]
    xs, ys = float(said.split(" m")[0]), float(said.split("y = ")[1].split(" m")[0])
    fields = np.load(tmp_path / "map.npz")
    i, j = int(np.argmin(np.abs(x - xs))), int(np.argmin(np.abs(y - ys)))
    assert fields["placed"][:, j, i].any()  # the rover does stand there


def _big_dem(tmp_path):
    x, y = np.arange(0.0, 100.0, 0.5), np.arange(0.0, 80.0, 0.5)
    X, Y = np.meshgrid(x, y)
    path = tmp_path / "big.npz"
    np.savez(path, x_m=x, y_m=y, z_m=0.25 * np.sin(X / 2.1) + 0.15 * np.cos(Y / 1.7) + 0.04 * X)
    return path


@needs_proc
@pytest.mark.parametrize("delay_s,group", [(1.0, True), (2.0, False)], ids=["timeout-s-INT", "main-process-only"])
def test_sigint_ends_a_map_without_a_traceback_and_leaves_no_worker(tmp_path, delay_s, group):
    """Ctrl-C to the main process, or ``timeout -s INT`` (the command, then its whole process group: two signals),
    while the map's worker pool starts or runs: "interrupted", exit 130, no traceback, no process left."""
    proc = subprocess.Popen([sys.executable, "-m", "rover_pin", "map", "juno", "--heightmap", _big_dem(tmp_path),
                             "--headings", "8", "--jobs", "2", "--out", tmp_path / "map.npz"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    if group:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        left = wait_until_gone(lambda: in_session(proc.pid), 10)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "rover-pin: interrupted", err
    assert not left and not (tmp_path / "map.npz").exists()


# --- the service's API and design page -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    from fastapi.testclient import TestClient

    from rover_pin.service.app import create_app

    app = create_app(tmp_path_factory.mktemp("service") / "data", workers=1)
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def _free_rocker_urdf() -> bytes:
    from tests.rocker_bogie import rocker_bogie_urdf

    return rocker_bogie_urdf(differential=False).encode()


def test_api_lists_become_comma_lists_for_joint_pairs_too(client, cli, tmp_path):
    rover = client.post("/rovers", content=_free_rocker_urdf(), headers={"Content-Type": "application/xml"}).json()
    assert {"left_rocker_joint", "right_rocker_joint"} <= set(rover["passive_joints"])
    answer = client.post("/analyze", json={"rover": rover["id"], "differential": ["left_rocker_joint",
                                                                                  "right_rocker_joint"]})
    assert answer.status_code == 200, answer.text
    urdf = tmp_path / "free.urdf"
    urdf.write_bytes(_free_rocker_urdf())
    local = cli("analyze", urdf, "--differential", "left_rocker_joint,right_rocker_joint", "--json")
    assert answer.json()["wheels"] == json.loads(local.stdout)["wheels"]
    wrong = client.post("/analyze", json={"rover": "juno", "differential": [["a"], "b"]})
    assert wrong.status_code == 422


def test_analyze_takes_an_uploaded_heightmap(client, cli, tmp_path):
    x, y = np.arange(-3.0, 3.01, 0.25), np.arange(-2.0, 2.01, 0.25)
    X, Y = np.meshgrid(x, y)
    buffer = io.BytesIO()
    np.savez(buffer, x_m=x, y_m=y, z_m=0.08 * X + 0.05 * Y + 0.03 * np.exp(-(X ** 2 + Y ** 2) / 0.3))
    record = client.post("/heightmaps", content=buffer.getvalue(), headers={"Content-Type": "application/x-npz"})
    answer = client.post("/analyze", json={"rover": "juno", "3d": True, "heightmap": record.json()["id"],
                                           "heading": 20})
    assert answer.status_code == 200, answer.text
    dem = tmp_path / "dem.npz"
    dem.write_bytes(buffer.getvalue())
    local = json.loads(cli("analyze", "juno", "--3d", "--heightmap", dem, "--heading", "20", "--json").stdout)
    assert [w["normal_N"] for w in answer.json()["wheels"]] == [w["normal_N"] for w in local["wheels"]]
    assert client.post("/analyze", json={"rover": "juno", "3d": True, "heightmap": "/etc/passwd"}).status_code == 404
    assert "heightmap" in client.get("/openapi.json").json()["paths"]["/analyze"]["post"]["requestBody"][
        "content"]["application/json"]["schema"]["properties"]


@needs_proc
def test_design_page_couples_an_uploaded_rovers_free_rockers_in_a_real_browser(tmp_path, cli):
    """An uploaded rocker-bogie with two free rockers: the page shows the refusal, offers its passive joints as a
    differential, and with them chosen shows the table the CLI gives with --differential."""
    from tests.test_viz import _browser_or_skip

    _browser_or_skip()
    urdf = tmp_path / "free.urdf"
    urdf.write_bytes(_free_rocker_urdf())
    expected = json.loads(cli("analyze", urdf, "--differential", "left_rocker_joint,right_rocker_joint", "--accel",
                              "0.3", "--json").stdout)
    proc, url, _ = _serve_in(tmp_path, str(tmp_path / "data"))
    try:
        import httpx

        from rover_pin.viz.browser import chrome_driver

        rover = httpx.post(url + "/rovers", content=_free_rocker_urdf(),
                           headers={"Content-Type": "application/xml"}).json()
        driver = chrome_driver()
        js = driver.execute_script

        def wait_for(check, what, timeout=30):
            wait_in_page(js, check, what, timeout)

        def normals():
            return js("return Array.from(document.querySelectorAll('#wheels td.normal'))"
                      ".map(td => Number(td.textContent))")

        try:
            driver.get(url + "/")
            wait_for(lambda: js(f"return !!document.querySelector('#rover option[value=\"{rover['id']}\"]')"),
                     "the uploaded rover in the list")
            js(f"const r = $('rover'); r.value = '{rover['id']}'; r.dispatchEvent(new Event('change'));")
            wait_for(lambda: "do not hold" in js("return $('error').textContent"), "the refusal")
            assert js("return $('differential-row').style.display") != "none"
            js("$('diff-left').value = 'left_rocker_joint'; const r = $('diff-right'); "
               "r.value = 'right_rocker_joint'; r.dispatchEvent(new Event('change'));")
            wait_for(lambda: normals() == pytest.approx([w["normal_N"] for w in expected["wheels"]], abs=0.006),
                     "the coupled rover's table")
            assert js("return window.lastRequest.differential") == ["left_rocker_joint", "right_rocker_joint"]
            assert js("return $('error').textContent") == ""
        finally:
            driver.quit()
    finally:
        assert _stop(proc) == 0


# --- figures ---------------------------------------------------------------------------------------------------------


def test_the_checker_sees_a_curve_hidden_under_another_colour_and_reveal_shows_it():
    from rover_pin.viz.style import layout_collisions, pyplot, reveal_coinciding

    plt = pyplot()
    fig, ax = plt.subplots()
    x = np.linspace(0.0, 1.0, 20)
    ax.plot(x, 2 * x, "C0", label="front")
    ax.plot(x, x, "C1", label="middle")
    ax.plot(x, x, "C2", label="rear")  # the bogie's equal split: middle lies under rear
    assert any("'middle' lies hidden under 'rear'" in c for c in layout_collisions(fig))
    reveal_coinciding(ax)
    assert layout_collisions(fig) == []
    assert ax.lines[1].get_linewidth() > ax.lines[2].get_linewidth()  # a band of its own colour around the rear
    assert ax.lines[0].get_linewidth() == ax.lines[2].get_linewidth()  # the front is left as it is
    plt.close(fig)


@pytest.fixture(scope="module")
def sloped_3d_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run3d") / "run.npz"
    from tests.conftest import run_cli

    done = run_cli("simulate", "juno", "--3d", "--soil", "dry-sand", "--slope", "10", "--heading", "30",
                   "--duration", "3", "--out", out)
    assert done.status == 0, done.stderr
    return out


def test_a_3d_run_figure_has_one_key_below_and_no_gaps_between_its_rows(sloped_3d_run, tmp_path):
    """Juno on a 10 deg slope at heading 30: its slip curves start at once, where the legend used to sit; one key
    below the panels instead, nothing covered, and rows no further apart than the figure's ticks need."""
    from rover_pin.predictive.runfile import load_run
    from rover_pin.viz import run_figure
    from rover_pin.viz.run_figure import plot_run
    from rover_pin.viz.style import layout_collisions
    from tests.conftest import figure_reports

    before = len(figure_reports())
    plot_run(load_run(sloped_3d_run), tmp_path / "run.png")
    assert [r["collisions"] for r in figure_reports()[before:]] == [[]]
    captured = {}  # the figure itself, before it is saved and closed, to measure its rows
    original = run_figure.save_figure
    run_figure.save_figure = lambda f, path: captured.setdefault("fig", f)
    try:
        plot_run(load_run(sloped_3d_run), tmp_path / "again.png")
    finally:
        run_figure.save_figure = original
    fig = captured["fig"]
    assert layout_collisions(fig) == []
    axes = [ax for ax in fig.axes if ax.get_ylabel() and not ax.get_label().startswith("twin")][:8]
    rows = sorted({round(ax.get_position().y0, 4) for ax in axes}, reverse=True)
    tops = sorted({round(ax.get_position().y1, 4) for ax in axes}, reverse=True)
    gaps = [tops[k + 1] - rows[k] for k in range(len(rows) - 1)]
    assert gaps and max(gaps) < 0.05, gaps  # the old layout opened 0.1 of the height under the torque legend
    assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1


def test_map_plot_hatches_every_no_go_cell_whole_and_draws_holes_apart(cli, tmp_path):
    x, y = np.arange(0.0, 16.0, 0.5), np.arange(0.0, 12.0, 0.5)
    X, Y = np.meshgrid(x, y)
    z = 0.25 * np.sin(X / 2.1) + 0.15 * np.cos(Y / 1.7) + 0.04 * X
    z[10:12, 14:16] = np.nan
    dem = tmp_path / "site.npz"
    np.savez(dem, x_m=x, y_m=y, z_m=z)
    out = cli("map", "juno", "--heightmap", dem, "--headings", "2", "--out", tmp_path / "map.npz", "--json")
    assert out.status == 0, out.stderr
    from rover_pin.maps import read_dem
    from rover_pin.viz import maps as map_viz
    from rover_pin.viz.style import pyplot

    fields = dict(np.load(tmp_path / "map.npz"))

    class Result:  # what map_figure reads of a map
        pass

    result = Result()
    result.x_m, result.y_m, result.heading_deg, result.mu = fields["x_m"], fields["y_m"], fields["heading_deg"], None
    result.fields = {k: fields[k] for k in ("traversable", "max_friction_ratio", "min_required_friction", "reason")}
    result.traction, result.judged_friction = "best", fields["min_required_friction"]
    captured = {}
    original = map_viz.save_figure
    map_viz.save_figure = lambda f, path: captured.setdefault("fig", f)
    try:
        map_viz.map_figure(result, read_dem(dem), tmp_path / "map.png")
    finally:
        map_viz.save_figure = original
    ax = captured["fig"].axes[0]
    hatched = {c.get_hatch(): c for c in ax.collections if c.get_hatch()}
    no_go = ~fields["traversable"].any(axis=0)
    hole = np.all(fields["reason"] == map_viz.HOLE, axis=0)
    assert hole.any() and (no_go & ~hole).any()
    assert len(hatched["////"].get_paths()) == int((no_go & ~hole).sum())  # one hatched square per no-go cell
    assert len(hatched["xx"].get_paths()) == int(hole.sum())
    step = x[1] - x[0]
    for path in hatched["////"].get_paths():  # each a whole cell, on the cell's own edges
        vx, vy = path.vertices[:-1, 0], path.vertices[:-1, 1]
        assert np.ptp(vx) == pytest.approx(step) and np.ptp(vy) == pytest.approx(step)
    pyplot().close(captured["fig"])


def test_a_planar_rover_whose_wheels_cannot_all_touch_rests_on_those_that_can():
    """The rocker-bogie with its bogies held at 2 deg: its six wheels cannot all touch flat ground in the plane, so
    it rests on the wheels that can (before, it was refused). Hand statics of the whole rover on flat ground at rest:
    the normals carry its weight, and their moment about the COM is zero (no tangential force is needed)."""
    import pinocchio as pin

    from rover_pin.model import load_rover
    from rover_pin.observative import ObservativeProblem

    rover = load_rover("rocker_bogie", hold_joints=["*bogie*=2"])
    problem = ObservativeProblem(rover)
    result = problem.solve()
    touching = [w for w in result.wheels if w.in_contact]
    assert 2 <= len(touching) < 6
    weight = rover.total_mass_kg * 9.81
    normals = np.array([w.normal_N for w in result.wheels])
    x = np.array([w.x_m for w in result.wheels])
    assert np.all(normals >= -1e-9 * weight)
    assert normals.sum() == pytest.approx(weight, rel=1e-9)
    com_x = float(pin.centerOfMass(rover.model, rover.new_data(), result.q)[0])
    assert float(normals @ (x - com_x)) == pytest.approx(0.0, abs=1e-9 * weight)
    assert max(abs(w.tangential_N) for w in result.wheels) <= 1e-9 * weight


def test_the_planar_message_names_the_wheel_farthest_from_the_ground_and_its_gap(cli):
    """The rocker-bogie with its bogies held at 2 deg, moving (the rest on fewer wheels is a standing rover's): its
    six wheels cannot all touch flat ground in the plane."""
    out = cli("analyze", "rocker_bogie", "--hold", "*bogie*=2", "--speed", "0.1")
    assert out.status == 2 and len(out.stderr.strip().splitlines()) == 1
    said = out.stderr.split("cannot all touch the terrain (")[1]
    wheel, gap = said.split(" is ")[0], float(said.split(" is ")[1].split(" mm")[0])
    gaps = {part.split(": ")[0]: float(part.split(": ")[1].split(" mm")[0])
            for part in said.split("gaps ")[1].split(")")[0].split(", ")}
    assert wheel in gaps and abs(gaps[wheel]) == pytest.approx(gap, rel=1e-2)
    assert abs(gaps[wheel]) == pytest.approx(max(abs(g) for g in gaps.values()))


def test_a_map_logs_progress_with_its_rate_and_time_left_when_stderr_is_not_a_terminal(cli, tmp_path, monkeypatch):
    """A batch job's log (stderr not a terminal) gets a line about every 10 s (here every progress call) with done /
    total, the rate and the time left; --quiet silences it (issue 40)."""
    import re

    from rover_pin.cli import maps as cli_maps

    monkeypatch.setattr(cli_maps, "LOG_EVERY_S", 0.0)
    x, y = np.arange(0.0, 40.0, 0.5), np.arange(0.0, 30.0, 0.5)
    dem = tmp_path / "dem.npz"
    np.savez(dem, x_m=x, y_m=y, z_m=0.05 * np.sin(np.meshgrid(x, y)[0]))
    out = cli("map", "juno", "--heightmap", dem, "--headings", "4", "--jobs", "1", "--out", tmp_path / "m.npz",
              "--json")
    assert out.status == 0, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.startswith("rover-pin map: ")]
    assert lines, out.stderr
    for line in lines:
        assert re.search(r"\d+/\d+ poses, [\d,]+ poses/s, .+ left\)$", line), line
    json.loads(out.stdout)  # the contract alone on stdout
    quiet = cli("map", "juno", "--heightmap", dem, "--headings", "4", "--jobs", "1", "--out", tmp_path / "q.npz",
                "--json", "--quiet")
    assert quiet.status == 0 and "rover-pin map: " not in quiet.stderr

"""The HTTP service: every endpoint and error class in-process, the contracts against the CLI's own output,
50 concurrent analyses, the job store across a kill -9, and the token."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx")

from fastapi.testclient import TestClient  # noqa: E402

from rover_pin.service.app import MAX_URDF_BYTES, create_app  # noqa: E402
from tests.conftest import ROOT, run_cli, wait_in_page  # noqa: E402

URDF = ROOT / "urdf" / "rover2d.urdf"


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    app = create_app(tmp_path_factory.mktemp("service"), workers=2)
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def _cli_json(*argv):
    result = run_cli(*argv, "--json")
    assert result.status == 0, result.stderr
    return json.loads(result.stdout)


def _wait(client, job_id, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        job = client.get(f"/jobs/{job_id}").json()
        if job["status"] not in ("queued", "running"):
            return job
        time.sleep(0.3)
    raise AssertionError(f"job {job_id} still {job['status']}")


def test_analyze_is_the_cli_contract(client):
    body = client.post("/analyze", json={"rover": "juno", "accel": 0.3, "slope": 10})
    assert body.status_code == 200
    assert body.json() == _cli_json("analyze", "juno", "--accel", "0.3", "--slope", "10")
    three_d = client.post("/analyze", json={"rover": "juno", "3d": True, "slope": 10, "heading": 90})
    assert three_d.status_code == 200
    assert three_d.json() == _cli_json("analyze", "juno", "--3d", "--slope", "10", "--heading", "90")


def test_wheel_and_stability_mirror_their_subcommands(client):
    wheel = client.post("/wheel", json={"soil": "dry-sand", "radius": 0.1, "width": 0.1, "load": 100,
                                        "slip_range": "0:0.4:3"})
    assert wheel.status_code == 200
    assert wheel.json() == _cli_json("wheel", "--soil", "dry-sand", "--radius", "0.1", "--width", "0.1", "--load",
                                     "100", "--slip-range", "0:0.4:3")
    stability = client.post("/stability", json={"rover": "juno"})
    assert stability.status_code == 200 and stability.json() == _cli_json("stability", "juno")


BYTE_FOR_BYTE = [
    ("/analyze", {"rover": "juno", "accel": 0.3, "slope": 10}, ["analyze", "juno", "--accel", "0.3", "--slope", "10"]),
    ("/analyze", {"rover": "rover2d", "torque": 4, "drawbar": 10, "drawbar_height": 0.05, "indicators": True},
     ["analyze", "rover2d", "--torque", "4", "--drawbar", "10", "--drawbar-height", "0.05", "--indicators"]),
    ("/analyze", {"rover": "juno", "3d": True, "slope": 10, "heading": 90, "stiffness": [1, 2, 1, 2]},
     ["analyze", "juno", "--3d", "--slope", "10", "--heading", "90", "--stiffness", "1,2,1,2"]),
    ("/analyze", {"rover": "juno", "3d": True, "drawbar": 50, "drawbar_height": 0.1, "wheel": {"front_left_wheel_joint": [0.2, 0.1]}},
     ["analyze", "juno", "--3d", "--drawbar", "50", "--drawbar-height", "0.1", "--wheel", "front_left_wheel_joint=0.2,0.1"]),
    ("/wheel", {"soil": "dry-sand", "radius": 0.1, "width": 0.1, "load": 100, "slip_range": "0:0.4:3"},
     ["wheel", "--soil", "dry-sand", "--radius", "0.1", "--width", "0.1", "--load", "100", "--slip-range", "0:0.4:3"]),
    ("/wheel", {"soil": "lunar-nominal", "radius": 0.2, "width": 0.15, "sinkage": 0.02, "slip_angle": 10},
     ["wheel", "--soil", "lunar-nominal", "--radius", "0.2", "--width", "0.15", "--sinkage", "0.02", "--slip-angle",
      "10"]),
    ("/stability", {"rover": "juno", "headings": "0:90:4", "mu": 0.5},
     ["stability", "juno", "--headings", "0:90:4", "--mu", "0.5"]),
]


@pytest.mark.parametrize("url, body, argv", BYTE_FOR_BYTE, ids=[f"{u}-{i}" for i, (u, _, _) in
                                                                 enumerate(BYTE_FOR_BYTE)])
def test_the_synchronous_answers_are_the_cli_json_byte_for_byte(client, url, body, argv):
    answer = client.post(url, json=body)
    assert answer.status_code == 200, answer.text
    printed = run_cli(*argv, "--json")
    assert printed.status == 0, printed.stderr
    assert answer.content == printed.stdout.encode("utf-8")


def test_the_scene_is_what_view_commands_writes(client, tmp_path):
    answer = client.post("/scene", json={"rover": "juno", "slope": 5, "accel": 0.1})
    assert answer.status_code == 200
    written = run_cli("view", "juno", "--slope", "5", "--accel", "0.1", "--commands", tmp_path / "scene.json")
    assert written.status == 0, written.stderr
    import re

    def without_uuids(data: bytes) -> bytes:  # Meshcat names each object afresh (uuid1)
        return re.sub(rb"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}", b"UUID", data)

    assert without_uuids(answer.content) == without_uuids((tmp_path / "scene.json").read_bytes())


def test_a_request_reuses_the_rover_an_earlier_one_built(client, monkeypatch):
    """The service builds a rover once per URDF and model options (the store's rovers never change)."""
    import rover_pin.service.bridge as bridge

    client.post("/analyze", json={"rover": "juno", "accel": 0.1})
    built = []
    monkeypatch.setattr(bridge, "load_rover", lambda *a, **k: built.append(a) or pytest.fail("rebuilt"))
    assert client.post("/analyze", json={"rover": "juno", "accel": 0.2}).status_code == 200
    assert not built


def test_openapi_documents_the_bodies_from_the_cli_options(client):
    spec = client.get("/openapi.json").json()
    schema = spec["paths"]["/analyze"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    fields = schema["properties"]
    assert fields["accel"]["type"] == "number" and "[m/s^2]" in fields["accel"]["description"]
    assert fields["3d"]["type"] == "boolean" and fields["split"]["type"] == "array"
    assert "terrain_profile" not in fields and "json" not in fields
    assert client.get("/docs").status_code == 200


def test_view_returns_the_meshcat_scene(client):
    page = client.post("/view", json={"rover": "juno", "accel": 0.2})
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "<script" in page.text and len(page.text) > 10_000
    # the legend is a screen-space overlay of the page, with the scene's scale, not a card in the scene
    assert '<div id="rover-pin-legend" style="position: fixed' in page.text
    assert "accel 0.2 m/s²" in page.text
    bad = client.post("/view", json={"rover": "juno", "html": "/tmp/x.html"})
    assert bad.status_code == 422


def _node_matrix(commands, path_end):
    """The last transform set on the scene node ending in ``path_end`` (4x4, from Meshcat's column-major list)."""
    import numpy as np

    found = [c for c in commands if c["type"] == "set_transform" and c["path"].endswith(path_end)]
    return np.array(found[-1]["matrix"]).reshape(4, 4).T


def test_the_scene_legend_gives_the_arrows_scale(client):
    """POST /scene answers the legend for the page's overlay (no legend card among the scene's commands), and the
    scale it states ("arrow L m = F N") is the one drawn: each normal arrow's length over L equals its reaction over
    F, for the planar and the 3-D scene; F is the largest reaction of analyze's answer."""
    import re

    import numpy as np

    for body, argv in (({"rover": "rocker_bogie", "accel": 0.3, "slope": 8}, ["--slope", "8"]),
                       ({"rover": "rocker_bogie", "accel": 0.3, "slope": 8, "3d": True, "heading": 90},
                        ["--slope", "8", "--3d", "--heading", "90"])):
        answer = client.post("/scene", json=body).json()
        assert not any(c["path"].endswith("/legend") for c in answer["commands"])
        scale = next(re.fullmatch(r"arrow ([0-9.]+) m = ([0-9]+) N", line) for line in answer["legend"]
                     if line.startswith("arrow "))
        arrow_m, force_N = float(scale[1]), float(scale[2])
        wheels = _cli_json("analyze", "rocker_bogie", "--accel", "0.3", *argv)["wheels"]
        components = ("longitudinal_N", "lateral_N", "normal_N") if "3d" in body else ("tangential_N", "normal_N")
        assert force_N == pytest.approx(max(abs(w[c]) for w in wheels for c in components), abs=0.5)
        for wheel in wheels:
            length = np.linalg.norm(_node_matrix(answer["commands"], f"/forces/{wheel['joint']}/normal")[:3, 2])
            assert length / arrow_m == pytest.approx(wheel["normal_N"] / force_N, rel=0.01)


def test_scene_commands_follow_the_reactions(client):
    """POST /scene (view --commands): the terrain turns by the slope, and each wheel's normal arrow points along
    the slope's normal with a length in proportion to the normal reaction that analyze gives."""
    import numpy as np

    for slope in (0.0, 12.0):
        commands = client.post("/scene", json={"rover": "juno", "accel": 0.3, "slope": slope}).json()["commands"]
        assert {c["type"] for c in commands} <= {"set_object", "set_transform", "set_property"}
        assert not any("/rover/" in c["path"] and c["type"] == "set_object" for c in commands)  # the page has them
        terrain = _node_matrix(commands, "/terrain")
        assert np.degrees(np.arctan2(terrain[2, 0], terrain[0, 0])) == pytest.approx(slope, abs=1e-9)
        reactions = _cli_json("analyze", "juno", "--accel", "0.3", "--slope", str(slope))["wheels"]
        theta = np.radians(slope)
        lengths = []
        for wheel in reactions:
            arrow = _node_matrix(commands, f"/forces/{wheel['joint']}/normal")[:3, 2]  # the arrow's scaled +z axis
            lengths.append(np.linalg.norm(arrow))
            np.testing.assert_allclose(arrow / lengths[-1], [-np.sin(theta), 0.0, np.cos(theta)], atol=1e-9)
        loads = np.array([w["normal_N"] for w in reactions])
        np.testing.assert_allclose(np.array(lengths) / max(lengths), loads / loads.max(), rtol=1e-9)
    three_d = client.post("/scene", json={"rover": "juno", "3d": True, "slope": 10, "heading": 90})
    assert three_d.status_code == 200 and three_d.json()["commands"]
    assert "heading 90 deg" in three_d.json()["legend"][1]
    assert client.post("/scene", json={"rover": "juno", "commands": "/tmp/x.json"}).status_code == 422


def test_rovers_upload_list_and_use(client):
    listed = client.get("/rovers").json()
    assert {"rover2d", "juno", "juno_b", "rocker_bogie"} <= {r["id"] for r in listed if r["shipped"]}
    assert client.get("/rovers/juno").json()["wheels"][0] == "front_left_wheel_joint"
    data = URDF.read_bytes().replace(b"24.0", b"26.0", 1)  # a rover of our own: a heavier chassis
    record = client.post("/rovers", content=data, headers={"Content-Type": "application/xml"}).json()
    assert set(record) >= {"id", "name", "sha256", "wheels"} and record["wheels"] == ["front_wheel_joint",
                                                                                      "rear_wheel_joint"]
    assert client.get(f"/rovers/{record['id']}").json()["sha256"] == record["sha256"]
    assert record["id"] in {r["id"] for r in client.get("/rovers").json()}
    ours = client.post("/analyze", json={"rover": record["id"]}).json()
    assert sum(w["normal_N"] for w in ours["wheels"]) == pytest.approx(ours["total_mass_kg"] * 9.81, rel=1e-9)
    again = client.post("/rovers", content=data, headers={"Content-Type": "application/xml"}).json()
    assert again["id"] == record["id"]  # stored once per SHA-256


def test_rover_records_give_their_axles(client):
    """The design page splits the torque by alpha only on two-axle rovers: each record lists its axles, front to
    rear, by the wheels' positions in its URDF (the rocker-bogie's three, Juno's two, an uploaded rover's own)."""
    listed = {r["id"]: r for r in client.get("/rovers").json()}
    assert listed["juno"]["axles"] == [["front_left_wheel_joint", "front_right_wheel_joint"],
                                       ["rear_left_wheel_joint", "rear_right_wheel_joint"]]
    assert [len(a) for a in listed["rocker_bogie"]["axles"]] == [2, 2, 2]
    assert [a[0].split("_")[1] for a in listed["rocker_bogie"]["axles"]] == ["front", "middle", "rear"]
    assert client.get("/rovers/rocker_bogie").json()["axles"] == listed["rocker_bogie"]["axles"]
    record = client.post("/rovers", content=URDF.read_bytes(), headers={"Content-Type": "application/xml"}).json()
    assert record["axles"] == [["front_wheel_joint"], ["rear_wheel_joint"]]


def test_stability_figure_downloads_from_the_url_it_returns(client, tmp_path, monkeypatch):
    """POST /stability with figure draws the envelope into the service's store (never its working folder) and
    answers the URL to download it; without figure the answer is the CLI's and no file is written."""
    monkeypatch.chdir(tmp_path)
    body = {"rover": "juno", "headings": "0:90:4", "mu": 0.5}
    plain = client.post("/stability", json=body).json()
    assert plain["figure"] is None and "figure_url" not in plain
    for kind, magic in (("png", b"\x89PNG"), ("svg", b"<?xml"), ("pdf", b"%PDF")):
        answer = client.post("/stability", json={**body, "figure": kind})
        assert answer.status_code == 200, answer.text
        payload = answer.json()
        assert {k: v for k, v in payload.items() if k not in ("figure", "figure_url")} == \
            {k: v for k, v in plain.items() if k != "figure"}
        assert payload["figure_url"] == f"/figures/{payload['figure']}" and "/" not in payload["figure"]
        figure = client.get(payload["figure_url"])
        assert figure.status_code == 200 and figure.content.startswith(magic)
    assert list(tmp_path.iterdir()) == []  # nothing in the server's working folder
    assert client.post("/stability", json={**body, "figure": "gif"}).status_code == 422
    assert client.get("/figures/../rover-pin.sqlite").status_code == 404
    assert client.get("/figures/none.png").status_code == 404


def test_soils_upload_in_toml_and_json(client):
    library = client.get("/soils").json()
    assert "paper-table1" in {s["id"] for s in library}
    toml = 'name = "my-sand"\nn = 1.0\nc_Pa = 500\nphi_deg = 33\nkc_N_m_n1 = 1000\nkphi_N_m_n2 = 9e5\nK_m = 0.02\n'
    soil = client.post("/soils", content=toml, headers={"Content-Type": "application/toml"}).json()
    assert soil["soil"]["kphi_N_m_n2"] == 9e5
    as_json = client.post("/soils", content=json.dumps({"name": "j", "n": 1.1, "c_Pa": 100, "phi_deg": 30,
                                                         "kc_N_m_n1": 10, "kphi_N_m_n2": 8e5, "K_m": 0.02}),
                          headers={"Content-Type": "application/json"})
    assert as_json.status_code == 200
    wheel = client.post("/wheel", json={"soil": soil["id"], "radius": 0.1, "width": 0.1, "load": 100}).json()
    assert wheel["soil"] == "my-sand"


@pytest.mark.parametrize("method, url, kwargs, status, kind", [
    ("post", "/analyze", {"json": {"rover": "juno", "foo": 1}}, 422, "SchemaError"),
    ("post", "/analyze", {"json": {"rover": "juno", "accel": "fast"}}, 422, "SchemaError"),
    ("post", "/analyze", {"json": {"rover": "juno", "terrain_profile": "/etc/passwd"}}, 422, "SchemaError"),
    ("post", "/analyze", {"content": b"not json", "headers": {"Content-Type": "application/json"}}, 422,
     "SchemaError"),
    ("post", "/analyze", {"json": {"rover": "nope"}}, 404, "NotFound"),
    ("post", "/jobs", {"json": {"command": "study", "kind": "alpha", "rover": "rover2d", "soils": ["/etc/passwd"]}},
     404, "NotFound"),
    ("post", "/jobs", {"json": {"command": "report", "validate_soil": "/etc/passwd"}}, 422, "SchemaError"),
    ("post", "/analyze", {"json": {"rover": "juno", "split": [1, 2, 3]}}, 400, "SplitError"),
    ("post", "/wheel", {"json": {"soil": "mud", "radius": 0.1, "width": 0.1, "load": 10}}, 404, "NotFound"),
    ("post", "/wheel", {"json": {"soil": "dry-sand", "radius": 0.1, "width": 0.1, "load": 1e9}}, 400,
     "WheelStateError"),
    ("post", "/rovers", {"content": b"<robot", "headers": {"Content-Type": "application/xml"}}, 400, "URDFError"),
    ("post", "/rovers", {"content": b"<robot/>", "headers": {"Content-Type": "text/plain"}}, 422, "SchemaError"),
    ("post", "/rovers", {"content": b" " * (MAX_URDF_BYTES + 1), "headers": {"Content-Type": "application/xml"}},
     413, "TooLarge"),
    ("post", "/soils", {"content": "n = ", "headers": {"Content-Type": "application/toml"}}, 400, "SoilError"),
    ("post", "/soils", {"content": "n = 1.0\n", "headers": {"Content-Type": "application/toml"}}, 400, "SoilError"),
    ("get", "/rovers/none", {}, 404, "NotFound"),
    ("get", "/jobs/none", {}, 404, "NotFound"),
    ("post", "/jobs", {"json": {"command": "rm"}}, 422, "SchemaError"),
    ("post", "/jobs", {"json": {"command": "simulate", "rover": "rover2d", "soil": "dry-sand", "rate": -1}}, 422,
     "SchemaError"),
])
def test_every_error_class_is_one_line_json(client, method, url, kwargs, status, kind):
    response = getattr(client, method)(url, **kwargs)
    assert response.status_code == status, response.text
    error = response.json()["error"]
    assert error["type"] == kind and "\n" not in error["message"] and "Traceback" not in error["message"]


def test_a_bug_is_a_500_without_details(client, monkeypatch):
    import rover_pin.service.app as module

    def broken(request, load):
        raise RuntimeError("secret internals")

    monkeypatch.setitem(module.SYNCHRONOUS, "analyze", broken)
    response = client.post("/analyze", json={"rover": "juno"})
    assert response.status_code == 500 and "secret" not in response.text
    assert response.json()["error"]["type"] == "InternalError"


def test_jobs_run_serve_files_cancel_and_retry(client, tmp_path):
    job = client.post("/jobs", json={"command": "simulate", "rover": "rover2d", "soil": "paper-table1",
                                     "duration": 3}).json()
    done = _wait(client, job["id"])
    assert done["status"] == "done" and done["progress"] == 1.0
    assert done["result"]["accel_mean_m_s2"] == pytest.approx(
        _cli_json("simulate", URDF, "--soil", "paper-table1", "--duration", "3", "--out",
                  tmp_path / "run.npz")["accel_mean_m_s2"], rel=1e-9)
    assert {"run.npz", "run.csv", "result.json"} <= set(done["files"])
    assert len(done["file_urls"]) == len(done["files"])  # each file downloads from the URL the job returns
    for url in done["file_urls"]:
        assert client.get(url).status_code == 200, url
    csv = client.get(f"/jobs/{job['id']}/files/run.csv")
    assert csv.status_code == 200 and csv.text.startswith("t_s,x_m,z_m,pitch_rad")
    assert client.get(f"/jobs/{job['id']}/files/stdout.json.part").status_code == 404
    assert client.get(f"/jobs/{job['id']}/files/../../rover-pin.sqlite").status_code == 404
    slow = client.post("/jobs", json={"command": "study", "kind": "alpha", "rover": "rover2d", "values": "0:2:6",
                                      "duration": 13}).json()
    cancelled = client.delete(f"/jobs/{slow['id']}").json()
    assert cancelled["cancelled"] and cancelled["status"] == "cancelled"
    assert client.post(f"/jobs/{job['id']}/retry").status_code == 400  # a done job does not retry
    retried = client.post(f"/jobs/{slow['id']}/retry").json()
    assert retried["status"] == "queued"
    client.delete(f"/jobs/{slow['id']}")


def test_a_fit_job_takes_its_data_in_the_body(client):
    data = (ROOT / "tests" / "data" / "wang2016_kls1_smooth.csv").read_text()
    job = client.post("/jobs", json={"command": "fit", "data_csv": data, "starts": 2, "model": "bekker"}).json()
    done = _wait(client, job["id"])
    assert done["status"] == "done", done
    assert {"soil.toml", "fit.png", "data.csv"} <= set(done["files"])
    assert {"parameters", "rms", "points"} <= set(done["result"])
    missing = client.post("/jobs", json={"command": "fit"})
    assert missing.status_code == 422


def test_fifty_concurrent_analyses_answer_correctly(client):
    accelerations = [0.01 * k for k in range(50)]
    expected = {a: client.post("/analyze", json={"rover": "juno", "accel": a}).json() for a in accelerations[:5]}
    with ThreadPoolExecutor(max_workers=16) as pool:
        # a scene (which starts a Meshcat server and parses a URDF) and an upload run among them: their output
        # and their capture of the C++ parser's stderr must not swallow the analyses' output
        scene = pool.submit(client.post, "/view", json={"rover": "juno"})
        upload = pool.submit(client.post, "/rovers", content=URDF.read_bytes().replace(b"24.0", b"23.0", 1),
                             headers={"Content-Type": "application/xml"})
        answers = list(pool.map(lambda a: (a, client.post("/analyze", json={"rover": "juno", "accel": a})),
                                accelerations))
        assert scene.result().status_code == 200 and upload.result().status_code == 200
    for a, response in answers:
        assert response.status_code == 200
        body = response.json()
        assert body["accel_m_s2"] == pytest.approx(a, abs=1e-12)
        if a in expected:
            assert body == expected[a]
        # each answer is its own: the wheels' net tangential reactions carry m a (flat ground)
        assert sum(w["tangential_N"] for w in body["wheels"]) == pytest.approx(body["total_mass_kg"] * a, abs=1e-6)


def test_a_slow_scene_does_not_hold_up_the_analyses(client):
    # /view takes a second or two (it starts a Meshcat server); it runs off the event loop, so analyses sent while
    # it runs answer first
    with ThreadPoolExecutor(max_workers=2) as pool:
        scene = pool.submit(client.post, "/view", json={"rover": "juno"})
        time.sleep(0.05)
        for a in (0.1, 0.2, 0.3, 0.4, 0.5):
            assert client.post("/analyze", json={"rover": "juno", "accel": a}).status_code == 200
        assert not scene.done()
        assert scene.result().status_code == 200


def test_token_is_required_when_set(tmp_path):
    app = create_app(tmp_path / "data", token="s3cret", start_jobs=False)
    with TestClient(app) as c:
        assert c.get("/rovers").status_code == 401
        assert c.get("/rovers", headers={"Authorization": "Bearer s3cret"}).status_code == 200


def test_serve_refuses_an_open_address_without_a_token(cli):
    result = cli("serve", "--host", "0.0.0.0")
    assert result.status == 2 and "--token" in result.stderr


def _serve(data, port):
    proc = subprocess.Popen([sys.executable, "-m", "rover_pin", "serve", "--data", str(data), "--port", str(port),
                             "--workers", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own session: what it leaves behind is counted by it
    line = proc.stdout.readline()
    url = line.split(" serving on ")[1].split()[0].rstrip("/")
    import httpx

    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            httpx.get(url + "/rovers", timeout=2)
            return proc, url
        except httpx.HTTPError:
            time.sleep(0.3)
    proc.kill()
    raise AssertionError("the server did not come up")


def test_a_killed_worker_fails_its_job_and_retry_completes(client):
    job = client.post("/jobs", json={"command": "simulate", "rover": "rover2d", "soil": "paper-table1",
                                     "duration": 13}).json()
    deadline = time.time() + 60
    while time.time() < deadline:
        state = client.get(f"/jobs/{job['id']}").json()
        if state["worker_pid"]:
            break
        time.sleep(0.1)
    os.kill(state["worker_pid"], signal.SIGKILL)
    failed = _wait(client, job["id"])
    assert failed["status"] == "failed" and "killed (signal 9)" in failed["error"]["message"]
    assert failed["result"] is None
    client.post(f"/jobs/{job['id']}/retry")
    done = _wait(client, job["id"])
    assert done["status"] == "done" and done["result"]["sim_duration_s"] == pytest.approx(13.0)


def test_a_job_survives_a_kill_of_the_server(tmp_path):
    import httpx

    from tests.proc_util import in_group, in_session, wait_until_gone

    data = tmp_path / "data"
    proc, url = _serve(data, 0)
    port = int(url.rsplit(":", 1)[1])
    groups = []
    try:
        job = httpx.post(url + "/jobs", json={"command": "study", "kind": "alpha", "rover": "rover2d",
                                              "values": "0:2:4", "duration": 13}).json()
        deadline = time.time() + 60
        while time.time() < deadline:
            state = httpx.get(f"{url}/jobs/{job['id']}").json()
            if state["status"] == "running" and state["worker_pgid"]:
                groups.append(state["worker_pgid"])
                break
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)  # kill -9 mid-run
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
        proc.stderr.close()
    sessions = [proc.pid]
    proc, url = _serve(data, port)
    sessions.append(proc.pid)
    try:
        state = httpx.get(f"{url}/jobs/{job['id']}").json()
        assert state["status"] == "failed" and "interrupted" in state["error"]["message"]
        assert httpx.post(f"{url}/jobs/{job['id']}/retry").json()["status"] == "queued"
        deadline = time.time() + 240
        while time.time() < deadline:
            state = httpx.get(f"{url}/jobs/{job['id']}").json()
            if state["status"] not in ("queued", "running"):
                break
            time.sleep(0.5)
        assert state["status"] == "done", state
        assert len(state["result"]["points"]) == 4 and "study/alpha.png" in state["files"]
        assert httpx.get(f"{url}/jobs/{job['id']}/files/study/alpha.png").status_code == 200
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
        proc.stdout.close()
        proc.stderr.close()
    # nothing of either server, nor of the job's first run (its own process group), is left running
    left = wait_until_gone(lambda: [pid for sid in sessions for pid in in_session(sid)] +
                           [pid for group in groups for pid in in_group(group)], 10)
    assert not left, f"processes left behind: {left}"


def test_design_page_follows_the_slope_in_a_real_browser(tmp_path):
    from tests.test_viz import _browser_or_skip

    _browser_or_skip()
    proc, url = _serve(tmp_path / "data", 0)
    try:
        from rover_pin.viz.browser import chrome_driver

        driver = chrome_driver()
        try:
            driver.get(url + "/")

            def normals():
                return driver.execute_script(
                    "return Array.from(document.querySelectorAll('#wheels td.normal')).map(td => Number(td.textContent))")

            def wait_for(check, timeout=30):
                deadline = time.time() + timeout
                while time.time() < deadline:
                    values = normals()
                    if values and check(values):
                        return values
                    time.sleep(0.1)
                raise AssertionError(f"the table did not update: {normals()}")

            flat = _cli_json("analyze", "juno", "--accel", "0.3", "--alpha", "1", "--slope", "0")
            wait_for(lambda v: v == pytest.approx([w["normal_N"] for w in flat["wheels"]], abs=0.006))
            # The Meshcat scene (loaded with the page) follows the inputs: the terrain turns with the slope slider.
            terrain_angle = ("const w = document.getElementById('view').contentWindow; "
                             "if (!w || !w.viewer) { return null; } "
                             "const n = w.viewer.scene_tree.find(['meshcat', 'world', 'terrain']); "
                             "if (!n) { return null; } const q = n.object.quaternion; "
                             "return 2 * Math.atan2(q.y, q.w) * 180 / Math.PI;")

            def wait_angle(expected, timeout=30):
                deadline = time.time() + timeout
                while time.time() < deadline:
                    angle = driver.execute_script(terrain_angle)
                    if angle is not None and abs(-angle - expected) < 1e-3:  # Meshcat's y rotation: uphill is -y
                        return
                    time.sleep(0.1)
                raise AssertionError(f"the scene did not follow: terrain at {driver.execute_script(terrain_angle)}")

            # the latencies below are the page's steady state: measured once its scene has loaded (the first load
            # starts a Meshcat server on the same two cores, a one-time cost of a second or two)
            wait_angle(0.0)
            # the expected answers are computed before each input, so that this process does not compete with the
            # page and the server for the two cores while the page measures itself
            slopes = {deg: _cli_json("analyze", "juno", "--accel", "0.3", "--alpha", "1", "--slope", str(deg))
                      for deg in (13, 14, 15)}
            moved = _cli_json("analyze", "juno", "--accel", "0.3", "--alpha", "1", "--slope", "15", "--com-shift", "0.1")
            latencies = []
            for deg, slope in slopes.items():  # three inputs: the median, not one sample of a shared 2-core machine
                start = time.perf_counter()
                driver.execute_script(f"const s = document.getElementById('slope'); s.value = {deg}; "
                                      "window.sceneMs = null; s.dispatchEvent(new Event('input'));")
                wait_for(lambda v, slope=slope: v == pytest.approx([w["normal_N"] for w in slope["wheels"]],
                                                                   abs=0.006))
                assert time.perf_counter() - start < 5.0
                latencies.append(driver.execute_script("return window.updateMs"))
                # each input from a settled page: the scene of this input applied (in software rendering, on the
                # same two cores, it delays the next input's response by ~100-200 ms; the scene's own latency is
                # asserted below)
                wait_angle(float(deg))
                deadline = time.time() + 10
                while driver.execute_script("return window.sceneMs") is None and time.time() < deadline:
                    time.sleep(0.05)
            latency = sorted(latencies)[1]
            assert latency < 300, latencies  # input to table, measured by the page itself [ms]
            driver.execute_script("const c = document.getElementById('com'); c.value = 0.1; "
                                  "c.dispatchEvent(new Event('input'));")
            wait_for(lambda v: v == pytest.approx([w["normal_N"] for w in moved["wheels"]], abs=0.006))
            wait_angle(15.0)
            scene_latencies = []
            for deg in (18, 19, 20):  # the median of three inputs, as for the table
                driver.execute_script(f"const s = document.getElementById('slope'); s.value = {deg}; "
                                      "s.dispatchEvent(new Event('input'));")
                wait_angle(float(deg))
                scene_latencies.append(driver.execute_script("return window.sceneMs"))
            scene_ms = sorted(scene_latencies)[1]
            assert scene_ms < 300, scene_latencies  # input to scene, measured by the page itself [ms]
        finally:
            driver.quit()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)


def test_design_page_on_a_three_axle_rover_and_a_3d_heading_in_a_real_browser(tmp_path):
    """The design page on the rocker-bogie: no alpha (it needs two axles) but an equal split per axle, results
    cleared when the rover changes, the 3-D table (longitudinal, lateral, normal, friction ratio) equal to the CLI's,
    the model and heading in the summary, a scale for every mark, an error in place of the results, the scene framing
    the rover with its legend as an overlay, and an emptied alpha that sends no alpha."""
    from tests.test_viz import _browser_or_skip

    _browser_or_skip()
    expected = {  # before the browser starts: this process does not compete with the page for the two cores
        "plane": _cli_json("analyze", "rocker_bogie", "--accel", "0.3", "--split", "1,1,1"),
        "3d": _cli_json("analyze", "rocker_bogie", "--accel", "0.3", "--split", "1,1,1", "--3d", "--heading", "90"),
        "juno": _cli_json("analyze", "juno", "--accel", "0.3", "--3d", "--heading", "90")}
    proc, url = _serve(tmp_path / "data", 0)
    try:
        from rover_pin.viz.browser import chrome_driver, legend_overlap_px, projected_box

        driver = chrome_driver()
        js = driver.execute_script

        def column(name):
            return js(f"return Array.from(document.querySelectorAll('#wheels td.{name}'))"
                      ".map(td => Number(td.textContent))")

        def wait_for(check, what, timeout=30):
            wait_in_page(js, check, what, timeout, shown=lambda: f"table {column('normal')}, ")

        def table_is(result, *names):
            return lambda: all(column(n.removesuffix("_N")) == pytest.approx([w[n] for w in result["wheels"]],
                                                                            abs=0.006) for n in names)

        try:
            driver.get(url + "/")
            wait_for(lambda: len(column("normal")) == 4, "juno's table")
            # Juno's rows gone at once: read in the same script as the change, before any answer can arrive
            rows_and_summary = js("const r = $('rover'); r.value = 'rocker_bogie'; r.dispatchEvent(new Event('change'));"
                                  "return [document.querySelectorAll('#wheels td.normal').length, "
                                  "$('summary').textContent];")
            assert rows_and_summary == [0, ""]
            wait_for(table_is(expected["plane"], "tangential_N", "normal_N"), "the rocker-bogie's planar table")
            assert js("return $('alpha').disabled") and js("return $('split').value") == "1,1,1"
            assert js("return window.lastRequest") == {"rover": "rocker_bogie", "slope": 0, "accel": 0.3,
                                                        "split": [1, 1, 1]}
            assert "3 axles" in js("return $('split-note').textContent")
            js("const c = $('three-d'); c.checked = true; c.dispatchEvent(new Event('change'));")
            wait_for(table_is(expected["3d"], "longitudinal_N", "lateral_N", "normal_N"), "the 3-D table")
            ratios = column("ratio")
            assert ratios == pytest.approx([w["friction_ratio"] for w in expected["3d"]["wheels"]], abs=6e-5)
            for w, ratio in zip(expected["3d"]["wheels"], ratios):  # the ratio's stated definition, from the columns
                assert ratio == pytest.approx(math.hypot(w["longitudinal_N"], w["lateral_N"]) / w["normal_N"],
                                              abs=6e-5)
            assert "√(longitudinal² + lateral²) / normal" in js("return $('ratio-note').textContent")
            summary = js("return $('summary').textContent")
            assert "3-D model" in summary and "heading 90°" in summary
            headers = js("return Array.from(document.querySelectorAll('#wheels th')).map(th => th.textContent)")
            assert {"longitudinal [N]", "lateral [N]", "normal [N]", "friction ratio [-]"} <= set(headers)
            # every mark has its scale: the loads' ticks on the left, the ratios' (and mu's) on the right
            assert len(js("return document.querySelectorAll('#chart .load-tick')")) == 3
            assert len(js("return document.querySelectorAll('#chart .ratio-tick')")) == 3
            # the scene: loaded for this rover in 3-D, the rover framed, the legend an overlay on the screen
            deadline = time.time() + 60
            while time.time() < deadline and not js(
                    "const w = $('view').contentWindow; return $('view').style.display === 'block' && !!(w && "
                    "w.viewer) && !!w.document.getElementById('rover-pin-legend') && "
                    "w.document.getElementById('rover-pin-legend').textContent.includes('heading 90');"):
                time.sleep(0.2)
            driver.switch_to.frame(driver.find_element("id", "view"))
            try:
                legend = js("const b = document.getElementById('rover-pin-legend').getBoundingClientRect(); "
                            "return [b.left, b.top, getComputedStyle(document.getElementById('rover-pin-legend'))"
                            ".position];")
                assert legend == [8, 8, "fixed"]
                assert "legend" not in (js("const n = viewer.scene_tree.find(['meshcat']); "
                                           "return Object.keys(n.children);") or [])
                time.sleep(1.0)
                x_min, x_max, y_min, y_max = projected_box(driver, "world", "rover")
                assert -1 < x_min < x_max < 1 and -1 < y_min < y_max < 1
                assert (x_max - x_min) / 2 >= 0.25, (x_min, x_max)  # a quarter of the view's width at least
                assert legend_overlap_px(driver, "world", "rover") == 0.0  # the legend leaves the rover clear
            finally:
                driver.switch_to.default_content()
            # an error replaces the results rather than sitting beside stale ones
            js("const s = $('split'); s.value = '1,2'; s.dispatchEvent(new Event('input'));")
            wait_for(lambda: "ratios" in js("return $('error').textContent"), "the split error")
            assert column("normal") == [] and js("return $('summary').textContent") == ""
            # back to Juno: alpha again (the rocker-bogie's default split dropped); an emptied alpha sends none
            js("const s = $('split'); s.value = '1,1,1'; s.dispatchEvent(new Event('input'));")
            js("const r = $('rover'); r.value = 'juno'; r.dispatchEvent(new Event('change'));")
            assert not js("return $('alpha').disabled") and js("return $('split').value") == ""
            js("const a = $('alpha'); a.value = ''; a.dispatchEvent(new Event('input'));")
            wait_for(table_is(expected["juno"], "longitudinal_N", "lateral_N", "normal_N"), "juno's 3-D table")
            assert "alpha" not in js("return window.lastRequest") and "split" not in js("return window.lastRequest")
        finally:
            driver.quit()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)


def test_fd2_capture_nests_in_a_thread_and_serialises_threads():
    # The URDF parse captures file descriptor 2 (process-wide); the fuzz harness nests a capture around it, and the
    # service parses in threads. Nested captures keep their own text; concurrent threads do not mix theirs.
    import threading

    from rover_pin.io import CapturedStderr

    with CapturedStderr() as outer:
        with CapturedStderr() as inner:
            os.write(2, b"inner\n")
        os.write(2, b"outer\n")
    assert inner.text == "inner\n" and outer.text == "outer\n"
    texts = {}

    def work(name):
        for _ in range(20):
            with CapturedStderr() as captured:
                os.write(2, name.encode())
                time.sleep(0.0005)
            texts.setdefault(name, []).append(captured.text)

    threads = [threading.Thread(target=work, args=(n,)) for n in ("a", "b", "c")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert all(text == name for name, captured in texts.items() for text in captured)
    assert sum(len(v) for v in texts.values()) == 60


def test_a_map_job_runs_on_an_uploaded_heightmap(client, tmp_path):
    import io

    import numpy as np

    x, y = np.arange(0.0, 8.0, 0.5), np.arange(0.0, 6.0, 0.5)
    z = 0.1 * np.sin(np.meshgrid(x, y)[0])
    buffer = io.BytesIO()
    np.savez(buffer, x_m=x, y_m=y, z_m=z)
    upload = client.post("/heightmaps", content=buffer.getvalue(), headers={"Content-Type": "application/x-npz"})
    assert upload.status_code == 200, upload.text
    record = upload.json()
    assert record["nx"] == x.size and record["ny"] == y.size and record["holes"] == 0
    again = client.post("/heightmaps", content=buffer.getvalue(), headers={"Content-Type": "application/x-npz"})
    assert again.json()["id"] == record["id"]  # once per SHA-256
    assert any(h["id"] == record["id"] for h in client.get("/heightmaps").json())
    job = client.post("/jobs", json={"command": "map", "rover": "juno", "heightmap": record["id"], "headings": 2,
                                     "step": 1.0, "mu": 0.6}).json()
    done = _wait(client, job["id"])
    assert done["status"] == "done", done
    assert done["result"]["poses"] == 2 * 6 * 8 and {"map.npz", "map.png"} <= set(done["files"])
    local = run_cli("map", "juno", "--heightmap", _write(tmp_path / "dem.npz", buffer.getvalue()), "--headings", "2",
                    "--step", "1.0", "--mu", "0.6", "--json")
    assert json.loads(local.stdout)["placed"] == done["result"]["placed"]
    bad = client.post("/heightmaps", content=b"x_m,y_m,z_m\n1,2,3\n", headers={"Content-Type": "text/csv"})
    assert bad.status_code == 400 and bad.json()["error"]["type"] == "TerrainError"
    unknown = client.post("/jobs", json={"command": "map", "rover": "juno", "heightmap": "/etc/passwd"})
    assert unknown.status_code == 404


def _write(path, data: bytes):
    path.write_bytes(data)
    return path

"""Maps cut into tiles (rover_pin.maps.tiles): the same numbers whatever the tiles, the executor or the run that
solved them; a cache that a rerun reuses and a stale or damaged tile never feeds; a map killed half way resumes.

A tile is solved in the same chunks wherever it runs, so a map's fields do not depend on its workers (local or Dask)
or on a resume: bit for bit. Across tile sizes every field is bit for bit the same but min_required_friction on a
rigid rover: its poses go to the cone solver batched by stance (one block-diagonal program per batch), whose
interior point steps couple the poses of a batch at its tolerance, so it agrees to 1e-8 there.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.proc_util import in_session, needs_proc, wait_until_gone

FIELDS_EXACT = ("placed", "reason", "wheels_in_contact", "min_normal_N", "max_drive_torque_Nm", "max_friction_ratio",
                "stability_margin_m", "tip_over_margin_deg", "traversable", "best_friction_ratio",
                "worst_friction_ratio", "traversable_fraction")


def _site(tmp_path, nx=64, ny=48):
    """A bumpy site at 0.1 m: a 3 deg fall, crossed swells and a mound (the rover stands on most of it)."""
    x, y = np.arange(nx) * 0.1, np.arange(ny) * 0.1
    X, Y = np.meshgrid(x, y)
    z = (0.05 * X + 0.03 * np.sin(2 * np.pi * X / 2.3) * np.cos(2 * np.pi * Y / 2.1)
         + 0.08 * np.exp(-((X - 3.2) ** 2 + (Y - 2.4) ** 2) / 0.6))
    path = tmp_path / "site.npz"
    np.savez(path, x_m=x, y_m=y, z_m=z)
    return path


def _map(cli, dem, out, *extra):
    result = cli("map", "juno", "--heightmap", dem, "--headings", "4", "--mu", "0.6", "--out", out, "--json",
                 "--quiet", *extra)
    assert result.status == 0, result.stderr
    return json.loads(result.stdout), np.load(out)


def _assert_same(a, b, exact_friction=True):
    for name in FIELDS_EXACT:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)  # NaN == NaN here
    for name in ("min_required_friction", "best_min_required_friction"):
        if exact_friction:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        else:
            np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-8, err_msg=name)


def test_tile_edges_change_nothing(cli, tmp_path):
    """Tiles of 5 cells (edges every 5 cells, and a ragged last row and column) against one tile for the whole map."""
    dem = _site(tmp_path)
    small, a = _map(cli, dem, tmp_path / "small.npz", "--tile", "5", "--no-cache")
    whole, b = _map(cli, dem, tmp_path / "whole.npz", "--tile", "1000", "--no-cache")
    assert small["tiles"] == -(-small["nx"] // 5) * -(-small["ny"] // 5) and whole["tiles"] == 1
    assert small["placed"] > 0.4 * small["poses"]  # (juno is 1.2 m long: the edges are off the map)
    _assert_same(a, b, exact_friction=False)


def test_a_rerun_reuses_the_cache_and_a_stale_or_damaged_tile_is_never_read(cli, tmp_path):
    dem = _site(tmp_path, 40, 32)
    out = tmp_path / "map.npz"
    first, a = _map(cli, dem, out, "--tile", "8")
    cache = tmp_path / "map.tiles"  # the default: beside --out
    assert first["cache"] == str(cache) and first["tiles_from_cache"] == 0 and first["tiles"] == 20
    assert len(list(cache.glob("tile-*.npz"))) == 20
    again, b = _map(cli, dem, out, "--tile", "8")
    assert again["tiles_from_cache"] == 20
    _assert_same(a, b)
    # another mu judges the same tiles: all reused, and traversable follows the new mu
    other, c = _map(cli, dem, out, "--tile", "8", "--mu", "0.05")
    assert other["tiles_from_cache"] == 20 and other["traversable"] < first["traversable"]
    # stale: another acceleration, another DEM, another tile size -> nothing reused
    assert _map(cli, dem, out, "--tile", "8", "--accel", "0.2")[0]["tiles_from_cache"] == 0
    changed = _site(tmp_path, 40, 32)
    with np.load(changed) as data:
        z = data["z_m"].copy()
    z[5, 5] += 1e-6
    np.savez(changed, x_m=np.arange(40) * 0.1, y_m=np.arange(32) * 0.1, z_m=z)
    assert _map(cli, changed, out, "--tile", "8")[0]["tiles_from_cache"] == 0
    dem = _site(tmp_path, 40, 32)  # the first DEM again: its tiles are still there
    assert _map(cli, dem, out, "--tile", "8")[0]["tiles_from_cache"] == 20
    assert _map(cli, dem, out, "--tile", "7")[0]["tiles_from_cache"] == 0
    # damaged: a truncated tile (and a temporary file a kill left) -> that tile is solved again, the rest reused
    tiles = sorted(cache.glob("tile-*.npz"), key=lambda p: p.stat().st_mtime)
    victim = [p for p in tiles if p.stat().st_size > 0][0]
    victim.write_bytes(victim.read_bytes()[:100])
    (cache / ".tile-partial.npz.123.tmp").write_bytes(b"PK\x03\x04 half")
    fresh_count = _map(cli, dem, out, "--tile", "8")[0]["tiles_from_cache"]
    assert 20 + 1 > fresh_count >= 19
    again, d = _map(cli, dem, out, "--tile", "8")
    _assert_same(a, d)
    assert _map(cli, dem, out, "--tile", "8", "--fresh")[0]["tiles_from_cache"] == 0


@pytest.mark.parametrize("args, fragment", [
    (["--tile", "0"], "--tile 0: must be a whole number of cells >= 1"),
    (["--cache", "FILE"], "is a file; give a folder"),
    (["--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler"),
])
def test_map_tile_bad_input(cli, tmp_path, args, fragment, monkeypatch):
    import rover_pin.studies.execution as execution

    monkeypatch.setattr(execution, "SCHEDULER_TIMEOUT_S", 1.0)  # a refused scheduler: 1 s is as good as 10
    dem = _site(tmp_path, 16, 16)
    (tmp_path / "FILE").write_text("not a folder")
    args = [str(tmp_path / a) if a == "FILE" else a for a in args]
    result = cli("map", "juno", "--heightmap", dem, "--out", tmp_path / "m.npz", *args)
    assert result.status == 2, (result.stdout, result.stderr)
    assert fragment in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.stderr and not (tmp_path / "m.npz").exists()


def _command(*argv):
    return [sys.executable, "-m", "rover_pin", *map(str, argv)]


@needs_proc
def test_a_map_killed_half_way_resumes_from_its_tiles(tmp_path):
    """SIGKILL to the map's whole process group (the command and its two workers) once some tiles are on disk:
    nothing is left running; the same command again reads those tiles, takes less time than a whole run, and its
    fields equal an uninterrupted run's bit for bit."""
    dem = _site(tmp_path, 96, 72)
    # 8 headings: the work, not the workers' start (about 1 s), must dominate for the rerun to take clearly less
    args = ("map", "juno", "--heightmap", dem, "--headings", "8", "--tile", "6", "--jobs", "2", "--quiet", "--json")
    whole = subprocess.run(_command(*args, "--out", tmp_path / "whole.npz", "--no-cache"), capture_output=True,
                           text=True, cwd=tmp_path, timeout=300)
    assert whole.returncode == 0, whole.stderr
    whole_s = json.loads(whole.stdout)["seconds"]
    cache = tmp_path / "map.tiles"
    proc = subprocess.Popen(_command(*args, "--out", tmp_path / "map.npz"), cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(cache.glob("tile-*.npz"))) < 96:  # half of the 192
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert wait_until_gone(lambda: in_session(proc.pid)) == []
    kept = len(list(cache.glob("tile-*.npz")))
    assert 0 < kept < 192 and not (tmp_path / "map.npz").exists()
    rerun = subprocess.run(_command(*args, "--out", tmp_path / "map.npz"), capture_output=True, text=True,
                           cwd=tmp_path, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    payload = json.loads(rerun.stdout)
    assert payload["tiles"] == 192 and payload["tiles_from_cache"] >= kept - 2 > 0  # (the last may be mid-rename)
    assert payload["seconds"] < 0.8 * whole_s, (payload["seconds"], whole_s)  # about half: clearly less
    _assert_same(np.load(tmp_path / "whole.npz"), np.load(tmp_path / "map.npz"))


@needs_proc
def test_a_map_on_a_dask_cluster_equals_the_local_one(tmp_path):
    """A scheduler and two workers started as a user starts them (dask scheduler, dask worker), on this machine:
    the map's fields equal the local run's bit for bit, and every process ends with the cluster."""
    pytest.importorskip("distributed")
    dem = _site(tmp_path, 40, 32)
    args = ("map", "juno", "--heightmap", dem, "--headings", "4", "--tile", "8", "--quiet", "--json", "--no-cache")
    local = subprocess.run(_command(*args, "--out", tmp_path / "local.npz"), capture_output=True, text=True,
                           cwd=tmp_path, timeout=300)
    assert local.returncode == 0, local.stderr
    dask = [sys.executable, "-m", "dask"]  # the 'dask' command of this interpreter's environment
    file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen([*dask, "scheduler", "--scheduler-file", str(file), "--port", "0", "--no-dashboard"],
                                 cwd=tmp_path, start_new_session=True, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    workers = []
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        for _ in range(2):
            workers.append(subprocess.Popen([*dask, "worker", address, "--nthreads", "1", "--no-dashboard"],
                                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                            start_new_session=True))
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        remote = subprocess.run(_command(*args, "--out", tmp_path / "remote.npz", "--scheduler", address),
                                capture_output=True, text=True, cwd=tmp_path, timeout=300)
        assert remote.returncode == 0, remote.stderr
        assert json.loads(remote.stdout)["workers"] == 2
    finally:
        for p in workers + [scheduler]:
            p.send_signal(signal.SIGTERM)
        for p in workers + [scheduler]:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
    sessions = [p.pid for p in workers + [scheduler]]  # each started its own session: the nannies' children too
    assert wait_until_gone(lambda: [pid for sid in sessions for pid in in_session(sid)]) == []
    _assert_same(np.load(tmp_path / "local.npz"), np.load(tmp_path / "remote.npz"))


def _geotiff(path, n: int, origin=(500000.0, 4000000.0)):
    """An n x n float32 GeoTIFF at 1 m posts (UTM 33N), gentle swells on a 0.6 deg fall, written in row blocks."""
    rasterio = pytest.importorskip("rasterio")
    from rasterio.transform import from_origin
    from rasterio.windows import Window

    with rasterio.open(path, "w", driver="GTiff", height=n, width=n, count=1, dtype="float32", crs="EPSG:32633",
                       transform=from_origin(origin[0], origin[1] + n, 1.0, 1.0)) as target:
        for r0 in range(0, n, 500):
            rows = np.arange(r0, min(r0 + 500, n))[:, None]
            cols = np.arange(n)[None, :]
            z = 1500 + 0.5 * np.sin(cols / 37.0) * np.cos(rows / 41.0) + 0.01 * cols
            target.write(z.astype("float32"), 1, window=Window(0, r0, n, rows.shape[0]))
    return path


REGION = "500100:500300,4000100:4000300"


def test_a_region_of_a_raster_is_read_by_window_and_maps_as_the_whole_raster_does(cli, tmp_path, monkeypatch):
    """The window (the region, the rover's reach and 32 nodes of the spline's reach) gives the fields of the map on
    the whole raster to round-off: the interpolating spline's dependence on a node decays by 0.27 a node."""
    dem = _geotiff(tmp_path / "dtm.tif", 600)
    from rover_pin.dem import read_dem

    window = read_dem(dem, region=((500100.0, 500300.0), (4000100.0, 4000300.0)), reach_m=1.0)
    assert window.window is not None and window.heightmap.z_m.size < 0.25 * 600 * 600
    assert window.bounds_m == read_dem(dem).bounds_m
    args = ("--region", REGION, "--step", "10", "--headings", "2", "--no-cache")
    by_window, a = _map(cli, dem, tmp_path / "a.npz", *args)
    assert by_window["placed"] == by_window["poses"]
    import rover_pin.maps

    monkeypatch.setattr(rover_pin.maps, "read_dem", lambda path, **_: read_dem(path))  # the whole raster, as before
    whole, b = _map(cli, dem, tmp_path / "b.npz", *args)
    assert whole["poses"] == by_window["poses"]
    for name in FIELDS_EXACT + ("min_required_friction",):
        if a[name].dtype == bool or a[name].dtype.kind == "i":
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        elif name == "min_required_friction":  # mu* is determined to about 2e-9 (traction.RATIO_RTOL: Clarabel's
            # blocks end almost solved, and a map stops on Newton's predicted error): a round-off apart, two maps may
            # stop one cone program apart
            np.testing.assert_allclose(a[name], b[name], rtol=0, atol=5e-9, err_msg=name)
        else:
            np.testing.assert_allclose(a[name], b[name], rtol=1e-9, atol=1e-12, err_msg=name)


PEAK = ("import resource, sys\nfrom rover_pin.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n"
        "    pass\nprint(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n")


def test_a_region_of_a_large_raster_peaks_as_the_same_region_of_a_small_one(tmp_path):
    """A 200 m region of a 6000 x 6000 float32 GeoTIFF (144 MB) against the same region of a 400 x 400 one: the peak
    resident memory of the two commands within 60 MB (before, the whole raster and its spline: 14.5 GB)."""
    peaks = {}
    for name, n in (("large", 6000), ("small", 400)):
        dem = _geotiff(tmp_path / f"{name}.tif", n)
        run = subprocess.run([sys.executable, "-c", PEAK, "map", "juno", "--heightmap", str(dem), "--region", REGION,
                              "--step", "10", "--headings", "2", "--jobs", "1", "--quiet", "--no-cache"],
                             capture_output=True, text=True, cwd=tmp_path, timeout=300)
        assert run.returncode == 0, run.stderr
        peaks[name] = int(run.stderr.strip().splitlines()[-1]) / 1024  # ru_maxrss is in KiB on Linux [MiB]
        (tmp_path / f"{name}.tif").unlink()
    assert peaks["large"] - peaks["small"] < 60, peaks


def _pds3_dtm(path, lines: int = 64, samples: int = 80):
    """A PDS3 .IMG written as HiRISE DTMs are (an attached label, PC_REAL 32-bit posts, an equirectangular Mars
    projection at 1 m, MISSING_CONSTANT 16#FF7FFFFB#), with one missing post."""
    z = (1500 + np.fromfunction(lambda r, c: 0.3 * np.sin(c / 7.0) * np.cos(r / 5.0), (lines, samples)))
    z = z.astype("<f4")
    z[30, 40] = np.frombuffer(bytes.fromhex("fbff7fff"), "<f4")[0]  # the missing constant, 0xFF7FFFFB
    fields = [("PDS_VERSION_ID", "PDS3"), ("RECORD_TYPE", "FIXED_LENGTH"), ("RECORD_BYTES", samples * 4),
              ("FILE_RECORDS", lines + 12), ("LABEL_RECORDS", 12), ("^IMAGE", 13),
              ("OBJECT", "IMAGE_MAP_PROJECTION"), ("MAP_PROJECTION_TYPE", '"EQUIRECTANGULAR"'),
              ("A_AXIS_RADIUS", "3396.19 <KM>"), ("B_AXIS_RADIUS", "3396.19 <KM>"),
              ("C_AXIS_RADIUS", "3396.19 <KM>"), ("COORDINATE_SYSTEM_NAME", "PLANETOCENTRIC"),
              ("POSITIVE_LONGITUDE_DIRECTION", "EAST"), ("CENTER_LATITUDE", "0.0 <DEG>"),
              ("CENTER_LONGITUDE", "180.0 <DEG>"), ("MAP_SCALE", "1.0 <METERS/PIXEL>"),
              ("MAP_RESOLUTION", "59274.697 <PIX/DEG>"), ("LINE_PROJECTION_OFFSET", "59.2747 <PIXEL>"),
              ("SAMPLE_PROJECTION_OFFSET", "-100.0 <PIXEL>"), ("END_OBJECT", "IMAGE_MAP_PROJECTION"),
              ("OBJECT", "IMAGE"), ("LINES", lines), ("LINE_SAMPLES", samples), ("SAMPLE_TYPE", "PC_REAL"),
              ("SAMPLE_BITS", 32), ("BANDS", 1), ("MISSING_CONSTANT", "16#FF7FFFFB#"), ("END_OBJECT", "IMAGE")]
    label = ("\r\n".join(f"{k} = {v}" for k, v in fields) + "\r\nEND\r\n").encode()
    assert len(label) <= 12 * samples * 4
    path.write_bytes(label + b" " * (12 * samples * 4 - len(label)) + z.tobytes())
    return path


def test_a_pds3_img_dtm_reads_through_rasterio_and_maps(cli, tmp_path):
    """rasterio's own GDAL reads a PDS3 .IMG DTM (its PDS driver): metres, the label's missing constant a hole."""
    pytest.importorskip("rasterio")
    dem = _pds3_dtm(tmp_path / "DTEEC_TEST.IMG")
    payload, fields = _map(cli, dem, tmp_path / "m.npz", "--no-cache")
    assert payload["placed"] > 0.5 * payload["poses"] and payload["reasons"]["a hole"] > 0
    assert fields["x_m"][1] - fields["x_m"][0] == pytest.approx(1.0)  # MAP_SCALE 1 m/pixel

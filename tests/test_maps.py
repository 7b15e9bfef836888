"""Traversability maps (issue 26): every cell of a map is the ``analyze --3d`` answer at that pose; a plane maps
uniformly to the slope's answer; a cliff and holes are refused with their reasons; bad input is one line; the
tip-over margin is the hand statics' atan(b / h) - slope."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rover_pin.maps import REASONS
from tests.conftest import run_cli

RNG_SEED = 20261218


def _site(tmp_path, holes=False, cliff=False, name="site.npz"):
    """A rough synthetic DEM at 0.5 m spacing: two sine swells, a cross-fall, and on request a hole of no-data
    cells and a 4 m cliff (a step the spline turns into a ramp steeper than 75 deg)."""
    x, y = np.arange(0.0, 16.0, 0.5), np.arange(0.0, 12.0, 0.5)
    X, Y = np.meshgrid(x, y)
    z = 0.25 * np.sin(X / 2.1) + 0.15 * np.cos(Y / 1.7) + 0.04 * X + 0.02 * np.sin(X * Y / 9.0)
    if holes:
        z[10:12, 14:16] = np.nan
    if cliff:
        z[:, x >= 12.0] += 4.0
    path = tmp_path / name
    np.savez(path, x_m=x, y_m=y, z_m=z)
    return path


def _map(path, tmp_path, *args):
    out = run_cli("map", "juno", "--heightmap", path, "--out", tmp_path / "map.npz", "--json", *args)
    assert out.status == 0, out.stderr
    with np.load(tmp_path / "map.npz", allow_pickle=False) as data:
        fields = {k: data[k] for k in data.files}
    return json.loads(out.stdout), fields


def _analyze(path, x, y, heading):
    out = run_cli("analyze", "juno", "--3d", "--heightmap", path, "--x", repr(float(x)), "--y", repr(float(y)),
                  "--heading", repr(float(heading)), "--json")
    return out


def _check_cell(fields, path, k, j, i):
    heading, x, y = fields["heading_deg"][k], fields["x_m"][i], fields["y_m"][j]
    out = _analyze(path, x, y, heading)
    if not fields["placed"][k, j, i]:
        return out.status  # analyze refuses it too (checked by the caller)
    assert out.status == 0, out.stderr
    data = json.loads(out.stdout)
    ind = data["indicators"]
    rtol = 1e-6
    assert fields["wheels_in_contact"][k, j, i] == data["wheels_in_contact"]
    assert fields["min_normal_N"][k, j, i] == pytest.approx(ind["min_normal_N"], rel=rtol, abs=1e-6)
    assert fields["max_friction_ratio"][k, j, i] == pytest.approx(ind["max_friction_ratio"], rel=rtol)
    assert fields["stability_margin_m"][k, j, i] == pytest.approx(ind["stability_margin_m"], rel=rtol, abs=1e-9)
    assert fields["tip_over_margin_deg"][k, j, i] == pytest.approx(ind["tip_over_margin_deg"], rel=rtol)
    torque = max(abs(w["drive_torque_Nm"]) for w in data["wheels"])
    assert fields["max_drive_torque_Nm"][k, j, i] == pytest.approx(torque, rel=rtol, abs=1e-9)
    return 0


@pytest.mark.parametrize("holes", [False, True], ids=["rough", "with-holes"])
def test_random_cells_equal_analyze_3d_at_the_same_pose(tmp_path, holes):
    path = _site(tmp_path, holes=holes)
    summary, fields = _map(path, tmp_path, "--headings", "3", "--step", "1.0")
    assert summary["poses"] == fields["placed"].size and summary["placed"] == int(fields["placed"].sum())
    rng = np.random.default_rng(RNG_SEED)
    placed = np.argwhere(fields["placed"])
    for k, j, i in placed[rng.choice(len(placed), size=6, replace=False)]:
        _check_cell(fields, path, k, j, i)
    if holes:
        refused = np.argwhere(fields["reason"] == 2)
        assert len(refused) and summary["reasons"]["a hole"] == len(refused)
        k, j, i = refused[len(refused) // 2]
        out = _analyze(path, fields["x_m"][i], fields["y_m"][j], fields["heading_deg"][k])
        assert out.status == 2 and "holes" in out.stderr
        assert np.isnan(fields["max_friction_ratio"][k, j, i])


def test_a_plane_maps_uniformly_to_the_slope_answer(tmp_path):
    """z = tan(8 deg) x over the whole DEM: every placed cell at a heading equals 'analyze --3d --slope 8 --heading
    H' (the same plane through the origin)."""
    x, y = np.arange(0.0, 10.0, 0.5), np.arange(0.0, 8.0, 0.5)
    z = math.tan(math.radians(8.0)) * np.meshgrid(x, y)[0]
    path = tmp_path / "plane.npz"
    np.savez(path, x_m=x, y_m=y, z_m=z)
    summary, fields = _map(path, tmp_path, "--heading-list", "0,90,210")
    placed = fields["placed"]
    assert placed[:, 4:-4, 4:-4].all() and (fields["reason"][~placed] == 1).all()  # only the edges are off the map
    for k, heading in enumerate(fields["heading_deg"]):
        out = run_cli("analyze", "juno", "--3d", "--slope", "8", "--heading", repr(float(heading)), "--json")
        ind = json.loads(out.stdout)["indicators"]
        for name in ("min_normal_N", "max_friction_ratio", "stability_margin_m", "tip_over_margin_deg"):
            values = fields[name][k][placed[k]]
            assert values == pytest.approx(np.full(values.shape, ind[name]), rel=1e-6, abs=1e-6), name
    assert summary["traversable"] == int(fields["traversable"].sum())


def test_a_cliff_is_not_crossed_and_says_why(tmp_path):
    """Across the step the rover either cannot be placed (it tips, or no three wheels carry it), with the reason
    recorded, or it could stand only with a friction ratio no soil supplies: with mu = 1 nothing there is
    traversable, while the swells beside it are."""
    path = _site(tmp_path, cliff=True)
    summary, fields = _map(path, tmp_path, "--headings", "4", "--step", "0.5", "--mu", "1")
    x = fields["x_m"]
    across = (x > 11.2) & (x < 12.3)  # the rover's wheelbase straddles the step there
    inner = fields["placed"][:, 4:-4, across]
    reasons = fields["reason"][:, 4:-4, across][~inner]
    assert inner.mean() < 0.2 and set(np.unique(reasons)) <= {3, 4, 6}
    assert not fields["traversable"][:, 4:-4, across].any()
    assert np.all(fields["max_friction_ratio"][:, 4:-4, across][inner] > 1.0)
    assert fields["traversable"][:, 4:-4, x < 10.0].mean() > 0.5
    counted = summary["reasons"]["tips"] + summary["reasons"]["cannot stand"] + summary["reasons"]["two contacts"]
    assert counted == int(np.isin(fields["reason"], [3, 4, 6]).sum())
    assert set(summary["reasons"]) == set(REASONS.values())
    # the step's foot and the spline's ringing beside it (two cells), curved more sharply than the wheel: a rim
    # there meets the ground twice, only near the step (half Juno's 0.82 m wheelbase plus its 0.25 m radius plus
    # two 0.5 m cells), and analyze refuses it so
    two = np.argwhere(fields["reason"] == 6)
    assert len(two) and np.all(np.abs(x[two[:, 2]] - 12.0) <= 0.41 + 0.25 + 1.0)
    k, j, i = two[len(two) // 2]
    out = _analyze(path, x[i], fields["y_m"][j], fields["heading_deg"][k])
    assert out.status == 2 and "two places" in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_the_tip_over_margin_is_hand_statics():
    """A rigid four-wheeler, COM centred at height h above flat ground, half-track b, half-wheelbase L > b: it tips
    first over a side edge, at atan(b / h); on a cross-slope s (heading 90, left side downhill) atan(b / h) - s;
    the envelope of 'stability' (gravity responses, an independent computation) gives the same slope."""
    from rover_pin.indicators import indicators_3d
    from rover_pin.observative import SpatialProblem, analyze3d
    from rover_pin.stability import envelope
    from rover_pin.terrain import Plane
    from tests.test_spatial import four_wheeler

    rover = four_wheeler(com=(0.0, 0.0, 0.15), front=0.8, rear=-0.8, half_track=0.35, radius=0.12)
    h = float(SpatialProblem(rover).kin.com_in_world_m[2])
    flat = indicators_3d(analyze3d(rover, Plane(0.0)), rover)["tip_over_margin_deg"]
    assert flat == pytest.approx(math.degrees(math.atan(0.35 / h)), rel=1e-9)
    across = indicators_3d(analyze3d(rover, Plane(10.0), yaw_deg=90.0), rover)["tip_over_margin_deg"]
    assert across == pytest.approx(math.degrees(math.atan(0.35 / h)) - 10.0, rel=1e-9)
    limit = envelope(rover, [90.0])["headings"][0]["max_slope_deg"]
    assert flat == pytest.approx(limit, rel=1e-9)


def test_the_map_on_worker_processes_equals_the_map_in_process(tmp_path):
    path = _site(tmp_path)
    one, fields_one = _map(path, tmp_path, "--headings", "2", "--step", "1.0", "--jobs", "1", "--no-cache")
    two, fields_two = _map(path, tmp_path, "--headings", "2", "--step", "1.0", "--jobs", "2", "--no-cache")
    assert one["workers"] == 0 and two["workers"] == 2 and two["poses"] == one["poses"]
    for name in ("placed", "reason", "wheels_in_contact", "min_normal_N", "max_friction_ratio", "tip_over_margin_deg",
                 "min_required_friction"):  # a tile's chunks are the same on any worker: bit for bit
        assert np.array_equal(fields_one[name], fields_two[name], equal_nan=True), name


def test_with_two_jobs_the_command_solves_tiles_beside_its_worker(tmp_path, monkeypatch):
    """--jobs 2: one worker process and the calling process share the tiles (the caller starts at once, while its
    worker imports and builds the rover), each tile solved once, and the map is the in-process one bit for bit."""
    import rover_pin.maps.executors as executors
    from rover_pin.commands.model import load_rover
    from rover_pin.maps import grid, read_dem, traversability_map

    dem = read_dem(_site(tmp_path))
    gx, gy = grid(dem)
    gx, gy = gx[::2], gy[::2]
    rover, source = load_rover("juno", spatial=True), ("juno", None, {"spatial": True})
    alone = traversability_map(rover, dem, gx, gy, np.array([0.0, 120.0]), jobs=1, tile_cells=4)
    here = []
    solve = executors.TileSolver.__call__
    monkeypatch.setattr(executors.TileSolver, "__call__", lambda self, x, y, yaw, stop=None: here.append(x.size) or
                        solve(self, x, y, yaw, stop))
    shared = traversability_map(rover, dem, gx, gy, np.array([0.0, 120.0]), jobs=2, rover_source=source,
                                tile_cells=4)
    assert shared.workers == 2 and shared.tiles >= 4
    assert 1 <= len(here) < shared.tiles  # the caller's share; the worker solved the rest
    for name in ("placed", "reason", "min_normal_N", "max_friction_ratio", "min_required_friction"):
        assert np.array_equal(alone.fields[name], shared.fields[name], equal_nan=True), name


def test_the_npz_carries_provenance_and_the_figure_is_drawn(tmp_path):
    path = _site(tmp_path)
    out = run_cli("map", "juno", "--heightmap", path, "--headings", "2", "--step", "2", "--mu", "0.5",
                  "--out", tmp_path / "m.npz", "--plot", tmp_path / "m.svg", "--json")
    assert out.status == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["files"] == {"npz": str(tmp_path / "m.npz"), "plot": str(tmp_path / "m.svg")}
    with np.load(tmp_path / "m.npz", allow_pickle=False) as data:
        meta = json.loads(str(data["meta_json"]))
        assert data["max_friction_ratio"].shape == (2, data["y_m"].size, data["x_m"].size)
        assert data["traversable_fraction"].shape == (data["y_m"].size, data["x_m"].size)
    assert meta["heightmap_sha256"] == summary["heightmap_sha256"] and meta["rover"] == "juno_a"
    assert meta["mu"] == 0.5 and "rover_pin_version" in meta
    assert (tmp_path / "m.svg").read_text().lstrip().startswith("<?xml")


@pytest.mark.parametrize("extra, fragment", [
    (["--region", "0:100,0:5"], "--region"),
    (["--step", "0.01"], "--step"),
    (["--heading-list", "0,90", "--headings", "3"], "not allowed with"),
    (["--plot", "map.gif"], "--plot"),
    (["--per-heading"], "--per-heading"),
    (["--stiffness", "1,2"], "--stiffness"),
    (["--geotiff", "m.tif"], "--geotiff"),
])
def test_bad_map_options_are_one_line(tmp_path, extra, fragment):
    path = _site(tmp_path)
    out = run_cli("map", "juno", "--heightmap", path, *extra)
    assert out.status == 2 and len(out.stderr.strip().splitlines()) == 1 and fragment in out.stderr, out.stderr


@pytest.mark.parametrize("z, fragment", [
    (np.full((6, 7), np.nan), "no heights"),
    (np.zeros((7, 6)), "shape"),
    (np.zeros((2, 2)), "at least 4"),
])
def test_bad_dems_are_one_line(tmp_path, z, fragment):
    path = tmp_path / "bad.npz"
    np.savez(path, x_m=np.arange(z.shape[1] if z.shape != (7, 6) else 7, dtype=float),
             y_m=np.arange(z.shape[0] if z.shape != (7, 6) else 6, dtype=float), z_m=z)
    out = run_cli("map", "juno", "--heightmap", path)
    assert out.status == 2 and len(out.stderr.strip().splitlines()) == 1 and fragment in out.stderr, out.stderr


def test_a_geotiff_round_trips_its_georeferencing(tmp_path):
    rasterio = pytest.importorskip("rasterio")
    from rasterio.transform import from_origin

    x0, y_top, cell = 500000.0, 4200012.0, 0.5
    ny, nx = 24, 32
    z = np.fromfunction(lambda j, i: 0.2 * np.sin(i / 4.0) + 0.1 * np.cos(j / 3.0), (ny, nx))
    source = tmp_path / "dem.tif"
    with rasterio.open(source, "w", driver="GTiff", height=ny, width=nx, count=1, dtype="float64",
                       crs="EPSG:32633", transform=from_origin(x0, y_top, cell, cell), nodata=-9999.0) as dst:
        dst.write(z, 1)
    out = run_cli("map", "juno", "--heightmap", source, "--headings", "2", "--step", "1", "--geotiff",
                  tmp_path / "map.tif", "--json")
    assert out.status == 0, out.stderr
    with rasterio.open(tmp_path / "map.tif") as result:
        assert result.crs.to_epsg() == 32633 and result.count >= 9
        assert result.transform.a == pytest.approx(1.0) and result.transform.e == pytest.approx(-1.0)
        west, north = result.transform.c, result.transform.f
        assert west + 0.5 == pytest.approx(x0 + cell / 2)  # the first cell is centred on the DEM's first centre
        top_centre = north - 0.5
        assert y_top - ny * cell < top_centre < y_top and (y_top - cell / 2 - top_centre) % 1.0 == pytest.approx(
            (ny - 1) * cell % 1.0)
        names = result.descriptions
        assert "max_friction_ratio (best heading)" in names and "traversable_fraction" in names
    geographic = tmp_path / "wgs84.tif"
    with rasterio.open(geographic, "w", driver="GTiff", height=ny, width=nx, count=1, dtype="float64",
                       crs="EPSG:4326", transform=from_origin(13.0, 45.0, 1e-5, 1e-5)) as dst:
        dst.write(z, 1)
    refused = run_cli("map", "juno", "--heightmap", geographic)
    assert refused.status == 2 and "reproject" in refused.stderr


@pytest.mark.parametrize("which", ["juno", "steered"])
def test_the_rigid_terms_are_pinocchio_at_every_root_pose(tmp_path, which):
    """The map's terms at a root pose, derived from one reference pose (M constant in the root frame, points
    o + R p0, Jacobians rotated, g = -m Jcom^T g_world), equal Pinocchio's crba, generalized gravity, COM Jacobian
    and joint Jacobians computed at each configuration: Juno (mimic-coupled wheels) and a four-wheeler whose
    wheels hang below steering joints (locked at neutral, so not the root's children)."""
    from rover_pin.commands.model import load_rover
    from rover_pin.maps import RestingReactions
    from rover_pin.poses import Poses
    from rover_pin.terrain import Plane
    from tests.rocker_bogie import steered_four_wheeler_urdf

    if which == "steered":
        path = tmp_path / "steered.urdf"
        path.write_text(steered_four_wheeler_urdf())
        which = str(path)
    rover = load_rover(which, spatial=True)
    reactions = RestingReactions(rover, Plane(0.0))
    rng = np.random.default_rng(RNG_SEED)
    n = 25
    x, y, z = rng.uniform(-50.0, 50.0, (3, n))
    roll, pitch = rng.uniform(-0.6, 0.6, (2, n))
    yaw = rng.uniform(-math.pi, math.pi, n)
    derived = reactions._rigid_terms(x, y, z, roll, pitch, yaw)
    nan = np.full((n, len(rover.wheels)), np.nan)
    poses = Poses(z, roll, pitch, nan, nan, nan, nan, np.ones(n, bool), np.zeros(n, bool), np.zeros(n, bool))
    computed = reactions._pinocchio_terms(reactions.poses.configurations(x, y, yaw, poses))
    names = ("mass", "gravity", "jcom", "com", "rotation", "jacobians", "centres")
    assert derived[0].shape == computed[0].shape[1:]  # one M for every pose
    for name, a, b in zip(names, derived, computed):
        scale = float(np.max(np.abs(b)))
        np.testing.assert_allclose(np.broadcast_to(a, b.shape), b, rtol=0, atol=1e-12 * scale, err_msg=name)


def test_the_least_squares_solutions_are_pinv():
    """The map's least-squares step (normal equations where well conditioned) equals numpy's pinv (rcond 1e-10)
    on seeded random systems, regular, ill-conditioned and rank-deficient (where it must take the SVD)."""
    from rover_pin.maps import _least_squares

    rng = np.random.default_rng(RNG_SEED)
    a = rng.normal(size=(60, 11, 2))
    a[20:40, :, 1] = a[20:40, :, 0] * (1.0 + 1e-9)  # nearly dependent columns: pinv's cut decides
    a[40:, :, 1] = 0.0  # rank-deficient
    b = rng.normal(size=(60, 11, 5))
    np.testing.assert_allclose(_least_squares(a, b), np.linalg.pinv(a, rcond=1e-10) @ b, rtol=1e-9, atol=1e-9)


def test_a_utm_geotiff_maps_as_analyze_reads_it(tmp_path):
    """A GeoTIFF in UTM coordinates (northing 4.2e6 m) at 1 500 m elevation, where a double resolves 1e-9 m: the
    map and ``analyze --3d`` both solve in the DEM's local frame, and random cells agree to 1e-6, positions
    reported in the world frame; the same ground at the origin gives the same indicators (translation)."""
    rasterio = pytest.importorskip("rasterio")
    from rasterio.transform import from_origin

    local = _site(tmp_path)
    with np.load(local) as site:
        x, y, z = site["x_m"], site["y_m"], site["z_m"]
    x0, y0, z0 = 612345.25, 4213456.75, 1500.0
    source = tmp_path / "utm.tif"
    with rasterio.open(source, "w", driver="GTiff", height=y.size, width=x.size, count=1, dtype="float64",
                       crs="EPSG:32633", transform=from_origin(x0 - 0.25, y0 + y[-1] + 0.25, 0.5, 0.5)) as dst:
        dst.write((z + z0)[::-1], 1)
    summary, fields = _map(source, tmp_path, "--headings", "2", "--step", "1.0")
    _, at_origin = _map(local, tmp_path, "--headings", "2", "--step", "1.0")
    np.testing.assert_allclose(fields["x_m"], at_origin["x_m"] + x0, rtol=0, atol=1e-6)
    assert np.array_equal(fields["placed"], at_origin["placed"])
    for name in ("min_normal_N", "stability_margin_m", "tip_over_margin_deg"):
        np.testing.assert_allclose(fields[name], at_origin[name], rtol=1e-9, atol=1e-9, err_msg=name)
    rng = np.random.default_rng(RNG_SEED)
    placed = np.argwhere(fields["placed"])
    for k, j, i in placed[rng.choice(len(placed), size=3, replace=False)]:
        _check_cell(fields, source, k, j, i)
    k, j, i = placed[0]
    out = _analyze(source, fields["x_m"][i], fields["y_m"][j], fields["heading_deg"][k])
    com = json.loads(out.stdout)["com_in_world_m"]
    assert abs(com[0] - fields["x_m"][i]) < 1.0 and abs(com[1] - fields["y_m"][j]) < 1.0 and com[2] > z0


def test_map_view_opens_the_best_heading_of_the_nearest_cell(tmp_path):
    """--view X,Y: the nearest cell, at the heading of the lowest required friction ratio among those that place
    the rover (checked here against the fields), written as a scene with --view-html; the JSON stays one document
    on stdout; a point off the map and a cell where the rover stands nowhere are one-line refusals."""
    path = _site(tmp_path, cliff=True)
    page = tmp_path / "cell.html"
    out = run_cli("map", "juno", "--heightmap", path, "--headings", "4", "--step", "1.0", "--out",
                  tmp_path / "map.npz", "--view", "6.3,5.8", "--view-html", page, "--json")
    assert out.status == 0, out.stderr
    summary = json.loads(out.stdout)
    with np.load(tmp_path / "map.npz") as data:
        x, y, heading = data["x_m"], data["y_m"], data["heading_deg"]
        i, j = int(np.argmin(np.abs(x - 6.3))), int(np.argmin(np.abs(y - 5.8)))
        ratio = np.where(data["placed"][:, j, i], data["max_friction_ratio"][:, j, i], np.inf)
    cell = summary["view"]
    assert (cell["x_m"], cell["y_m"]) == (x[i], y[j]) and cell["heading_deg"] == heading[int(np.argmin(ratio))]
    assert cell["max_friction_ratio"] == pytest.approx(float(ratio.min()), rel=1e-12)
    assert page.stat().st_size > 1000 and "wrote" in out.stderr
    off = run_cli("map", "juno", "--heightmap", path, "--headings", "2", "--step", "2.0", "--view", "99,5")
    assert off.status == 2 and "--view" in off.stderr and len(off.stderr.strip().splitlines()) == 1
    with np.load(tmp_path / "map.npz") as data:
        nowhere = np.argwhere(~data["placed"].any(axis=0))
    assert len(nowhere)  # the cliff
    j, i = nowhere[len(nowhere) // 2]
    refused = run_cli("map", "juno", "--heightmap", path, "--headings", "4", "--step", "1.0", "--view",
                      f"{x[i]},{y[j]}")
    assert refused.status == 2 and "stands at no heading" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1


def test_the_geotiff_is_cloud_optimized(tmp_path):
    """--geotiff writes a COG (GDAL's COG driver): LAYOUT=COG in its image-structure tags, tiled and compressed, with
    overviews where the raster is larger than a tile; the values are the map's (issue 40)."""
    rasterio = pytest.importorskip("rasterio")
    from rasterio.transform import from_origin

    ny, nx = 300, 340  # larger than a 256-pixel tile: overviews
    z = np.fromfunction(lambda j, i: 0.2 * np.sin(i / 9.0) + 0.1 * np.cos(j / 7.0), (ny, nx))
    source = tmp_path / "dem.tif"
    with rasterio.open(source, "w", driver="GTiff", height=ny, width=nx, count=1, dtype="float64",
                       crs="EPSG:32633", transform=from_origin(500000.0, 4200000.0, 1.0, 1.0)) as dst:
        dst.write(z, 1)
    out = run_cli("map", "juno", "--heightmap", source, "--headings", "1", "--geotiff", tmp_path / "map.tif",
                  "--out", tmp_path / "map.npz", "--traction", "split", "--json")  # the file's layout is tested here:
    # the split's rule alone maps the 100 000 poses it needs in half the time
    assert out.status == 0, out.stderr
    with rasterio.open(tmp_path / "map.tif") as cog:
        assert cog.tags(ns="IMAGE_STRUCTURE").get("LAYOUT") == "COG"
        assert cog.profile.get("tiled") and cog.compression is not None and cog.overviews(1)
        k = list(cog.descriptions).index("max_friction_ratio (best heading)") + 1
        band = cog.read(k)[::-1]  # north up in the file
    fields = np.load(tmp_path / "map.npz")
    np.testing.assert_allclose(band, fields["max_friction_ratio"][0].astype(np.float32), equal_nan=True)
    assert not list(tmp_path.glob(".*.tmp.tif"))  # no temporary left beside it


@pytest.mark.parametrize("rule", ["best", "all"])
def test_the_costmap_is_a_ros_map_of_the_maps_grid(tmp_path, rule):
    """--costmap MAP.yaml: the YAML a ROS map_server (ROS 1 or Nav2) reads, and a P5 PGM of nx x ny whose first row
    is the map's largest y; occupied where the rover cannot go (by the heading rule), unknown over the DEM's hole."""
    path = _site(tmp_path, holes=True, cliff=True)
    out = run_cli("map", "juno", "--heightmap", path, "--headings", "4", "--mu", "0.6", "--out", tmp_path / "map.npz",
                  "--costmap", tmp_path / "cost.yaml", "--costmap-heading", rule, "--json")
    assert out.status == 0, out.stderr
    payload = json.loads(out.stdout)
    yaml = dict(line.split(": ", 1) for line in (tmp_path / "cost.yaml").read_text().splitlines())
    assert {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"} <= set(yaml)
    assert yaml["image"] == "cost.pgm" and yaml["negate"] == "0" and float(yaml["resolution"]) == pytest.approx(0.5)
    fields = np.load(tmp_path / "map.npz")
    x, y = fields["x_m"], fields["y_m"]
    origin = [float(v) for v in yaml["origin"].strip("[]").split(",")]
    assert origin == pytest.approx([x[0] - 0.25, y[0] - 0.25, 0.0])
    data = (tmp_path / "cost.pgm").read_bytes()
    lines = data.split(b"\n", 3)
    assert lines[0] == b"P5" and lines[2] == f"{x.size} {y.size}".encode() and lines[3][:4] == b"255\n"
    pixels = np.frombuffer(lines[3][4:], np.uint8).reshape(y.size, x.size)[::-1]
    traversable = fields["traversable"]
    free = traversable.any(axis=0) if rule == "best" else traversable.all(axis=0)
    unknown = pixels == 205
    reasons = fields["reason"][:, unknown]
    assert np.all((reasons == 1) | (reasons == 2))  # no data: a wheel off the DEM or on its hole
    assert np.all(unknown[np.all(fields["reason"] == 2, axis=0)])  # the hole's cells are unknown, not occupied
    assert np.array_equal(pixels[~unknown] == 254, free[~unknown])
    assert np.array_equal(pixels[~unknown] == 0, ~free[~unknown])
    p_occupied = (255 - pixels[~unknown & ~free]) / 255.0  # map_server's trinary reading, negate 0
    assert np.all(p_occupied > float(yaml["occupied_thresh"]))
    assert payload["costmap"]["occupied"] == int((pixels == 0).sum()) and payload["files"]["costmap"]

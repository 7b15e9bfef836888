"""Study points: one picklable point runner, and the batched runner of points that share a rover and set-up.

A *task* is a JSON-serialisable dict (URDF text, soil, terrain, drive, duration, parameters). Its cache key is the
SHA-256 of the task and rover-pin's version, so a rerun with the same inputs reuses finished points and an
interrupted study resumes where it stopped. A point that fails (a wheel sinks, an invalid model) is returned as
``{"failed": true, "reason": ...}``; it does not abort the study. :mod:`.execution` runs many tasks (cache, local
processes or Dask).
"""

from __future__ import annotations

import hashlib
import json
from functools import partial

from .. import __version__
from ..errors import RoverPinError


RESULT_KEYS = ("wheels", "accel_m_s2", "speed_mean_m_s", "window_s", "integration_wall_s", "failed", "reason",
               "warnings", "drawbar_pull_sum_N", "front_load_share")
"""Keys of a finished point that are results; every other key is one of the point's parameters."""

POINT_FORMAT = 2
"""Version of a finished point's fields (2: warnings, mean speed, determinacy); a change invalidates the cache."""


def task_key(task: dict) -> str:
    blob = json.dumps(task, sort_keys=True, default=str) + __version__ + f"/point{POINT_FORMAT}"
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:32]


def run_point(task: dict) -> dict:
    """Run one study point: the predictive simulation and the observative solve at its mean acceleration."""
    from ..predictive.simulate import run_simulation

    point = dict(task["param"])
    try:
        model = _point_model(task, _point_rover(task))
        run = run_simulation(model, task["duration_s"], rate_hz=task.get("rate_hz", 25.0))
    except RoverPinError as e:
        point.update({"failed": True, "reason": str(e)})
        return point
    return _point_result(task, run, model)


def _point_rover(task: dict):
    from ..model import rover_from_urdf_bytes

    return rover_from_urdf_bytes(task["urdf"].encode("utf-8"), source="study URDF", **task.get("rover_options", {}))


def _point_model(task: dict, rover, terrain=None):
    """The task's predictive model on ``rover`` (and ``terrain``, when points share one)."""
    from ..observative import split_weights
    from ..predictive.drive import SpeedDrive, trapezoid
    from ..predictive.dynamics import PredictiveModel
    from ..terrain import Plane
    from ..terramechanics import soil_from_mapping

    soil = soil_from_mapping(dict(task["soil"]), task["soil"].get("name", "soil"), "study")
    terrain = terrain or Plane(task.get("slope_deg", 0.0))
    drive_spec = task["drive"]
    if drive_spec["kind"] == "speed":
        drive = SpeedDrive(drive_spec["omega_rad_s"], drive_spec.get("drawbar_N", 0.0))
    else:
        weights = split_weights(rover, alpha=drive_spec.get("alpha"), split=drive_spec.get("split"))
        drive = trapezoid(weights, drive_spec.get("peak_Nm", 11.0))
    return PredictiveModel(rover, terrain, soil, drive, model=task.get("model", "bekker"))


def _point_result(task: dict, run, model) -> dict:
    """The point's results from its run: the summary, and the observative solve at its mean acceleration."""
    from ..predictive.simulate import summarize

    point = dict(task["param"])
    try:
        summary = summarize(run, model, window_s=task.get("window_s"))
    except RoverPinError as e:
        point.update({"failed": True, "reason": str(e)})
        return point
    if run.partial or not summary.get("wheels"):
        point.update({"failed": True, "reason": run.failure or "no samples"})
        return point
    observative = {o["joint"]: o for o in summary.get("observative", [])}
    point["accel_m_s2"] = summary["accel_mean_m_s2"]
    point["speed_mean_m_s"] = summary["speed_mean_m_s"]
    point["warnings"] = summary["warnings"]
    point["window_s"] = summary["window_s"]
    point["integration_wall_s"] = summary["integration_wall_s"]
    point["wheels"] = [{"joint": w["joint"],
                        "observative_tangential_N": observative.get(w["joint"], {}).get("tangential_N"),
                        "observative_normal_N": observative.get(w["joint"], {}).get("normal_N"),
                        "observative_tangential_determinate": observative.get(w["joint"], {}).get(
                            "tangential_determinate"),
                        "predictive_tangential_N": w["tangential_mean_N"], "predictive_normal_N": w["normal_mean_N"],
                        "drawbar_pull_N": w["tangential_mean_N"],  # the glossary's name of the same mean
                        "slip": w["slip_mean"], "sinkage_m": w["sinkage_mean_m"]} for w in summary["wheels"]]
    return point


def _batch_key(task: dict):
    """Points with the same key run as one batch (:func:`rover_pin.predictive.batch.run_models`): one URDF, slope,
    terramechanics model, duration, sample rate and kind of drive (torque or speed), and rover options."""
    return (task["urdf"], task.get("slope_deg", 0.0), task.get("model", "bekker"), task["duration_s"],
            task.get("rate_hz", 25.0), task["drive"]["kind"], json.dumps(task.get("rover_options", {}), sort_keys=True))


def run_points_batched(tasks: list, progress=None) -> list:
    """:func:`run_point` for every task, the points that share a rover and set-up advanced together in lockstep.

    ``progress``, if given, is called with the fraction of these points done [0, 1] (a batch's part by the simulated
    time of its members, :func:`rover_pin.predictive.batch.run_models`)."""
    from ..predictive.batch import run_models
    from ..terrain import Plane

    results: list = [None] * len(tasks)
    groups: dict = {}
    for k, task in enumerate(tasks):
        groups.setdefault(_batch_key(task), []).append(k)
    done = 0

    def report(members: int, fraction: float) -> None:
        if progress is not None:
            progress((done + fraction * members) / len(tasks))

    for key, members in groups.items():
        if len(members) == 1:  # alone in its set-up: the single run
            for k in members:
                results[k] = run_point(tasks[k])
                done += 1
                report(0, 0.0)
            continue
        runs = None
        try:
            rover = _point_rover(tasks[members[0]])
        except RoverPinError as e:
            for k in members:
                results[k] = {**tasks[k]["param"], "failed": True, "reason": str(e)}
            done += len(members)
            continue
        terrain, models, ready = Plane(key[1]), [], []
        for k in members:
            try:
                models.append(_point_model(tasks[k], rover, terrain))
                ready.append(k)
            except RoverPinError as e:
                results[k] = {**tasks[k]["param"], "failed": True, "reason": str(e)}
        if models:
            try:
                runs = run_models(models, key[3], rate_hz=key[4], progress=partial(report, len(members)))
            except RoverPinError:  # a set-up the batch does not take: one by one
                runs = None
        for i, k in enumerate(ready):
            results[k] = run_point(tasks[k]) if runs is None else _point_result(tasks[k], runs[i], models[i])
        done += len(members)
        report(0, 0.0)
    return results

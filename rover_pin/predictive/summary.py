"""The JSON summary of a predictive run: means over the constant-acceleration window, validity warnings, and the
observative reactions at the same motion and the same external loads.

Validity warnings (``warnings: [{"code", "message"}]``) flag runs outside the model's range, whose means look like
results but are not:

* ``stalled``: the mean forward speed in the window is below :data:`STALL_SPEED_M_S`, or the rover moves backward
  under a forward drive;
* ``low-speed``: the mean forward speed is below :data:`BLEND_SPEED_M_S`, where the rolling-wheel model is blended
  toward the static contact (see :mod:`rover_pin.predictive.dynamics`), so the forces are not the paper's;
* ``high-slip``: a wheel's mean slip is above :data:`HIGH_SLIP`, where the shear model saturates and the rover is
  digging in rather than driving.
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import REST_SPEED_M_S, PredictiveModel, summary_window

STALL_SPEED_M_S = 0.01
"""Mean forward speed [m/s] below which a run counts as stalled."""
BLEND_SPEED_M_S = REST_SPEED_M_S * math.sqrt(6.0 * math.log(10.0))
"""Forward speed [m/s] below which the rest blend s = 1 - exp(-v^2 / v_eps^2) departs from 1 by more than 1e-6
(about 0.074 m/s for v_eps = 0.02 m/s): the rolling-wheel forces are then no longer the paper's to the accuracy of
the quadrature."""
HIGH_SLIP = 0.9
"""Mean slip [-] above which a wheel counts as spinning in place."""


def validity_warnings(speed_mean_m_s: float, slip_means, joints, forward_drive: bool) -> list[dict]:
    """The warnings of a run's window (see the module docstring)."""
    out = []
    if abs(speed_mean_m_s) < STALL_SPEED_M_S or (forward_drive and speed_mean_m_s < 0.0):
        how = "moves backward under a forward drive" if speed_mean_m_s < 0.0 and abs(
            speed_mean_m_s) >= STALL_SPEED_M_S else f"moves slower than {STALL_SPEED_M_S} m/s"
        out.append({"code": "stalled", "message": f"the rover {how} (mean speed {speed_mean_m_s:.4f} m/s): the "
                    "drive cannot move it here, and the means are not a driving state"})
    elif abs(speed_mean_m_s) < BLEND_SPEED_M_S:
        out.append({"code": "low-speed", "message": f"mean speed {speed_mean_m_s:.4f} m/s is below "
                    f"{BLEND_SPEED_M_S:.3f} m/s, where the rolling-wheel model is blended toward the static contact; "
                    "the forces are not the paper's model there"})
    for joint, slip in zip(joints, slip_means):
        if slip > HIGH_SLIP:
            out.append({"code": "high-slip", "message": f"wheel {joint} spins at mean slip {slip:.3f} > {HIGH_SLIP}: "
                        "it digs in rather than drives"})
    return out


def summary_inputs(model: PredictiveModel, run) -> dict:
    """What the summary needs of the live model besides the series, kept in the run file so that a saved run can be
    summarised again without it (:func:`summarize_saved`): the drive's plateau [s] (its end None when it lasts to
    the end of the run, so that the record stays plain JSON), drawbar load [N], speed-drive
    wheel speed [rad/s] (None for torque drives), whether it turns in place, the wheel axis signs, and for 3-D runs
    the initial forward and left directions in the world frame and the steering profile."""
    drive = model.drive
    speed = drive.prescribes_wheel_speeds
    plateau = drive.plateau_s
    out = {"plateau_s": None if plateau is None else [float(plateau[0]),
                                                      None if math.isinf(plateau[1]) else float(plateau[1])],
           "drawbar_N": float(drive.drawbar_N),
           "speed_omega_rad_s": float(drive.omega_rad_s) if speed else None,
           "turning_in_place": _turning_in_place(drive), "axis_signs": [float(s) for s in model.axis_signs]}
    if run.spatial and run.q.shape[0]:
        forward0 = model.root.forward_direction(run.q[0])
        out["forward0_in_world"] = forward0.tolist()
        out["left0_in_world"] = np.cross(model.root.surface_normal(run.q[0]), forward0).tolist()
        steering = getattr(model, "steering", None)
        out["steering_profile"] = None if steering is None else steering.to_dict()
    return out


def _turning_in_place(drive) -> bool:
    """A skid-steer drive whose wheel speeds average zero."""
    return (getattr(drive, "wheel_omegas_rad_s", None) is not None
            and abs(drive.omega_rad_s) <= 1e-12 * max(abs(w) for w in drive.wheel_omegas_rad_s))


def _forward_drive(inputs: dict, run, inside) -> bool:
    if inputs["speed_omega_rad_s"] is not None:
        return inputs["speed_omega_rad_s"] > 0.0
    return float((run.drive_torque_Nm[inside] * np.asarray(inputs["axis_signs"])).sum(axis=1).mean()) > 0.0


def summarize(run, model: PredictiveModel | None, window_s=None, observative: bool = True) -> dict:
    """The JSON summary contract of ``rover-pin simulate`` (see the README).

    With ``model`` None (a saved run: :func:`summarize_saved`) the model's part comes from the run's stored
    :func:`summary_inputs`, and the observative reactions are left out (they need the live model)."""
    inputs = run.summary_inputs or summary_inputs(model, run)  # (a run made by run_simulation carries them)
    out = {"rover": run.rover, "soil": run.soil.get("name", ""), "total_mass_kg": run.total_mass_kg,
           "sim_duration_s": float(run.t[-1]) if run.t.size else 0.0, "integration_wall_s": run.integration_wall_s,
           "realtime_factor": (float(run.t[-1]) / run.integration_wall_s) if run.t.size and run.integration_wall_s
           else None, "rhs_calls": run.rhs_calls, "partial": run.partial,
           "failure": run.failure or None, "model": run.model, "warnings": []}  # null, not "", when none
    if run.t.size < 3:
        out.update({"window_s": None, "accel_mean_m_s2": None, "speed_mean_m_s": None, "wheels": [],
                    "observative": []})
        return out
    plateau = inputs["plateau_s"]
    plateau = None if plateau is None else (plateau[0], math.inf if plateau[1] is None else plateau[1])
    t0, t1 = summary_window(run.t, run.forward_speed_m_s, plateau, window_s)
    inside = (run.t >= t0 - 1e-9) & (run.t <= t1 + 1e-9)
    if inside.sum() < 3:
        inside = np.ones_like(run.t, dtype=bool)
        t0, t1 = float(run.t[0]), float(run.t[-1])
    accel = float(np.polyfit(run.t[inside], run.forward_speed_m_s[inside], 1)[0])
    net = run.traction_N - run.compaction_resistance_N
    speed_mean = float(run.forward_speed_m_s[inside].mean())
    slip_means = run.slip[inside].mean(axis=0)
    out["window_s"] = [t0, t1]
    out["accel_mean_m_s2"] = accel
    out["speed_mean_m_s"] = speed_mean
    out["drawbar_load_N"] = inputs["drawbar_N"]
    out["wheels"] = [{"joint": joint, "tangential_mean_N": float(net[inside, k].mean()),
                      "drawbar_pull_mean_N": float(net[inside, k].mean()),  # the canonical name (glossary)
                      "normal_mean_N": float(run.normal_N[inside, k].mean()), "slip_mean": float(slip_means[k]),
                      "sinkage_mean_m": float(run.sinkage_m[inside, k].mean()),
                      "drive_torque_mean_Nm": float(run.drive_torque_Nm[inside, k].mean())}
                     for k, joint in enumerate(run.wheel_joints)]
    from scipy.integrate import trapezoid

    slide = getattr(run, "slide_speed_m_s", None)
    ruts = getattr(run, "rut_depth_m", None)
    for k, wheel in enumerate(out["wheels"]):  # Thueer et al.'s slip distance, over the whole run
        wheel["slip_distance_m"] = None if slide is None else float(trapezoid(slide[:, k], run.t))
        wheel["compaction_resistance_mean_N"] = float(run.compaction_resistance_N[inside, k].mean())
        # multi-pass: the rut surface it found, below the undisturbed one (null: every wheel on virgin soil)
        wheel["rut_depth_mean_m"] = None if ruts is None else float(ruts[inside, k].mean())
    duration = float(run.t[-1] - run.t[0])
    out["rolling_violation_mean_m_s"] = (None if slide is None or duration <= 0 else
                                         float(np.mean(trapezoid(slide, run.t, axis=0)) / duration))
    out["warnings"] = validity_warnings(speed_mean, slip_means, run.wheel_joints, _forward_drive(inputs, run, inside))
    if inputs["turning_in_place"]:  # no forward speed is asked for: a slow rover is not a stalled one
        out["warnings"] = [w for w in out["warnings"] if w["code"] not in ("stalled", "low-speed")]
    out["predictive_tangential_sum_N"] = float(sum(w["tangential_mean_N"] for w in out["wheels"]))
    out["observative"] = []
    if run.lateral_N is not None:  # a 3-D run: its drift, yaw and lateral forces
        out.update(_spatial_motion(run, inputs, inside))
        for k, wheel in enumerate(out["wheels"]):
            wheel["lateral_mean_N"] = float(run.lateral_N[inside, k].mean())
            wheel["slip_angle_mean_deg"] = float(run.slip_angle_deg[inside, k].mean())
        out["predictive_lateral_sum_N"] = float(sum(w["lateral_mean_N"] for w in out["wheels"]))
    if observative and model is not None:
        out.update(_observative3d(run, model, inside, accel, speed_mean) if run.spatial
                   else _observative(run, model, inside, accel))
    return out


def heading_deg(run) -> np.ndarray:
    """Yaw of the chassis x axis seen from above, from world +x about +z, unwrapped [deg] (3-D runs)."""
    import pinocchio as pin

    x_axes = np.array([pin.Quaternion(q[3:7]).toRotationMatrix()[:, 0] for q in run.q])
    return np.degrees(np.unwrap(np.arctan2(x_axes[:, 1], x_axes[:, 0])))


def _spatial_motion(run, inputs: dict, inside) -> dict:
    """Drift and yaw of a 3-D run. The initial forward direction f0 is the chassis x axis in the terrain plane at
    the start, the initial left l0 = n0 x f0: ``lateral_drift_m`` is the COM's displacement along l0 over the run
    (> 0 toward the initial left), ``travel_m`` along f0; ``drift_per_m`` is lateral over forward displacement
    inside the window; ``yaw_change_deg`` > 0 counter-clockwise seen from above."""
    forward0, left0 = np.asarray(inputs["forward0_in_world"]), np.asarray(inputs["left0_in_world"])
    moved = run.com_in_world_m[-1] - run.com_in_world_m[0]
    window = run.com_in_world_m[inside]
    step = window[-1] - window[0]
    along = float(step @ forward0)
    yaw = heading_deg(run)
    return {"lateral_drift_m": float(moved @ left0), "travel_m": float(moved @ forward0),
            "drift_per_m": float(step @ left0) / along if abs(along) > 1e-6 else None,
            "yaw_change_deg": float(yaw[-1] - yaw[0]), "heading_start_deg": float(yaw[0]),
            "yaw_rate_mean_deg_s": float(np.polyfit(run.t[inside], yaw[inside], 1)[0]),
            "steering_profile": inputs.get("steering_profile")}


def _observative3d(run, model, inside, accel: float, speed: float) -> dict:
    """The 3-D observative reactions at the window's mean motion: the rover settled rigidly where it is in the
    middle of the window, with its heading there, moving at the window's mean speed and acceleration."""
    from ..errors import RoverPinError, SpecificationError
    from ..observative import ObservativeProblem

    middle = np.flatnonzero(inside)[inside.sum() // 2]
    q = run.q[middle]
    yaw = heading_deg(run)[middle]
    rover = model.root.observative_rover(q)  # with a steering profile: the steering held at the middle's angles
    loads = []
    if model.drive.drawbar_N:
        from ..loads import ExternalForce

        rotation = model.pin.Quaternion(q[3:7]).toRotationMatrix()
        loads.append(ExternalForce(rover.chassis_link, (0.0, 0.0, 0.0),
                                   tuple(-model.drive.drawbar_N * model.root.horizontal_heading(rotation))))
    try:
        try:
            problem = ObservativeProblem(rover, model.surface, x_m=float(q[0]), y_m=float(q[1]), yaw_deg=yaw,
                                     speed_m_s=speed, couplings=bool(rover.couplings), external_forces=loads)
        except RoverPinError:  # the wheels cannot all roll without slip at this motion (skid-steer): stand still
            problem = ObservativeProblem(rover, model.surface, x_m=float(q[0]), y_m=float(q[1]), yaw_deg=yaw,
                                     couplings=bool(rover.couplings), external_forces=loads)
        weights = _observative_weights(run, model, inside)
        notes = []
        try:
            result = problem.solve(accel_m_s2=accel, weights=weights, check=False)
        except SpecificationError as e:
            if math.isfinite(e.residual):
                raise
            # steered wheels without a common centre cannot roll: only the reactions at rest are defined
            result = problem.solve(accel_m_s2=0.0, weights=weights, check=False)
            notes.append({"code": "observative-at-rest", "message": f"the observative reactions are those at rest "
                          f"in the window's middle pose: {e}"})
    except RoverPinError as e:
        return {"observative_error": str(e)}
    payload = result.to_dict()
    payload["warnings"].extend(notes)
    turned = _steering_turn_deg(run, model, inside)
    if turned > 0.5:
        payload["warnings"].append({"code": "steering-varies", "message": (
            f"the steering turns by up to {turned:.1f} deg in the summary window; the observative reactions hold "
            "it at the window's middle")})
    return {"observative": [{key: w[key] for key in (
                "joint", "tangential_N", "normal_N", "tangential_determinate", "normal_determinate", "longitudinal_N",
                "lateral_N", "lateral_determinate", "friction_ratio")} for w in payload["wheels"]],
            "observative_tangential_sum_N": float(sum(w.longitudinal_N for w in result.wheels)),
            "observative_lateral_sum_N": float(sum(w.lateral_N for w in result.wheels)),
            "observative_warnings": payload["warnings"], "observative_external_forces": [f.to_dict() for f in loads]}


def _steering_turn_deg(run, model, inside) -> float:
    """The largest change of a prescribed steering angle inside the window [deg] (0 without a steering profile)."""
    if getattr(model, "steering", None) is None:
        return 0.0
    angles = np.array([model.steering.state(t)[0] for t in run.t[inside]])
    return float(np.degrees(np.ptp(angles, axis=0).max()))


def _observative(run, model: PredictiveModel, inside, accel: float) -> dict:
    """The observative reactions at the window's mean acceleration, with the run's split and external loads."""
    from ..errors import RoverPinError
    from ..loads import drawbar_force
    from ..observative import ObservativeProblem

    loads = []
    if model.drive.drawbar_N:
        loads.append(drawbar_force(model.rover, model.drive.drawbar_N))  # at the chassis origin, as simulated
    try:
        problem = ObservativeProblem(model.rover, model.terrain, x_m=float(run.q[inside][0, 0]),
                                     couplings=bool(model.rover.couplings), external_forces=loads)
        result = problem.solve(accel_m_s2=accel, weights=_observative_weights(run, model, inside))
    except RoverPinError as e:  # the summary still stands without the observative column
        return {"observative_error": str(e)}
    return {"observative": [{"joint": w.joint, "tangential_N": w.tangential_N, "normal_N": w.normal_N,
                             "tangential_determinate": w.tangential_determinate,
                             "normal_determinate": w.normal_determinate} for w in result.wheels],
            "observative_tangential_sum_N": float(result.tangential_N().sum()),
            "observative_external_forces": [f.to_dict() for f in loads]}


def _observative_weights(run, model: PredictiveModel, inside) -> np.ndarray:
    """The torque split of the run's drive (mean over the window), for the observative solve at the same motion."""
    torques = run.drive_torque_Nm[inside].mean(axis=0) * model.axis_signs
    total = torques.sum()
    if abs(total) < 1e-9:
        return np.full(len(torques), 1.0 / len(torques))
    return torques / total


def summarize_saved(run, window_s=None) -> dict:
    """The summary of a saved run (:func:`rover_pin.predictive.runfile.load_run`) without its live model.

    Without ``window_s`` (or with the stored window) it is the summary written with the run. Over another window the
    predictive means, motion and warnings are recomputed from the series; the observative reactions, which need the
    live model at the new window's mean acceleration, are left out, and ``observative_note`` says so.

    Raises:
        RunFileError: The run file predates stored summary inputs and another window is asked for.
    """
    from ..errors import RunFileError

    stored = run.extras.get("summary", {})
    if window_s is None or (stored.get("window_s") and np.allclose(stored["window_s"], window_s, atol=1e-9)):
        return stored
    if not run.summary_inputs:
        raise RunFileError(run.rover, "was written by an older rover-pin without the summary inputs; re-run "
                           "'rover-pin simulate' to summarise it over another window")
    out = summarize(run, None, window_s=window_s)
    out["soil"] = run.soil.get("name", "")
    out["observative_note"] = ("not recomputed for this window: the observative reactions need the live model at "
                               "the window's mean acceleration; simulate again with this summary window to get them")
    return out

"""The paper's studies (Section 4.3 and 5) and Monte Carlo sweeps over soils.

Every simulated point runs the predictive model (the paper's torque trapezoid unless a speed drive is given) and the
observative solve at that run's mean acceleration over its constant-acceleration window, with the same split.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError, OptionError
from ..model import rover_from_urdf_bytes
from .execution import Cache, execute
from .params import with_chassis_com_shift, with_wheel_radius

FIELDS = ("n", "c_Pa", "phi_deg", "kc_N_m_n1", "kphi_N_m_n2", "K_m")


def value_range(text: str) -> list[float]:
    """START:STOP:COUNT -> COUNT values; refuses an empty or reversed range."""
    parts = str(text).split(":")
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except (IndexError, ValueError) as e:
        raise OptionError("values", text, "expected START:STOP:COUNT, e.g. 0:2:15") from e
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise OptionError("values", text, "START and STOP must be finite")
    if count < 1 or (count > 1 and not stop > start):
        raise OptionError("values", text, "the range is empty or reversed; need STOP > START and COUNT >= 1")
    return np.linspace(start, stop, count).tolist()


def _task(urdf: str, soil, param: dict, drive: dict, duration_s: float, slope_deg: float = 0.0,
          model: str = "bekker") -> dict:
    return {"urdf": urdf, "soil": soil.to_dict(), "param": param, "drive": drive, "duration_s": duration_s,
            "slope_deg": slope_deg, "model": model}


def _drive(alpha=None, speed=None, drawbar=0.0, peak=11.0) -> dict:
    if speed is not None:
        return {"kind": "speed", "omega_rad_s": speed, "drawbar_N": drawbar}
    return {"kind": "trapezoid", "alpha": alpha, "peak_Nm": peak}


def _duration(drive: dict, duration_s) -> float:
    return duration_s or (10.0 if drive["kind"] == "speed" else 13.0)


def alpha_tasks(urdf: str, soil, alphas, duration_s=None, peak_Nm=11.0, extra=None):
    """Fig. 3: one point per torque split alpha (T_rear = alpha T_front)."""
    extra = extra or {}
    drive_base = _drive(peak=peak_Nm)
    tasks = []
    for alpha in alphas:
        if abs(1.0 + alpha) < 1e-12:
            raise InputError(f"alpha = {alpha}: the split T_rear = alpha T_front is singular at alpha = -1")
        tasks.append(_task(urdf, soil, {"alpha": float(alpha), **extra}, {**drive_base, "alpha": float(alpha)},
                           _duration(drive_base, duration_s)))
    return tasks


def radius_tasks(urdf: str, soil, radii, duration_s=None, peak_Nm=11.0):
    """Fig. 5: wheel radius with alpha = 1 and the same torque (geometry and inertia edited together)."""
    tasks = []
    for radius in radii:
        if not radius > 0:
            raise InputError(f"point radius_m = {radius}: a wheel radius must be > 0")
        edited = with_wheel_radius(urdf, radius)
        tasks.append(_task(edited, soil, {"radius_m": float(radius)}, _drive(alpha=1.0, peak=peak_Nm),
                           _duration({"kind": "trapezoid"}, duration_s)))
    return tasks


def com_tasks(urdf: str, soil, shifts, duration_s=None, speed=None, drawbar=0.0, peak_Nm=11.0, rover_options=None):
    """Fig. 7: the chassis COM moved along the chassis x axis; refuses a COM outside the wheelbase."""
    rover = rover_from_urdf_bytes(urdf.encode("utf-8"), **(rover_options or {}))
    tasks = []
    for shift in shifts:
        check_com_inside(rover, shift)
        drive = _drive(alpha=None if speed is not None else 1.0, speed=speed, drawbar=drawbar, peak=peak_Nm)
        tasks.append(_task(with_chassis_com_shift(urdf, shift), soil, {"com_x_m": float(shift)}, drive,
                           _duration(drive, duration_s)))
    return tasks


def check_com_inside(rover, shift_m: float) -> None:
    """Refuse a chassis COM shift [m] that would move the rover's COM out of the wheelbase."""
    xs = [w.x_in_chassis_m for w in rover.wheels]
    chassis_mass = rover.model.inertias[rover.chassis_joint_id].mass
    x_total = float(rover.com_in_chassis_m()[0]) + chassis_mass * shift_m / rover.total_mass_kg
    if not min(xs) < x_total < max(xs):
        raise InputError(f"point com_x_m = {shift_m}: the rover COM (x = {x_total:.3f} m) would leave the "
                         f"wheelbase [{min(xs):.3f}, {max(xs):.3f}] m; choose smaller shifts")


def soil_tasks(urdf: str, soil, field: str, values, alphas, duration_s=None, peak_Nm=11.0):
    """Fig. 4: the alpha study repeated for soils whose ``field`` (kc, kphi, ...) takes each value."""
    if field not in FIELDS:
        raise OptionError("field", field, f"choose one of {', '.join(FIELDS)}")
    tasks = []
    for value in values:
        varied = soil.with_values(**{field: float(value)})
        tasks += alpha_tasks(urdf, varied, alphas, duration_s, peak_Nm, extra={field: float(value)})
    return tasks


def run_study(name: str, tasks: list, rover: str, soil, jobs=None, scheduler=None, cache_dir=None, progress=None):
    """Execute the tasks and assemble the study's JSON contract."""
    points = execute(tasks, jobs=jobs, scheduler=scheduler, cache=Cache(cache_dir), progress=progress)
    return {"study": name, "rover": rover, "soil": soil.name, "points": points}


CONSTANT_TOLERANCE_N = 1e-6
"""A series whose spread is below this [N] (or 1e-9 of its size) counts as constant: its ranks are round-off."""


def rank_correlations(study: dict) -> tuple[dict, dict]:
    """Spearman rank correlation per wheel between the observative tangential reaction and the predictive slip.

    Returns ({joint: rho or None}, {joint: reason}). A correlation is None, with its reason, when the model does not
    determine that wheel's tangential reaction (it is a minimum-norm share, so its ranks mean nothing), when the
    reaction or the slip is constant over the study (ranks of round-off), or when fewer than 3 points succeeded.
    """
    from scipy.stats import spearmanr

    good = [p for p in study["points"] if not p.get("failed")]
    if not study["points"]:
        return {}, {}
    joints = [w["joint"] for w in good[0]["wheels"]] if good else []
    if len(good) < 3:
        return {j: None for j in joints}, {j: f"only {len(good)} points succeeded; a rank correlation needs 3"
                                          for j in joints}
    values, notes = {}, {}
    for k, joint in enumerate(joints):
        observative = np.array([p["wheels"][k]["observative_tangential_N"] for p in good], dtype=float)
        slip = np.array([p["wheels"][k]["slip"] for p in good], dtype=float)
        if not all(p["wheels"][k].get("observative_tangential_determinate", True) for p in good):
            values[joint], notes[joint] = None, ("the observative model does not determine this wheel's tangential "
                                                 "reaction (a minimum-norm share of coupled or redundant wheels)")
        elif _constant(observative):
            values[joint], notes[joint] = None, (f"the observative tangential reaction is constant over the study "
                                                 f"({observative.mean():.3g} N)")
        elif _constant(slip, 1e-9):
            values[joint], notes[joint] = None, "the predictive slip is constant over the study"
        else:
            values[joint] = float(spearmanr(observative, slip).statistic)
    return values, notes


def _constant(series: np.ndarray, tolerance: float = CONSTANT_TOLERANCE_N) -> bool:
    return bool(np.ptp(series) <= max(tolerance, 1e-9 * float(np.max(np.abs(series)))))


# --- Juno (Section 5) -------------------------------------------------------------------------------------------


MEASURED_GAIN_B_OVER_A = 340.0 / 290.0 - 1.0
"""The paper's measured drawbar-pull gain of configuration B over A: 340 N against 290 N, +17.2 %."""

JUNO_VARIANTS = (
    # (name, multi-pass, shear memory, what it is)
    ("virgin", False, False, "every wheel on virgin soil (the paper's model)"),
    ("multi-pass", True, True, "rear wheels in the front wheels' ruts, with the soil's shear memory"),
    ("ruts-only", True, False, "rear wheels in the ruts, their shear starting afresh at the rut's entry"),
)
"""The soil models ``study juno`` compares (:mod:`rover_pin.terramechanics.ruts`)."""


def juno_study(urdf_a: str, urdf_b: str, soil, condition: str = "equal-power", slip: float | None = None,
               wheel_speed_rad_s: float = 0.5, measured_a_N: float = 290.0, measured_b_N: float = 340.0,
               multi_pass: bool = True) -> dict:
    """Observative normal-force differences and predictive drawbar pulls of configurations A and B (Section 5).

    At the experiment's steady state (wheels at 0.5 rad/s, constant forward speed) the accelerations vanish, so the
    wheels carry the static loads (observative, a = 0); each wheel's soil forces follow from its load and slip
    (terramechanics), and the drawbar pull is the sum of the wheels' DP. With ``multi_pass`` the rear wheels run in
    the ruts of the front wheels of their side (:mod:`rover_pin.terramechanics.ruts`); ``configurations`` holds that
    model's A and B, and ``gains`` the gain B/A of each model of :data:`JUNO_VARIANTS` against the measured one.

    ``condition``:
        * "equal-power" (default): the paper kept runs "where the motor currents were found to be the same for both
          configurations, so the input power ... can be considered constant". Same wheel speed and same motor
          torque: A's total torque is calibrated so that A pulls the measured 290 N on the soil; B gets the same
          torque, and its slip and drawbar pull follow.
        * "equal-slip": the same slip for both (calibrated on A's 290 N unless ``slip`` is given).
    """
    from ..observative import analyze

    if condition not in ("equal-power", "equal-slip"):
        raise OptionError("condition", condition, "choose equal-power or equal-slip")
    configs = {}
    for name, urdf in (("A", urdf_a), ("B", urdf_b)):
        rover = rover_from_urdf_bytes(urdf.encode("utf-8"))
        configs[name] = (rover, analyze(rover, accel_m_s2=0.0))
    rows = {variant: _juno_rows(configs, soil, condition, slip, wheel_speed_rad_s, measured_a_N, measured_b_N,
                                ruts_on, memory)
            for variant, ruts_on, memory, _ in JUNO_VARIANTS}
    gains = [{"model": variant, "multi_pass": ruts_on, "shear_memory": memory, "description": text,
              "drawbar_pull_a_N": rows[variant][0]["drawbar_pull_N"],
              "drawbar_pull_b_N": rows[variant][1]["drawbar_pull_N"],
              "gain_b_over_a": rows[variant][1]["drawbar_pull_N"] / rows[variant][0]["drawbar_pull_N"] - 1.0,
              "measured_gain_b_over_a": measured_b_N / measured_a_N - 1.0}
             for variant, ruts_on, memory, text in JUNO_VARIANTS]
    return {"study": "juno", "soil": soil.name, "condition": condition, "wheel_speed_rad_s": wheel_speed_rad_s,
            "calibration": f"configuration A pulls the measured {measured_a_N:g} N" if slip is None else "given slip",
            "multi_pass": bool(multi_pass), "reload_modulus_Pa_m": soil.reload_modulus_Pa_m,
            "configurations": rows["multi-pass" if multi_pass else "virgin"], "gains": gains}


def _juno_rows(configs, soil, condition, slip, wheel_speed_rad_s, measured_a_N, measured_b_N, multi_pass,
               shear_memory) -> list:
    """A's and B's records of one soil model (:func:`juno_study`)."""
    from scipy.optimize import brentq

    from ..terramechanics import Wheel, points_in_tracks

    def points(name, i):
        rover, result = configs[name]
        models = [Wheel(soil, w.radius_m, w.width_m) for w in rover.wheels]
        return points_in_tracks(models, [r.normal_N for r in result.wheels], [i] * len(models),
                                [w.x_in_chassis_m for w in rover.wheels], [w.y_in_chassis_m for w in rover.wheels],
                                multi_pass=multi_pass, shear_memory=shear_memory)

    def totals(name, i):
        found = points(name, i)
        return (sum(float(p.forces.drawbar_pull_N) for p in found),
                sum(float(p.forces.resisting_torque_Nm) for p in found))

    def solve(function, target, what):
        try:
            return brentq(lambda i: function(i) - target, 0.0, 0.95, xtol=1e-10)
        except ValueError as e:
            raise InputError(f"soil {soil.name}: no slip in [0, 0.95] gives {what}; choose another soil") from e

    if slip is None:
        slip_a = solve(lambda i: totals("A", i)[0], measured_a_N, f"configuration A the measured {measured_a_N:g} N")
    else:
        slip_a = float(slip)
    torque = totals("A", slip_a)[1]
    slip_b = slip_a if condition == "equal-slip" else solve(lambda i: totals("B", i)[1], torque,
                                                          f"configuration B the torque {torque:.1f} N·m")
    out = []
    for name, i, measured in (("A", slip_a, measured_a_N), ("B", slip_b, measured_b_N)):
        rover, result = configs[name]
        front, rear = result.axles[0], result.axles[-1]
        found = points(name, i)
        dp, tr = (sum(float(getattr(p.forces, f)) for p in found) for f in ("drawbar_pull_N", "resisting_torque_Nm"))
        out.append({"name": name, "rover": rover.name, "normal_difference_N": front.normal_N - rear.normal_N,
                    "front_normal_N": front.normal_N, "rear_normal_N": rear.normal_N, "drawbar_pull_N": dp,
                    "measured_drawbar_pull_N": measured, "slip": i, "motor_torque_Nm": tr,
                    "input_power_W": tr * wheel_speed_rad_s,
                    "forward_speed_m_s": wheel_speed_rad_s * rover.wheels[0].radius_m * (1 - i),
                    "wheels": [{"joint": w.joint, "normal_N": p.load_N, "sinkage_m": p.sinkage_m,
                                "rut_depth_m": p.rut_depth_m,
                                "compaction_resistance_N": float(p.forces.compaction_resistance_N),
                                "traction_N": float(p.forces.traction_N),
                                "drawbar_pull_N": float(p.forces.drawbar_pull_N)}
                               for w, p in zip(rover.wheels, found)]})
    return out


# --- Monte Carlo over soils -------------------------------------------------------------------------------------


def montecarlo_tasks(urdf: str, soil, ranges: dict, samples: int, seed: int = 0, duration_s=None, alpha=1.0):
    """Soil fields sampled uniformly from ``ranges`` {field: [low, high]} (seeded), alpha fixed."""
    if samples < 2:
        raise OptionError("samples", samples, "need at least 2")
    for field, bounds in ranges.items():
        if field not in FIELDS or len(bounds) != 2 or not bounds[0] < bounds[1]:
            raise InputError(f"soil range {field} = {bounds}: need a soil field ({', '.join(FIELDS)}) and "
                             "[low, high] with low < high")
    rng = np.random.default_rng(seed)
    tasks = []
    for k in range(samples):
        values = {f: float(rng.uniform(lo, hi)) for f, (lo, hi) in ranges.items()}
        tasks.append(_task(urdf, soil.with_values(**values), {"sample": k, **values}, _drive(alpha=alpha),
                           _duration({"kind": "trapezoid"}, duration_s)))
    return tasks


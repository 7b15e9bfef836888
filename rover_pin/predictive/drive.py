"""Drive inputs: the paper's torque trapezoid, torque profiles from CSV, and speed control.

The total drive torque T(t) [N·m] (forward-rolling sense) is split over the wheels by weights summing to 1
(Eq. 26 for alpha). A speed-controlled drive prescribes every wheel's angular velocity instead; the motor torques are
then the constraint torques that realise it.

Every drive answers the same questions, so that the dynamics ask rather than test its type:

* ``prescribes_wheel_speeds``: whether the wheels' velocities are prescribed (rows of g(t) in the dynamics);
* ``wheel_velocities(t)``: (omega [rad/s], its rate [rad/s^2]) per wheel or for every wheel, or None when not
  prescribed;
* ``wheel_torques_Nm(t)``: the torque imposed on each wheel [N·m] (forward sense; 0 when the speeds are prescribed:
  the motors' torques are then what the constraint needs);
* ``drawbar_N``: a horizontal load pulling the chassis backward [N] (0 when none);
* ``knots_s``: the times where the drive has a kink [s], where the integrator starts a new chunk;
* ``batches``: whether the lockstep batch (:mod:`.batch_dynamics`) can run it: its torques, or its speeds' ramp,
  are what the batch evaluates for every member at once.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import OptionError


@dataclass(frozen=True)
class TorqueDrive:
    """Total torque T(t) by linear interpolation of (t [s], T [N·m]) knots, or per-wheel torques.

    Attributes:
        times_s: Knot times [s], increasing.
        torques_Nm: (knots,) totals split by ``weights``, or (knots, n_wheels) per-wheel torques (forward sense).
        weights: Split per wheel (sum 1), used with totals.
        plateau_s: The interval where the total torque is constant and largest (the constant-acceleration window
            is looked for inside it), or None.
    """

    times_s: np.ndarray
    torques_Nm: np.ndarray
    weights: np.ndarray
    plateau_s: tuple | None = None
    kind: str = "torque"

    prescribes_wheel_speeds = False
    drawbar_N = 0.0
    batches = True

    def wheel_velocities(self, t: float):
        """None: a torque drive leaves the wheels' velocities free."""
        return None

    @property
    def knots_s(self) -> list:
        return list(self.times_s)

    def __post_init__(self):
        if np.ndim(self.torques_Nm) == 1:  # the knots as floats, for the scalar interpolation of every step
            object.__setattr__(self, "_knots", ([float(x) for x in self.times_s], [float(y) for y in self.torques_Nm]))

    def wheel_torques_Nm(self, t: float) -> np.ndarray:
        """Forward-sense torque per wheel at time t [N·m]."""
        if self.torques_Nm.ndim == 1:
            return interpolate(float(t), *self._knots) * self.weights
        return np.array([np.interp(t, self.times_s, column) for column in self.torques_Nm.T])

    def total_torque_Nm(self, t: float) -> float:
        return float(self.wheel_torques_Nm(t).sum())


def interpolate(t: float, times: list, values: list) -> float:
    """np.interp(t, times, values) for one time, as numpy computes it (slope (y1 - y0) / (x1 - x0) times (t - x0),
    plus y0; the end values outside), without numpy's per-call overhead (a drive is asked at every step)."""
    if t < times[0]:
        return values[0]
    j = bisect.bisect_right(times, t) - 1
    if j >= len(times) - 1:
        return values[-1]
    slope = (values[j + 1] - values[j]) / (times[j + 1] - times[j])
    return slope * (t - times[j]) + values[j]


def trapezoid(weights, peak_Nm: float = 11.0, start_s: float = 1.0, rise_s: float = 1.0, hold_s: float = 10.0,
              fall_s: float = 1.0) -> TorqueDrive:
    """The paper's manoeuvre: 0 until 1 s, linear rise to 11 N·m at 2 s, hold 10 s, linear fall to 0 over 1 s."""
    from ..limits import check_torque

    peak_Nm = check_torque("peak_Nm", peak_Nm)
    t1, t2, t3 = start_s + rise_s, start_s + rise_s + hold_s, start_s + rise_s + hold_s + fall_s
    times = np.array([0.0, start_s, t1, t2, t3, t3 + 1e6])
    torques = np.array([0.0, 0.0, peak_Nm, peak_Nm, 0.0, 0.0])
    return TorqueDrive(times, torques, np.asarray(weights, float), plateau_s=(t1, t2))


def torque_profile_csv(path, weights, n_wheels: int) -> TorqueDrive:
    """Torque profile from a CSV: columns t_s, T_Nm (a total, split by the weights) or t_s and one column per wheel.

    Raises:
        OptionError: Missing file, non-numeric or NaN values, fewer than 2 rows, time not strictly increasing, or a
            column count that fits neither form.
    """
    path = Path(path)
    if not path.is_file():
        raise OptionError("torque_profile", str(path), "file not found; give a CSV with columns t_s,T_Nm")
    from ..io import read_csv_numbers

    try:
        data = read_csv_numbers(path)
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise OptionError("torque_profile", str(path), f"{e}; expected columns t_s,T_Nm") from e
    if data.shape[0] < 2:
        raise OptionError("torque_profile", str(path), "needs at least 2 rows with the same number of columns")
    if not np.all(np.isfinite(data)):
        raise OptionError("torque_profile", str(path), "holds NaN or infinite values")
    if np.any(np.diff(data[:, 0]) <= 0):
        raise OptionError("torque_profile", str(path), "time (first column) must be strictly increasing")
    if data.shape[1] == 2:
        torques = data[:, 1]
    elif data.shape[1] == n_wheels + 1:
        torques = data[:, 1:]
    else:
        raise OptionError("torque_profile", str(path), f"has {data.shape[1]} columns; expected t_s,T_Nm or t_s and "
                          f"{n_wheels} wheel torques")
    totals = torques if torques.ndim == 1 else torques.sum(axis=1)
    peak = np.max(np.abs(totals))
    flat = np.flatnonzero(np.isclose(totals, totals[np.argmax(np.abs(totals))], rtol=1e-9, atol=1e-12))
    plateau = None
    if peak > 0 and flat.size >= 2 and np.all(np.diff(flat) == 1):
        plateau = (float(data[flat[0], 0]), float(data[flat[-1], 0]))
    return TorqueDrive(data[:, 0], torques, np.asarray(weights, float), plateau_s=plateau)


@dataclass(frozen=True)
class SpeedDrive:
    """Every wheel turns at ``omega_rad_s`` [rad/s] (forward), reached by a smooth ramp over ``ramp_s`` [s] from
    ``start_s``; an optional horizontal drawbar load ``drawbar_N`` [N] pulls the chassis backward (-x).

    ``wheel_omegas_rad_s`` (one per wheel, front to rear) gives each wheel its own speed instead: skid-steer
    (:func:`skid_steer`). ``omega_rad_s`` is then their mean.
    """

    omega_rad_s: float
    drawbar_N: float = 0.0
    start_s: float = 1.0
    ramp_s: float = 1.0
    kind: str = "speed"
    wheel_omegas_rad_s: tuple | None = None

    def __post_init__(self):
        from ..limits import check_force, check_wheel_speed

        check_wheel_speed("omega_rad_s", self.omega_rad_s)
        for omega in self.wheel_omegas_rad_s or ():
            check_wheel_speed("wheel_omegas_rad_s", omega)
        check_force("drawbar_N", self.drawbar_N)

    prescribes_wheel_speeds = True
    batches = True

    @property
    def plateau_s(self):
        return (self.start_s + self.ramp_s, math.inf)

    @property
    def knots_s(self) -> list:
        return [self.start_s, self.start_s + self.ramp_s]

    def wheel_velocities(self, t: float):
        """(omega [rad/s], rate [rad/s^2]) of the wheels at t: :meth:`omega`."""
        return self.omega(t)

    def wheel_torques_Nm(self, t: float) -> float:
        """0: no torque is imposed; the motors give what the prescribed speed needs."""
        return 0.0

    def omega(self, t: float) -> tuple[float, float]:
        """Prescribed wheel speed [rad/s] and its rate [rad/s^2] at t (a C1 cubic ramp)."""
        target = self.omega_rad_s if self.wheel_omegas_rad_s is None else np.asarray(self.wheel_omegas_rad_s)
        u = (t - self.start_s) / self.ramp_s
        if u <= 0:
            return 0.0 * target, 0.0 * target
        if u >= 1:
            return target, 0.0 * target
        return target * (3 * u * u - 2 * u**3), target * (6 * u - 6 * u * u) / self.ramp_s

    def angle(self, t: float) -> float:
        """Integral of the prescribed speed [rad]."""
        u = min(max((t - self.start_s) / self.ramp_s, 0.0), 1.0)
        ramp = self.omega_rad_s * self.ramp_s * (u**3 - u**4 / 2)
        return ramp + self.omega_rad_s * max(t - self.start_s - self.ramp_s, 0.0)


def skid_steer(sides, left_rad_s: float | None = None, right_rad_s: float | None = None, *, omega_rad_s: float = 0.0,
               yaw_rate_rad_s: float | None = None, track_m: float | None = None, radius_m: float | None = None,
               drawbar_N: float = 0.0) -> SpeedDrive:
    """A skid-steer speed drive: the left wheels at ``left_rad_s``, the right ones at ``right_rad_s`` [rad/s].

    Or, with ``yaw_rate_rad_s`` [rad/s] (> 0 counter-clockwise seen from above): the no-slip conversion
    omega_left/right = omega -/+ yaw_rate track / (2 r), about the mean wheel speed ``omega_rad_s``. It is open loop:
    the rover turns slower than commanded, by the skid the soil allows (the run reports the yaw it achieves).

    Args:
        sides: +1 (left) or -1 (right) per wheel, front to rear.
        track_m: Distance between the left and right wheel centres [m]; radius_m: wheel radius [m].
    """
    sides = np.asarray(sides, dtype=float)
    if not (np.any(sides > 0) and np.any(sides < 0)):
        raise OptionError("skid_steer", sides.tolist(), "skid-steer needs wheels on both sides of the rover")
    if yaw_rate_rad_s is not None:
        if left_rad_s is not None or right_rad_s is not None:
            raise OptionError("skid_steer", (left_rad_s, right_rad_s), "give side speeds or a yaw rate, not both")
        from ..limits import check_wheel_speed, check_yaw_rate

        check_yaw_rate("yaw_rate_rad_s", yaw_rate_rad_s)
        check_wheel_speed("omega_rad_s", omega_rad_s)
        delta = yaw_rate_rad_s * track_m / (2.0 * radius_m)
        left_rad_s, right_rad_s = omega_rad_s - delta, omega_rad_s + delta
    for name, value in (("left_rad_s", left_rad_s), ("right_rad_s", right_rad_s)):
        if value is None or not math.isfinite(value):
            raise OptionError(name, value, "give a finite wheel speed [rad/s] for each side")
    omegas = np.where(sides > 0, left_rad_s, right_rad_s)
    return SpeedDrive(float(omegas.mean()), drawbar_N, wheel_omegas_rad_s=tuple(omegas.tolist()), kind="skid-steer")


@dataclass(frozen=True, eq=False)
class SteeringProfile:
    """Steering joint angles that vary in time, for a 3-D rover loaded with ``hold_steering=False``.

    Each joint's angle [rad] (the joint's own angle: see ``Rover.steering_axis_signs`` for the sense) follows a
    shape-preserving cubic (PCHIP) through the knots, so angle and rate are continuous and a hold between two equal
    knots stays flat; before the first knot and after the last the angle is held. Steering joints not listed stay
    at zero.

    Attributes:
        times_s: (knots,) knot times [s], strictly increasing.
        angles_rad: {steering joint: (knots,) angles [rad]}.
    """

    times_s: np.ndarray
    angles_rad: dict

    def __post_init__(self):
        times = np.asarray(self.times_s, dtype=float)
        if times.ndim != 1 or times.size < 2 or not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
            raise OptionError("steering", self.times_s, "knot times must be 2 or more finite, strictly increasing "
                              "values [s]")
        for name, angles in self.angles_rad.items():
            angles = np.asarray(angles, dtype=float)
            if angles.shape != times.shape or not np.all(np.isfinite(angles)):
                raise OptionError("steering", name, f"needs one finite angle per knot time ({times.size})")

    @property
    def joints(self) -> list:
        return list(self.angles_rad)

    def _splines(self):
        cached = self.__dict__.get("_cache")
        if cached is None:
            from scipy.interpolate import PchipInterpolator

            table = np.column_stack([np.asarray(a, float) for a in self.angles_rad.values()])
            spline = PchipInterpolator(np.asarray(self.times_s, float), table, axis=0)
            cached = (spline, spline.derivative(1), spline.derivative(2))
            object.__setattr__(self, "_cache", cached)
        return cached

    def angles(self, t: float) -> np.ndarray:
        """Angles [rad] at t, in the order of :attr:`joints` (the hot path: the angle spline only)."""
        t0, t1 = float(self.times_s[0]), float(self.times_s[-1])
        return self._splines()[0](min(max(t, t0), t1))

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(angles [rad], rates [rad/s], accelerations [rad/s^2]) at t, in the order of :attr:`joints`."""
        angle, rate, accel = self._splines()
        t0, t1 = float(self.times_s[0]), float(self.times_s[-1])
        if t <= t0 or t >= t1:
            zero = np.zeros(len(self.angles_rad))
            return angle(min(max(t, t0), t1)), zero, zero
        return angle(t), rate(t), accel(t)

    def angles_at(self, t: float) -> dict:
        """{joint: angle [rad]} at t."""
        return dict(zip(self.joints, self.angles(t).tolist()))

    def to_dict(self) -> dict:
        return {"t_s": np.asarray(self.times_s, float).tolist(),
                "angles_deg": {k: np.degrees(np.asarray(v, float)).tolist() for k, v in self.angles_rad.items()}}


def steering_profile_csv(path) -> SteeringProfile:
    """A steering profile from a CSV with the header ``t_s,JOINT_deg,...``: knot times [s] and each steering
    joint's angle [deg].

    Raises:
        OptionError: Missing or unreadable file, no header, a column not named JOINT_deg, or bad knots.
    """
    from ..io import read_csv_table

    path = Path(path)
    example = "expected a header t_s,JOINT_deg,... e.g. t_s,fl_steer_joint_deg,fr_steer_joint_deg"
    if not path.is_file():
        raise OptionError("steering_profile", str(path), f"file not found; {example}")
    try:
        header, data = read_csv_table(path)
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise OptionError("steering_profile", str(path), f"{e}; {example}") from e
    if header is None or len(header) < 2 or header[0] != "t_s" or not all(h.endswith("_deg") for h in header[1:]):
        raise OptionError("steering_profile", str(path), f"header {header}; {example}")
    if data.shape[0] < 2 or data.shape[1] != len(header):
        raise OptionError("steering_profile", str(path), f"needs at least 2 rows of {len(header)} numbers")
    angles = {name.removesuffix("_deg"): np.radians(data[:, k]) for k, name in enumerate(header) if k}
    return SteeringProfile(data[:, 0], angles)

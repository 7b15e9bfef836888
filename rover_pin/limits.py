"""The physical ranges that inputs are checked against before any solve (SI units).

A finite number can still be no physical input: a chassis placed 1e308 m away, an acceleration of 1e308 m/s^2.
Pushed through the solvers, such numbers end in overflow, a failed SVD or a "contradiction" with an infinite
residual, none of which says what is wrong. Each quantity below has a range wide enough for any rover and site
and narrow enough that the float arithmetic of the models stays exact to their tolerances (a position of 1e6 m
still resolves a wheel's contact to 1e-10 m). An input outside it is an :class:`~rover_pin.errors.OptionError`,
named by its Python API parameter.

Tiny values (1e-308, subnormals) are inside the ranges where zero is: they are treated as the numbers they are.
"""

from __future__ import annotations

import math

from .errors import OptionError

TIE_RTOL = 1e-9
"""Wheels whose indicator is within this fraction of the extreme share it: mirror-image wheels (left and right of a
symmetric rover on an extruded profile) are equal to rounding, and rounding must not pick the one named (the
indicators, the stability envelope's limiting wheel)."""

POSITION_M = 1.0e6
"""Largest |x| or |y| of the chassis on the terrain [m] (1000 km: beyond it float spacing exceeds 1e-10 m)."""

COM_SHIFT_M = 100.0
"""Largest |shift| of a chassis's centre of mass [m]."""

SPEED_M_S = 100.0
"""Largest |forward speed| [m/s] (360 km/h; rovers drive below 1 m/s)."""

ACCEL_M_S2 = 100.0
"""Largest |forward acceleration| [m/s^2], about 10 g: far beyond what wheels on soil can give."""

TORQUE_NM = 1.0e6
"""Largest |total drive torque| [N·m]."""

FORCE_N = 1.0e7
"""Largest |external force| (a drawbar) [N]: the weight of a 1000 t rover."""

HEADING_DEG = 3600.0
"""Largest |heading| or |yaw| [deg] (ten turns)."""

WHEEL_SPEED_RAD_S = 1000.0
"""Largest |wheel angular speed| [rad/s] (a 0.1 m wheel at 100 m/s)."""

YAW_RATE_RAD_S = 100.0
"""Largest |yaw rate| [rad/s] (about 5700 deg/s)."""

FRICTION_COEFFICIENT = 10.0
"""Largest friction coefficient mu [-] (soils give 0.3 to 1.2)."""

DURATION_S = (1.0e-3, 1.0e5)
"""Range of a simulated duration [s]: a millisecond to about a day."""

SAMPLE_RATE_HZ = (1.0e-3, 1.0e4)
"""Range of the output sample rate of a simulation [Hz]."""

SAMPLES = 10_000_000
"""Most output samples of one simulation (duration times rate)."""

RTOL = (1.0e-10, 0.1)
"""Range of an integrator's relative tolerance [-] (below 1e-10 float round-off dominates)."""

DAMPING_RATIO = 100.0
"""Largest damping ratio of a wheel's vertical soil mode [-] (1 is critical)."""


def _number(name: str, value, unit: str) -> float:
    """``value`` as a finite float; else an OptionError naming ``name``."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise OptionError(name, value, f"must be a number [{unit}]") from None
    if not math.isfinite(value):
        raise OptionError(name, value, f"must be a finite number [{unit}]")
    return value


def check_interval(name: str, value, interval: tuple, unit: str, what: str) -> float:
    """``value`` as a float if it is finite and within ``interval`` (low, high); else an OptionError."""
    low, high = interval
    value = _number(name, value, unit)
    if not low <= value <= high:
        raise OptionError(name, value, f"must be from {low:g} to {high:g} {unit}, the range of {what}")
    return value


def check_range(name: str, value, limit: float, unit: str, what: str) -> float:
    """``value`` as a float if it is finite and |value| <= ``limit``; else an OptionError naming ``name``."""
    value = _number(name, value, unit)
    if abs(value) > limit:
        raise OptionError(name, value, f"must be within ±{limit:g} {unit}, the physical range of {what}")
    return value


def check_position(name: str, value) -> float:
    return check_range(name, value, POSITION_M, "m", "a chassis position")


def check_speed(name: str, value) -> float:
    return check_range(name, value, SPEED_M_S, "m/s", "a rover's speed")


def check_accel(name: str, value) -> float:
    return check_range(name, value, ACCEL_M_S2, "m/s^2", "a rover's acceleration (about 10 g)")


def check_torque(name: str, value) -> float:
    return check_range(name, value, TORQUE_NM, "N·m", "a rover's drive torque")


def check_force(name: str, value) -> float:
    return check_range(name, value, FORCE_N, "N", "an external force on a rover")


def check_heading(name: str, value) -> float:
    return check_range(name, value, HEADING_DEG, "deg", "a heading")


def check_wheel_speed(name: str, value) -> float:
    return check_range(name, value, WHEEL_SPEED_RAD_S, "rad/s", "a wheel's angular speed")


def check_yaw_rate(name: str, value) -> float:
    return check_range(name, value, YAW_RATE_RAD_S, "rad/s", "a rover's yaw rate (5730 deg/s)")

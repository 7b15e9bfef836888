"""What an error says to the user: the library raises in API terms (``accel_m_s2``); each face shows the option
that sets the value (``--accel``), the service's messages being the command line's."""

from __future__ import annotations


OPTION_FLAGS = {
    "lugs": "--lugs", "speed_m_s": "--speed", "accel_m_s2": "--accel", "torque_Nm": "--torque", "accel_m_s2/torque_Nm": "--accel/--torque",
    "x_m": "--x", "peak_Nm": "--peak", "torque_profile": "--torque-profile", "drawbar_N": "--drawbar",
    "drawbar_height_m": "--drawbar-height", "values": "--values", "field": "--field", "condition": "--condition",
    "samples": "--samples", "soil_ranges": "--soil-ranges", "slips": "--slips", "out": "--out", "scheduler": "--scheduler",
    "forward": "--forward", "wheels": "--wheel", "output": "output", "mode": "mode", "duration_s": "--duration",
    "stiffness": "--stiffness", "steer": "--steer", "curvature_per_m": "--curvature", "yaw_deg": "--heading", "y_m": "--y", "spatial": "--3d",
    "skid_steer": "--skid-steer", "yaw_rate_rad_s": "--yaw-rate", "left_rad_s": "--skid-steer",
    "right_rad_s": "--skid-steer", "steering": "--steer-profile", "steering_profile": "--steer-profile",
    "hold_steering": "--steer-profile", "free": "--free", "start": "--start", "rate_hz": "--rate", "rtol": "--rtol",
    "damping_ratio": "--damping-ratio", "mu": "--mu", "hold_joints": "--hold", "free_joints": "--free",
    "differential": "--differential", "couple": "--couple", "omega_rad_s": "--wheel-speed",
    "wheel_omegas_rad_s": "--skid-steer", "headings_deg": "--headings",
    "slope": "--slope", "com_shift_m": "--com-shift",
}
"""Python API parameter -> the CLI flag that sets it (errors carry the API name; the CLI shows the flag)."""

API_HINTS = {
    "couplings=False": "--ignore-mimic", "lock_passive=True": "--lock-passive",
    "differential=(LEFT, RIGHT)": "--differential LEFT,RIGHT", "hold_joints": "--hold", "free_joints": "--free",
    "wheels={JOINT: RADIUS_M}": "--wheel JOINT=RADIUS[,WIDTH]", "wheels={JOINT: (RADIUS_M, WIDTH_M)}":
    "--wheel JOINT=RADIUS,WIDTH", "forward axis": "forward axis (--forward)", "allow_moving=True": "--allow-moving",
    "spatial=True": "--3d", "package_dirs {NAME: DIR}": "--package-dir NAME=DIR",
}
"""Hints in library messages, written in API terms, and how the CLI says them."""


def cli_terms(message: str) -> str:
    """A library message with its API hints said as CLI flags."""
    for api, flag in API_HINTS.items():
        message = message.replace(api, flag)
    return message


def cli_message(error) -> str:
    """One line for the terminal: the error's message, with API parameter names shown as flags."""
    from ..errors import OptionError, TerrainError

    if isinstance(error, OptionError) and error.option in OPTION_FLAGS:
        value = "" if error.value is None else f" {error.value!r}"
        return cli_terms(f"{OPTION_FLAGS[error.option]}{value}: {error.reason}")
    if isinstance(error, TerrainError) and error.source in OPTION_FLAGS:
        return cli_terms(f"{OPTION_FLAGS[error.source]}: {error.reason}")
    return cli_terms(str(error))

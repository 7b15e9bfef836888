"""Shared pieces of the command line: the one-line-error parser, argparse validators, table formatting."""

from __future__ import annotations

import math
import re
import threading

import argparse


EXIT_INPUT = 2
EXIT_SIMULATION = 3


NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d)[\d.eE+\-:,]*$|^-[xyz]$")
"""A value that starts with a minus sign and a digit (-0.3, -1e-3, -0.3:0.3:7, -0.4,0.4), or a negative axis (-x,
-y, -z, as ``--forward -y`` takes): never an option (no parser has a one-letter option)."""


_GIVEN = threading.local()
"""Per thread, {id(parser): the arguments it was last given}: what _Parser.error reads to name a mistyped option."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line (exit status 2), reads values that start with a minus sign
    (``--values -0.3:0.3:7``, ``--skid-steer -0.4,0.4``, ``--forward -y``) as values, not as options (argparse's
    own rule knows only plain negative numbers), takes no abbreviation of an option (``--slop`` is not ``--slope``),
    and names the subcommand and the closest options for an unknown one."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_VALUE

    def error(self, message):
        given = getattr(_GIVEN, "args", {}).get(id(self), ())
        unknown = [a for a in given if a.startswith("--") and a.split("=", 1)[0] not in self._option_string_actions]
        if unknown and not message.startswith("unknown option"):
            message = unknown_arguments_message(self, unknown)  # a mistyped option first: it explains the rest
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")

    def parse_known_args(self, args=None, namespace=None):
        # for error(): the arguments this parser was given, per thread (the service's threads share one parser)
        if not hasattr(_GIVEN, "args"):
            _GIVEN.args = {}
        _GIVEN.args[id(self)] = list(args) if args is not None else []
        return super().parse_known_args(args, namespace)

    def parse_args(self, args=None, namespace=None):
        namespace, extras = self.parse_known_args(args, namespace)
        if extras:
            parser = self._innermost(namespace)
            parser.error(unknown_arguments_message(parser, extras))
        return namespace

    def _innermost(self, namespace):
        """The (sub)subcommand's parser that the namespace went through: ``rover-pin study montecarlo``'s."""
        parser = self
        while True:
            chosen = None
            for action in parser._actions:
                if isinstance(action, argparse._SubParsersAction) and action.dest is not argparse.SUPPRESS:
                    chosen = action.choices.get(getattr(namespace, action.dest, None))
            if chosen is None:
                return parser
            parser = chosen


def unknown_arguments_message(parser: argparse.ArgumentParser, extras: list) -> str:
    """What is wrong with arguments no option took: an unknown option with the closest known ones (difflib), or
    arguments left over."""
    import difflib

    known = sorted({s for action in parser._actions for s in action.option_strings if s.startswith("--")})
    for extra in extras:
        if extra.startswith("--"):
            name = extra.split("=", 1)[0]
            close = difflib.get_close_matches(name, known, n=2, cutoff=0.8)
            hint = f"; did you mean {' or '.join(close)}?" if close else ""
            return f"unknown option {name}{hint}"
    return f"unexpected argument{'s' if len(extras) > 1 else ''} {' '.join(extras)}"


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Help that keeps the description's and the example's line breaks, and shows each option's default unless
    the help already states it (or there is none: None, False, a flag)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if ("default" in text or default in (None, False, argparse.SUPPRESS) or not action.option_strings
                or isinstance(action, (argparse._StoreTrueAction, argparse._HelpAction, argparse._VersionAction))):
            return text
        shown = ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in default) if isinstance(
            default, (list, tuple)) else (f"{default:g}" if isinstance(default, float) else str(default))
        return f"{text} (default: {shown.replace('%', '%%')})"


def report_progress(fraction: float) -> None:
    """Write the fraction done [0, 1] to the file ``ROVER_PIN_PROGRESS_FILE`` names, when it is set (the service's
    job runner reads it); atomic, so a reader never sees half a number."""
    import os

    path = os.environ.get("ROVER_PIN_PROGRESS_FILE")
    if path:
        from ..io import atomic_write_text

        atomic_write_text(path, f"{fraction:.4f}")


_WARNED: set = set()


def deprecated_alias(new: str):
    """An argparse action class that stores like "store" and, when the option is given by an old name (any option
    string but ``new``), warns once per process on stderr that ``new`` replaces it."""

    class _Alias(argparse._StoreAction):
        def __call__(self, parser, namespace, values, option_string=None):
            if option_string and option_string != new and option_string not in _WARNED:
                _WARNED.add(option_string)
                import sys

                print(f"rover-pin: warning: {option_string} is deprecated and will be removed; use {new}",
                      file=sys.stderr)
            super().__call__(parser, namespace, values, option_string)

    return _Alias


def finite_float(text: str) -> float:
    """argparse type: a finite float (rejects NaN and infinities)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return value


def float_list(text: str) -> list[float]:
    """argparse type: comma-separated finite floats."""
    return [finite_float(part) for part in text.split(",") if part.strip()]


def _fmt(value, digits=3):
    if value is None:
        return "-"
    if isinstance(value, float) and not math.isfinite(value):
        return "inf"
    if abs(value) < 0.5 * 10.0**-digits:
        value = 0.0  # no "-0.000" from round-off
    return f"{value:.{digits}f}"


def _g(value, digits=4, scale=1.0):
    """Compact number for a sentence; round-off below 1e-9 of ``scale`` reads as 0."""
    return f"{0.0 if abs(value) < 1e-9 * scale else value:.{digits}g}"


def _numeric(cell) -> bool:
    """Numbers (and the '-' of a missing one) are right-aligned in tables, words left-aligned."""
    if isinstance(cell, (int, float)):
        return True
    try:
        float(str(cell).replace("inf", "1"))
    except ValueError:
        return str(cell) in ("-", "")
    return True


def _table(headers, rows) -> str:
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(headers)]
    lines = ["  ".join(str(h).ljust(w) for h, w in zip(headers, widths)),
             "  ".join("-" * w for w in widths)]
    for row in rows:
        lines.append("  ".join(str(c).rjust(w) if i and _numeric(c) else str(c).ljust(w) for i, (c, w) in
                               enumerate(zip(row, widths))))
    return "\n".join(lines)


def wheel_override(text: str):
    """argparse type: JOINT=RADIUS[,WIDTH] [m] -> (joint, (radius, width or None))."""
    joint, sep, sizes = text.partition("=")
    parts = sizes.split(",")
    if not sep or not joint or not 1 <= len(parts) <= 2:
        raise argparse.ArgumentTypeError(f"{text!r} is not JOINT=RADIUS[,WIDTH], e.g. wheel_fl=0.1,0.08")
    values = [positive_float(part) for part in parts]
    return joint, (values[0], values[1] if len(values) == 2 else None)


def joint_pair(text: str):
    """argparse type: LEFT,RIGHT joint names."""
    parts = [part.strip() for part in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(f"{text!r} is not LEFT,RIGHT, e.g. left_rocker_joint,right_rocker_joint")
    return tuple(parts)


def coupling(text: str):
    """argparse type: JOINT=LEADER[,MULTIPLIER] -> (joint, leader, multiplier)."""
    joint, sep, rest = text.partition("=")
    leader, _, multiplier = rest.partition(",")
    if not sep or not joint or not leader:
        raise argparse.ArgumentTypeError(f"{text!r} is not JOINT=LEADER[,MULTIPLIER], e.g. right_bogie=left_bogie,-1")
    return joint, leader, finite_float(multiplier) if multiplier else 1.0


def package_dir(text: str):
    """argparse type: NAME=DIR for package:// mesh names."""
    name, sep, folder = text.partition("=")
    if not sep or not name or not folder:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=DIR, e.g. my_rover_description=./description")
    return name, folder


def add_model_options(p, lock_passive: bool = True) -> None:
    """The options that say how a URDF becomes a rover (shared by every subcommand that loads one)."""
    p.add_argument("urdf", help="rover URDF (REP 103: x forward, y left, z up), or a shipped rover's name "
                   "(see 'rover-pin rovers'); an existing path wins")
    p.add_argument("--wheel", type=wheel_override, action="append", default=[], metavar="JOINT=RADIUS[,WIDTH]",
                   help="take JOINT as a wheel of this radius (and width) [m], whatever its shapes; repeatable")
    p.add_argument("--forward", choices=("+x", "-x", "+y", "-y"), default="+x",
                   help="the chassis axis that points forward in the URDF (default +x, REP 103); the model is "
                        "turned about z so that the analysis is in REP 103's frame")
    p.add_argument("--package-dir", type=package_dir, action="append", default=[], metavar="NAME=DIR",
                   help="folder of package NAME for package:// mesh names (ROS_PACKAGE_PATH is searched too)")
    if lock_passive:
        p.add_argument("--lock-passive", action="store_true",
                       help="lock passive joints about ±y (arms, legs) at zero; by default they are free "
                            "rockers/bogies")
    p.add_argument("--hold", action="append", default=[], metavar="PATTERN[=DEG]",
                   help="hold the joints whose names match PATTERN (a glob) at DEG [deg] (default 0), as an "
                        "actuator does; joints named in a <transmission> or <ros2_control> block are held anyway; "
                        "repeatable")
    p.add_argument("--free", dest="free_joints", action="append", default=[], metavar="PATTERN",
                   help="make the held joints whose names match PATTERN (a glob) passive again; repeatable")
    p.add_argument("--differential", type=joint_pair, default=None, metavar="LEFT,RIGHT",
                   help="couple two passive joints (rockers) so that their rotations about the chassis's lateral "
                        "axis are equal and opposite, as a differential bar does (signs from the joints' axes)")
    p.add_argument("--couple", type=coupling, action="append", default=[], metavar="JOINT=LEADER[,MULTIPLIER]",
                   help="q_JOINT = MULTIPLIER · q_LEADER (default 1), as a <mimic> would; repeatable")


def load_rover_from_args(args, spatial: bool = False, steer=None, hold_steering: bool = True):
    """The rover the model options describe (``spatial``: the 3-D model, steering held at ``steer`` [rad], or kept
    in the model for a steering profile when ``hold_steering`` is False)."""
    from ..model import load_rover, read_urdf_bytes, rover_from_urdf_bytes
    from ..shipped import resolve_urdf

    options = dict(lock_passive=getattr(args, "lock_passive", False), wheels=dict(args.wheel), forward=args.forward,
                   package_dirs=dict(args.package_dir), spatial=spatial, steer=steer, hold_steering=hold_steering,
                   hold_joints=list(getattr(args, "hold", [])), free_joints=list(getattr(args, "free_joints", [])),
                   differential=getattr(args, "differential", None), couple=list(getattr(args, "couple", [])))
    shift = getattr(args, "com_shift", None)
    if not shift:
        return load_rover(args.urdf, **options)
    from ..studies.params import with_chassis_com_shift

    path = resolve_urdf(args.urdf)
    text = with_chassis_com_shift(read_urdf_bytes(path).decode("utf-8"), shift)
    return rover_from_urdf_bytes(text.encode("utf-8"), source=f"{args.urdf} (chassis COM {shift:+g} m along x)",
                                 urdf_dir=path.resolve().parent, **options)


def roles_summary(rover) -> str:
    """One line: how many joints of each role, with the held ones named and why."""
    roles = rover.joint_roles
    parts = [f"{len(roles[k])} {k}" for k in ("wheels", "steering", "passive", "coupled", "locked") if roles[k]]
    if roles["held"]:
        parts.append(f"{len(roles['held'])} held (" + ", ".join(
            f"{h['joint']}: {h['reason']}" + (f" at {h['angle_deg']:g} deg" if h["angle_deg"] else "")
            for h in roles["held"][:6]) + (", ..." if len(roles["held"]) > 6 else "") + ")")
    return "joints: " + ", ".join(parts)


def model_notes(rover) -> list[str]:
    """Lines that say how the URDF was read, when it was not read as it stands."""
    notes = []
    if rover.forward_axis != "+x":
        notes.append(f"note: the URDF's forward axis is {rover.forward_axis}; the model was turned about z so that "
                     "forward is +x (REP 103), and every result is in that frame.")
    sized = [f"{w.joint} ({w.size_source})" for w in rover.wheels if w.size_source in ("mesh", "given")]
    if sized:
        notes.append("note: wheel sizes from meshes or given: " + ", ".join(sized) + ".")
    return notes


OPTION_FLAGS = {
    "speed_m_s": "--speed", "accel_m_s2": "--accel", "torque_Nm": "--torque", "accel_m_s2/torque_Nm": "--accel/--torque",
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
    "--wheel JOINT=RADIUS,WIDTH", "forward axis": "forward axis (--forward)",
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

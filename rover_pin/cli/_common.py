"""Shared pieces of the command line: the one-line-error parser, argparse validators, table formatting."""

from __future__ import annotations

import argparse
import math
import re
import sys
import threading
from functools import lru_cache
from pathlib import Path

from ..commands.messages import API_HINTS, OPTION_FLAGS, cli_message, cli_terms  # noqa: F401
from ..commands.model import load_rover_from_args, model_notes  # noqa: F401
from ..commands.options import KINDS, ValueRefused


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
                or (isinstance(default, (list, dict)) and not default)
                or isinstance(action, (argparse._StoreTrueAction, argparse._HelpAction, argparse._VersionAction))):
            return text
        shown = ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in default) if isinstance(
            default, (list, tuple)) else (f"{default:g}" if isinstance(default, float) else str(default))
        return f"{text} (default: {shown.replace('%', '%%')})"


class _DefaultsFormatter(argparse.HelpFormatter):
    """Wrapped help that shows each option's default as :class:`_Formatter` does (not "(default: None)", not a
    second default where the help states one)."""

    _get_help_string = _Formatter._get_help_string


TYPE_NAMES = {"float": "finite_float", "positive_float": "positive_float", "positive_int": "positive_int",
              "float_list": "float_list", "wheel_size": "wheel_override", "package_dir": "package_dir",
              "joint_pair": "joint_pair", "coupling": "coupling", "steer": "steer_list", "slip_range": "slip_range",
              "angle_range": "angle_range", "window": "window_range", "port": "port_number",
              "region": "region"}
"""Value kind -> the name argparse shows for its type (the names the validators had)."""


@lru_cache(maxsize=None)
def argparse_type(kind: str):
    """The argparse type of a value kind: its parser, with a refused value as argparse's type error."""
    if kind == "int":
        return int
    if kind == "path":
        return Path
    if kind == "text":
        return None
    parse = KINDS[kind]

    def convert(text: str):
        try:
            return parse(text)
        except ValueRefused as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    convert.__name__ = convert.__qualname__ = TYPE_NAMES.get(kind, kind)
    convert.__doc__ = parse.__doc__
    return convert


def determinacy(wheel: dict, components=("longitudinal", "lateral", "normal")) -> str:
    """One wording for what the rigid model leaves open, on every face (the design page says the same): "yes", or
    "not determined: lateral, normal" naming the components; "lifted" for a wheel off the ground (it carries
    nothing, by the stance)."""
    if wheel.get("in_contact", True) is False:
        return "lifted"
    open_ = [c for c in components if wheel.get(f"{c}_determinate") is False]
    if wheel.get("drive_torque_determinate") is False:  # a brake's (the rover cannot roll)
        open_.append("brake torque")
    return "not determined: " + ", ".join(open_) if open_ else "yes"


def min_friction_lines(payload: dict) -> list[str]:
    """The best torques' lines of an analyze table (:mod:`rover_pin.traction`): the minimum friction requirement,
    its binding wheels, and each wheel's holding (at rest) or optimal drive torque."""
    if "min_required_friction" not in payload:
        return []
    if payload["min_required_friction"] is None:
        return ["min required friction           not determined (the mechanism moves: no rest state to hold)"]
    holding = "holding" if abs(float(payload.get("accel_m_s2") or 0.0)) == 0.0 else "optimal drive"
    # round-off (below 1e-9 of the loads' torque scale, sum of normals x largest radius) is said as 0
    scale = sum(abs(float(w.get("normal_N") or 0.0)) for w in payload["wheels"]) * max(
        float(w.get("radius_m") or 0.0) for w in payload["wheels"])
    torques = ", ".join(f"{w['joint']} " + (f"{w['optimal_drive_torque_Nm']:.3g}"
                                             if abs(w["optimal_drive_torque_Nm"]) > 1e-9 * scale else "0")
                        for w in payload["wheels"])
    binding = ", ".join(payload["binding_wheels"]) or "none"
    return [f"min required friction           {payload['min_required_friction']:.3f} under the best wheel torques "
            f"(binding: {binding})",
            f"  their {holding} torques [N·m]: {torques}"]


def lifted_cell(wheel: dict, value: str) -> str:
    """A friction-ratio cell: the value, or "lifted, gap X mm" for a wheel off the ground (its ratio is none)."""
    if wheel.get("in_contact", True) is False:
        return f"lifted, gap {1e3 * float(wheel.get('gap_m') or 0.0):.3g} mm"
    return value


def looks_like_radians(value: float) -> bool:
    """A value given in degrees that reads like radians: not zero, within one turn (2 pi), and finer than half a
    degree (0.35, 1.57, 6.28; not 5, 12.5 or 0.5, which are common in degrees)."""
    return 0.0 < abs(value) <= 2.0 * math.pi + 0.005 and (2.0 * value) != round(2.0 * value)


def radian_notice(flag: str, text: str, named: bool) -> str | None:
    """A one-line notice when a degree option's value looks like radians (:func:`looks_like_radians`), naming the
    unit and the value in degrees the user may have meant; None otherwise. ``named``: the values are NAME=VALUE
    (``--steer``, ``--hold``), so only what follows an '=' is a number."""
    found = []
    for token in re.split(r"[,:]", text):
        if named:
            if "=" not in token:
                continue
            token = token.rpartition("=")[2]
        try:
            value = float(token)
        except ValueError:
            continue
        if math.isfinite(value) and looks_like_radians(value):
            found.append(value)
    if not found:
        return None
    said = ", ".join(f"{v:g}" for v in found)
    meant = ", ".join(f"{math.degrees(v):.4g}" for v in found)
    return (f"note: {flag} {text} is in degrees ({said} deg); if you meant radians, that is {meant} deg")


def degree_type(flag: str, kind_type, named: bool):
    """``kind_type`` (an argparse type, or None for text) that also prints :func:`radian_notice` on stderr."""

    def convert(text: str):
        value = kind_type(text) if kind_type is not None else text
        notice = radian_notice(flag, text, named)
        if notice:
            print(f"rover-pin: {notice}", file=sys.stderr)
        return value

    convert.__name__ = getattr(kind_type, "__name__", "text")
    return convert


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


finite_float = argparse_type("float")
positive_float = argparse_type("positive_float")
positive_int = argparse_type("positive_int")
float_list = argparse_type("float_list")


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


def roles_summary(rover, roles: dict | None = None) -> str:
    """One line: how many joints of each role, with the held ones named and why (the rover's, or ``roles`` as a
    contract's ``joint_roles`` gives them)."""
    roles = rover.joint_roles if roles is None else roles
    parts = [f"{len(roles[k])} {k}" for k in ("wheels", "steering", "passive", "coupled", "locked") if roles[k]]
    if roles["held"]:
        parts.append(f"{len(roles['held'])} held (" + ", ".join(
            f"{h['joint']}: {h['reason']}" + (f" at {h['angle_deg']:g} deg" if h["angle_deg"] else "")
            for h in roles["held"][:6]) + (", ..." if len(roles["held"]) > 6 else "") + ")")
    undriven = [w["joint"] for w in roles["wheels"] if w.get("driven") is False]
    if undriven:
        parts.append(f"{len(undriven)} undriven (rolling free: " + ", ".join(undriven[:6])
                     + (", ..." if len(undriven) > 6 else "") + ")")
    return "joints: " + ", ".join(parts)

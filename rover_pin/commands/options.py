"""A command's options as data: one :class:`Option` per field of the command's request, read by both faces.

The command line builds its argparse parsers from them (``rover_pin.cli``), and the service builds its JSON schema,
its validation and its job command lines from them (``rover_pin.service``). Nothing here imports argparse.

An option's *value kind* names the parser that turns its text into a value (:data:`KINDS`); both faces use the same
parsers, so that a value the command line refuses is refused by the service with the same words. The service gets
JSON: a number or a string is read as the text the command line would get, a list of numbers as a comma list, an
object ``{"JOINT": value}`` as ``JOINT=value`` (repeatable options take a list of those), and a flag takes a boolean.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import dataclass, field
from typing import Any, Callable


class ValueRefused(ValueError):
    """A value an option cannot take; its message says why (the command line shows it after the flag)."""


class SchemaError(Exception):
    """A request that does not fit the command's options: an unknown field, a wrong type or a refused value, two
    options of one exclusive group, or a required one missing (the service answers 422)."""


# --- the value parsers: text -> value, ValueRefused on bad text -----------------------------------------------------


def finite_float(text: str) -> float:
    """A finite float (NaN and infinities refused)."""
    try:
        value = float(text)
    except ValueError:
        raise ValueRefused(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueRefused(f"{text!r} is not a finite number")
    return value


def positive_float(text: str) -> float:
    """A finite float > 0."""
    value = finite_float(text)
    if value <= 0:
        raise ValueRefused(f"{text!r} must be > 0")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise ValueRefused(f"{text!r} is not an integer") from None
    if value < 1:
        raise ValueRefused(f"{text!r} must be >= 1")
    return value


def integer(text: str) -> int:
    """Any integer."""
    try:
        return int(text)
    except ValueError:
        raise ValueRefused(f"invalid int value: {text!r}") from None


def float_list(text: str) -> list[float]:
    """Comma-separated finite floats."""
    return [finite_float(part) for part in text.split(",") if part.strip()]


def wheel_override(text: str):
    """JOINT=RADIUS[,WIDTH] [m] -> (joint, (radius, width or None))."""
    joint, sep, sizes = text.partition("=")
    parts = sizes.split(",")
    if not sep or not joint or not 1 <= len(parts) <= 2:
        raise ValueRefused(f"{text!r} is not JOINT=RADIUS[,WIDTH], e.g. wheel_fl=0.1,0.08")
    values = [positive_float(part) for part in parts]
    return joint, (values[0], values[1] if len(values) == 2 else None)


def lug_spec(text: str):
    """[JOINT=]HEIGHT,COUNT -> (joint or None for every wheel, height [m] >= 0, count >= 1): grousers."""
    joint, sep, rest = text.rpartition("=")
    parts = rest.split(",")
    if len(parts) != 2 or (sep and not joint):
        raise ValueRefused(f"{text!r} is not [JOINT=]HEIGHT,COUNT, e.g. 0.01,16 or front_left_wheel_joint=0.01,16")
    height = finite_float(parts[0])
    if height < 0:
        raise ValueRefused(f"the lug height {parts[0]} must be >= 0 [m] (0: a smooth wheel)")
    try:
        count = float(parts[1])
    except ValueError:
        raise ValueRefused(f"the lug count {parts[1]!r} must be a whole number >= 1") from None
    if not (math.isfinite(count) and count.is_integer() and count >= 1):
        raise ValueRefused(f"the lug count {parts[1]} must be a whole number >= 1")
    return (joint.strip() or None, height, int(count))


def joint_pair(text: str):
    """LEFT,RIGHT joint names."""
    parts = [part.strip() for part in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise ValueRefused(f"{text!r} is not LEFT,RIGHT, e.g. left_rocker_joint,right_rocker_joint")
    return tuple(parts)


def coupling(text: str):
    """JOINT=LEADER[,MULTIPLIER] -> (joint, leader, multiplier)."""
    joint, sep, rest = text.partition("=")
    leader, _, multiplier = rest.partition(",")
    if not sep or not joint or not leader:
        raise ValueRefused(f"{text!r} is not JOINT=LEADER[,MULTIPLIER], e.g. right_bogie=left_bogie,-1")
    return joint, leader, finite_float(multiplier) if multiplier else 1.0


def package_dir(text: str):
    """NAME=DIR for package:// mesh names."""
    name, sep, folder = text.partition("=")
    if not sep or not name or not folder:
        raise ValueRefused(f"{text!r} is not NAME=DIR, e.g. my_rover_description=./description")
    return name, folder


def steer_list(text: str) -> dict:
    """JOINT=DEG[,JOINT=DEG...] -> {joint: angle [rad]}."""
    out = {}
    for part in text.split(","):
        joint, sep, value = part.partition("=")
        if not sep or not joint:
            raise ValueRefused(f"{part!r} is not JOINT=DEG, e.g. front_left_steer=12")
        out[joint.strip()] = math.radians(finite_float(value))
    return out


def steer_text(steer_rad: dict) -> str:
    """{joint: angle [rad]} as the option says it: JOINT=DEG,... (the inverse of :func:`steer_list`)."""
    return ",".join(f"{joint}={math.degrees(angle):.6g}" for joint, angle in steer_rad.items())


def shown(name: str, value) -> str:
    """A request field's value as the user gave it (steering angles in degrees, not the request's radians)."""
    if name == "steer" and isinstance(value, dict):
        return steer_text(value)
    return str(value)


def slip_range(text: str):
    """START:STOP:COUNT with -1 <= START < STOP <= 1 and COUNT >= 2."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ValueRefused(f"{text!r} is not START:STOP:COUNT")
    start, stop = finite_float(parts[0]), finite_float(parts[1])
    try:
        count = int(parts[2])
    except ValueError:
        raise ValueRefused(f"COUNT {parts[2]!r} is not an integer") from None
    if count < 2 or not start < stop:
        raise ValueRefused(f"{text!r}: need START < STOP and COUNT >= 2")
    return start, stop, count


def angle_range(text: str):
    """START:STOP:COUNT slip angles [deg] within [-90, 90]."""
    start, stop, count = slip_range(text)
    if start < -90.0 or stop > 90.0:
        raise ValueRefused(f"{text!r}: slip angles must be within [-90, 90] deg")
    return start, stop, count


def window_range(text: str):
    """T0:T1 with T0 < T1 [s]."""
    parts = text.split(":")
    if len(parts) != 2:
        raise ValueRefused(f"{text!r} is not T0:T1")
    t0, t1 = finite_float(parts[0]), finite_float(parts[1])
    if not t0 < t1:
        raise ValueRefused(f"{text!r}: need T0 < T1")
    return t0, t1


def port_number(text: str) -> int:
    """A TCP port, 0 to 65535 (0: the OS picks a free one)."""
    try:
        value = int(text)
    except ValueError:
        raise ValueRefused(f"{text!r} is not an integer") from None
    if not 0 <= value <= 65535:
        raise ValueRefused(f"{text!r} must be a TCP port from 0 to 65535 (0: any free port)")
    return value


def region(text: str):
    """X0:X1,Y0:Y1 [m] -> ((x0, x1), (y0, y1)) with X0 < X1 and Y0 < Y1."""
    parts = text.split(",")
    spans = [p.split(":") for p in parts]
    if len(parts) != 2 or any(len(s) != 2 for s in spans):
        raise ValueRefused(f"{text!r} is not X0:X1,Y0:Y1, e.g. 0:500,-200:300")
    (x0, x1), (y0, y1) = ((finite_float(a), finite_float(b)) for a, b in spans)
    if not (x0 < x1 and y0 < y1):
        raise ValueRefused(f"{text!r}: need X0 < X1 and Y0 < Y1")
    return (x0, x1), (y0, y1)


def text_value(text: str) -> str:
    return text


def path_value(text: str):
    from pathlib import Path

    return Path(text)


KINDS: dict[str, Callable[[str], Any]] = {
    "text": text_value, "flag": text_value, "float": finite_float, "positive_float": positive_float,
    "int": integer, "positive_int": positive_int, "float_list": float_list, "wheel_size": wheel_override,
    "package_dir": package_dir, "joint_pair": joint_pair, "coupling": coupling, "steer": steer_list,
    "slip_range": slip_range, "angle_range": angle_range, "window": window_range, "port": port_number,
    "path": path_value, "region": region, "lugs": lug_spec,
}
"""Value kind -> its parser (text -> value, :class:`ValueRefused` on bad text)."""

JSON_TYPES = {"float": "number", "positive_float": "number", "int": "integer", "positive_int": "integer",
              "port": "integer", "float_list": "array", "flag": "boolean"}


# --- options and commands ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Option:
    """One field of a command's request.

    Attributes:
        flags: The command-line names, the first the canonical one (``("--terrain-profile", "--profile")``), or the
            field's name for a positional argument (``("urdf",)``).
        dest: The request's field name.
        kind: The value kind (:data:`KINDS`); "flag" for a boolean option that takes no value.
        default: The value when the option is not given (a repeatable option's default is an empty list).
        help: What it means, with its unit in brackets ([m], [deg], [-]).
        metavar: The value's placeholder in the help.
        choices: The values it takes, when they are a closed set.
        repeat: Repeatable (a list of values).
        required: Must be given.
        optional_positional: A positional argument that may be left out.
        group: Options of one group exclude each other (at most one; ``group_required``: exactly one).
        section: The help section it is listed under (None: the command's own options).
        deprecated: Every flag after the first is a deprecated alias, which warns once.
        file: The value names a file or a folder on the machine that runs the command (the service never takes
            one in a body: it resolves rovers and soils from its store, and chooses its own outputs).
        api: The service offers it in a body (False for output and process options: --json, --jobs, --scheduler).
    """

    flags: tuple[str, ...]
    dest: str
    kind: str = "text"
    default: Any = None
    help: str = ""
    metavar: str | None = None
    choices: tuple | None = None
    repeat: bool = False
    required: bool = False
    optional_positional: bool = False
    group: str | None = None
    group_required: bool = False
    section: str | None = None
    deprecated: bool = False
    file: bool = False
    api: bool = True

    @property
    def positional(self) -> bool:
        return not self.flags[0].startswith("-")

    @property
    def flag(self) -> str:
        """The canonical command-line name."""
        return self.flags[0]

    @property
    def key(self) -> str:
        """The field's name in a service body: the canonical long option without dashes (``terrain_profile``)."""
        return self.flags[0].lstrip("-").replace("-", "_")

    @property
    def in_body(self) -> bool:
        return self.api and not self.file and not self.positional

    def parse(self, text: str):
        """The value of ``text`` (ValueRefused when it is not one, or not one of the choices)."""
        value = KINDS[self.kind](text)
        if self.choices is not None and value not in self.choices:
            raise ValueRefused(f"invalid choice: {text!r} (choose from {', '.join(map(repr, self.choices))})")
        return value

    def default_value(self):
        if self.repeat:
            return []
        if self.kind == "flag":
            return False
        if isinstance(self.default, (dict, list)):
            return type(self.default)(self.default)
        return self.default


def option(*flags: str, dest: str | None = None, **kwargs) -> Option:
    """An option whose field name is its first long flag's (``--drawbar-height`` -> ``drawbar_height``)."""
    return Option(tuple(flags), dest or flags[0].lstrip("-").replace("-", "_"), **kwargs)


def flag(name: str, help: str, **kwargs) -> Option:
    return option(name, kind="flag", help=help, **kwargs)


def positional(name: str, help: str, **kwargs) -> Option:
    return Option((name,), name, help=help, **kwargs)


@dataclass(frozen=True)
class Command:
    """A command: its name ("analyze", "study alpha"), its help, and the options of its request."""

    name: str
    summary: str
    description: str | None
    options: tuple[Option, ...]
    epilog: str | None = None
    formatter: str = "plain"  # the help layout: plain, manual (defaults shown), defaults (argparse's own)

    def __post_init__(self):
        dests = [o.dest for o in self.options]
        if len(set(dests)) != len(dests):
            raise ValueError(f"{self.name}: options share a field name")

    @functools.cached_property
    def request_type(self) -> type:
        """The request dataclass: one field per option, its Option in the field's metadata (made on first use:
        the command line's start-up builds every parser but runs one command)."""
        fields = []
        for o in self.options:
            default = o.default_value()
            if isinstance(default, (list, dict)):
                spec = field(default_factory=lambda d=default: type(d)(d), metadata={"option": o})
            else:
                spec = field(default=default, metadata={"option": o})
            fields.append((o.dest, Any, spec))
        name = "".join(part.capitalize() for part in self.name.split()) + "Request"
        return dataclasses.make_dataclass(name, fields, namespace={
            "__doc__": f"The request of '{self.name}': {self.summary}.", "command": self.name})

    def option(self, dest: str) -> Option:
        return next(o for o in self.options if o.dest == dest)

    def request(self, **values):
        """A request with these field values, the others at their defaults."""
        return self.request_type(**values)

    def body_fields(self) -> dict[str, Option]:
        """{body key: option} of the fields a service body may carry: each long flag without its dashes, hyphens
        as underscores (a deprecated alias too: ``speed_control`` as ``wheel_speed``)."""
        return {f.lstrip("-").replace("-", "_"): o for o in self.options if o.in_body for f in o.flags}

    # --- the service's side: JSON bodies -------------------------------------------------------------------------

    def body_texts(self, body: dict) -> dict[str, list[str] | bool]:
        """{field: the texts the command line would get, or a flag's boolean} of a JSON body.

        Raises:
            SchemaError: An unknown field or a value of the wrong JSON type.
        """
        if not isinstance(body, dict):
            raise SchemaError("the body must be a JSON object")
        fields = self.body_fields()
        out = {}
        for key, value in body.items():
            if key not in fields:
                raise SchemaError(f"unknown field {key!r} for {self.name}; known fields: {', '.join(sorted(fields))}")
            o = fields[key]
            if o.kind == "flag":
                if not isinstance(value, bool):
                    raise SchemaError(f"field {key!r} is a flag: give true or false")
                out[o.dest] = value
                continue
            if value is None:
                continue
            if o.repeat and isinstance(value, dict):  # {"JOINT": value, ...}: one JOINT=value each
                items = [{k: v} for k, v in value.items()]
            else:
                items = value if o.repeat and isinstance(value, list) else [value]
            out[o.dest] = [_text(key, item) for item in items]
        return out

    def request_from_body(self, body: dict, **given):
        """The request of a JSON body, checked as the command line checks its arguments; ``given`` sets fields the
        body may not carry (the rover's path, the soil the service resolved).

        Raises:
            SchemaError: The body does not fit (its message names the field and what is wrong).
        """
        values = dict(given)
        for dest, texts in self.body_texts(body).items():
            o = self.option(dest)
            if o.kind == "flag":
                values[dest] = texts
                continue
            try:
                parsed = [o.parse(t) for t in texts]
            except ValueRefused as e:
                raise SchemaError(f"{o.key}: {e}") from None
            values[dest] = parsed if o.repeat else parsed[-1]
        self._check_groups(values, lambda o: o.key)
        return self.request(**values)

    def _check_groups(self, values: dict, name) -> None:
        groups: dict[str, list[Option]] = {}
        for o in self.options:
            if o.group:
                groups.setdefault(o.group, []).append(o)
            if o.required and values.get(o.dest) is None:
                raise SchemaError(f"{name(o)}: required")
        for members in groups.values():
            given = [o for o in members if o.dest in values and values[o.dest] not in (None, False)]
            if len(given) > 1:
                raise SchemaError(f"{name(given[1])}: not allowed with {name(given[0])}")
            if not given and members[0].group_required:
                raise SchemaError(f"one of {', '.join(name(o) for o in members)} is required")

    def argv_from_body(self, body: dict, positional: list[str], chosen: dict | None = None) -> list[str]:
        """The command line of a JSON body (for a job that runs the command as a process): the command's words,
        ``positional``, each field's flag and text, then the options the caller ``chosen`` itself ({field: text,
        or True for a flag}: the outputs, which a body never names). The whole is checked first as the command
        line would check it (:meth:`request_from_body`)."""
        chosen = dict(chosen or {})
        placeholders = {o.dest: "-" for o in self.options if o.positional}
        self.request_from_body(body, **placeholders, **{d: (v if v is True else self.option(d).parse(v))
                                                        for d, v in chosen.items()})
        argv = self.name.split() + list(positional)
        for dest, texts in [*self.body_texts(body).items(), *chosen.items()]:
            o = self.option(dest)
            if o.kind == "flag":
                argv += [o.flag] if texts else []
            else:
                for text in [texts] if isinstance(texts, str) else texts:
                    argv += [o.flag, text]
        return argv

    def body_schema(self, rover: bool = True) -> dict:
        """The JSON schema of a body (OpenAPI): each field's type, help, choices and default; ``rover`` adds the
        rover field."""
        properties = {}
        if rover:
            properties["rover"] = {"type": "string", "description": "a shipped rover's name or an uploaded rover's id"}
        for o in self.options:
            if not o.in_body:
                continue
            key = o.key
            kind = JSON_TYPES.get(o.kind, "string")
            entry = {"type": kind, **({"items": {"type": "number"}} if kind == "array" else {})}
            if o.choices:
                entry["enum"] = list(o.choices)
            entry["description"] = o.help.replace("%%", "%")
            if o.default not in (None, False) and not isinstance(o.default, (list, dict)):
                entry["default"] = o.default
            properties[key] = entry
        return {"type": "object", "properties": properties, "additionalProperties": False}


def _text(key: str, value) -> str:
    if isinstance(value, bool):
        raise SchemaError(f"field {key!r} takes a value, not true/false")
    if isinstance(value, (int, float, str)):
        return str(value)
    if isinstance(value, list) and all(isinstance(v, (int, float, str)) and not isinstance(v, bool) for v in value):
        return ",".join(str(v) for v in value)  # lists become comma lists: [1, 1, 2, 2], ["LEFT", "RIGHT"]
    if isinstance(value, dict):  # {"JOINT": value}: the NAME=VALUE options (--steer, --wheel)
        return ",".join(f"{k}={_text(key, v) if isinstance(v, list) else v}" for k, v in value.items())
    raise SchemaError(f"field {key!r}: {json.dumps(value)} is not a number, a string or a list of them")

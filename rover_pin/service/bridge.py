"""The service speaks the CLI's contracts: a JSON body becomes a subcommand's arguments, and its output is the JSON
the CLI prints. One schema source: the CLI's argument parsers (their options, types, defaults and checks).

Body keys are the subcommand's long option names with hyphens as underscores (``{"accel": 0.3, "slope": 10}``);
flags take booleans (``{"3d": true, "ignore_mimic": true}``), lists become comma lists (``{"split": [1, 1, 2, 2]}``),
repeatable options take lists of their values. Options that name files on the server (profiles, heightmaps,
outputs) are not accepted: the service resolves rovers and soils itself, from its store or the library.

Each call runs the subcommand's handler in the calling thread with that thread's stdout and stderr captured
(:class:`_ThreadStreams`), so concurrent requests do not mix their output.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import threading
from functools import lru_cache

FILE_OPTIONS = {"terrain_profile", "profile", "torque_profile", "heightmap", "steer_profile", "package_dir", "out",
                "plot", "csv", "mat", "html", "cache", "scheduler", "soil_ranges", "jobs", "urdf", "validate",
                "validate_soil", "start", "json", "commands"}
"""Options the API does not take: they name files or processes on the server, or the output format. Any option
whose metavar names a file or folder (:data:`FILE_METAVARS`) is refused as well, so that a new one cannot slip
through."""

FILE_METAVARS = {"FILE", "DIR", "NAME=DIR", "PATH", "FOLDER"}


def _refused(key: str, action) -> bool:
    return key in FILE_OPTIONS or action.metavar in FILE_METAVARS


class SchemaError(Exception):
    """A body that does not fit the subcommand's options (HTTP 422): an unknown key, a wrong type, a bad value."""


class _ThreadStreams(io.TextIOBase):
    """A stand-in for sys.stdout / sys.stderr that writes to the calling thread's buffer when it has one."""

    thread_local = True  # (rover_pin.viz.playback checks it before redirecting stdout)

    def __init__(self, default):
        self._default = default
        self._local = threading.local()

    def capture(self, buffer) -> None:
        self._local.buffer = buffer

    def release(self) -> None:
        self._local.buffer = None

    def write(self, text):
        return (getattr(self._local, "buffer", None) or self._default).write(text)

    def flush(self):
        target = getattr(self._local, "buffer", None) or self._default
        return target.flush()

    def isatty(self) -> bool:
        return False


_INSTALL_LOCK = threading.Lock()


def _streams() -> tuple[_ThreadStreams, _ThreadStreams]:
    with _INSTALL_LOCK:
        if not isinstance(sys.stdout, _ThreadStreams):
            sys.stdout = _ThreadStreams(sys.stdout)
        if not isinstance(sys.stderr, _ThreadStreams):
            sys.stderr = _ThreadStreams(sys.stderr)
    return sys.stdout, sys.stderr


def _raise(message):
    raise SchemaError(message)


@lru_cache(maxsize=1)
def _parser() -> argparse.ArgumentParser:
    """The CLI's parser, built once (parsing does not change it, so threads share it), with usage errors raised as
    SchemaError instead of printed with an exit."""
    from ..cli import get_argument_parser

    parser = get_argument_parser()
    for sub in _all_parsers(parser):
        sub.error = _raise
    return parser


def _all_parsers(parser):
    yield parser
    if parser._subparsers is not None:
        for action in parser._subparsers._group_actions:
            for sub in action.choices.values():
                yield from _all_parsers(sub)


def subcommand_parser(command: str) -> argparse.ArgumentParser:
    """The parser of ``command`` ("analyze", "study alpha", ...)."""
    node = _parser()
    for word in command.split():
        if node._subparsers is None or word not in node._subparsers._group_actions[0].choices:
            raise SchemaError(f"unknown command {command!r}")
        node = node._subparsers._group_actions[0].choices[word]
    return node


def body_to_argv(command: str, body: dict, positional: list[str]) -> list[str]:
    """The argument list of ``command`` for a JSON body (module docstring); ``positional`` goes first."""
    if not isinstance(body, dict):
        raise SchemaError("the body must be a JSON object")
    parser = subcommand_parser(command)
    options = {}
    for action in parser._actions:
        for flag in action.option_strings:
            if flag.startswith("--"):
                options.setdefault(flag[2:].replace("-", "_"), (flag, action))
    argv = command.split() + list(positional)
    for key, value in body.items():
        if key not in options or _refused(key, options[key][1]):
            known = sorted(k for k in options if not _refused(k, options[k][1]) and k not in {"help", "version"})
            raise SchemaError(f"unknown field {key!r} for {command}; known fields: {', '.join(known)}")
        flag, action = options[key]
        if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
            if not isinstance(value, bool):
                raise SchemaError(f"field {key!r} is a flag: give true or false")
            if value:
                argv.append(flag)
            continue
        if value is None:
            continue
        repeat = isinstance(action, argparse._AppendAction)
        if repeat and isinstance(value, dict):  # {"JOINT": value, ...}: one --option JOINT=value each
            values = [{k: v} for k, v in value.items()]
        else:
            values = value if repeat and isinstance(value, list) else [value]
        for item in values:
            argv += [flag, _text(key, item)]
    return argv


def body_schema(command: str, rover: bool = True) -> dict:
    """The JSON schema of a body for ``command``, made from the subcommand's own options (for the OpenAPI docs):
    each option's type, help and default; ``rover`` adds the rover field."""
    types = {"finite_float": "number", "positive_float": "number", "int": "integer", "positive_int": "integer",
             "float_list": "array"}
    properties = {}
    if rover:
        properties["rover"] = {"type": "string", "description": "a shipped rover's name or an uploaded rover's id"}
    for action in subcommand_parser(command)._actions:
        names = [f[2:].replace("-", "_") for f in action.option_strings if f.startswith("--")]
        if not names or _refused(names[0], action) or names[0] in ("help", "version"):
            continue
        if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
            entry = {"type": "boolean"}
        else:
            kind = types.get(getattr(action.type, "__name__", ""), "string")
            entry = {"type": kind, **({"items": {"type": "number"}} if kind == "array" else {})}
            if action.choices:
                entry["enum"] = list(action.choices)
        entry["description"] = (action.help or "").replace("%%", "%")
        if action.default not in (None, False, argparse.SUPPRESS) and not isinstance(action.default, (list, dict)):
            entry["default"] = action.default
        properties[names[0]] = entry
    return {"type": "object", "properties": properties, "additionalProperties": False}


def _text(key: str, value) -> str:
    if isinstance(value, bool):
        raise SchemaError(f"field {key!r} takes a value, not true/false")
    if isinstance(value, (int, float, str)):
        return str(value)
    if isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return ",".join(str(v) for v in value)
    if isinstance(value, dict):  # {"JOINT": value}: the NAME=VALUE options (--steer, --wheel)
        return ",".join(f"{k}={_text(key, v) if isinstance(v, list) else v}" for k, v in value.items())
    raise SchemaError(f"field {key!r}: {json.dumps(value)} is not a number, a string or a list of numbers")


def run_text_command(argv: list[str]) -> str:
    """Run a subcommand as it is in this thread; returns what it printed on stdout (its stderr is kept apart and
    dropped: a RoverPinError carries the message)."""
    out, err = _streams()
    buffer, errors = io.StringIO(), io.StringIO()
    args = _parser().parse_args(argv)
    args.argv = list(argv)
    out.capture(buffer)
    err.capture(errors)
    try:
        args.handler(args)
    finally:
        out.release()
        err.release()
    return buffer.getvalue()


def run_command(argv: list[str]) -> dict:
    """Run a subcommand with ``--json`` in this thread; returns its JSON output.

    Raises:
        SchemaError: The arguments do not parse (a wrong value for an option).
        RoverPinError: The command refused its input or failed (its one-line message is the CLI's).
    """
    return json.loads(run_text_command([*argv, "--json"]))

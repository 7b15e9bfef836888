"""The argparse parsers, built from the commands' options (:mod:`rover_pin.commands.specs`): argparse lives here.

An option's value parser raises :class:`~rover_pin.commands.options.ValueRefused`; here it is wrapped into an
argparse type of the same name, so that the message is argparse's one line.
"""

from __future__ import annotations

import argparse

from ..commands.options import Command
from ._common import _DefaultsFormatter, _Formatter, argparse_type, degree_type, deprecated_alias

FORMATTERS = {"plain": argparse.HelpFormatter, "manual": _Formatter, "defaults": _DefaultsFormatter}

def add_command(sub, command: Command, handler, name: str | None = None) -> argparse.ArgumentParser:
    """Add ``command`` to the subparsers ``sub`` (as ``name``, by default its last word), calling ``handler``."""
    p = sub.add_parser(name or command.name.split()[-1], help=command.summary, description=command.description,
                       epilog=command.epilog, formatter_class=FORMATTERS[command.formatter])
    add_options(p, command)
    p.set_defaults(handler=handler, spec=command)
    return p


def add_options(p: argparse.ArgumentParser, command: Command) -> None:
    """The command's options on ``p``, in order, with their help sections and exclusive groups."""
    sections, groups = {}, {}
    for o in command.options:
        container = p
        if o.section is not None:
            if o.section not in sections:
                sections[o.section] = p.add_argument_group(o.section)
            container = sections[o.section]
        if o.group is not None:
            if o.group not in groups:
                groups[o.group] = container.add_mutually_exclusive_group(required=o.group_required)
            container = groups[o.group]
        container.add_argument(*o.flags, **_arguments(o))


def _arguments(o) -> dict:
    if o.positional:
        out = {"help": o.help}
        if o.metavar:
            out["metavar"] = o.metavar
        if o.optional_positional:
            out["nargs"] = "?"
        return out
    out = {"dest": o.dest, "help": o.help}
    if o.kind == "flag":
        out["action"] = "store_true"
        return out
    kind_type = argparse_type(o.kind)
    if "[deg]" in o.help:  # values in degrees: a notice when one reads like radians (issue 37)
        kind_type = degree_type(o.flag, kind_type, named="=" in (o.metavar or ""))
    if kind_type is not None:
        out["type"] = kind_type
    if o.repeat:
        out["action"], out["default"] = "append", []
    elif o.deprecated:
        out["action"] = deprecated_alias(o.flags[0])
    if not o.repeat:
        out["default"] = o.default_value()
    if o.metavar:
        out["metavar"] = o.metavar
    if o.choices:
        out["choices"] = o.choices
    if o.required:
        out["required"] = True
    return out


def request_of(args: argparse.Namespace):
    """The typed request of a parsed command line (the fields of its command's options)."""
    command: Command = args.spec
    return command.request(**{o.dest: getattr(args, o.dest) for o in command.options})

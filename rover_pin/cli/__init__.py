"""The ``rover-pin`` command line: thin subcommands over the Python API.

Exit status: 0 on success, 2 for bad input (one line on stderr, nothing written), 3 for a failed simulation.
Heavy modules (Pinocchio, scipy, matplotlib, meshcat) are imported inside the subcommands.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading

from .. import __version__
from ._common import EXIT_INPUT, EXIT_SIMULATION, _Parser, cli_message, finite_float  # noqa: F401
from .analyze import _add_analyze
from .analyze3d import _add_stability
from .fit import _add_fit, _add_validate
from .glossary import _add_glossary
from .rovers import _add_rovers
from .runs import _add_plot, _add_summary
from .serve import _add_serve
from .simulate import _add_simulate
from .study import _add_report, _add_study
from .viz import _add_playback, _add_view
from .wheel import _add_soils, _add_wheel


def run_study_command(*args, **kwargs):
    """See :func:`rover_pin.studies.command.run_study_command`."""
    from ..studies.command import run_study_command as run

    return run(*args, **kwargs)


def get_argument_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rover-pin`` with all subcommands."""
    parser = _Parser(prog="rover-pin", description="Analyse wheeled rovers on soft soil with Pinocchio: "
                     "observative constraint reactions (no soil parameters) and predictive terramechanics.")
    parser.add_argument("--version", action="version", version=f"rover-pin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


_SUBCOMMANDS = [_add_analyze, _add_stability, _add_rovers, _add_wheel, _add_soils, _add_fit, _add_validate, _add_simulate,
                _add_summary, _add_plot, _add_study, _add_report, _add_view, _add_playback, _add_serve, _add_glossary]


def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    from ..errors import RoverPinError

    parser = get_argument_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command line, for the outputs that record it
    if not getattr(args, "handler", None):
        parser.print_help()
        return EXIT_INPUT
    try:
        with _terminate_as_interrupt():
            return args.handler(args)
    except RoverPinError as e:
        print(f"rover-pin {args.command}: error: {cli_message(e)}", file=sys.stderr)
        return e.exit_status
    except Terminated:
        print("rover-pin: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print("rover-pin: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so that every ``finally`` runs: worker pools are ended, the
    Meshcat server is stopped, and no half-written file is left."""


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM raises :class:`Terminated` while a subcommand runs (main thread only: signals go there)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminate(signum, frame):
        raise Terminated

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)

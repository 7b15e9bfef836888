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
def run_study_command(*args, **kwargs):
    """See :func:`rover_pin.studies.command.run_study_command`."""
    from ..studies.command import run_study_command as run

    return run(*args, **kwargs)


def _handlers() -> dict:
    """Command name -> the function that runs it on the command line (its table or its --json)."""
    from .analyze import _cmd_analyze
    from .analyze3d import _cmd_stability
    from .fit import _cmd_fit, _cmd_validate
    from .glossary import _cmd_glossary
    from .maps import _cmd_map
    from .rovers import _cmd_rovers
    from .runs import _cmd_plot, _cmd_summary
    from .serve import _cmd_serve
    from .simulate import _cmd_simulate
    from .study import _cmd_report, _cmd_study
    from .viz import _cmd_playback, _cmd_view
    from .wheel import _cmd_soils, _cmd_wheel

    return {"analyze": _cmd_analyze, "stability": _cmd_stability, "rovers": _cmd_rovers, "wheel": _cmd_wheel,
            "soils": _cmd_soils, "fit": _cmd_fit, "validate": _cmd_validate, "simulate": _cmd_simulate,
            "summary": _cmd_summary, "plot": _cmd_plot, "study": _cmd_study, "report": _cmd_report,
            "view": _cmd_view, "playback": _cmd_playback, "map": _cmd_map, "serve": _cmd_serve,
            "glossary": _cmd_glossary}


def get_argument_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rover-pin`` with all subcommands, built from :data:`rover_pin.commands.COMMANDS`."""
    from ..commands.specs import COMMANDS, STUDY_DESCRIPTION, STUDY_EPILOG, STUDY_SUMMARY
    from ._build import add_command
    from ._common import _Formatter

    parser = _Parser(prog="rover-pin", description="Analyse wheeled rovers on soft soil with Pinocchio: "
                     "observative constraint reactions (no soil parameters) and predictive terramechanics.")
    parser.add_argument("--version", action="version", version=f"rover-pin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    handlers, kinds = _handlers(), None
    for name, command in COMMANDS.items():
        if name.startswith("study "):
            if kinds is None:
                study = sub.add_parser("study", help=STUDY_SUMMARY, formatter_class=_Formatter,
                                       description=STUDY_DESCRIPTION, epilog=STUDY_EPILOG)
                kinds = study.add_subparsers(dest="kind", metavar="KIND", parser_class=_Parser, required=True)
            add_command(kinds, command, handlers["study"])
        else:
            add_command(sub, command, handlers[name])
    return parser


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
        with _terminate_as_interrupt(keep_ignoring=argv is None):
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
def _terminate_as_interrupt(keep_ignoring: bool = False):
    """SIGTERM raises :class:`Terminated`, and SIGINT KeyboardInterrupt, while a subcommand runs (main thread only:
    signals go there). The first of them stops the command; those after it are ignored, so that the clean-up (the
    pool's workers killed, files not half-written) and the interpreter's exit are not cut short with a traceback:
    ``timeout -s INT`` signals the command and then its whole process group, so the command gets two. With
    ``keep_ignoring`` (a command line of its own, not a call in a caller's process) they stay ignored after an
    interrupt, until the process exits. A SIGINT the process was started ignoring (a background job) stays so."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt

    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, stop)}
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        previous[signal.SIGINT] = signal.signal(signal.SIGINT, stop)
    stopped = False
    try:
        yield
    except KeyboardInterrupt:
        stopped = True
        raise
    finally:
        if not (stopped and keep_ignoring):
            for signum, handler in previous.items():
                signal.signal(signum, handler)

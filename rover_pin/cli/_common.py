"""Shared pieces of the command line: the one-line-error parser, argparse validators, table formatting."""

from __future__ import annotations

import math

import argparse


EXIT_INPUT = 2
EXIT_SIMULATION = 3


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line (exit status 2)."""

    def error(self, message):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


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


def _table(headers, rows) -> str:
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(headers)]
    lines = ["  ".join(str(h).ljust(w) for h, w in zip(headers, widths)),
             "  ".join("-" * w for w in widths)]
    for row in rows:
        lines.append("  ".join(str(c).rjust(w) if i else str(c).ljust(w) for i, (c, w) in
                               enumerate(zip(row, widths))))
    return "\n".join(lines)

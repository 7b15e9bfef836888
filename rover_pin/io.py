"""Atomic file writes and JSON helpers: no half-written files, ever."""

from __future__ import annotations

import json
import math
import os
import tempfile
import threading
from pathlib import Path

import numpy as np

from .errors import OptionError


def check_writable_target(path) -> Path:
    """Check that ``path`` can be created: its folder exists and is writable.

    Raises:
        OptionError: The folder does not exist or is not writable.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OptionError("output", str(path), f"folder '{folder}' does not exist; create it or choose another path")
    if not os.access(folder, os.W_OK):
        raise OptionError("output", str(path), f"folder '{folder}' is not writable; choose another path")
    return path


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename it into place."""
    path = check_writable_target(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent if str(path.parent) else ".")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the permissions open() would
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically; see :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def json_safe(value):
    """Convert numpy scalars/arrays and non-finite floats into JSON-compatible values (non-finite -> None, -0.0 ->
    0.0)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        if value == 0.0:
            return 0.0  # -0.0 (round-off, or a sign flip of zero) reads as 0.0
    return value


def dumps(value) -> str:
    """JSON text of ``value`` with numpy and non-finite floats handled, indented for humans."""
    return json.dumps(json_safe(value), indent=2)


_FD2_LOCK = threading.RLock()
"""File descriptor 2 belongs to the whole process: one thread captures at a time (the service parses URDFs in
threads). Re-entrant: a capture inside a capture, in one thread, nests as before."""


class CapturedStderr:
    """Text written to file descriptor 2 inside a ``with`` block (C++ libraries write there directly)."""

    def __init__(self):
        self.text = ""

    def __enter__(self):
        import sys

        _FD2_LOCK.acquire()
        sys.stderr.flush()
        self._saved = os.dup(2)
        self._file = tempfile.TemporaryFile()
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        try:
            os.dup2(self._saved, 2)
            os.close(self._saved)
            self._file.seek(0)
            self.text = self._file.read().decode("utf-8", errors="replace")
            self._file.close()
        finally:
            _FD2_LOCK.release()
        return False

    def first_line(self) -> str:
        """The first non-empty line, stripped of the parser's 'Error:' prefix."""
        for line in self.text.splitlines():
            line = line.strip()
            if line:
                return line.removeprefix("Error:").strip()
        return ""


def read_csv_numbers(path) -> np.ndarray:
    """The numbers of a CSV file as a (rows, columns) float array, read by numpy (see :func:`read_csv_table`)."""
    return read_csv_table(path)[1]


def read_csv_table(path) -> tuple[list | None, np.ndarray]:
    """The header names (None without a header) and the numbers of a CSV file as a (rows, columns) float array.

    '#' comments, blank lines and one header line (a first line that is not numbers) are allowed; the separator is
    ',' (or ';' when the first line has no comma). An empty table gives shape (0, 0).

    Raises:
        OSError, UnicodeDecodeError: The file cannot be read.
        ValueError: A line that is not numbers, or rows of different lengths; the message names the file's line.
    """
    text = Path(path).read_text(encoding="utf-8")
    lines = [(number, line.split("#", 1)[0].strip()) for number, line in enumerate(text.splitlines(), start=1)]
    lines = [(number, line) for number, line in lines if line]
    if not lines:
        return None, np.zeros((0, 0))
    delimiter = ";" if ";" in lines[0][1] and "," not in lines[0][1] else ","
    lines = [(number, line.rstrip(delimiter).rstrip()) for number, line in lines]  # spreadsheets end rows with ','

    header = None
    if not _numbers_line(lines[0][1], delimiter):
        header = [name.strip() for name in lines[0][1].split(delimiter)]
        lines = lines[1:]
    if not lines:
        return header, np.zeros((0, 0))
    try:
        return header, np.loadtxt([line for _, line in lines], delimiter=delimiter, ndmin=2)
    except ValueError:
        pass
    width = None  # only on failure: find the first line at fault, by its number in the file
    for number, line in lines:
        if not _numbers_line(line, delimiter):
            raise ValueError(f"line {number} is not numbers: {line!r}") from None
        count = len(line.split(delimiter))
        if width is not None and count != width:
            raise ValueError(f"line {number} has {count} columns, the lines before it {width}") from None
        width = count
    raise ValueError("the table cannot be read as numbers")


def _numbers_line(line: str, delimiter: str) -> bool:
    try:
        [float(field) for field in line.split(delimiter)]
    except ValueError:
        return False
    return True

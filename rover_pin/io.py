"""Atomic file writes and JSON helpers: no half-written files, ever."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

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
    """Convert numpy scalars/arrays and non-finite floats into JSON-compatible values (non-finite -> None)."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if np is not None and isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if np is not None and isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value) -> str:
    """JSON text of ``value`` with numpy and non-finite floats handled, indented for humans."""
    return json.dumps(json_safe(value), indent=2)


class CapturedStderr:
    """Text written to file descriptor 2 inside a ``with`` block (C++ libraries write there directly)."""

    def __init__(self):
        self.text = ""

    def __enter__(self):
        import sys

        sys.stderr.flush()
        self._saved = os.dup(2)
        self._file = tempfile.TemporaryFile()
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.seek(0)
        self.text = self._file.read().decode("utf-8", errors="replace")
        self._file.close()
        return False

    def first_line(self) -> str:
        """The first non-empty line, stripped of the parser's 'Error:' prefix."""
        for line in self.text.splitlines():
            line = line.strip()
            if line:
                return line.removeprefix("Error:").strip()
        return ""

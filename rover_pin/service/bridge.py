"""The service speaks the commands' contracts: a JSON body becomes a command's typed request, checked by the
command's own options (:mod:`rover_pin.commands.options`), and the answer is the contract the command line prints
with ``--json``, byte for byte.

Body keys are a command's long option names with hyphens as underscores (``{"accel": 0.3, "slope": 10}``); flags
take booleans (``{"3d": true, "ignore_mimic": true}``), lists become comma lists (``{"split": [1, 1, 2, 2]}``),
repeatable options take lists of their values. Options that name files on the server (profiles, heightmaps,
outputs) are not taken: the service resolves rovers and soils itself, from its store or the library.

Rovers are built once per URDF and model options and kept (:class:`RoverCache`): a request reuses the rover an
earlier one built, as the store's rovers never change.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

from ..commands.model import load_rover, model_options
from ..commands.options import SchemaError  # noqa: F401  (the service's 422)
from ..commands.specs import COMMANDS, Command


def command_spec(name: str) -> Command:
    """The command called ``name`` ("analyze", "study alpha").

    Raises:
        SchemaError: There is none.
    """
    if name not in COMMANDS:
        raise SchemaError(f"unknown command {name!r}")
    return COMMANDS[name]


class RoverCache:
    """Rovers built from URDFs with model options, the ``maxsize`` most recently used kept; shared by threads."""

    def __init__(self, maxsize: int = 32):
        self.maxsize = maxsize
        self._rovers: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def load(self, request, spatial: bool = False, steer=None, hold_steering: bool = True):
        """The rover of ``request`` (the signature of :func:`rover_pin.commands.model.load_rover_for`)."""
        options = model_options(request, spatial, steer, hold_steering)
        shift = getattr(request, "com_shift", None)
        key = (str(request.urdf), shift, repr(sorted(options.items())))
        with self._lock:
            if key in self._rovers:
                self._rovers.move_to_end(key)
                return self._rovers[key]
        rover = load_rover(request.urdf, shift, **options)  # outside the lock: two threads may both build it once
        with self._lock:
            self._rovers[key] = rover
            while len(self._rovers) > self.maxsize:
                self._rovers.popitem(last=False)
        return rover

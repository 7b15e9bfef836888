"""A scene as Meshcat commands in JSON, without a Meshcat server: for a page that already shows the scene.

:func:`scene_commands` runs a scene builder (:func:`.views.build_view`) on a
``meshcat.Visualizer`` whose window records each command instead of sending it, and returns the commands as Meshcat
lowers them (``{"type": "set_transform", "path": "/meshcat/...", "matrix": [16 numbers, column-major]}``, and
``set_object`` / ``set_property``). A Meshcat page applies them with ``viewer.handle_command(command)``: the page
of ``view --html`` defines ``viewer``. The rover's own shapes (``rover/<link>/shape*``, mesh files among them) and the
camera are left out, since the page has them already: their transforms are kept.
"""

from __future__ import annotations

import numpy as np


class _Recorder:
    """A Meshcat window that keeps the lowered commands."""

    def __init__(self):
        self.commands: list[dict] = []

    def send(self, command) -> None:
        from meshcat.commands import SetObject

        path = "/".join(command.path.entries) if hasattr(command, "path") else ""
        if path.startswith("Cameras") or (isinstance(command, SetObject) and "/rover/" in f"/{path}/"):
            return
        self.commands.append(_plain(command.lower()))

    def close(self) -> None:  # Visualizer.close
        pass


TYPED_ARRAYS = {"Float32Array": np.float32, "Float64Array": np.float64, "Uint32Array": np.uint32,
                "Int32Array": np.int32, "Uint16Array": np.uint16, "Uint8Array": np.uint8}
"""The dtypes of the three.js typed arrays that Meshcat packs as msgpack extensions (``pack_numpy_array``)."""


def _plain(value):
    """The lowered command in JSON types: numpy arrays, and Meshcat's packed typed arrays ({"type": "Float32Array",
    "array": Ext(code, bytes)}), as lists, which three.js's loaders take as well; other bytes (a mesh file) are
    refused."""
    if isinstance(value, dict):
        packed = value.get("array")
        if value.get("type") in TYPED_ARRAYS and hasattr(packed, "data") and not isinstance(packed, np.ndarray):
            return {**{k: _plain(v) for k, v in value.items() if k != "array"},
                    "array": np.frombuffer(packed.data, dtype=TYPED_ARRAYS[value["type"]]).tolist()}
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (bytes, bytearray)):
        raise TypeError("a binary payload (a mesh file) cannot be sent as JSON")
    return value


def scene_commands(build) -> list[dict]:
    """The commands ``build(vis)`` sends, in order (module docstring)."""
    import meshcat

    recorder = _Recorder()
    build(meshcat.Visualizer(window=recorder))
    return recorder.commands

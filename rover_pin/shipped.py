"""The rovers shipped with rover-pin as package data, found by name through :mod:`importlib.resources`.

Anywhere a URDF path is accepted, a shipped rover's name works too (``load_rover("juno")``); a path that exists
wins over a name.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

SHIPPED_ROVERS = {
    "rover2d": "the paper's two-wheel, 5-DOF planar rover (Fig. 2); dimensions assumed (the paper gives none)",
    "juno": "Juno, configuration A (payload at the front tip), derived from the paper's Section 5",
    "juno_b": "Juno, configuration B (payload 0.91 m further back), derived from the paper's Section 5",
    "rocker_bogie": "a six-wheel rocker-bogie with a differential (generic, for the 3-D analysis; not a real rover)",
}
"""Name -> source of every shipped rover."""


def shipped_urdf(name: str) -> Path:
    """Path of a shipped rover's URDF (``name`` from :data:`SHIPPED_ROVERS`)."""
    if name not in SHIPPED_ROVERS:
        raise KeyError(name)
    return Path(str(resources.files("rover_pin") / "data" / "urdf" / f"{name}.urdf"))


def resolve_urdf(path_or_name) -> Path:
    """The URDF a user means: an existing path, else a shipped rover's name, else the path as given."""
    path = Path(path_or_name)
    if path.exists():
        return path
    name = str(path_or_name)
    name = name[:-5] if name.endswith(".urdf") and "/" not in name else name
    if name in SHIPPED_ROVERS:
        return shipped_urdf(name)
    return path

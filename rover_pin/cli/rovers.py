"""``rover-pin rovers``: the rovers shipped with rover-pin, usable by name wherever a URDF is accepted."""

from __future__ import annotations

from ._common import _fmt, _table


def rover_listing() -> list[dict]:
    """Name, robot name, mass [kg], wheel count, file and source of every shipped rover."""
    from ..model import load_rover
    from ..shipped import SHIPPED_ROVERS, shipped_urdf

    out = []
    for name, source in SHIPPED_ROVERS.items():
        rover = load_rover(shipped_urdf(name))
        out.append({"name": name, "robot": rover.name, "total_mass_kg": rover.total_mass_kg,
                    "wheels": len(rover.wheels), "urdf": str(shipped_urdf(name)), "source": source})
    return out


def _cmd_rovers(args) -> int:
    from ..io import dumps

    listing = rover_listing()
    if args.json:
        print(dumps(listing))
        return 0
    print(_table(["name", "mass [kg]", "wheels", "source"],
                 [[r["name"], _fmt(r["total_mass_kg"], 1), r["wheels"], r["source"]] for r in listing]))
    return 0

"""``rover-pin rovers``: the rovers shipped with rover-pin, usable by name wherever a URDF is accepted."""

from __future__ import annotations

from ._common import _fmt, _table


def _add_rovers(sub):
    p = sub.add_parser("rovers", help="list the shipped rovers (usable by name, e.g. 'rover-pin analyze juno')",
                       description="Lists the rovers that ship with rover-pin as package data, with their mass, "
                                   "wheel count and source. Their names work wherever a URDF path is accepted; a "
                                   "path that exists wins over a name.")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    p.set_defaults(handler=_cmd_rovers)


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

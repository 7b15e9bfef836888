"""``rover-pin wheel`` and ``rover-pin soils``: single-wheel terramechanics and the soil library."""

from __future__ import annotations

import math

import argparse

from ._common import (EXIT_INPUT, EXIT_SIMULATION, _fmt, _g, _table, finite_float, float_list,  # noqa: F401
                      positive_float)


def slip_range(text: str):
    """argparse type: START:STOP:COUNT with -1 <= START < STOP <= 1 and COUNT >= 2."""
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not START:STOP:COUNT")
    start, stop = finite_float(parts[0]), finite_float(parts[1])
    try:
        count = int(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f"COUNT {parts[2]!r} is not an integer") from None
    if count < 2 or not start < stop:
        raise argparse.ArgumentTypeError(f"{text!r}: need START < STOP and COUNT >= 2")
    return start, stop, count


def _add_wheel(sub):
    p = sub.add_parser(
        "wheel", help="single rigid wheel on soft soil: sinkage, drawbar pull, torque against slip",
        description="Bekker (the paper's Eqs. 7-12) or Wong-Reece forces on a rigid wheel. Give the vertical load "
                    "(the static sinkage is solved for) or the sinkage. Slip > 0 drives (i = (r w - v) / r w), "
                    "slip < 0 skids (i = (r w - v) / v). Forces: compaction resistance Rc, traction Ft, normal Fn, "
                    "drawbar pull DP = Ft - Rc [N], resisting torque Tr [N·m].")
    p.add_argument("--soil", required=True, help="library soil name (see 'rover-pin soils') or a TOML file")
    p.add_argument("--radius", required=True, type=finite_float, metavar="R", help="wheel radius [m]")
    p.add_argument("--width", required=True, type=finite_float, metavar="B", help="wheel width [m]")
    given = p.add_mutually_exclusive_group(required=True)
    given.add_argument("--load", type=finite_float, metavar="W", help="vertical load [N]")
    given.add_argument("--sinkage", type=finite_float, metavar="Z", help="sinkage [m], 0 <= Z < R")
    slips = p.add_mutually_exclusive_group()
    slips.add_argument("--slip", type=finite_float, default=0.2, metavar="I", help="slip in [-1, 1] (default 0.2)")
    slips.add_argument("--slip-range", type=slip_range, metavar="START:STOP:COUNT", help="a slip curve")
    p.add_argument("--model", choices=("bekker", "wong-reece"), default="bekker", help="stress model")
    p.add_argument("--plot", metavar="FILE", help="with --slip-range: draw DP, Tr and z against slip (.png or .svg)")
    p.add_argument("--json", action="store_true", help="print the JSON contract instead of a table")
    p.set_defaults(handler=_cmd_wheel)


def _cmd_wheel(args) -> int:
    import numpy as np

    from ..errors import OptionError
    from ..io import check_writable_target, dumps
    from ..terramechanics import Wheel

    if args.plot:
        if not args.slip_range:
            raise OptionError("--plot", args.plot, "needs --slip-range")
        if not args.plot.lower().endswith((".png", ".svg")):
            raise OptionError("--plot", args.plot, "must end in .png or .svg")
        check_writable_target(args.plot)
    wheel = Wheel(args.soil, args.radius, args.width, args.model)
    slips = np.linspace(*args.slip_range[:2], args.slip_range[2]) if args.slip_range else [args.slip]
    points = wheel.slip_curve(slips, load_N=args.load, sinkage_m=args.sinkage)
    head = {"soil": wheel.soil.name, "model": wheel.model, "radius_m": wheel.radius_m, "width_m": wheel.width_m}
    records = [{**head, **p.to_dict()} for p in points]
    if args.plot:
        _plot_slip_curve(records, args.plot)
    if args.json:
        print(dumps({**head, "points": records} if args.slip_range else records[0]))
        return 0
    rows = [[_fmt(r["slip"]), _fmt(r["sinkage_m"] * 1e3, 2), _fmt(r["load_N"], 1), _fmt(r["traction_N"], 2),
             _fmt(r["compaction_resistance_N"], 2), _fmt(r["drawbar_pull_N"], 2), _fmt(r["resisting_torque_Nm"]),
             _fmt(math.degrees(r["theta1_rad"]), 1)] for r in records]
    print(f"{wheel.model} wheel r = {wheel.radius_m} m, b = {wheel.width_m} m on {wheel.soil.name}\n")
    print(_table(["slip", "sinkage [mm]", "load [N]", "Ft [N]", "Rc [N]", "DP [N]", "Tr [N·m]", "theta1 [deg]"], rows))
    if args.plot:
        print(f"\nwrote {args.plot}")
    return 0


def _plot_slip_curve(records, path) -> None:
    import io as _io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io import atomic_write_bytes

    slip = [r["slip"] for r in records]
    fig, axes = plt.subplots(3, 1, figsize=(6, 7), sharex=True)
    axes[0].plot(slip, [r["drawbar_pull_N"] for r in records], "C0")
    axes[0].set_ylabel("drawbar pull DP [N]")
    axes[1].plot(slip, [r["resisting_torque_Nm"] for r in records], "C1")
    axes[1].set_ylabel("torque Tr [N·m]")
    axes[2].plot(slip, [r["sinkage_m"] * 1e3 for r in records], "C2")
    axes[2].set_ylabel("sinkage z [mm]")
    axes[2].set_xlabel("slip i [-]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    first = records[0]
    fig.suptitle(f"{first['model']} wheel r = {first['radius_m']} m, b = {first['width_m']} m on {first['soil']}")
    fig.tight_layout()
    buffer = _io.BytesIO()
    fig.savefig(buffer, format=path.rsplit(".", 1)[1].lower())
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


def _add_soils(sub):
    p = sub.add_parser("soils", help="list the built-in soil library",
                       description="The built-in soils with their parameters and sources (SI units).")
    p.add_argument("--json", action="store_true", help="print the library as JSON")
    p.set_defaults(handler=_cmd_soils)


def _cmd_soils(args) -> int:
    from ..io import dumps
    from ..terramechanics import LIBRARY

    if args.json:
        print(dumps({name: soil.to_dict() for name, soil in LIBRARY.items()}))
        return 0
    rows = [[s.name, f"{s.n:g}", f"{s.c_Pa:g}", f"{s.phi_deg:g}", f"{s.kc_N_m_n1:g}", f"{s.kphi_N_m_n2:g}",
             f"{s.K_m:g}", s.pressure_form] for s in LIBRARY.values()]
    print(_table(["soil", "n", "c [Pa]", "phi [deg]", "kc [N/m^(n+1)]", "kphi [N/m^(n+2)]", "K [m]", "form"], rows))
    print("\nSources: rover-pin soils --json, or rover_pin/terramechanics/soil.py")
    return 0

"""The ``rover-pin`` command line: thin subcommands over the Python API.

Exit status: 0 on success, 2 for bad input (one line on stderr, nothing written), 3 for a failed simulation.
Heavy modules (Pinocchio, scipy, matplotlib) are imported inside the subcommands.
"""

from __future__ import annotations

import argparse
import math
import sys

from . import __version__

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


def _add_analyze(sub):
    p = sub.add_parser(
        "analyze", help="observative reactions of a URDF rover (no soil parameters needed)",
        description="Impose no slip and no penetration at every wheel and report the reactions the terrain must "
                    "supply (KKT solve through Pinocchio). Give the required forward acceleration (--accel, Eq. 18 "
                    "of the paper) or the total drive torque (--torque, Eq. 13). Signs: tangential > 0 when the "
                    "ground pushes the wheel forward along the terrain; normal > 0 when it pushes the wheel out of "
                    "the ground; drive torque about the wheel joint's URDF axis.")
    p.add_argument("urdf", help="rover URDF (REP 103: x forward, y left, z up)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--accel", type=finite_float, metavar="M_S2",
                      help="forward acceleration of the COM along the terrain [m/s^2] (default 0)")
    mode.add_argument("--torque", type=finite_float, metavar="N_M", help="total drive torque [N·m], forward > 0")
    split = p.add_mutually_exclusive_group()
    split.add_argument("--alpha", type=finite_float, metavar="A",
                       help="two-axle torque split T_rear = A · T_front (Eq. 26)")
    split.add_argument("--split", type=float_list, metavar="a,b,...",
                       help="torque ratios per wheel (front to rear) or per axle (default: equal per wheel)")
    p.add_argument("--speed", type=finite_float, default=0.0, metavar="M_S", help="forward speed [m/s] (default 0)")
    terrain = p.add_mutually_exclusive_group()
    terrain.add_argument("--slope", type=finite_float, metavar="DEG", help="constant slope [deg], > 0 uphill")
    terrain.add_argument("--profile", metavar="FILE", help="height profile CSV with columns x_m,z_m")
    p.add_argument("--x", type=finite_float, default=0.0, metavar="M", help="abscissa of the chassis [m]")
    p.add_argument("--ignore-mimic", action="store_true",
                   help="drive <mimic>-coupled wheels independently (needed where coupled wheels would have to slip)")
    p.add_argument("--lock-passive", action="store_true",
                   help="lock passive joints about ±y (arms, legs) at zero; by default they are free rockers/bogies")
    p.add_argument("--indicators", action="store_true", help="also list every indicator in the table")
    p.add_argument("--json", action="store_true", help="print the JSON contract instead of a table")
    p.set_defaults(handler=_cmd_analyze)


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


def analysis_report(result, indicators_dict, terrain_name: str, show_all: bool = False, rover=None) -> str:
    """Terminal table of an observative result."""

    def det(t, n):
        return {(True, True): "yes", (False, True): "normal only", (True, False): "tangential only"}.get(
            (t, n), "no")

    given = "given" if result.mode == "accel" else "resulting"
    weight_torque = 9.81 * max(w.radius_m for w in result.wheels) * sum(max(w.normal_N, 0) for w in result.wheels)
    head = (f"{result.rover} on {terrain_name}: acceleration {_g(result.accel_m_s2)} m/s^2 ({given}), total drive "
            f"torque {_g(result.total_torque_Nm, scale=weight_torque)} N·m, speed {_g(result.speed_m_s, 3)} m/s")
    wheel_rows = [[w.joint, _fmt(w.x_m), _fmt(w.radius_m), _fmt(w.tangential_N, 2), _fmt(w.normal_N, 2),
                   _fmt(w.friction_ratio), _fmt(w.drive_torque_Nm), det(w.tangential_determinate, w.normal_determinate)]
                  for w in result.wheels]
    parts = [head, "", _table(["wheel (front to rear)", "x [m]", "r [m]", "tangential [N]", "normal [N]",
                               "friction |t|/n", "drive torque [N·m]", "determinate"], wheel_rows)]
    if len(result.axles) < len(result.wheels) or show_all:
        axle_rows = [[", ".join(a.joints), _fmt(a.x_m), _fmt(a.tangential_N, 2), _fmt(a.normal_N, 2),
                      det(a.tangential_determinate, a.normal_determinate)] for a in result.axles]
        parts += ["", _table(["axle", "x [m]", "tangential [N]", "normal [N]", "determinate"], axle_rows)]
    if result.rank_deficiency:
        parts += ["", f"note: the constraints are redundant (rank deficiency {result.rank_deficiency}); "
                      "undetermined reactions show the minimum-norm solution."]
    if abs(result.chassis_pitch_accel_rad_s2) > 1e-9:
        parts += ["", f"warning: the wheels do not hold the chassis pitch (pitch acceleration "
                      f"{result.chassis_pitch_accel_rad_s2:.3g} rad/s^2, > 0 nose down): fewer than two axles or a free "
                      "passive joint; the rover would tip."]
    moving = {k: v for k, v in (result.passive_joint_accelerations(rover) if rover else {}).items() if abs(v) > 1e-9}
    if moving:
        names = ", ".join(list(moving)[:6]) + (f" and {len(moving) - 6} more" if len(moving) > 6 else "")
        parts += ["", f"warning: passive joints accelerate ({names}): the mechanism is not in equilibrium; lock "
                      "them with --lock-passive if they are not rockers or bogies."]
    ind = indicators_dict
    lines = [f"max friction ratio            {_fmt(ind['max_friction_ratio'])} ({ind['max_friction_ratio_joint']})",
             f"normal load spread (axles)    {_fmt(ind['normal_load_spread_N'], 2)} N",
             f"COM shift for equal loads     {_fmt(ind['com_shift_equal_loads_m'], 4)} m of the chassis COM "
             f"({_fmt(ind['total_com_shift_equal_loads_m'], 4)} m of the rover COM), > 0 forward"]
    if show_all:
        lines += [f"normal load ratio min/max     {_fmt(ind['normal_load_ratio'])}",
                  f"front - rear normal load      {_fmt(ind['front_rear_normal_difference_N'], 2)} N"]
        best = ind.get("optimal_split", {})
        if best.get("alpha") is not None:
            lines.append(f"alpha minimising max friction {best['alpha']:.4f} (ratio {best['max_friction_ratio']:.4f}, "
                         f"{best['method']})")
        elif best.get("axle_shares") is not None:
            shares = ", ".join(f"{x:.3f}" for x in best["axle_shares"])
            lines.append(f"axle torque shares minimising max friction: {shares} ({best['method']})")
        for key, value in ind.get("sensitivities", {}).items():
            lines.append(f"{key:<42s}{value:+.5g}")
    parts += ["", *lines, f"KKT relative residual         {result.kkt_residual:.1e}"]
    return "\n".join(parts)


def _cmd_analyze(args) -> int:
    from .indicators import indicators
    from .io import dumps
    from .model import load_rover
    from .observative import ObservativeProblem, split_weights
    from .terrain import make_terrain

    rover = load_rover(args.urdf, lock_passive=args.lock_passive)
    terrain = make_terrain(args.slope, args.profile)
    problem = ObservativeProblem(rover, terrain, speed_m_s=args.speed, x_m=args.x, couplings=not args.ignore_mimic)
    weights = split_weights(rover, alpha=args.alpha, split=args.split)
    result = problem.solve(accel_m_s2=args.accel, torque_Nm=args.torque, weights=weights)
    ind = indicators(problem, result, full=args.indicators)
    if args.json:
        payload = result.to_dict()
        payload["indicators"] = ind
        payload["terrain"] = terrain.name
        payload["total_mass_kg"] = rover.total_mass_kg
        payload["urdf_sha256"] = rover.digest
        payload["passive_joint_accelerations_rad_s2"] = result.passive_joint_accelerations(rover)
        print(dumps(payload))
    else:
        print(analysis_report(result, ind, terrain.name, show_all=args.indicators, rover=rover))
    return 0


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

    from .errors import OptionError
    from .io import check_writable_target, dumps
    from .terramechanics import Wheel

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

    from .io import atomic_write_bytes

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
    from .io import dumps
    from .terramechanics import LIBRARY

    if args.json:
        print(dumps({name: soil.to_dict() for name, soil in LIBRARY.items()}))
        return 0
    rows = [[s.name, f"{s.n:g}", f"{s.c_Pa:g}", f"{s.phi_deg:g}", f"{s.kc_N_m_n1:g}", f"{s.kphi_N_m_n2:g}",
             f"{s.K_m:g}", s.pressure_form] for s in LIBRARY.values()]
    print(_table(["soil", "n", "c [Pa]", "phi [deg]", "kc [N/m^(n+1)]", "kphi [N/m^(n+2)]", "K [m]", "form"], rows))
    print("\nSources: rover-pin soils --json, or rover_pin/terramechanics/soil.py")
    return 0


def window_range(text: str):
    """argparse type: T0:T1 with T0 < T1 [s]."""
    parts = text.split(":")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{text!r} is not T0:T1")
    t0, t1 = finite_float(parts[0]), finite_float(parts[1])
    if not t0 < t1:
        raise argparse.ArgumentTypeError(f"{text!r}: need T0 < T1")
    return t0, t1


def _add_simulate(sub):
    p = sub.add_parser(
        "simulate", help="predictive forward dynamics on soft soil (Pinocchio + terramechanics)",
        description="Start the rover at rest in its static sinkage, drive it (by default the paper's torque "
                    "trapezoid: 0 until 1 s, up to 11 N·m at 2 s, held 10 s, down to 0 over 1 s, split by alpha), and "
                    "integrate with LSODA. Writes a run file (.npz) and prints a summary over the constant-"
                    "acceleration window, beside the observative reactions at the mean acceleration. Exit status 3 "
                    "if the run fails (a wheel sinks to its radius, the rover tips, the integrator fails); what was "
                    "computed is written and flagged partial.")
    p.add_argument("urdf", help="rover URDF")
    p.add_argument("--soil", required=True, help="library soil name (see 'rover-pin soils') or a TOML file")
    split = p.add_mutually_exclusive_group()
    split.add_argument("--alpha", type=finite_float, metavar="A", help="torque split T_rear = A · T_front (Eq. 26)")
    split.add_argument("--split", type=float_list, metavar="a,b,...", help="torque ratios per wheel or per axle")
    drive = p.add_mutually_exclusive_group()
    drive.add_argument("--peak", type=finite_float, default=11.0, metavar="N_M",
                       help="peak total torque of the trapezoid [N·m] (default 11)")
    drive.add_argument("--profile", metavar="FILE", help="torque profile CSV: t_s,T_Nm (total) or t_s and one "
                       "column per wheel (front to rear) [N·m]")
    drive.add_argument("--speed-control", type=finite_float, metavar="RAD_S",
                       help="hold every wheel at this angular velocity [rad/s] (reached over 1 s from t = 1 s)")
    p.add_argument("--drawbar", type=finite_float, default=0.0, metavar="N",
                   help="with --speed-control: horizontal load pulling the chassis back [N]")
    terrain = p.add_mutually_exclusive_group()
    terrain.add_argument("--slope", type=finite_float, metavar="DEG", help="constant slope [deg], > 0 uphill")
    terrain.add_argument("--terrain-profile", metavar="FILE", help="terrain height profile CSV x_m,z_m")
    p.add_argument("--model", choices=("bekker", "wong-reece"), default="bekker", help="terramechanics model")
    p.add_argument("--damping-ratio", type=finite_float, default=1.0, metavar="ZETA",
                   help="damping ratio of each wheel's vertical soil mode (c_z; default 1, near-critical)")
    p.add_argument("--duration", type=finite_float, default=None, metavar="S",
                   help="simulated time [s] (default 13 s for torque drives, 10 s with --speed-control)")
    p.add_argument("--rtol", type=positive_float, default=1e-3, help="integrator relative tolerance (default 1e-3)")
    p.add_argument("--rate", type=positive_float, default=50.0, metavar="HZ", help="output samples per second")
    p.add_argument("--window", type=window_range, metavar="T0:T1", help="summary window [s] (default: detected)")
    p.add_argument("--x", type=finite_float, default=0.0, metavar="M", help="starting abscissa of the chassis [m]")
    p.add_argument("--out", required=True, metavar="RUN.npz", help="run file to write")
    p.add_argument("--csv", action="store_true", help="also write the series as CSV next to the run file")
    p.add_argument("--json", action="store_true", help="print the JSON summary contract instead of a table")
    p.set_defaults(handler=_cmd_simulate)


class _Progress:
    """A progress bar on stderr, shown only on a terminal."""

    def __init__(self, label: str):
        self.label = label
        self.enabled = sys.stderr.isatty() and sys.stdout.isatty()

    def __call__(self, fraction: float):
        if self.enabled:
            bar = "#" * int(30 * fraction)
            print(f"\r{self.label} [{bar:<30s}] {100 * fraction:5.1f} %", end="", file=sys.stderr, flush=True)

    def close(self):
        if self.enabled:
            print(file=sys.stderr)


def _cmd_simulate(args) -> int:
    from pathlib import Path

    from .errors import OptionError
    from .io import check_writable_target, dumps
    from .model import load_rover
    from .observative import split_weights
    from .predictive.drive import SpeedDrive, torque_profile_csv, trapezoid
    from .predictive.dynamics import PredictiveModel
    from .predictive.runfile import save_csv, save_run
    from .predictive.simulate import run_simulation, summarize
    from .terrain import make_terrain
    from .terramechanics import load_soil

    out = check_writable_target(args.out)
    if args.duration is not None and args.duration <= 0:
        raise OptionError("--duration", args.duration, "must be > 0 [s]")
    if args.drawbar and args.speed_control is None:
        raise OptionError("--drawbar", args.drawbar, "needs --speed-control")
    rover = load_rover(args.urdf)
    soil = load_soil(args.soil)
    terrain = make_terrain(args.slope, args.terrain_profile)
    weights = split_weights(rover, alpha=args.alpha, split=args.split)
    if args.speed_control is not None:
        drive = SpeedDrive(args.speed_control, args.drawbar)
        drive_dict = {"kind": "speed", "omega_rad_s": args.speed_control, "drawbar_N": args.drawbar}
        duration = args.duration or 10.0
    elif args.profile:
        drive = torque_profile_csv(args.profile, weights, len(rover.wheels))
        drive_dict = {"kind": "torque-profile", "file": str(args.profile), "weights": weights.tolist()}
        duration = args.duration or float(drive.times_s[-1])
    else:
        drive = trapezoid(weights, args.peak)
        drive_dict = {"kind": "trapezoid", "peak_Nm": args.peak, "weights": weights.tolist()}
        duration = args.duration or 13.0
    terrain_dict = {"name": terrain.name, "slope_deg": getattr(terrain, "slope_deg", None),
                    "profile": args.terrain_profile}
    model = PredictiveModel(rover, terrain, soil, drive, model=args.model, damping_ratio=args.damping_ratio)
    progress = _Progress(f"simulating {duration:g} s")
    run = run_simulation(model, duration, x_m=args.x, rate_hz=args.rate, rtol=args.rtol, progress=progress,
                         soil_dict=soil.to_dict(), terrain_dict=terrain_dict, drive_dict=drive_dict)
    progress.close()
    summary = summarize(run, model, window_s=args.window)
    summary["soil"] = soil.name
    save_run(run, out, summary)
    if args.csv:
        save_csv(run, Path(out).with_suffix(".csv"))
    if args.json:
        print(dumps(summary))
    else:
        print(_simulation_report(summary, out))
    if run.partial:
        print(f"rover-pin simulate: error: {run.failure}; the partial run is in {out}", file=sys.stderr)
        return EXIT_SIMULATION
    return 0


def _simulation_report(summary: dict, out) -> str:
    head = (f"{summary['rover']} on {summary['soil']} ({summary['model']}): {summary['sim_duration_s']:.2f} s "
            f"simulated in {summary['integration_wall_s']:.2f} s")
    if summary.get("realtime_factor"):
        head += f" ({summary['realtime_factor']:.0f}x real time)"
    lines = [head]
    if summary.get("window_s"):
        t0, t1 = summary["window_s"]
        lines.append(f"window {t0:.2f}-{t1:.2f} s: mean acceleration {_fmt(summary['accel_mean_m_s2'], 4)} m/s^2\n")
        observative = {o["joint"]: o for o in summary.get("observative", [])}
        rows = [[w["joint"], _fmt(w["tangential_mean_N"], 2), _fmt(w["normal_mean_N"], 2), _fmt(w["slip_mean"]),
                 _fmt(w["sinkage_mean_m"] * 1e3, 2), _fmt(observative.get(w["joint"], {}).get("tangential_N"), 2),
                 _fmt(observative.get(w["joint"], {}).get("normal_N"), 2)] for w in summary["wheels"]]
        lines.append(_table(["wheel", "Ft - Rc [N]", "Fn [N]", "slip", "sinkage [mm]", "observative t [N]",
                             "observative n [N]"], rows))
    lines.append(f"\nrun file: {out}")
    return "\n".join(lines)


STUDY_PARAMETER = {"alpha": "alpha", "radius": "radius_m", "com": "com_x_m"}


def _add_study(sub):
    p = sub.add_parser(
        "study", help="parametric studies of the paper (alpha, radius, com, soil, juno) and Monte Carlo sweeps",
        description="Each point runs the predictive simulation and the observative solve at the same (mean) "
                    "acceleration. Writes CSV, JSON and a PNG/SVG figure to --out. Finished points are cached on "
                    "disk: an interrupted study resumes and a rerun reuses them.")
    p.add_argument("kind", choices=("alpha", "radius", "com", "soil", "juno", "montecarlo"), help="the study")
    p.add_argument("urdf", nargs="?", help="rover URDF (juno: not needed)")
    p.add_argument("--values", metavar="START:STOP:COUNT", help="parameter values (alpha, radius [m], COM shift [m], "
                   "or the soil field's values)")
    p.add_argument("--soil", default=None, help="soil name or TOML (default paper-table1; juno: dry-sand)")
    p.add_argument("--soils", metavar="A,B,...", help="alpha: repeat the study on these soils too (Fig. 4)")
    p.add_argument("--field", default="kphi_N_m_n2", help="soil: the soil field to vary (default kphi_N_m_n2)")
    p.add_argument("--alphas", default="0:2:5", metavar="START:STOP:COUNT", help="soil: alpha values")
    p.add_argument("--speed-control", type=finite_float, metavar="RAD_S", help="com: drive at constant wheel speed")
    p.add_argument("--drawbar", type=finite_float, default=0.0, metavar="N", help="com: drawbar load [N]")
    p.add_argument("--condition", choices=("equal-power", "equal-slip"), default="equal-power",
                   help="juno: compare A and B at equal input power (the paper's runs) or equal slip")
    p.add_argument("--samples", type=int, default=20, help="montecarlo: number of soil samples")
    p.add_argument("--soil-ranges", metavar="FILE", help="montecarlo: TOML with [ranges] field = [low, high]")
    p.add_argument("--seed", type=int, default=0, help="montecarlo: random seed")
    p.add_argument("--duration", type=positive_float, default=None, metavar="S", help="simulated time per point [s]")
    p.add_argument("--jobs", type=int, default=None, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the points on a Dask scheduler (dask.distributed)")
    p.add_argument("--cache", metavar="DIR", default=None, help="cache of finished points (default OUT/cache)")
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (default study-KIND)")
    p.add_argument("--json", action="store_true", help="print the study's JSON contract")
    p.set_defaults(handler=_cmd_study)


class _Counter:
    def __init__(self, label):
        self.label = label
        self.enabled = sys.stderr.isatty()

    def __call__(self, done, total):
        if self.enabled:
            bar = "#" * int(30 * done / max(total, 1))
            print(f"\r{self.label} [{bar:<30s}] {done}/{total}", end="", file=sys.stderr, flush=True)
            if done == total:
                print(file=sys.stderr)


def run_study_command(kind, urdf=None, values=None, soil=None, soils=None, field="kphi_N_m_n2", alphas="0:2:5",
                      speed_control=None, drawbar=0.0, condition="equal-power", samples=20, soil_ranges=None,
                      seed=0, duration=None, jobs=None, scheduler=None, cache=None, out=None, progress=None) -> dict:
    """The ``study`` subcommand as a function (also used by ``report``): returns the study and writes its files."""
    from pathlib import Path

    from .errors import InputError
    from .io import atomic_write_text, dumps
    from .model import read_urdf_bytes, rover_from_urdf_bytes
    from .studies import paper
    from .studies.figures import juno_figure, study_figure
    from .terramechanics import load_soil

    out = Path(out or f"study-{kind}")
    if not out.parent.exists() if str(out.parent) else False:
        raise InputError(f"--out {out}: folder {out.parent} does not exist")
    root = Path(__file__).resolve().parent.parent / "urdf"
    if kind == "juno":
        a_path = Path(urdf) if urdf else root / "juno.urdf"
        b_path = a_path.with_name(a_path.stem + "_b.urdf") if urdf else root / "juno_b.urdf"
        soil_obj = load_soil(soil or "dry-sand")
        study = paper.juno_study(read_urdf_bytes(a_path).decode(), read_urdf_bytes(b_path).decode(), soil_obj,
                                 condition=condition)
        out.mkdir(parents=True, exist_ok=True)
        rows = ["name,normal_difference_N,drawbar_pull_N,measured_drawbar_pull_N,slip,motor_torque_Nm"] + [
            f"{c['name']},{c['normal_difference_N']:.6g},{c['drawbar_pull_N']:.6g},{c['measured_drawbar_pull_N']},"
            f"{c['slip']:.6g},{c['motor_torque_Nm']:.6g}" for c in study["configurations"]]
        atomic_write_text(out / "juno.csv", "\n".join(rows) + "\n")
        atomic_write_text(out / "juno.json", dumps(study))
        juno_figure(study, [out / "juno.png", out / "juno.svg"])
        return study
    if not urdf:
        raise InputError(f"study {kind} needs a URDF, e.g. urdf/rover2d.urdf")
    text = read_urdf_bytes(urdf).decode("utf-8")
    rover = rover_from_urdf_bytes(text.encode("utf-8"), source=str(urdf))
    soil_obj = load_soil(soil or "paper-table1")
    defaults = {"alpha": "0:2:15", "radius": "0.1:0.25:7", "com": "-0.1:0.1:7", "soil": None}
    if kind == "soil":
        base = getattr(soil_obj, field, None)
        if base is None:
            raise InputError(f"--field {field!r}: choose one of {', '.join(paper.FIELDS)}")
        vals = paper.value_range(values) if values else [0.5 * base, base, 2.0 * base]
        tasks = paper.soil_tasks(text, soil_obj, field, vals, paper.value_range(alphas), duration)
        parameter = "alpha"
    elif kind == "montecarlo":
        if not soil_ranges:
            raise InputError("study montecarlo needs --soil-ranges FILE (TOML: [ranges] kphi_N_m_n2 = [4e5, 1.2e6])")
        from .terramechanics.soil import _toml_loads

        try:
            ranges = _toml_loads(Path(soil_ranges).read_text()).get("ranges", {})
        except (OSError, ValueError) as e:
            raise InputError(f"--soil-ranges {soil_ranges}: cannot read it ({e})") from e
        tasks = paper.montecarlo_tasks(text, soil_obj, ranges, samples, seed, duration)
        parameter = "sample"
    else:
        vals = paper.value_range(values or defaults[kind])
        if kind == "alpha":
            tasks = paper.alpha_tasks(text, soil_obj, vals, duration)
            for other in (soils.split(",") if soils else []):
                extra_soil = load_soil(other)
                tasks += paper.alpha_tasks(text, extra_soil, vals, duration, extra={"soil": extra_soil.name})
                for t in tasks[-len(vals):]:
                    t["param"]["soil"] = extra_soil.name
        elif kind == "radius":
            tasks = paper.radius_tasks(text, soil_obj, vals, duration)
        else:
            tasks = paper.com_tasks(text, soil_obj, vals, duration, speed=speed_control, drawbar=drawbar)
        parameter = STUDY_PARAMETER[kind]
    out.mkdir(parents=True, exist_ok=True)
    study = paper.run_study(kind, tasks, rover.name, soil_obj, jobs=jobs, scheduler=scheduler,
                            cache_dir=cache or out / "cache", progress=progress)
    if kind in ("alpha", "soil"):
        study["rank_correlation_observative_tangential_vs_slip"] = paper.rank_correlations(study)
    if kind == "com":
        from .indicators import com_shift_equal_loads
        from .observative import ObservativeProblem

        problem = ObservativeProblem(rover)
        study["com_shift_equal_loads_m"] = com_shift_equal_loads(problem, problem.solve(accel_m_s2=0.0))[
            "com_shift_equal_loads_m"]
    if kind == "montecarlo":
        study["summary"] = paper.montecarlo_summary(study)
    _write_study_files(study, parameter, out)
    if kind != "montecarlo":
        study_figure(study, parameter, [out / f"{kind}.png", out / f"{kind}.svg"])
    return study


def _write_study_files(study: dict, parameter: str, out) -> None:
    from .io import atomic_write_text, dumps

    header = [parameter, "accel_m_s2", "joint", "observative_tangential_N", "observative_normal_N",
              "predictive_tangential_N", "predictive_normal_N", "slip", "sinkage_m", "failed"]
    extra = sorted({k for p in study["points"] for k in p if k not in header and k not in
                    ("wheels", "window_s", "integration_wall_s", "reason")})
    rows = [",".join(header + extra)]
    for p in study["points"]:
        tail = [str(p.get(k, "")) for k in extra]
        if p.get("failed"):
            rows.append(",".join([str(p.get(parameter, "")), "", "", "", "", "", "", "", "", "1"] + tail))
            continue
        for w in p["wheels"]:
            rows.append(",".join(str(x) for x in [p.get(parameter, ""), p["accel_m_s2"], w["joint"],
                                                   w["observative_tangential_N"], w["observative_normal_N"],
                                                   w["predictive_tangential_N"], w["predictive_normal_N"], w["slip"],
                                                   w["sinkage_m"], 0] + tail))
    atomic_write_text(out / f"{study['study']}.csv", "\n".join(rows) + "\n")
    atomic_write_text(out / f"{study['study']}.json", dumps(study))


def _cmd_study(args) -> int:
    from .io import dumps

    study = run_study_command(args.kind, args.urdf, args.values, args.soil, args.soils, args.field, args.alphas,
                              args.speed_control, args.drawbar, args.condition, args.samples, args.soil_ranges,
                              args.seed, args.duration, args.jobs, args.scheduler, args.cache, args.out,
                              progress=_Counter(f"study {args.kind}"))
    if args.json:
        print(dumps(study))
        return 0
    if args.kind == "juno":
        rows = [[c["name"], _fmt(c["normal_difference_N"], 1), _fmt(c["drawbar_pull_N"], 1),
                 _fmt(c["measured_drawbar_pull_N"], 0), _fmt(c["slip"]), _fmt(c["motor_torque_Nm"], 1)]
                for c in study["configurations"]]
        print(f"Juno on {study['soil']}, {study['condition']} at {study['wheel_speed_rad_s']} rad/s "
              f"({study['calibration']})\n")
        print(_table(["config", "front - rear normal [N]", "drawbar pull [N]", "measured [N]", "slip",
                      "motor torque [N·m]"], rows))
        return 0
    failed = [p for p in study["points"] if p.get("failed")]
    print(f"{args.kind} study of {study['rover']} on {study['soil']}: {len(study['points'])} points, "
          f"{len(failed)} failed; files in {args.out or 'study-' + args.kind}")
    for p in failed:
        print(f"  failed point {({k: v for k, v in p.items() if k not in ('failed', 'reason')})}: {p['reason']}")
    if "rank_correlation_observative_tangential_vs_slip" in study:
        for joint, rho in study["rank_correlation_observative_tangential_vs_slip"].items():
            print(f"  rank correlation observative tangential vs predictive slip, {joint}: {rho:+.3f}")
    return 0


def _add_report(sub):
    p = sub.add_parser("report", help="run the paper's studies and write one self-contained HTML report",
                       description="Runs the alpha, radius, COM, soil and Juno studies on the shipped models and "
                                   "writes OUT/report.html with figures, tables, trend agreement (rank correlation), "
                                   "the Juno comparison, the errata and the assumptions.")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--jobs", type=int, default=None, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the points on a Dask scheduler")
    p.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="simulated time per point [s] (default: the paper's 13 s manoeuvre)")
    p.set_defaults(handler=_cmd_report)


def _cmd_report(args) -> int:
    from pathlib import Path

    from .errors import OptionError
    from .report import write_report

    out = Path(args.out)
    if str(out.parent) and not out.parent.exists():
        raise OptionError("--out", args.out, f"folder '{out.parent}' does not exist")
    path = write_report(out, jobs=args.jobs, scheduler=args.scheduler, progress=_Counter("report"),
                        duration=args.duration)
    print(f"wrote {path}")
    return 0


def _add_view(sub):
    p = sub.add_parser("view", help="show a rover, its terrain and its observative reactions in Meshcat",
                       description="Serves a Meshcat scene on 127.0.0.1 (the next free port if the default is "
                                   "taken) and prints its URL; runs until Ctrl-C. With --html, writes a "
                                   "self-contained HTML file instead and exits.")
    p.add_argument("urdf", help="rover URDF")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--accel", type=finite_float, metavar="M_S2", help="forward acceleration [m/s^2]")
    mode.add_argument("--torque", type=finite_float, metavar="N_M", help="total drive torque [N·m]")
    terrain = p.add_mutually_exclusive_group()
    terrain.add_argument("--slope", type=finite_float, metavar="DEG", help="constant slope [deg], > 0 uphill")
    terrain.add_argument("--profile", metavar="FILE", help="height profile CSV x_m,z_m")
    p.add_argument("--html", metavar="FILE", help="write a self-contained HTML file and exit")
    p.set_defaults(handler=_cmd_view)


def _cmd_view(args) -> int:
    from .io import check_writable_target
    from .model import load_rover
    from .observative import analyze
    from .terrain import make_terrain
    from .viz.playback import build_view

    if args.html:
        check_writable_target(args.html)
    rover = load_rover(args.urdf)
    terrain = make_terrain(args.slope, args.profile)
    result = analyze(rover, terrain, accel_m_s2=args.accel, torque_Nm=args.torque)
    return _show(lambda vis: build_view(vis, rover, terrain, result) or "", args.html)


def _show(build, html) -> int:
    """Build a Meshcat scene, then export it to ``html`` (and stop the server) or serve it until Ctrl-C."""
    from .viz.playback import close_visualizer, export_html, open_visualizer, serve_until_interrupted

    vis = open_visualizer()
    try:
        note = build(vis)
        if html:
            export_html(vis, html)
            print(f"wrote {html}" + (f" ({note})" if note else ""))
            return 0
    except BaseException:
        close_visualizer(vis)
        raise
    finally:
        if html:
            close_visualizer(vis)
    return serve_until_interrupted(vis)


def _add_playback(sub):
    p = sub.add_parser("playback", help="play a simulate run file as a Meshcat animation",
                       description="Animates a run file (time slider): the rover moving and sinking, its wheels "
                                   "turning, per-wheel force arrows, and slip by colour. Serves on 127.0.0.1 until "
                                   "Ctrl-C, or writes a self-contained HTML file with --html.")
    p.add_argument("run", help="run file from 'rover-pin simulate'")
    p.add_argument("--urdf", help="check the run against this URDF (its SHA-256 must match the run's)")
    p.add_argument("--speed", type=positive_float, default=1.0, metavar="FACTOR", help="playback speed factor")
    p.add_argument("--html", metavar="FILE", help="write a self-contained HTML file and exit")
    p.set_defaults(handler=_cmd_playback)


def _cmd_playback(args) -> int:
    import hashlib

    from .errors import InputError
    from .io import check_writable_target
    from .model import read_urdf_bytes, rover_from_urdf_bytes
    from .predictive.runfile import load_run
    from .terrain import make_terrain
    from .viz.playback import build_playback

    if args.html:
        check_writable_target(args.html)
    run = load_run(args.run)
    if args.urdf:
        data = read_urdf_bytes(args.urdf)
        if hashlib.sha256(data).hexdigest() != run.urdf_sha256:
            raise InputError(f"{args.run} was simulated with another URDF than {args.urdf} (SHA-256 differs); "
                             "give the URDF of the run, or none")
        rover = rover_from_urdf_bytes(data, source=str(args.urdf))
    else:
        rover = rover_from_urdf_bytes(run.urdf_text.encode("utf-8"), source=run.rover)
    terrain_spec = run.terrain or {}
    terrain = make_terrain(terrain_spec.get("slope_deg"), terrain_spec.get("profile"))
    return _show(lambda vis: f"{build_playback(vis, rover, terrain, run, speed=args.speed)} frames", args.html)


def get_argument_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rover-pin`` with all subcommands."""
    parser = _Parser(prog="rover-pin", description="Analyse wheeled rovers on soft soil with Pinocchio: "
                     "observative constraint reactions (no soil parameters) and predictive terramechanics.")
    parser.add_argument("--version", action="version", version=f"rover-pin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


_SUBCOMMANDS = [_add_analyze, _add_wheel, _add_soils, _add_simulate, _add_study, _add_report, _add_view,
                _add_playback]


def main(argv=None) -> int:
    """Run the command line; returns the exit status."""
    from .errors import RoverPinError

    parser = get_argument_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return EXIT_INPUT
    try:
        return args.handler(args)
    except RoverPinError as e:
        print(f"rover-pin {args.command}: error: {e}", file=sys.stderr)
        return e.exit_status
    except KeyboardInterrupt:
        print("rover-pin: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0

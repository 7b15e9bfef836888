"""``rover-pin study`` and ``rover-pin report``."""

from __future__ import annotations

import sys

from ._common import (EXIT_INPUT, EXIT_SIMULATION, _fmt, _g, _table, finite_float, float_list,  # noqa: F401
                      deprecated_alias, positive_float, positive_int, report_progress)



STUDIES = {
    # kind: (help, description, example)
    "alpha": ("torque split alpha = T_rear / T_front (the paper's Figs. 3 and 4)",
              "For each torque split alpha, the predictive run of the paper's manoeuvre and the observative "
              "reactions at its mean acceleration: net tangential force per wheel and slip against alpha.",
              "rover-pin study alpha urdf/rover2d.urdf --values 0:2:9 --soils dry-sand,lunar-nominal"),
    "radius": ("wheel radius (the paper's Fig. 5)",
               "The wheel radius of every wheel is changed in the URDF (visuals and collisions too), and each point "
               "runs the paper's manoeuvre.",
               "rover-pin study radius urdf/rover2d.urdf --values 0.1:0.25:7"),
    "com": ("chassis COM shift along x (the paper's Figs. 6 and 7)",
            "The chassis centre of mass is moved along x; each point runs the trapezoid (or a speed drive) and reports "
            "the loads and the net tangential forces; the COM shift of equal normal loads is marked.",
            "rover-pin study com urdf/rover2d.urdf --condition equal-slip --slips 0.05,0.1,0.2,0.4"),
    "soil": ("a soil field against alpha (the paper's Fig. 4 over soils)",
             "Varies one soil field (kphi by default) and, for each value, sweeps alpha.",
             "rover-pin study soil urdf/rover2d.urdf --field kphi_N_m_n2 --values 4e5:1.6e6:3 --alphas 0:2:5"),
    "juno": ("Juno configurations A and B against the paper's measured drawbar pull",
             "Runs the shipped Juno A and B (or URDF and its _b twin) at equal input power or equal slip and compares "
             "the drawbar pull with the paper's measurements.",
             "rover-pin study juno --condition equal-slip"),
    "montecarlo": ("sampled soils: the spread of the predictive results and their rank correlation with the "
                   "observative indicator",
                   "Samples soils uniformly in the ranges of --soil-ranges ([ranges] field = [low, high] in TOML), "
                   "runs the paper's manoeuvre on each, and reports the statistics.",
                   "rover-pin study montecarlo urdf/rover2d.urdf --samples 200"),
    "traverse": ("3-D cross-slope drift against the observative indicators",
                 "Drives the rover across slopes (heading 90 deg: left side downhill) at constant wheel speed, "
                 "and compares the drift per metre with the observative downhill load share and lateral friction "
                 "ratio.",
                 "rover-pin study traverse urdf/juno.urdf --cross-slopes 0:20:5"),
}


def _add_study(sub):
    from ._common import _Formatter, _Parser

    p = sub.add_parser(
        "study", help="parametric studies of the paper (alpha, radius, com, soil, juno) and Monte Carlo sweeps",
        formatter_class=_Formatter,
        description="Each point runs the predictive simulation and the observative solve at the same (mean) "
                    "acceleration. Writes CSV, JSON and a PNG/SVG figure to --out. Finished points are cached on "
                    "disk: an interrupted study resumes and a rerun reuses them. 'rover-pin study KIND --help' "
                    "shows each study's own options.",
        epilog="example: rover-pin study alpha urdf/rover2d.urdf --values 0:2:9")
    kinds = p.add_subparsers(dest="kind", metavar="KIND", parser_class=_Parser, required=True)
    for kind, (summary, description, example) in STUDIES.items():
        q = kinds.add_parser(kind, help=summary, description=description, epilog=f"example: {example}",
                             formatter_class=_Formatter)
        _study_options(q, kind)
        q.set_defaults(handler=_cmd_study)


def _study_options(q, kind: str) -> None:
    """The options of one study: its parameter, its drive and soil, then how it runs."""
    if kind == "juno":
        q.add_argument("urdf", nargs="?", metavar="URDF", help="Juno A's URDF; its twin URDF_b.urdf is B "
                       "(default: the shipped juno and juno_b)")
    else:
        q.add_argument("urdf", metavar="URDF", help="rover URDF (a file or a shipped rover's name)")
    values = {"alpha": ("alpha values [-]", "0:2:15"), "radius": ("wheel radii [m]", "0.1:0.25:7"),
              "com": ("COM shifts along x [m] (> 0 forward)", "-0.1:0.1:7"),
              "soil": ("values of --field, in its unit", None), "traverse": ("cross-slopes [deg]", "0:20:9")}
    if kind in values:
        what, default = values[kind]
        names = ("--values", "--cross-slopes") if kind == "traverse" else ("--values",)
        shown = "0.5, 1 and 2 times the soil's own value" if default is None else default
        q.add_argument(*names, dest="values", default=default, metavar="START:STOP:COUNT",
                       help=f"{what}, COUNT points from START to STOP (default {shown}); negative values as they "
                            "are, e.g. --values -0.3:0.3:7")
    soil_default = "dry-sand" if kind in ("juno", "traverse") else "paper-table1"
    q.add_argument("--soil", default=soil_default, help="soil: a library name (see 'rover-pin soils') or a TOML file")
    if kind == "alpha":
        q.add_argument("--soils", metavar="A,B,...", help="repeat the study on these soils too (Fig. 4)")
    if kind == "soil":
        q.add_argument("--field", default="kphi_N_m_n2", help="the soil field to vary")
        q.add_argument("--alphas", default="0:2:5", metavar="START:STOP:COUNT", help="alpha values at each soil")
    if kind in ("com", "traverse"):
        default = 0.5 if kind == "traverse" else None
        q.add_argument("--wheel-speed", "--speed-control", dest="speed_control", type=finite_float, default=default,
                       metavar="RAD_S", action=deprecated_alias("--wheel-speed"),
                       help="drive every wheel at this angular velocity [rad/s]" + (
                           " instead of the torque trapezoid" if kind == "com" else ""))
    if kind == "com":
        q.add_argument("--drawbar", type=finite_float, default=0.0, metavar="N",
                       help="with --wheel-speed: horizontal load pulling the chassis back [N]")
        q.add_argument("--condition", choices=("drive", "equal-slip"), default="drive",
                       help="drive: simulate the trapezoid (or --wheel-speed) at each shift; equal-slip: the paper's "
                            "Fig. 7, every wheel at each common slip of --slips under its static load, and the sum "
                            "of their drawbar pulls (no simulation)")
        q.add_argument("--slips", type=float_list, default=[0.05, 0.1, 0.2, 0.4], metavar="I,I,...",
                       help="with --condition equal-slip: the common slips [-]")
    if kind == "juno":
        q.add_argument("--condition", choices=("equal-power", "equal-slip"), default="equal-power",
                       help="compare A and B at equal input power (the paper's runs) or at equal slip")
    if kind == "montecarlo":
        from ..studies.montecarlo import DEFAULT_RANGES

        q.add_argument("--samples", type=positive_int, default=20, help="number of soil samples")
        shown = ", ".join(f"{k} {lo:g}..{hi:g}" for k, (lo, hi) in DEFAULT_RANGES.items())
        q.add_argument("--soil-ranges", metavar="FILE", help="TOML with [ranges] field = [low, high], sampled "
                       f"uniformly (default: {shown}; the library's loose sands and lunar simulants)")
        q.add_argument("--seed", type=int, default=0, help="random seed of the samples")
    if kind != "juno":
        q.add_argument("--duration", type=positive_float, default=None, metavar="S", help=(
            "simulated time per point [s] (default 8 s)" if kind == "traverse" else
            "simulated time per point [s] (default: the paper's 13 s manoeuvre)"))
        q.add_argument("--jobs", type=positive_int, default=None, help="local worker processes (default: all "
                       "cores); with --scheduler, the workers the points are cut into batches for (default: the "
                       "cluster's threads)")
        q.add_argument("--scheduler", metavar="ADDRESS", help="run the points on a Dask scheduler "
                       "(dask.distributed), e.g. tcp://10.0.0.5:8786; each Dask task is a batch of points")
        q.add_argument("--cache", metavar="DIR", default=None, help="cache of finished points (default OUT/cache)")
    q.add_argument("--out", metavar="DIR", default=f"study-{kind}", help="output folder")
    q.add_argument("--json", action="store_true", help="print the study's JSON contract instead of a table")


class _Counter:
    """Progress per point on stderr: only on a terminal (stdout and stderr) and without --json."""

    def __init__(self, label, json_output: bool = False):
        self.label = label
        self.enabled = sys.stderr.isatty() and sys.stdout.isatty() and not json_output

    def __call__(self, done, total, stage: str | None = None):
        report_progress(done / max(total, 1))
        if self.enabled:
            bar = "#" * int(30 * done / max(total, 1))
            label = f"{self.label} {stage}" if stage else self.label
            print(f"\r{label} [{bar:<30s}] {done}/{total}", end="", file=sys.stderr, flush=True)
            if done == total:
                print(file=sys.stderr)


def _cmd_study(args) -> int:
    import inspect

    from ..io import dumps
    from ..studies.command import run_study_command

    # the options this study has, by name; the others keep run_study_command's own defaults
    accepted = set(inspect.signature(run_study_command).parameters) - {"kind", "urdf", "progress"}
    options = {name: value for name, value in vars(args).items() if name in accepted}
    study = run_study_command(args.kind, args.urdf, progress=_Counter(f"study {args.kind}", args.json), **options)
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
    if args.kind == "traverse":
        print(_traverse_report(study, args.out))
        return 0
    if study.get("condition") == "equal-slip":
        print(_equal_slip_report(study, args.out))
        return 0
    failed = [p for p in study["points"] if p.get("failed")]
    print(f"{args.kind} study of {study['rover']} on {study['soil']}: {len(study['points'])} points, "
          f"{len(failed)} failed; files in {args.out}")
    if args.kind == "montecarlo":  # thousands of samples: counts, not one line each
        print(_montecarlo_report(study["summary"], study["points"]))
        return 0
    for p in failed:
        print(f"  failed point {_point_label(p)}: {p['reason']}")
    for p in study["points"]:
        for warning in p.get("warnings", []):
            print(f"  point {_point_label(p)}: warning ({warning['code']}): {warning['message']}")
    if "rank_correlation_observative_tangential_vs_slip" in study:
        notes = study.get("rank_correlation_notes", {})
        for joint, rho in study["rank_correlation_observative_tangential_vs_slip"].items():
            shown = f"{rho:+.3f}" if rho is not None else f"none ({notes.get(joint, 'not determined')})"
            print(f"  rank correlation observative tangential vs predictive slip, {joint}: {shown}")
    return 0


def _montecarlo_report(summary: dict, points: list) -> str:
    """The Monte Carlo statistics as a table (mean, standard deviation, 5/50/95 % points), the warnings and
    failures counted by kind, and the rank correlations."""
    from collections import Counter

    if "accel_mean_m_s2" not in summary:
        return f"every one of the {summary['samples']} samples failed"
    def cells(entry, name, unit="", scale=1.0, digits=3):
        return [_fmt(entry[f"{name}_{s}{unit}"] * scale, digits) for s in ("mean", "std", "p5", "p50", "p95")]

    def table(stats):
        rows = [["acceleration [m/s^2]", ""] + cells(stats, "accel", "_m_s2", digits=4)]
        for w in stats["wheels"]:
            rows.append(["slip [-]", w["joint"]] + cells(w, "slip"))
            rows.append(["sinkage [mm]", w["joint"]] + cells(w, "sinkage", "_m", 1e3, 2))
        return _table(["quantity", "wheel", "mean", "std", "5 %", "50 %", "95 %"], rows)

    ran = summary["samples"] - summary["failed"]
    lines = [f"\n{ran} of {summary['samples']} samples ran\n", table(summary)]
    in_range = summary.get("in_range", {})
    if 0 < in_range.get("samples", 0) < ran:
        lines += [f"\nthe {in_range['samples']} samples without validity warnings\n", table(in_range)]
    elif in_range and not in_range["samples"]:
        lines.append("\nevery sample carries a validity warning: none of these statistics is inside the model's "
                     "range")
    codes = Counter(w["code"] for p in points for w in p.get("warnings", []))
    for code, count in sorted(codes.items()):
        lines.append(f"  warning ({code}) in {count} samples: their means are outside the model's range "
                     "(see the JSON's points)")
    reasons = Counter(p["reason"].split(":")[0] for p in points if p.get("failed"))
    for reason, count in sorted(reasons.items()):
        lines.append(f"  failed in {count} samples: {reason}")
    def shown(stats, joint):
        rho = stats.get("rank_correlation_observative_tangential_vs_slip", {}).get(joint)
        reason = stats.get("rank_correlation_notes", {}).get(joint, "not determined")
        return f"{rho:+.3f}" if rho is not None else f"none ({reason})"

    for joint in summary.get("rank_correlation_observative_tangential_vs_slip", {}):
        line = f"  rank correlation observative tangential vs predictive slip, {joint}: {shown(summary, joint)}"
        if 0 < in_range.get("samples", 0) < ran:
            line += f"; without the flagged samples {shown(in_range, joint)}"
        lines.append(line)
    return "\n".join(lines)


def _equal_slip_report(study: dict, out) -> str:
    slips = study["slips"]
    rows = {}
    for p in study["points"]:
        row = rows.setdefault(p["com_x_m"], [f"{p['com_x_m']:+.4f}", _fmt(p.get("front_load_share"), 3)]
                              + [""] * len(slips))
        row[2 + slips.index(p["slip"])] = "failed" if p.get("failed") else _fmt(p["drawbar_pull_sum_N"], 2)
    lines = [f"COM study at equal slip of {study['rover']} on {study['soil']}: the sum of the wheels' drawbar pull "
             f"at each common slip under the static loads; files in {out}\n",
             _table(["COM shift [m]", "front load share"] + [f"sum DP at i = {s:g} [N]" for s in slips],
                    [rows[k] for k in sorted(rows)])]
    equal = study.get("com_shift_equal_loads_m")
    if equal is not None:
        lines.append(f"equal normal loads at a chassis COM shift of {equal:+.4f} m")
    for slip, peak in study["peak_per_slip"].items():
        edge = " (at the edge of the range: the peak may lie beyond it)" if peak["at_range_edge"] else ""
        lines.append(f"  i = {slip}: the sum peaks at {peak['com_x_m']:+.4f} m, {peak['drawbar_pull_sum_N']:.2f} N, "
                     f"front load share {peak['front_load_share']:.3f}{edge}")
    for p in study["points"]:
        if p.get("failed"):
            lines.append(f"  failed point com_x_m = {p['com_x_m']:g}, slip {p['slip']:g}: {p['reason']}")
    return "\n".join(lines)


def _traverse_report(study: dict, out) -> str:
    rows = []
    for p in study["points"]:
        if p["failed"]:
            rows.append([f"{p['cross_slope_deg']:g}", "failed: " + p["reason"], "", "", "", ""])
            continue
        slips = " ".join(f"{w['slip']:.3f}" for w in p["wheels"])
        rows.append([f"{p['cross_slope_deg']:g}", _fmt(100 * p["drift_per_m"], 3), _fmt(p["heading_error_deg"], 3),
                     _fmt(p["downhill_load_share"], 3), _fmt(p["lateral_friction_ratio"], 3), slips])
    lines = [f"traverse study of {study['rover']} on {study['soil']} (3-D, heading 90 deg: left side downhill, "
             f"{study['speed_control_rad_s']:g} rad/s); files in {out}\n",
             _table(["cross-slope [deg]", "drift [cm/m]", "heading error [deg]", "downhill load share",
                     "lateral friction ratio", "slip per wheel (front to rear)"], rows)]
    for name, rho in study["rank_correlations"].items():
        note = study["rank_correlation_notes"].get(name, "")
        shown = f"{rho:+.3f}" if rho is not None else "none"
        lines.append(f"  rank correlation {name} vs drift: {shown} ({note})")
    return "\n".join(lines)


def _point_label(point: dict) -> dict:
    """The parameters of a study point (what identifies it in a table)."""
    from ..studies.engine import RESULT_KEYS

    return {k: v for k, v in point.items() if k not in RESULT_KEYS}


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
    p.add_argument("--validate", default=None, metavar="DATA.csv",
                   help="add a section comparing --validate-soil with single-wheel testbed data (the CSV of "
                        "'rover-pin fit')")
    p.add_argument("--validate-soil", default="paper-table1", metavar="SOIL",
                   help="the soil of the validation section (a name or TOML, e.g. from 'rover-pin fit'; default "
                        "paper-table1)")
    p.set_defaults(handler=_cmd_report)


def _cmd_report(args) -> int:
    from pathlib import Path

    from ..errors import OptionError
    from ..report import write_report

    from ..terramechanics import load_soil
    from ..terramechanics.measurements import read_measurements

    out = Path(args.out)
    if str(out.parent) and not out.parent.exists():
        raise OptionError("--out", args.out, f"folder '{out.parent}' does not exist")
    if args.validate is not None:  # refuse bad validation input before the studies run
        read_measurements(args.validate)
        load_soil(args.validate_soil)
    path = write_report(out, jobs=args.jobs, scheduler=args.scheduler, progress=_Counter("report"),
                        duration=args.duration, validate=args.validate, validate_soil=args.validate_soil,
                        command=getattr(args, "argv", None))
    print(f"wrote {path}")
    return 0

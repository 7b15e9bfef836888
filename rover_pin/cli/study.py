"""``rover-pin study`` and ``rover-pin report``."""

from __future__ import annotations

import sys

from ._common import (EXIT_INPUT, EXIT_SIMULATION, _fmt, _g, _table, finite_float, float_list,  # noqa: F401
                      positive_float)



def _add_study(sub):
    p = sub.add_parser(
        "study", help="parametric studies of the paper (alpha, radius, com, soil, juno) and Monte Carlo sweeps",
        description="Each point runs the predictive simulation and the observative solve at the same (mean) "
                    "acceleration. Writes CSV, JSON and a PNG/SVG figure to --out. Finished points are cached on "
                    "disk: an interrupted study resumes and a rerun reuses them.")
    p.add_argument("kind", choices=("alpha", "radius", "com", "soil", "juno", "montecarlo", "traverse"),
                   help="the study (traverse: 3-D cross-slope drift against the observative indicators)")
    p.add_argument("urdf", nargs="?", help="rover URDF (juno: not needed)")
    p.add_argument("--values", "--cross-slopes", dest="values", metavar="START:STOP:COUNT",
                   help="parameter values (alpha, radius [m], COM shift [m], the soil field's values, or traverse: "
                        "the cross-slopes [deg], default 0:20:9); negative values as they are, e.g. "
                        "--values -0.3:0.3:7")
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


def _cmd_study(args) -> int:
    from ..io import dumps
    from ..studies.command import run_study_command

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
    if args.kind == "traverse":
        print(_traverse_report(study, args.out or "study-traverse"))
        return 0
    failed = [p for p in study["points"] if p.get("failed")]
    print(f"{args.kind} study of {study['rover']} on {study['soil']}: {len(study['points'])} points, "
          f"{len(failed)} failed; files in {args.out or 'study-' + args.kind}")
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
                        duration=args.duration, validate=args.validate, validate_soil=args.validate_soil)
    print(f"wrote {path}")
    return 0

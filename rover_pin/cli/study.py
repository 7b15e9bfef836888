"""``rover-pin study`` and ``rover-pin report``."""

from __future__ import annotations

import sys

from ._common import (EXIT_INPUT, EXIT_SIMULATION, _fmt, _g, _table, finite_float, float_list,  # noqa: F401
                      deprecated_alias, positive_float, positive_int, report_progress)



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
    from ..commands.study import study as run_study
    from ..io import dumps
    from ._build import request_of

    study = run_study(request_of(args), progress=_Counter(f"study {args.kind}", args.json))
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
        where = "rear wheels in the front wheels' ruts" if study["multi_pass"] else "every wheel on virgin soil"
        print(f"\n({where}; "
              f"reload modulus {study['reload_modulus_Pa_m']:.3g} Pa/m)\n")
        gains = [[g["model"], _fmt(g["drawbar_pull_a_N"], 1), _fmt(g["drawbar_pull_b_N"], 1),
                  f"{100 * g['gain_b_over_a']:+.1f} %", f"{100 * g['measured_gain_b_over_a']:+.1f} %", g["description"]]
                 for g in study["gains"]]
        print(_table(["soil model", "DP A [N]", "DP B [N]", "gain B/A", "measured", "what it is"], gains))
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
        tied = peak.get("tied_com_x_m", [peak["com_x_m"]])
        if len(tied) > 1:  # e.g. a symmetric rover's mirrored load distributions
            where = " and ".join(f"{x:+.4f}" for x in tied)
            lines.append(f"  i = {slip}: the sum peaks equally at {where} m, {peak['drawbar_pull_sum_N']:.2f} N "
                         f"(no single best shift){edge}")
            continue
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

"""``rover-pin simulate``: predictive forward dynamics on soft soil."""

from __future__ import annotations

import sys

from ._common import EXIT_INPUT, EXIT_SIMULATION, _fmt, _g, _table, report_progress  # noqa: F401


class _Progress:
    """A progress bar on stderr, shown only on a terminal (stdout and stderr) and not with --json."""

    def __init__(self, label: str, quiet: bool = False):
        self.label = label
        self.enabled = sys.stderr.isatty() and sys.stdout.isatty() and not quiet

    def __call__(self, fraction: float):
        report_progress(fraction)
        if self.enabled:
            bar = "#" * int(30 * fraction)
            print(f"\r{self.label} [{bar:<30s}] {100 * fraction:5.1f} %", end="", file=sys.stderr, flush=True)

    def close(self):
        if self.enabled:
            print(file=sys.stderr)


def _cmd_simulate(args) -> int:
    from ..commands.simulate import execute, prepare
    from ..io import dumps
    from ._build import request_of

    simulation = prepare(request_of(args))
    progress = _Progress(f"simulating {simulation.duration_s:g} s", quiet=args.json)
    outcome = execute(simulation, progress)
    progress.close()
    if args.json:
        print(dumps(outcome.summary))
    else:
        print(_simulation_report(outcome.summary, outcome.out))
    if outcome.partial:
        print(f"rover-pin simulate: error: {outcome.run.failure}; the partial run is in {outcome.out}", file=sys.stderr)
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
        lines.append(f"window {t0:.2f}-{t1:.2f} s: mean acceleration {_fmt(summary['accel_mean_m_s2'], 4)} m/s^2, "
                     f"mean speed {_fmt(summary['speed_mean_m_s'], 4)} m/s\n")
        observative = {o["joint"]: o for o in summary.get("observative", [])}
        rows = [[w["joint"], _fmt(w["tangential_mean_N"], 2), _fmt(w["normal_mean_N"], 2), _fmt(w["slip_mean"]),
                 _fmt(w["sinkage_mean_m"] * 1e3, 2), _fmt(observative.get(w["joint"], {}).get("tangential_N"), 2),
                 _fmt(observative.get(w["joint"], {}).get("normal_N"), 2)] for w in summary["wheels"]]
        rows.append(["sum", _fmt(summary["predictive_tangential_sum_N"], 2), "", "", "",
                     _fmt(summary.get("observative_tangential_sum_N"), 2), ""])
        lines.append(_table(["wheel", "Ft - Rc [N]", "Fn [N]", "slip", "sinkage [mm]", "observative t [N]",
                             "observative n [N]"], rows))
        if summary.get("drawbar_load_N"):
            lines.append(f"both carry the drawbar load of {summary['drawbar_load_N']:g} N at the chassis origin")
        if any(w.get("rut_depth_mean_m") for w in summary["wheels"]):  # multi-pass: the followers' ruts
            lines.append("multi-pass, in the window: " + "; ".join(
                f"{w['joint']} in a rut {w['rut_depth_mean_m'] * 1e3:.1f} mm deep (R_c "
                f"{w['compaction_resistance_mean_N']:.1f} N)" for w in summary["wheels"] if w["rut_depth_mean_m"]))
    if "lateral_drift_m" in summary:
        lines.append(_spatial_report(summary))
    for warning in summary.get("warnings", []):
        lines.append(f"warning ({warning['code']}): {warning['message']}")
    lines.append(f"\nrun file: {out}")
    return "\n".join(lines)


def _spatial_report(summary: dict) -> str:
    per_m = summary.get("drift_per_m")
    lines = [f"\n3-D: lateral drift {summary['lateral_drift_m']:+.4f} m over {summary['travel_m']:.3f} m travelled "
             f"(> 0 toward the initial left; {_fmt(per_m, 4)} m per m in the window), yaw change "
             f"{summary['yaw_change_deg']:+.2f} deg (> 0 counter-clockwise from above)\n"]
    observative = {o["joint"]: o for o in summary.get("observative", [])}
    rows = [[w["joint"], _fmt(w["lateral_mean_N"], 2), _fmt(w["slip_angle_mean_deg"], 3),
             _fmt(observative.get(w["joint"], {}).get("lateral_N"), 2)] for w in summary["wheels"]]
    rows.append(["sum", _fmt(summary.get("predictive_lateral_sum_N"), 2), "",
                 _fmt(summary.get("observative_lateral_sum_N"), 2)])
    lines.append(_table(["wheel", "lateral Fy [N]", "slip angle [deg]", "observative lateral [N]"], rows))
    return "\n".join(lines)

"""``rover-pin map``: a traversability map over an elevation model (:mod:`rover_pin.commands.map`)."""

from __future__ import annotations

import sys

from ._common import _fmt, _table, report_progress, roles_summary


LOG_EVERY_S = 10.0
"""Seconds between progress lines when stderr is not a terminal (a batch job's log)."""


class _Bar:
    """Progress on stderr: on a terminal a bar with the rate and the time left (not with --json); otherwise (a log)
    a line about every :data:`LOG_EVERY_S` seconds with done / total, the rate and the time left, so a short map
    prints none. ``--quiet`` silences both. The service's job runner reads the fraction done either way."""

    def __init__(self, quiet: bool, json_output: bool = False):
        import time

        self.terminal = sys.stderr.isatty() and not quiet and not json_output
        self.log = not sys.stderr.isatty() and not quiet
        self.started = self.last_line = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        import time

        report_progress(done / max(total, 1))
        now = time.monotonic()
        elapsed = max(now - self.started, 1e-9)
        rate = done / elapsed
        left = (total - done) / rate if rate > 0 else float("nan")
        said = f"{done}/{total} poses, {rate:,.0f} poses/s, {_duration(left)} left"
        if self.terminal:
            bar = "#" * int(30 * done / max(total, 1))
            print(f"\rmap [{bar:<30s}] {said}   ", end="", file=sys.stderr, flush=True)
            if done == total:
                print(file=sys.stderr)
        elif self.log and (now - self.last_line >= LOG_EVERY_S) and done < total:
            self.last_line = now
            print(f"rover-pin map: {100.0 * done / max(total, 1):.1f} % ({said})", file=sys.stderr, flush=True)


def _needs(cell: dict) -> str:
    """What a viewed cell needs: the best torques' friction where the map computed it, and the split's ratio."""
    split = f"the rover's own split {cell['max_friction_ratio']:.3f}"
    if cell.get("min_required_friction") is None:
        return f"required friction ratio: {split}"
    return f"min required friction {cell['min_required_friction']:.3f} under the best torques, {split}"


def _duration(seconds: float) -> str:
    """A time left as a person says it: 45 s, 12 min, 3.5 h."""
    if seconds != seconds:  # NaN: no rate yet
        return "unknown time"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _cmd_map(args) -> int:
    from ..commands.map import run
    from ..io import dumps
    from ..maps import REASONS
    from ._build import request_of

    result, payload = run(request_of(args), progress=_Bar(args.quiet, args.json))
    if args.json:
        print(dumps(payload))
        return _view(args, payload)
    fields = result.fields
    print(f"{payload['rover']} on {payload['heightmap']}: {payload['nx']} x {payload['ny']} cells, "
          f"{len(payload['headings_deg'])} headings, {payload['poses']} poses in {payload['seconds']:.1f} s "
          f"({payload['poses_per_s']:.0f} poses/s, {payload['solver']})\n")
    import numpy as np

    rows = []
    best_torques = result.traction == "best"
    for k, heading in enumerate(result.heading_deg):
        placed = fields["placed"][k]
        ratio = fields["max_friction_ratio"][k][placed]
        row = [_fmt(heading, 1), f"{placed.mean():.3f}", f"{fields['traversable'][k].mean():.3f}",
               _fmt(float(ratio.min()) if ratio.size else None), _fmt(float(ratio.max()) if ratio.size else None)]
        if best_torques:  # the friction traversable judged: under the best torques
            needed = fields["min_required_friction"][k][placed]
            needed = needed[np.isfinite(needed)]
            row.append(_fmt(float(needed.max()) if needed.size else None))
        rows.append(row)
    headers = ["heading [deg]", "placed", "traversable", "split friction min [-]", "split friction max [-]"]
    print(_table(headers + (["min required friction max [-]"] if best_torques else []), rows))
    reasons = ", ".join(f"{name}: {payload['reasons'][name]}" for name in REASONS.values() if payload["reasons"][name])
    print(f"\nposes: {reasons}")
    if payload["worst"]:
        w = payload["worst"]
        print(f"largest friction ratio {w['max_friction_ratio']:.3f} at x = {w['x_m']:.10g} m, y = {w['y_m']:.10g} m, "
              f"heading {w['heading_deg']:g} deg")
    print(roles_summary(None, payload["joint_roles"]))
    for kind, path in payload["files"].items():
        print(f"wrote {path} ({kind})")
    return _view(args, payload)


def _view(args, payload) -> int:
    """--view: the chosen cell's pose in Meshcat, as 'view --3d' shows it."""
    if "view" not in payload:
        return 0
    from ..commands.map import view_request
    from ..commands.view import scene
    from ._build import request_of
    from .viz import _show, print_warnings

    import contextlib

    cell = payload["view"]
    with contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext():  # keep JSON alone
        print(f"viewing the cell x = {cell['x_m']:.10g} m, y = {cell['y_m']:.10g} m at heading {cell['heading_deg']:g} "
              f"deg ({_needs(cell)}; "
              f"{'traversable' if cell['traversable'] else 'not traversable'})")
        build, warnings = scene(view_request(request_of(args), cell))
        print_warnings(warnings)
        return _show(build, args.view_html)


"""``rover-pin map``: a traversability map over an elevation model (:mod:`rover_pin.commands.map`)."""

from __future__ import annotations

import sys

from ._common import _fmt, _table, report_progress, roles_summary


class _Bar:
    """Progress on stderr (a terminal only, not with --json), and for the service's job runner."""

    def __init__(self, quiet: bool):
        self.enabled = sys.stderr.isatty() and not quiet

    def __call__(self, done: int, total: int) -> None:
        report_progress(done / max(total, 1))
        if self.enabled:
            bar = "#" * int(30 * done / max(total, 1))
            print(f"\rmap [{bar:<30s}] {done}/{total} poses", end="", file=sys.stderr, flush=True)
            if done == total:
                print(file=sys.stderr)


def _cmd_map(args) -> int:
    from ..commands.map import run
    from ..io import dumps
    from ..maps import REASONS
    from ._build import request_of

    result, payload = run(request_of(args), progress=_Bar(args.json))
    if args.json:
        print(dumps(payload))
        return _view(args, payload)
    fields = result.fields
    print(f"{payload['rover']} on {payload['heightmap']}: {payload['nx']} x {payload['ny']} cells, "
          f"{len(payload['headings_deg'])} headings, {payload['poses']} poses in {payload['seconds']:.1f} s "
          f"({payload['poses_per_s']:.0f} poses/s, {payload['solver']})\n")
    rows = []
    for k, heading in enumerate(result.heading_deg):
        placed = fields["placed"][k]
        ratio = fields["max_friction_ratio"][k][placed]
        rows.append([_fmt(heading, 1), f"{placed.mean():.3f}", f"{fields['traversable'][k].mean():.3f}",
                     _fmt(float(ratio.min()) if ratio.size else None), _fmt(float(ratio.max()) if ratio.size else None)])
    print(_table(["heading [deg]", "placed", "traversable", "friction min [-]", "friction max [-]"], rows))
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
              f"deg (required friction ratio {cell['max_friction_ratio']:.3f}; "
              f"{'traversable' if cell['traversable'] else 'not traversable'})")
        build, warnings = scene(view_request(request_of(args), cell))
        print_warnings(warnings)
        return _show(build, args.view_html)


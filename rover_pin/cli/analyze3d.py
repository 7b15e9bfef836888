"""``rover-pin analyze --3d`` and ``rover-pin stability``: the 3-D observative analysis on the command line."""

from __future__ import annotations

from ._common import _fmt, _table, determinacy, lifted_cell, min_friction_lines, roles_summary


def report_turn(payload: dict) -> str:
    """Terminal table of a steady turn (``analyze --3d --curvature``)."""
    turn = payload["turn"]
    rows = [[w["joint"], _fmt(w["lateral_N"], 2), _fmt(w["normal_N"], 2), _fmt(w["load_transfer_N"], 2),
             _fmt(w["longitudinal_N"], 2), _fmt(w["friction_ratio"])] for w in payload["wheels"]]
    steering = ", ".join(f"{k} {v:+.2f} deg" for k, v in turn["steering_deg"].items())
    parts = [f"{payload['rover']} (3-D) in a steady turn of radius {turn['radius_m']:.3f} m at {turn['speed_m_s']:g} "
             f"m/s on {payload['terrain']}: yaw rate {turn['yaw_rate_rad_s']:.4g} rad/s, centripetal acceleration "
             f"{turn['centripetal_accel_m_s2']:.4g} m/s^2\nsteering: {steering}\n",
             _table(["wheel (front to rear)", "lateral [N]", "normal [N]", "load transfer [N]", "longitudinal [N]",
                     "friction"], rows)]
    if payload["resolution"]:
        parts.append(f"\nnote: {payload['rank_deficiency']} reaction direction(s) undetermined, resolved by "
                     f"{payload['resolution']}.")
    return "\n".join(parts)


def report_3d(payload: dict) -> str:
    head = (f"{payload['rover']} (3-D) on {payload['terrain']}, heading {_fmt(payload['heading_deg'], 1)} deg: "
            f"acceleration {_fmt(payload['accel_m_s2'], 4)} m/s^2 ({'given' if payload['mode'] == 'accel' else 'resulting'}), "
            f"total drive torque {_fmt(payload['total_torque_Nm'], 3)} N·m")
    rows = [[w["joint"], _fmt(w["longitudinal_N"], 2), _fmt(w["lateral_N"], 2), _fmt(w["normal_N"], 2),
             lifted_cell(w, _fmt(w["friction_ratio"])), _fmt(w["drive_torque_Nm"]), determinacy(w)]
            for w in payload["wheels"]]
    parts = [head, "", _table(["wheel (front to rear)", "longitudinal [N]", "lateral [N]", "normal [N]",
                               "friction", "drive torque [N·m]", "determinate"], rows)]
    if payload["resolution"]:
        braked = any(w.get("drive_torque_determinate") is False for w in payload["wheels"])
        among = " (the brake torques of a rover that cannot roll among them)" if braked else ""
        parts += ["", f"note: the rigid model leaves {payload['rank_deficiency']} reaction direction(s) undetermined"
                      f"{among}; the components not determined are resolved by {payload['resolution']} "
                      "(relative stiffness "
                      f"{', '.join(_fmt(w['relative_stiffness'], 2) for w in payload['wheels'])})."]
    if payload.get("soil_compliance"):
        soil = payload["soil_compliance"]
        sinkages = ", ".join(f"{w['joint']} {_fmt(None if w['static_sinkage_m'] is None else 1e3 * w['static_sinkage_m'], 2)}"
                             for w in payload["wheels"])
        parts += ["", f"soil compliance on {soil['soil']} ({soil['iterations']} iterations): static sinkage [mm] "
                      f"{sinkages}"]
    if payload.get("mu") is not None:
        limit = ", ".join(payload["at_friction_limit"]) or "none"
        parts += ["", f"friction cones (mu = {_fmt(payload['mu'], 3)}): every reaction within them; at the limit: "
                      f"{limit} (the undetermined components chosen within the cones, nearest the equal-stiffness "
                      "ones)"]
    ind = payload["indicators"]
    parts += ["", f"smallest normal load            {_fmt(ind['min_normal_N'], 2)} N ({', '.join(ind['min_normal_joints'])})",
              f"largest friction ratio          {_fmt(ind['max_friction_ratio'])} ({', '.join(ind['max_friction_ratio_joints'])}; "
              "the rover's own split)"]
    parts += min_friction_lines(payload)
    if ind.get("stability_margin_m") is not None:
        parts.append(f"static stability margin         {_fmt(ind['stability_margin_m'], 3)} m: the COM's distance to "
                     f"the support edge {ind['stability_margin_edge']}, seen along gravity and inertia")
        parts.append(f"  the same in the ground's plane {_fmt(ind['stability_margin_in_ground_plane_m'], 3)} m "
                     "(the COM projected along the ground's normal)")
    parts.append(f"KKT relative residual           {payload['kkt_residual']:.1e}")
    parts += [f"warning: {w['message']}." for w in payload["warnings"]]
    parts += payload["notes"]
    return "\n".join(parts)


def _cmd_stability(args) -> int:
    from ..commands.stability import run
    from ..io import dumps
    from ._build import request_of

    result, rover = run(request_of(args))
    if args.json:
        print(dumps(result))
        return 0
    rows = [[_fmt(h["heading_deg"], 1), _fmt(h["max_slope_deg"], 2), h["limit"], h["limiting_wheel"],
             _fmt(h["wheel_lift_slope_deg"], 2), _fmt(h["tip_over_slope_deg"], 2), h["tip_over_edge"] or "-"]
            for h in result["headings"]]
    print(f"{rover.name}: static stability envelope" + (f", mu = {args.mu:g}" if args.mu else "") + "\n")
    print(_table(["heading [deg]", "max slope [deg]", "limit", "limiting wheel", "wheel lift [deg]",
                  "tip-over [deg]", "tip-over edge"], rows))
    print(f"\nnote: {result['tip_over_note']}")
    if result["resolution"]:
        print(f"\nnote: the rigid model does not determine the normal loads; they are resolved by {result['resolution']}.")
    print(f"\n{roles_summary(rover)}")
    if result["figure"] is not None:
        print(f"\nfigure: {result['figure']}")
    return 0

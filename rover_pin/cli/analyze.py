"""``rover-pin analyze``: observative reactions and indicators of a URDF rover."""

from __future__ import annotations


from ._common import (EXIT_INPUT, EXIT_SIMULATION, _fmt, _g, _table, cli_terms, determinacy, lifted_cell,  # noqa: F401
                      min_friction_lines, model_notes, roles_summary)


def analysis_report(result, indicators_dict, terrain_name: str, show_all: bool = False, rover=None,
                    payload: dict | None = None) -> str:
    """Terminal table of an observative result."""

    def det(t, n, in_contact=True):
        return determinacy({"tangential_determinate": t, "normal_determinate": n, "in_contact": in_contact},
                           ("tangential", "normal"))

    given = "given" if result.mode == "accel" else "resulting"
    weight_torque = 9.81 * max(w.radius_m for w in result.wheels) * sum(max(w.normal_N, 0) for w in result.wheels)
    head = (f"{result.rover} on {terrain_name}: acceleration {_g(result.accel_m_s2)} m/s^2 ({given}), total drive "
            f"torque {_g(result.total_torque_Nm, scale=weight_torque)} N·m, speed {_g(result.speed_m_s, 3)} m/s")
    wheel_rows = [[w.joint, _fmt(w.x_m), _fmt(w.radius_m), _fmt(w.tangential_N, 2), _fmt(w.normal_N, 2),
                   lifted_cell({"in_contact": w.in_contact, "gap_m": w.gap_m}, _fmt(w.friction_ratio)),
                   _fmt(w.drive_torque_Nm), det(w.tangential_determinate, w.normal_determinate, w.in_contact)]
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
    for force in result.external_forces:
        fx, _, fz = force.force_in_world_N
        parts += ["", f"external load on {force.link} at {tuple(round(c, 3) for c in force.point_in_link_m)} m "
                      f"(link frame): ({_g(fx)}, {_g(fz)}) N along world x, z"]
    for _code, message in result.warnings:
        parts += ["", f"warning: {cli_terms(message)}."]
    ind = indicators_dict
    lines = [f"max friction ratio            {_fmt(ind['max_friction_ratio'])} ({', '.join(ind['max_friction_ratio_joints'])})",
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
    parts += ["", *lines, *min_friction_lines(payload or {}),
              f"KKT relative residual         {result.kkt_residual:.1e}"]
    return "\n".join(parts)


def _cmd_analyze(args) -> int:
    from ..commands.analyze import run
    from ..io import dumps
    from ._build import request_of
    from .analyze3d import report_3d, report_turn

    analysis = run(request_of(args))
    if args.json:
        print(dumps(analysis.payload))
    elif analysis.kind == "turn":
        print(report_turn(analysis.payload))
    elif analysis.kind == "3d":
        print("\n".join([report_3d(analysis.payload), roles_summary(analysis.rover)]))
    else:
        print("\n".join([analysis_report(analysis.result, analysis.indicators, analysis.terrain_name,
                                         show_all=args.indicators, rover=analysis.rover, payload=analysis.payload),
                         roles_summary(analysis.rover), *model_notes(analysis.rover)]))
    return 0

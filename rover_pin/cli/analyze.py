"""``rover-pin analyze``: observative reactions and indicators of a URDF rover."""

from __future__ import annotations


from ._common import (EXIT_INPUT, EXIT_SIMULATION, _fmt, _g, _table, add_model_options,  # noqa: F401
                      cli_terms, deprecated_alias, finite_float, float_list, load_rover_from_args, model_notes, positive_float,
                      roles_summary)


def _add_analyze(sub):
    p = sub.add_parser(
        "analyze", help="observative reactions of a URDF rover (no soil parameters needed)",
        description="Impose no slip and no penetration at every wheel and report the reactions the terrain must "
                    "supply (KKT solve through Pinocchio). Give the required forward acceleration (--accel, Eq. 18 "
                    "of the paper) or the total drive torque (--torque, Eq. 13). Signs: tangential > 0 when the "
                    "ground pushes the wheel forward along the terrain; normal > 0 when it pushes the wheel out of "
                    "the ground; drive torque about the wheel joint's URDF axis.")
    add_model_options(p)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--accel", type=finite_float, metavar="M_S2",
                      help="forward acceleration of the COM along the terrain [m/s^2] (default 0)")
    mode.add_argument("--torque", type=finite_float, metavar="N_M", help="total drive torque [N·m], forward > 0")
    split = p.add_mutually_exclusive_group()
    split.add_argument("--alpha", type=finite_float, metavar="A",
                       help="two-axle torque split T_rear = A · T_front [-] (Eq. 26)")
    split.add_argument("--split", type=float_list, metavar="a,b,...",
                       help="torque ratios per wheel (front to rear) or per axle (default: equal per wheel)")
    p.add_argument("--speed", type=finite_float, default=0.0, metavar="M_S", help="forward speed [m/s] (default 0)")
    terrain = p.add_mutually_exclusive_group()
    terrain.add_argument("--slope", type=finite_float, metavar="DEG", help="constant slope [deg], > 0 uphill")
    terrain.add_argument("--terrain-profile", "--profile", dest="profile", metavar="FILE",
                         action=deprecated_alias("--terrain-profile"),
                         help="terrain height profile CSV with columns x_m,z_m (--profile: deprecated alias)")
    p.add_argument("--x", type=finite_float, default=0.0, metavar="M", help="abscissa of the chassis [m]")
    p.add_argument("--drawbar", type=finite_float, default=None, metavar="N",
                   help="a horizontal load pulling the chassis back (toward -x) [N], as simulate's --drawbar")
    p.add_argument("--drawbar-height", type=finite_float, default=None, metavar="M",
                   help="height of the drawbar's point above the ground, below the chassis origin [m] (default: the "
                        "chassis origin, the point simulate uses)")
    p.add_argument("--ignore-mimic", action="store_true",
                   help="drive <mimic>-coupled wheels independently (needed where coupled wheels would have to slip)")
    p.add_argument("--com-shift", type=finite_float, default=None, metavar="M",
                   help="move the chassis COM along the chassis (URDF) x axis first [m] (> 0 forward): a payload "
                        "placed elsewhere, as 'study com' does")
    p.add_argument("--indicators", action="store_true", help="also list every indicator in the table")
    from .analyze3d import add_3d_options

    add_3d_options(p)
    p.add_argument("--json", action="store_true", help="print the JSON contract instead of a table")
    p.set_defaults(handler=_cmd_analyze)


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
    for force in result.external_forces:
        fx, _, fz = force.force_in_world_N
        parts += ["", f"external load on {force.link} at {tuple(round(c, 3) for c in force.point_in_link_m)} m "
                      f"(link frame): ({_g(fx)}, {_g(fz)}) N along world x, z"]
    for _code, message in result.warnings:
        parts += ["", f"warning: {cli_terms(message)}."]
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
    from .analyze3d import check_3d_options, run_3d

    check_3d_options(args)
    if args.three_d:
        return run_3d(args)
    from ..indicators import indicators
    from ..io import dumps
    from ..contact import settle
    from ..errors import OptionError
    from ..loads import drawbar_force
    from ..observative import ObservativeProblem, split_weights
    from ..terrain import make_terrain

    rover = load_rover_from_args(args)
    terrain = make_terrain(args.slope, args.profile)
    loads, q = [], None
    if args.drawbar_height is not None and args.drawbar is None:
        raise OptionError("--drawbar-height", args.drawbar_height, "needs --drawbar N")
    if args.drawbar is not None:
        q = settle(rover, terrain, args.x)
        loads.append(drawbar_force(rover, args.drawbar, args.drawbar_height, q, terrain))
    problem = ObservativeProblem(rover, terrain, speed_m_s=args.speed, x_m=args.x, q=q,
                                 couplings=not args.ignore_mimic, external_forces=loads)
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
        payload["warnings"] = [{"code": w["code"], "message": cli_terms(w["message"])} for w in payload["warnings"]]
        payload["forward_axis"] = rover.forward_axis
        payload["notes"] = model_notes(rover)
        payload["joint_roles"] = rover.joint_roles
        for wheel, entry in zip(rover.wheels, payload["wheels"]):
            entry["size_source"] = wheel.size_source
        print(dumps(payload))
    else:
        print("\n".join([analysis_report(result, ind, terrain.name, show_all=args.indicators, rover=rover),
                         roles_summary(rover), *model_notes(rover)]))
    return 0

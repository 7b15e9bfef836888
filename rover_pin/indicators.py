"""Rover-level mobility indicators from an observative result (they need no soil parameters).

* ``max_friction_ratio`` [-]: the largest required friction ratio |tangential| / normal over the wheels
  (inf when a wheel would lift). The smaller, the likelier the terrain can supply the reactions without slip.
* ``normal_load_spread_N`` [N]: max - min of the per-axle normal loads; ``normal_load_ratio`` [-]: min / max.
* ``front_rear_normal_difference_N`` [N]: front axle normal load minus rear axle normal load.
* ``optimal_split``: the torque split minimising the largest friction ratio (closed form for two axles).
* ``sensitivities``: d(indicator)/d(parameter) by central differences.
* ``com_shift_equal_loads_m`` [m]: the shift of the chassis link's COM (the URDF root link's ``<inertial>``, what
  ``--com-shift`` and the COM study move) along the chassis x axis (> 0 forward) that makes the per-axle normal
  loads equal (least squares with more than two axles); ``total_com_shift_equal_loads_m`` is the same expressed as
  the shift of the whole rover's COM. None when the axle loads are not determined. Links fixed to the chassis (a
  payload) ride along with it but do not move: the body they form with the chassis shifts its COM by
  m_link / m_body of the link's shift, and the loads depend on that mass moment alone (the chassis does not pitch
  while every wheel rolls on the ground).
"""

from __future__ import annotations

import math

import numpy as np

from .limits import TIE_RTOL  # noqa: F401  (named here before it moved to limits)
from .observative import ObservativeProblem, ObservativeResult




def extreme(wheels, values, largest: bool) -> tuple[float, str, list[str]]:
    """(extreme value, the first wheel in the rover's order that reaches it, every wheel that does, to
    :data:`TIE_RTOL`)."""
    values = [float(v) for v in values]
    best = max(values) if largest else min(values)
    tied = [w.joint for w, v in zip(wheels, values) if abs(v - best) <= TIE_RTOL * abs(best)]
    return best, tied[0], tied


def friction_and_load(result: ObservativeResult) -> dict:
    """Friction-ratio and normal-load indicators of one result."""
    ratios = [w.friction_ratio if w.in_contact else -math.inf for w in result.wheels]  # a lifted wheel needs none
    worst, worst_joint, worst_joints = extreme(result.wheels, ratios, largest=True)
    loads = np.array([a.normal_N for a in result.axles])
    determinate = all(a.normal_determinate for a in result.axles)
    return {
        "max_friction_ratio": worst,
        "max_friction_ratio_joint": worst_joint,
        "max_friction_ratio_joints": worst_joints,
        "normal_load_spread_N": float(loads.max() - loads.min()) if determinate else None,
        "normal_load_ratio": float(loads.min() / loads.max()) if determinate and loads.max() > 0 else None,
        "front_rear_normal_difference_N": float(loads[0] - loads[-1]) if determinate else None,
        "axle_loads_determinate": determinate,
        "lifted_wheels": [w.joint for w in result.wheels if not w.in_contact],
    }


def _axle_loads(problem: ObservativeProblem, result: ObservativeResult, shift_m: float) -> np.ndarray:
    rover = problem.rover.copy()
    chassis = rover.model.inertias[rover.chassis_joint_id]
    lever = chassis.lever.copy()
    lever[0] += shift_m
    chassis.lever = lever
    rover.model.inertias[rover.chassis_joint_id] = chassis
    shifted = ObservativeProblem(rover, problem.terrain, speed_m_s=problem.speed_m_s, q=result.q,
                                 couplings=problem.nc > 0)
    if result.mode == "accel":
        out = shifted.solve(accel_m_s2=result.accel_m_s2, weights=result.weights, check=False)
    else:
        out = shifted.solve(torque_Nm=result.total_torque_Nm, weights=result.weights, check=False)
    return np.array([a.normal_N for a in out.axles])


def com_shift_equal_loads(problem: ObservativeProblem, result: ObservativeResult) -> dict:
    """Chassis-COM shift [m] along the chassis x axis that equalises the axle normal loads (see module docstring).

    The axle loads are affine in the shift when the configuration is held (moment balance is linear in the COM
    position), so two solves give the exact answer; a third checks it.
    """
    if (len(result.axles) < 2 or not all(a.normal_determinate for a in result.axles) or problem.unheld_joints()
            or not problem.stance.all()):
        # undetermined loads, a mechanism that can move (its loads are a first instant's, not a stance's), or a
        # lifted wheel (an axle carrying nothing: no shift equalises the loads of a stance that changes with it)
        return {"com_shift_equal_loads_m": None, "total_com_shift_equal_loads_m": None}
    base = np.array([a.normal_N for a in result.axles])
    step = 0.01
    slope = (_axle_loads(problem, result, step) - base) / step
    centred_base = base - base.mean()
    centred_slope = slope - slope.mean()
    denominator = float(centred_slope @ centred_slope)
    if denominator <= 1e-12 * max(1.0, float(base @ base)):
        return {"com_shift_equal_loads_m": None, "total_com_shift_equal_loads_m": None}
    body_shift = -float(centred_slope @ centred_base) / denominator  # of the chassis body (with its fixed links)
    body_mass = problem.rover.model.inertias[problem.rover.chassis_joint_id].mass
    return {"com_shift_equal_loads_m": body_shift * body_mass / chassis_link_mass_kg(problem.rover, body_mass),
            "total_com_shift_equal_loads_m": body_shift * body_mass / problem.rover.total_mass_kg}


def chassis_link_mass_kg(rover, default: float) -> float:
    """The mass [kg] of the URDF root link alone (without the links fixed to it), or ``default`` without one."""
    description = getattr(rover, "description", None)
    try:
        inertial = description.link(rover.chassis_link).inertial
    except (AttributeError, StopIteration):
        return default
    return float(inertial.mass_kg) if inertial is not None and inertial.mass_kg > 0 else default


def indicators(problem: ObservativeProblem, result: ObservativeResult, full: bool = False) -> dict:
    """All rover-level indicators of a result, as a JSON-ready dict (infinite ratios become None in JSON).

    With ``full``: also the optimal torque split and the sensitivities (a few more solves).
    """
    out = friction_and_load(result)
    out.update(com_shift_equal_loads(problem, result))
    if full:
        out["tangential_indicator_N"] = [w.tangential_N for w in result.wheels]
        try:
            out["optimal_split"] = optimal_split(problem, result.accel_m_s2)
        except (ValueError, np.linalg.LinAlgError) as e:
            out["optimal_split"] = {"error": str(e)}
        out["sensitivities"] = sensitivities(problem, result)
    if not math.isfinite(out["max_friction_ratio"]):
        out["wheel_lifts"] = True
    return out


def optimal_split(problem: ObservativeProblem, accel_m_s2: float) -> dict:
    """The torque split that minimises the largest required friction ratio at a given acceleration.

    Two axles: the reactions are affine in the front axle's share f of the torque at a fixed acceleration (the KKT
    solution is x0 + T(f) (P S) w(f), with T independent of f on a rolling rover), so equal friction ratios
    lambda_t1 / lambda_n1 = lambda_t2 / lambda_n2 give f in closed form, and alpha = (1 - f) / f.
    More axles: a numeric minimisation over the simplex of axle shares.
    """
    from scipy.optimize import minimize

    rover = problem.rover
    groups = problem.axle_groups
    n = len(rover.wheels)

    def weights_for(shares):
        w = np.zeros(n)
        for share, group in zip(shares, groups):
            w[group] = share / len(group)
        return w

    def axle_sums(out):
        t = np.array([[out["tangential_N"][k][g].sum() for g in groups] for k in range(len(out["tangential_N"]))])
        nn = np.array([[out["normal_N"][k][g].sum() for g in groups] for k in range(len(out["normal_N"]))])
        return t, nn

    if len(groups) == 2:
        probe = np.array([weights_for([f, 1 - f]) for f in (0.0, 1.0, 0.5)])
        t, nn = axle_sums(problem.solve_batch("accel", [accel_m_s2] * 3, probe))
        slope, intercept = t[1] - t[0], t[0]
        if not np.allclose(t[2], intercept + 0.5 * slope, rtol=1e-9, atol=1e-9 * np.abs(t).max()):
            raise ValueError("the reactions are not affine in the split")
        normal = nn[0]
        # (i1 + s1 f) / n1 = (i2 + s2 f) / n2
        denominator = slope[0] / normal[0] - slope[1] / normal[1]
        if abs(denominator) < 1e-15:
            return {"alpha": None, "front_share": None, "max_friction_ratio": None, "method": "degenerate"}
        f = (intercept[1] / normal[1] - intercept[0] / normal[0]) / denominator
        ratio = abs((intercept[0] + slope[0] * f) / normal[0])
        alpha = (1 - f) / f if abs(f) > 1e-12 else float("inf")
        return {"alpha": float(alpha), "front_share": float(f), "max_friction_ratio": float(ratio),
                "method": "closed form (two axles)"}

    def worst(x):
        shares = np.append(x, 1.0 - x.sum())
        out = problem.solve_batch("accel", [accel_m_s2], weights_for(shares)[None, :])
        ratios = np.abs(out["tangential_N"][0]) / np.maximum(out["normal_N"][0], 1e-9)
        return float(ratios.max())

    start = np.full(len(groups) - 1, 1.0 / len(groups))
    best = minimize(worst, start, method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000})
    shares = np.append(best.x, 1.0 - best.x.sum())
    return {"axle_shares": shares.tolist(), "max_friction_ratio": float(best.fun), "method": "numeric (Nelder-Mead)"}


def sensitivities(problem: ObservativeProblem, result: ObservativeResult, step: float = 1e-4) -> dict:
    """d(indicator)/d(parameter) by central finite differences (exact up to O(step^2)) at the result's state.

    Indicators: the largest friction ratio and the axles' normal-load spread. Parameters: the acceleration
    [m/s^2], the front axle's torque share [-] (two axles), and the chassis COM shift along x [m].
    """
    accel = result.accel_m_s2
    weights = result.weights

    def indicators_at(accel_value, w, shift=0.0):
        if shift:
            normals = _axle_loads(problem, result, shift)
            solved = None
        else:
            solved = problem.solve(accel_m_s2=accel_value, weights=w, check=False)
            normals = np.array([a.normal_N for a in solved.axles])
        ratio = max(w_.friction_ratio for w_ in solved.wheels) if solved is not None else float("nan")
        return ratio, float(normals.max() - normals.min())

    out = {}
    plus, minus = indicators_at(accel + step, weights), indicators_at(accel - step, weights)
    out["d_max_friction_ratio_d_accel_s2_m"] = (plus[0] - minus[0]) / (2 * step)
    out["d_normal_load_spread_d_accel_kg"] = (plus[1] - minus[1]) / (2 * step)
    if len(problem.axle_groups) == 2 and result.mode == "accel":
        front = problem.axle_groups[0]
        share = weights[front].sum()

        def with_share(s):
            w = np.zeros_like(weights)
            w[front] = s / len(front)
            rear = problem.axle_groups[1]
            w[rear] = (1 - s) / len(rear)
            return w

        plus, minus = indicators_at(accel, with_share(share + step)), indicators_at(accel, with_share(share - step))
        out["d_max_friction_ratio_d_front_share"] = (plus[0] - minus[0]) / (2 * step)
    if all(a.normal_determinate for a in result.axles) and len(result.axles) >= 2:
        plus, minus = _axle_loads(problem, result, step), _axle_loads(problem, result, -step)
        out["d_normal_load_spread_d_com_shift_N_m"] = float(((plus.max() - plus.min()) - (minus.max() - minus.min()))
                                                             / (2 * step))
    return out


def indicators_3d(result, rover) -> dict:
    """The 3-D indicators, with the planar contract's keys kept (null where the 3-D analysis does not give them)."""
    from .stability import support_margin

    # over the stance: a lifted wheel carries nothing and needs no friction (it is listed in lifted_wheels)
    stance = [w for w in result.wheels if w.in_contact]
    low, low_joint, low_joints = extreme(stance, [w.normal_N for w in stance], largest=False)
    high, high_joint, high_joints = extreme(stance, [w.friction_ratio for w in stance], largest=True)
    axle_loads = [a.normal_N for a in result.axles]
    return {"max_friction_ratio": high, "max_friction_ratio_joint": high_joint, "max_friction_ratio_joints": high_joints,
            "min_normal_N": low, "min_normal_joint": low_joint, "min_normal_joints": low_joints,
            "lifted_wheels": [w.joint for w in result.wheels if not w.in_contact],
            "normal_load_spread_N": max(axle_loads) - min(axle_loads),
            "com_shift_equal_loads_m": None, "total_com_shift_equal_loads_m": None,
            "com_shift_note": "the COM shift for equal loads is a planar indicator (analyze without --3d)",
            **support_margin(result, rover)}

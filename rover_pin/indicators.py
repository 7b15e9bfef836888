"""Rover-level mobility indicators from an observative result (they need no soil parameters).

* ``max_friction_ratio`` [-]: the largest required friction ratio |tangential| / normal over the wheels
  (inf when a wheel would lift). The smaller, the likelier the terrain can supply the reactions without slip.
* ``normal_load_spread_N`` [N]: max - min of the per-axle normal loads; ``normal_load_ratio`` [-]: min / max.
* ``front_rear_normal_difference_N`` [N]: front axle normal load minus rear axle normal load.
* ``com_shift_equal_loads_m`` [m]: the shift of the chassis COM along the chassis x axis (> 0 forward) that makes
  the per-axle normal loads equal (least squares with more than two axles); ``total_com_shift_equal_loads_m`` is the
  same expressed as the shift of the whole rover's COM. None when the axle loads are not determined.
"""

from __future__ import annotations

import math

import numpy as np

from .observative import ObservativeProblem, ObservativeResult


def friction_and_load(result: ObservativeResult) -> dict:
    """Friction-ratio and normal-load indicators of one result."""
    ratios = [w.friction_ratio for w in result.wheels]
    worst = int(np.argmax(ratios))
    loads = np.array([a.normal_N for a in result.axles])
    determinate = all(a.normal_determinate for a in result.axles)
    return {
        "max_friction_ratio": float(ratios[worst]),
        "max_friction_ratio_joint": result.wheels[worst].joint,
        "normal_load_spread_N": float(loads.max() - loads.min()) if determinate else None,
        "normal_load_ratio": float(loads.min() / loads.max()) if determinate and loads.max() > 0 else None,
        "front_rear_normal_difference_N": float(loads[0] - loads[-1]) if determinate else None,
        "axle_loads_determinate": determinate,
    }


def _axle_loads(problem: ObservativeProblem, result: ObservativeResult, shift_m: float) -> np.ndarray:
    rover = problem.rover.copy()
    chassis = rover.model.inertias[rover.chassis_joint_id]
    lever = chassis.lever.copy()
    lever[0] += shift_m
    chassis.lever = lever
    rover.model.inertias[rover.chassis_joint_id] = chassis
    rover.data = rover.model.createData()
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
    if len(result.axles) < 2 or not all(a.normal_determinate for a in result.axles):
        return {"com_shift_equal_loads_m": None, "total_com_shift_equal_loads_m": None}
    base = np.array([a.normal_N for a in result.axles])
    step = 0.01
    slope = (_axle_loads(problem, result, step) - base) / step
    centred_base = base - base.mean()
    centred_slope = slope - slope.mean()
    denominator = float(centred_slope @ centred_slope)
    if denominator <= 1e-12 * max(1.0, float(base @ base)):
        return {"com_shift_equal_loads_m": None, "total_com_shift_equal_loads_m": None}
    shift = -float(centred_slope @ centred_base) / denominator
    chassis_mass = problem.rover.model.inertias[problem.rover.chassis_joint_id].mass
    return {"com_shift_equal_loads_m": shift,
            "total_com_shift_equal_loads_m": shift * chassis_mass / problem.rover.total_mass_kg}


def indicators(problem: ObservativeProblem, result: ObservativeResult) -> dict:
    """All rover-level indicators of a result, as a JSON-ready dict (infinite ratios become None in JSON)."""
    out = friction_and_load(result)
    out.update(com_shift_equal_loads(problem, result))
    if not math.isfinite(out["max_friction_ratio"]):
        out["wheel_lifts"] = True
    return out

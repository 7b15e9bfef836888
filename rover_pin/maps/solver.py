"""Solving a piece of a map: the poses of a rigid rover batched (:class:`~.reactions.RestingReactions`), those of an
articulated one pose by pose (:class:`rover_pin.observative.ObservativeProblem`)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import RoverPinError
from .fields import _INDICATOR_NAMES, PoseIndicators, _empty
from .reactions import RestingReactions

BATCH_ARTICULATED = True
"""Articulated rovers' poses batched (:class:`~.reactions.ArticulatedReactions`), the per-pose path for what the batch
leaves; False: every pose by the per-pose path (the reference the tests compare the batch with)."""


def _off_map(rover, bounds_m, x, y, yaw) -> np.ndarray:
    """Reason 1 where a wheel's rim could reach beyond the DEM of bounds ((x0, x1), (y0, y1)) [m] (its centre within a
    radius of the edge, level)."""
    (x0, x1), (y0, y1) = bounds_m
    out = np.zeros(x.size, np.int8)
    for wheel in rover.wheels:
        cx, cy = wheel.x_in_chassis_m, wheel.y_in_chassis_m
        wx = x + np.cos(yaw) * cx - np.sin(yaw) * cy
        wy = y + np.sin(yaw) * cx + np.cos(yaw) * cy
        reach = wheel.radius_m + 0.1 * abs(wheel.z_in_chassis_m)  # the tilt moves a centre by about z sin(tilt)
        inside = (wx - reach >= x0) & (wx + reach <= x1) & (wy - reach >= y0) & (wy + reach <= y1)
        out[~inside] = 1
    return out



def articulated_batch(rover) -> bool:
    """Whether an articulated rover's poses go to the batch (:class:`~.reactions.ArticulatedReactions`)."""
    if not BATCH_ARTICULATED:
        return False
    from ..articulated import ArticulatedPoses
    from ..errors import InputError
    from ..terrain import Plane

    try:
        ArticulatedPoses(rover, Plane(0.0))
    except InputError:
        return False
    return True


class _Solver:
    """Solves a chunk of poses: batched for a rigid rover, pose by pose otherwise."""

    def __init__(self, rover, heightmap, accel, weights, stiffness, is_rigid, traction):
        self.rover, self.heightmap, self.accel, self.traction = rover, heightmap, accel, traction
        self.weights, self.stiffness, self.is_rigid = weights, stiffness, is_rigid
        self.batch = RestingReactions(rover, heightmap, weights, stiffness) if is_rigid else None
        self.articulated = None
        if not is_rigid and BATCH_ARTICULATED:
            from ..errors import InputError
            from .reactions import ArticulatedReactions

            try:
                self.articulated = ArticulatedReactions(rover, heightmap, weights, stiffness)
            except InputError:  # a root or joint the batch does not handle: pose by pose
                self.articulated = None

    def __call__(self, x, y, yaw) -> PoseIndicators:
        if self.is_rigid:
            return self.batch.solve(x, y, yaw, self.accel, self.traction)
        if self.articulated is None:
            return self._one_by_one(x, y, yaw)
        from .reactions import PENDING

        out = self.articulated.solve(x, y, yaw, self.accel, self.traction)
        pending = np.flatnonzero(out.reason == PENDING)
        if pending.size:  # what the batch leaves: pose by pose, as analyze --3d
            alone = self._one_by_one(x[pending], y[pending], yaw[pending])
            for name in _INDICATOR_NAMES:
                getattr(out, name)[pending] = getattr(alone, name)
        return out

    def _one_by_one(self, x, y, yaw) -> PoseIndicators:
        from ..errors import JointLimitError, RollsFreeError, SpecificationError, TerrainContactError, TerrainError
        from ..indicators import indicators_3d
        from ..observative import ObservativeProblem

        out = _empty(x.size, len(self.rover.wheels), np.zeros(x.size))
        for k in range(x.size):
            try:
                problem = ObservativeProblem(self.rover, self.heightmap, x_m=x[k], y_m=y[k],
                                             yaw_deg=math.degrees(yaw[k]), stiffness=self.stiffness)
                result = problem.solve(accel_m_s2=self.accel, weights=self.weights)
            except JointLimitError:
                out.reason[k] = 8
                continue
            except RollsFreeError:
                out.reason[k] = 9
                continue
            except TerrainError as e:
                out.reason[k] = 2 if "holes" in str(e) else 1
                continue
            except TerrainContactError as e:
                out.reason[k] = 4 if "rolls over" in str(e) else 3
                continue
            except SpecificationError:
                out.reason[k] = 5
                continue
            normals = np.array([w.normal_N for w in result.wheels])
            # the split lifted wheels of the rest pose and its mechanism then moves: no state of the split's to
            # tabulate (analyze refuses it: SplitCannotHoldError)
            split_cannot_hold = bool(problem.unheld_joints())
            best = None
            if self.traction == "best":  # the rest pose stands under the best torques, whatever the split lifts
                from ..traction import min_required_friction

                try:
                    best = min_required_friction(problem, result)
                except RoverPinError:  # a mechanism its stance leaves free: no rest, not placed
                    out.reason[k] = 7
                    continue
            elif split_cannot_hold:
                out.reason[k] = 7
                continue
            elif any(w.in_contact and w.normal_N < 0 for w in result.wheels):
                out.reason[k] = 4
                continue
            ind = indicators_3d(result, self.rover)
            out.placed[k] = True
            out.wheels_in_contact[k] = sum(w.in_contact for w in result.wheels)
            out.min_normal_N[k] = ind["min_normal_N"]
            out.max_drive_torque_Nm[k] = max(abs(w.drive_torque_Nm) for w in result.wheels)
            out.max_friction_ratio[k] = ind["max_friction_ratio"]
            out.stability_margin_m[k] = np.nan if ind["stability_margin_m"] is None else ind["stability_margin_m"]
            out.tip_over_margin_deg[k] = np.nan if ind.get("tip_over_margin_deg") is None else ind["tip_over_margin_deg"]
            out.normal_N[k] = normals
            if best is not None:
                out.min_required_friction[k] = best.min_required_friction
                out.stability_margin_m[k], out.tip_over_margin_deg[k] = _rest_margins(problem, best)
                if split_cannot_hold:  # the split holds it at no friction; the loads are the best torques'
                    best_normals = np.where(problem.settled_stance, best.forces_in_contact_N[:, -1], 0.0)
                    out.max_friction_ratio[k] = np.inf
                    out.normal_N[k] = best_normals
                    out.min_normal_N[k] = float(np.min(best_normals[problem.settled_stance]))
                    out.max_drive_torque_Nm[k] = float(np.max(np.abs(best.drive_torques_Nm)))
                    out.wheels_in_contact[k] = int(problem.settled_stance.sum())
        return out


def _rest_margins(problem, best) -> tuple[float, float]:
    """(stability margin [m], tip-over margin [deg]) of the rest pose's stance under the best torques' motion
    (:func:`rover_pin.stability.support_margins`), not of the wheels the split lifted from it."""
    from ..stability import support_margins

    kin = problem.kin
    stance = problem.settled_stance
    accel_com = kin.com_jacobian @ best.joint_accelerations + kin.com_drift
    gravity = np.asarray(problem.rover.model.gravity.linear, dtype=float)
    margin, tip = support_margins(kin.contact_points_in_world_m[None], stance[None], kin.com_in_world_m[None],
                                  (gravity - accel_com)[None])
    return float(margin[0]), float(tip[0])



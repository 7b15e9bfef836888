"""The map's fields per pose (:class:`PoseIndicators`), their reason codes and the ways a map judges friction."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

REASONS = {0: "placed", 1: "off the map", 2: "a hole", 3: "cannot stand", 4: "tips", 5: "wheels would slip",
           6: "two contacts", 7: "mechanism moves", 8: "joint at its limit", 9: "rolls free"}
"""Reason codes of a pose: 0 placed; 1 a wheel off the map; 2 a wheel within reach of a hole (no-data); 3 no three
wheels can carry it with the others above the ground; 4 it rolls over (its COM beyond the support, or a wheel that
the ground would have to pull down on three wheels); 5 the kinematic specifications contradict each other there
(wheels coupled by <mimic> that would have to slip, or wheels that cannot roll together: what ``analyze`` refuses
with a SpecificationError; ``couplings=False`` drops the couplings); 6 no rest pose, and a wheel's rim would meet
the ground at two places (the foot of a step or a cliff: :mod:`rover_pin.poses`), where the model's one contact
per wheel does not hold; 7 the wheels it rests on leave its mechanism free: no rest state, which ``analyze``
refuses with a MechanismError; and with ``traction="split"``, also a pose whose rest the rover's own split cannot
hold (the ground would have to pull wheels down, and once they lift the mechanism moves: ``analyze`` refuses it
with a SplitCannotHoldError). Under the best torques such a pose is placed, on the loads of the best torques, with
``max_friction_ratio`` inf (the split holds it at no friction); 8 the rest pose would turn a passive joint beyond its
URDF limits and the stop would have to pull to hold it (``analyze`` refuses it: JointLimitError,
StopCannotHoldError; where the stop pushes the pose is placed on it, :func:`rover_pin.observative._rest_on_stops`);
9 no driven wheel touches the ground and gravity alone moves the rover (its wheels roll free; ``analyze``:
RollsFreeError)."""

FIELDS = ("placed", "reason", "wheels_in_contact", "min_normal_N", "max_drive_torque_Nm", "max_friction_ratio",
          "stability_margin_m", "tip_over_margin_deg", "traversable", "min_required_friction")
TRACTIONS = ("best", "split")
"""How a map judges friction: the best wheel torques (min_required_friction, the default: Thueer's minimum friction
requirement, about 0.2 ms a pose) or the rover's own torque split (its largest friction ratio; min_required_friction
is then not computed, NaN)."""




@dataclass(frozen=True)
class PoseIndicators:
    """The map's fields over N poses (see the module docstring); arrays (N,)."""

    placed: np.ndarray
    reason: np.ndarray
    wheels_in_contact: np.ndarray
    min_normal_N: np.ndarray
    max_drive_torque_Nm: np.ndarray
    max_friction_ratio: np.ndarray
    stability_margin_m: np.ndarray
    tip_over_margin_deg: np.ndarray
    normal_N: np.ndarray = field(repr=False)
    """(N, n_wheels) each wheel's normal load [N] (0 for a lifted wheel)."""
    min_required_friction: np.ndarray = None
    """(N,) the friction the pose needs under the best wheel torques [-] (:mod:`rover_pin.traction`); NaN unless
    the map was asked for it (``traction="best"``)."""

    def __post_init__(self):
        if self.min_required_friction is None:
            object.__setattr__(self, "min_required_friction", np.full(self.placed.shape, np.nan))

    def traversable(self, mu: float | None, traction: str) -> np.ndarray:
        """Placed, both margins > 0, and with ``mu`` the friction within it: the rover's own split's ratio
        (``traction`` "split") or the best torques' min_required_friction ("best")."""
        ok = self.placed & (self.stability_margin_m > 0) & (self.tip_over_margin_deg > 0)
        if mu is None:
            return ok
        return ok & ((self.min_required_friction if traction == "best" else self.max_friction_ratio) <= mu)


_INDICATOR_NAMES = tuple(f.name for f in dataclasses.fields(PoseIndicators))


def _empty(count: int, nw: int, reason) -> PoseIndicators:
    nan = np.full(count, np.nan)
    return PoseIndicators(placed=np.zeros(count, bool), reason=np.asarray(reason, dtype=np.int8).copy(),
                          wheels_in_contact=np.zeros(count, np.int8), min_normal_N=nan.copy(),
                          max_drive_torque_Nm=nan.copy(), max_friction_ratio=nan.copy(),
                          stability_margin_m=nan.copy(), tip_over_margin_deg=nan.copy(),
                          normal_N=np.full((count, nw), np.nan), min_required_friction=nan.copy())



def _concatenate(results, nw) -> PoseIndicators:
    return PoseIndicators(**{n: np.concatenate([getattr(r, n) for r in results]) for n in _INDICATOR_NAMES})



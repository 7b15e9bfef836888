"""rover-pin's exception hierarchy.

Every error a user can cause derives from :class:`InputError` (CLI exit status 2); every failure of a simulation
derives from :class:`SimulationError` (exit status 3). Errors raised by Pinocchio, URDF parsers or solvers are
re-raised as one of these, chained with ``from e``. Each exception carries the offending value as attributes, and
its message says what is wrong and how to fix it, in one line.
"""

from __future__ import annotations


class RoverPinError(Exception):
    """Base class of all rover-pin errors."""

    exit_status = 1


class InputError(RoverPinError):
    """Bad input from the user: a file, a model, an option. CLI exit status 2."""

    exit_status = 2


class URDFError(InputError):
    """The file is missing, is not XML, is unsafe XML, or is not a usable URDF.

    Attributes:
        path: The file at fault.
        reason: What is wrong with it.
    """

    def __init__(self, path, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class MeshNotFoundError(URDFError):
    """A wheel's collision mesh names a file that is not there, so its size cannot be measured.

    Attributes:
        mesh: The mesh name as the URDF gives it. link: The wheel link. searched: The folders looked in.
    """

    def __init__(self, path, mesh: str, link: str, searched):
        self.mesh, self.link, self.searched = mesh, link, [str(s) for s in searched]
        looked = ", ".join(self.searched) or "nowhere: the URDF came without a folder"
        super().__init__(path, f"mesh '{mesh}' of link {link} not found (looked in {looked}); give package_dirs "
                         "{NAME: DIR} or fix the path")


class NoWheelsError(InputError):
    """The URDF has no joint that rover-pin recognises as a wheel.

    Attributes:
        path: The URDF.
        joints: Names of the joints it does have.
        candidates: The continuous joints (about any axis): the likely wheels.
    """

    def __init__(self, path, joints, candidates=()):
        self.path = str(path)
        self.joints = list(joints)
        self.candidates = list(candidates)
        names = self.candidates or self.joints
        shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
        seen = "continuous joints" if self.candidates else "joints"
        super().__init__(
            f"{self.path}: no wheels found: no joint about ±y (REP 103) has a cylinder, sphere or mesh collision "
            f"({seen}: {shown or 'none'}); mark wheels with wheels={{JOINT: RADIUS_M}} or give the forward axis"
        )


class InvalidInertiaError(InputError):
    """A link has a non-positive mass or inertia, or a wheel a non-positive radius.

    Attributes:
        link: Link name.
        quantity: Which quantity ("mass", "inertia", "radius", ...).
        value: The offending value.
    """

    def __init__(self, link: str, quantity: str, value, hint: str = ""):
        self.link = link
        self.quantity = quantity
        self.value = value
        hint = hint or f"give link '{link}' a positive {quantity}"
        super().__init__(f"link '{link}' has {quantity} {value}; {hint}")


class TerrainContactError(InputError):
    """The wheels cannot all touch the terrain at once.

    Attributes:
        gaps_m: Mapping wheel joint -> remaining gap to the terrain [m] after settling.
    """

    def __init__(self, gaps_m: dict, hint: str = ""):
        import math

        self.gaps_m = dict(gaps_m)
        gaps = ", ".join(f"{k}: {v * 1e3:+.3g} mm" for k, v in self.gaps_m.items())
        finite = {k: v for k, v in self.gaps_m.items() if isinstance(v, float) and math.isfinite(v)}
        worst = max(finite, key=lambda k: abs(finite[k]), default=None)
        named = "" if worst is None else (f"{worst} is {abs(finite[worst]) * 1e3:.3g} mm "
                                          f"{'above' if finite[worst] > 0 else 'into'} the ground; ")
        hint = hint or "check the wheel positions and radii in the URDF, or the terrain"
        super().__init__(f"the wheels cannot all touch the terrain ({named}gaps {gaps}); {hint}")


class SlidingError(InputError):
    """No reactions within the friction cones balance the rover: it slides.

    Attributes:
        mu: The friction coefficient [-].
        ratios: Mapping wheel joint -> the friction ratio |tangential| / normal it would need at least [-], for
            the wheels beyond mu in the reactions closest to the cones.
    """

    def __init__(self, mu: float, ratios: dict):
        self.mu, self.ratios = float(mu), dict(ratios)
        wheels = ", ".join(f"{k} (needs {v:.3g})" for k, v in self.ratios.items())
        super().__init__(f"the rover slides: no reactions within the friction cones (mu = {self.mu:g}) hold it here; "
                         f"{wheels}: a gentler slope or acceleration, or a soil with more friction")


class TerrainError(InputError):
    """A terrain description (slope, profile file) is invalid.

    Attributes:
        source: The profile file or description.
        reason: What is wrong.
    """

    def __init__(self, source, reason: str):
        self.source = str(source)
        self.reason = reason
        super().__init__(f"{self.source}: {reason}")


class SplitError(InputError):
    """A torque split is singular (sums to zero, e.g. alpha = -1) or does not fit the rover.

    Attributes:
        split: The split given.
    """

    def __init__(self, split, reason: str):
        self.split = split
        super().__init__(f"torque split {split}: {reason}")


class OptionError(InputError):
    """An option value is invalid (NaN, infinite, out of range).

    Attributes:
        option: The parameter's name in the Python API (``speed_m_s``, ``peak_Nm``, ...); the CLI shows its flag.
        value: The value given.
    """

    def __init__(self, option: str, value, reason: str):
        self.option = option
        self.value = value
        self.reason = reason
        super().__init__(f"{option} {value!r}: {reason}")


STANDING_HINT = ("hold them (hold_joints), couple two rockers (differential=(LEFT, RIGHT)) or lock the passive "
                 "joints (lock_passive=True)")
"""How to make a rover that cannot stand stand: the fixes ``analyze`` and the studies name (a
:class:`MechanismError`'s hint)."""


class MechanismError(InputError):
    """The rover cannot stand: contacts and couplings leave the chassis or passive joints free at rest.

    Attributes:
        joints: The joints the wheels do not hold (the chassis pitch is named "chassis pitch").
    """

    def __init__(self, joints, hint: str):
        self.joints = list(joints)
        super().__init__(f"the wheels do not hold {', '.join(self.joints)} at rest, so the rover has no static "
                         f"equilibrium: {hint}")


class SplitCannotHoldError(MechanismError):
    """The rover's own torque split cannot hold its rest pose, which the best wheel torques hold: under the split
    the terrain would have to pull wheels down, and once they lift the mechanism moves.

    Attributes:
        joints: The joints the wheels left on the ground do not hold.
        lifted: The wheels the split lifts.
        min_required_friction: The friction the rest pose needs under the best wheel torques [-].
    """

    def __init__(self, joints, lifted, min_required_friction: float, hint: str):
        self.joints, self.lifted = list(joints), list(lifted)
        self.min_required_friction = float(min_required_friction)
        InputError.__init__(self, f"under its own torque split the rover cannot stand here: the terrain would have to "
                            f"pull {', '.join(self.lifted)} down, and once they lift {', '.join(self.joints)} move; "
                            "under the best wheel torques it stands on all the wheels it rests on, needing a friction "
                            f"of {self.min_required_friction:.3g} (min_required_friction): {hint}")


class RollsFreeError(InputError):
    """No driven wheel touches the ground (the rover's wheels roll free: a trailer, a rover whose driven wheels are
    lifted), so no torque holds or drives it, and gravity alone does not give the motion asked.

    Attributes:
        undriven: The stance's wheels (all of them undriven).
        accel_m_s2: The forward acceleration gravity alone gives [m/s^2], the rover's one motion.
    """

    def __init__(self, undriven, accel_m_s2: float, asked_m_s2: float, hint: str):
        self.undriven, self.accel_m_s2 = list(undriven), float(accel_m_s2)
        super().__init__(f"no driven wheel touches the ground ({', '.join(self.undriven)} roll free), so nothing "
                         f"holds the rover here: it would accelerate forward at {self.accel_m_s2:.3g} m/s^2, not "
                         f"{asked_m_s2:.3g}; {hint}")


class JointLimitError(InputError):
    """The rest pose would turn a passive joint beyond its URDF limits, and no rest on its stop was found (at speed,
    in the plane, a coupled joint beyond its own limit there, a rover edited after loading; or, as
    :class:`StopCannotHoldError`, a stop that would have to pull).

    Attributes:
        joints: {joint: (angle, lower, upper)} [rad].
        rest: (unknowns, configuration) of the every-wheel rest beyond the limits where the batched rest found it
            (:func:`rover_pin.observative._rest_on_stops` starts there), else None.
    """

    def __init__(self, joints: dict, rest=None):
        import math

        self.joints, self.rest = dict(joints), rest
        named = ", ".join(f"{name} at {math.degrees(a):.1f} deg (limits {math.degrees(lo):.1f} to "
                          f"{math.degrees(hi):.1f} deg)" for name, (a, lo, hi) in self.joints.items())
        super().__init__(f"the rest pose here would turn {named}: its stop cannot hold it there; move the "
                         "rover")


class StopCannotHoldError(JointLimitError):
    """A rest pose against a joint's stop whose reactions would need the stop to pull the joint further (no stop
    can): the mechanism has no rest there.

    Attributes:
        joints: {joint: (stop torque [N·m] the reactions need, limit [rad], "upper" | "lower")}.
    """

    def __init__(self, joints: dict):
        import math

        self.joints, self.rest = dict(joints), None
        named = ", ".join(f"{name} (its {side} stop at {math.degrees(limit):.1f} deg would have to give "
                          f"{torque:+.3g} N·m)" for name, (torque, limit, side) in self.joints.items())
        InputError.__init__(self, f"the rest pose here leans on {named}: a stop only pushes, so the mechanism has no "
                            "rest here; move the rover")


class SpecificationError(InputError):
    """The kinematic specifications contradict each other (the KKT system has no solution).

    Attributes:
        residual: The relative residual of the least-squares solution.
    """

    def __init__(self, residual: float, reason: str):
        self.residual = residual
        super().__init__(f"{reason} (relative KKT residual {residual:.2e})")


class SoilError(InputError):
    """An unknown soil, or a malformed soil file or value.

    Attributes:
        soil: The soil name or file.
    """

    def __init__(self, soil, reason: str):
        self.soil = str(soil)
        super().__init__(f"soil {self.soil}: {reason}")


class WheelStateError(InputError):
    """A wheel geometry or state outside the model's domain (r <= 0, z >= r, |slip| > 1, ...).

    Attributes:
        quantity: The quantity at fault.
        value: Its value.
    """

    def __init__(self, quantity: str, value, reason: str):
        self.quantity = quantity
        self.value = value
        super().__init__(f"{quantity} = {value}: {reason}")


class RunFileError(InputError):
    """A run file that is missing, corrupt, or of another format version.

    Attributes:
        path: The run file.
    """

    def __init__(self, path, reason: str):
        self.path = str(path)
        super().__init__(f"{self.path}: {reason}")


class MeasurementError(InputError):
    """A testbed measurement file that cannot be used as it stands.

    Attributes:
        path: The file. line: Its line at fault (1-based), or None for the whole file.
    """

    def __init__(self, path, reason: str, line: int | None = None):
        self.path, self.line = str(path), line
        where = f" line {line}" if line is not None else ""
        super().__init__(f"{self.path}{where}: {reason}")


class SimulationError(RoverPinError):
    """A simulation failed (a wheel sank to its radius, the rover tipped, the integrator failed). Exit status 3.

    Attributes:
        time_s: Simulation time of the failure [s].
        wheel: The wheel joint involved, if any.
    """

    exit_status = 3

    def __init__(self, reason: str, time_s: float | None = None, wheel: str | None = None):
        self.reason = reason
        self.time_s = time_s
        self.wheel = wheel
        where = f" at t = {time_s:.3f} s" if time_s is not None else ""
        which = f" (wheel {wheel})" if wheel else ""
        super().__init__(f"simulation failed{where}{which}: {reason}")


class WorkerError(RoverPinError):
    """A worker process of a pool ended abruptly (killed, out of memory, or started by a script whose top level is
    not guarded, which each spawned worker runs again). Exit status 3."""

    exit_status = 3

    def __init__(self):
        super().__init__("a worker process ended abruptly (killed, out of memory, or, from a script, a pool started "
                         "without 'if __name__ == \"__main__\":' guarding the script's top level, which each worker "
                         "runs again); run with one worker (jobs=1) to see the worker's own error")

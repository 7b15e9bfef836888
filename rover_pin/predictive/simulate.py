"""Integrate a predictive run, detect failures, and summarise it against the observative model.

Integrator: scipy's LSODA (Adams for the smooth phases, BDF where slip at low speed makes the problem stiff,
switched automatically), with relative tolerance ``rtol`` (default 1e-3) and absolute tolerance ``atol``
(default 1e-5, on positions [m, rad] and velocities [m/s, rad/s]), and at most ``max_step_s`` (0.1 s) per step. The run is
integrated in chunks of ``chunk_s``; after each chunk the accepted states are checked for failure: a wheel sunk to
99 % of its radius, a chassis pitched beyond 60 deg (tipped over), non-finite values, or an integrator error.
A failed run keeps what was computed before the failure and is flagged ``partial``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SimulationError
from .drive import SpeedDrive
from .dynamics import PredictiveModel
from .summary import summarize  # noqa: F401 - re-exported: run files and studies summarise through here

TIP_LIMIT_RAD = math.radians(60.0)
SINK_LIMIT = 0.99
MAX_RHS_CALLS_PER_SIMULATED_S = 2_000
"""Backstop against a stiff collapse: more right-hand sides than this per simulated second fails the run."""


class _StepBudgetExceeded(Exception):
    pass


def _events(model: PredictiveModel, q_ref):
    """Terminal events on accepted steps: a wheel sinks to 99 % of its radius; the chassis pitches past 60 deg."""
    import pinocchio as pin

    from ..contact import wheel_centers_in_world_m, wheel_terrain

    m, d = model.rover.model, model.rover.new_data()  # the event's own Data: it runs between RHS calls
    nv = model.nv

    def sink(t, y, *args):
        pin.forwardKinematics(m, d, model.configuration(q_ref, y[:nv]))
        distances = wheel_terrain(model.terrain, wheel_centers_in_world_m(model.rover, d)).distances_m
        return float(np.min(SINK_LIMIT * model.radii - (model.radii - distances)))

    def tip(t, y, *args):
        return TIP_LIMIT_RAD - abs(model.configuration(q_ref, y[:nv])[2])

    for event in (sink, tip):
        event.terminal = True
        event.direction = -1
    return [sink, tip]

@dataclass
class Run:
    """A predictive run: time series (one row per output sample) and metadata.

    Per-wheel arrays are (samples, wheels), front to rear, in each wheel's contact frame (t forward along the
    terrain, n out of the ground; see :mod:`rover_pin.terrain`):

    * ``traction_N`` F_t [N] along +t; ``compaction_resistance_N`` R_c [N] > 0 when it pushes toward -t (it opposes
      the travel, so it changes sign when the wheel travels backward); F_t - R_c is the net force along +t.
    * ``normal_N`` F_n [N] along +n (damping included). ``resisting_torque_Nm`` T_r [N·m]: the soil applies -T_r
      about world +y, i.e. T_r > 0 resists forward rolling.
    * ``slip`` [-] in the wheel's direction of travel (> 0 driving, < 0 skid); ``sinkage_m`` [m] > 0 into the soil.
    * ``drive_torque_Nm`` [N·m] about each wheel joint's URDF axis; ``forward_speed_m_s`` [m/s] of the COM along
      the terrain under the chassis.
    """

    rover: str
    urdf_sha256: str
    urdf_text: str
    soil: dict
    model: str
    terrain: dict
    drive: dict
    wheel_joints: list
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    sinkage_m: np.ndarray
    slip: np.ndarray
    traction_N: np.ndarray
    compaction_resistance_N: np.ndarray
    normal_N: np.ndarray
    resisting_torque_Nm: np.ndarray
    drive_torque_Nm: np.ndarray
    forward_speed_m_s: np.ndarray
    integration_wall_s: float
    rhs_calls: int
    total_mass_kg: float
    partial: bool = False
    failure: str = ""
    extras: dict = field(default_factory=dict)

    @property
    def drawbar_pull_N(self) -> np.ndarray:
        return self.traction_N - self.compaction_resistance_N


def _sample(model: PredictiveModel, q_ref, times, ys):
    """Per-sample configuration, velocity and wheel quantities (recomputed from the accepted states)."""
    nv = model.nv
    rows = {k: [] for k in ("q", "v", "sinkage_m", "slip", "traction_N", "compaction_resistance_N", "normal_N",
                            "resisting_torque_Nm", "drive_torque_Nm", "forward_speed_m_s")}
    for t, y in zip(times, ys):
        q = model.configuration(q_ref, y[:nv])
        a, state, v = model.acceleration(t, q, y[nv:])
        rows["q"].append(q)
        rows["v"].append(v)
        rows["sinkage_m"].append(state.sinkage_m)
        rows["slip"].append(state.slip)
        rows["traction_N"].append(state.traction_N)
        # the compaction resistance as applied (it opposes the travel; see dynamics)
        rows["compaction_resistance_N"].append(state.compaction_resistance_N)
        rows["normal_N"].append(state.normal_N)
        rows["resisting_torque_Nm"].append(state.resisting_torque_Nm)
        rows["drive_torque_Nm"].append(model.motor_torques(t, q, v, a, state))
        com_velocity = _com_velocity(model, q, v)
        rows["forward_speed_m_s"].append(float(model.terrain_tangent(q) @ com_velocity))
    return {k: np.array(vals) for k, vals in rows.items()}


def _com_velocity(model: PredictiveModel, q, v) -> np.ndarray:
    import pinocchio as pin

    pin.centerOfMass(model.rover.model, model.data, q, v)
    return model.data.vcom[0][[0, 2]].copy()


def _failure(model: PredictiveModel, samples: dict, times) -> tuple[int, str, str | None] | None:
    """First failing sample (index, reason, wheel) or None."""
    radii = model.radii
    for k in range(len(times)):
        if not (np.all(np.isfinite(samples["q"][k])) and np.all(np.isfinite(samples["v"][k]))):
            return k, "the state became NaN or infinite", None
        sunk = samples["sinkage_m"][k] >= SINK_LIMIT * radii
        if sunk.any():
            w = int(np.argmax(sunk))
            return k, f"wheel sank to {samples['sinkage_m'][k][w]:.3f} m, its radius is {radii[w]:.3f} m", \
                model.rover.wheels[w].joint
        if abs(samples["q"][k][2]) > TIP_LIMIT_RAD:
            return k, f"the rover tipped over (pitch {math.degrees(samples['q'][k][2]):.0f} deg)", None
    return None


def run_simulation(model: PredictiveModel, duration_s: float, x_m: float = 0.0, rate_hz: float = 50.0,
                   rtol: float = 1e-3, atol: float = 1e-5, max_step_s: float = 0.1, chunk_s: float = 15.0,
                   progress=None, soil_dict=None, terrain_dict=None, drive_dict=None) -> Run:
    """Settle the rover at rest on the soil, then integrate for ``duration_s`` [s].

    Returns the :class:`Run` (``partial`` with ``failure`` set if it failed; nothing is raised for a failed run,
    so that the caller can write what was computed).
    """
    from scipy.integrate import solve_ivp

    rover = model.rover
    meta = dict(rover=rover.name, urdf_sha256=rover.digest, urdf_text=rover.urdf_text, soil=soil_dict or {},
                model=model.model, terrain=terrain_dict or {}, drive=drive_dict or {},
                wheel_joints=[w.joint for w in rover.wheels], total_mass_kg=rover.total_mass_kg)
    failure = ""
    try:
        q_ref = model.settle(x_m)
    except SimulationError as e:
        empty = np.zeros((0, len(rover.wheels)))
        return Run(**meta, t=np.zeros(0), q=np.zeros((0, rover.model.nq)), v=np.zeros((0, rover.model.nv)),
                   sinkage_m=empty, slip=empty, traction_N=empty, compaction_resistance_N=empty, normal_N=empty,
                   resisting_torque_Nm=empty, drive_torque_Nm=empty, forward_speed_m_s=np.zeros(0),
                   integration_wall_s=0.0, rhs_calls=0, partial=True, failure=str(e))
    y = np.zeros(model.nv + len(model.independent))
    times_all = np.arange(0.0, duration_s + 0.5 / rate_hz, 1.0 / rate_hz)
    times_all = times_all[times_all <= duration_s + 1e-12]
    collected = {}
    wall = 0.0
    model.rhs_calls = 0
    # Chunk boundaries at the drive's kinks (the trapezoid's corners, the speed ramp), so that no step straddles
    # one, and at least every chunk_s.
    knots = {float(k) for k in _drive_knots(model.drive) if 0.0 < k < duration_s}
    knots |= set(np.arange(chunk_s, duration_s, chunk_s).tolist())
    boundaries = sorted(knots | {duration_s})
    events = _events(model, q_ref)
    budget = 20_000 + MAX_RHS_CALLS_PER_SIMULATED_S * duration_s  # normal runs need 100-300 per simulated second

    def rhs(t, y, q):
        if model.rhs_calls > budget:
            raise _StepBudgetExceeded(t)
        return model.rhs(t, y, q)

    t0 = 0.0
    for t1 in boundaries:
        start = time.perf_counter()
        try:
            try:
                sol = solve_ivp(rhs, (t0, t1), y, method="LSODA", args=(q_ref,), rtol=rtol, atol=atol,
                                max_step=max_step_s, dense_output=True, events=events)
            except ValueError:
                # The event root find can fail right at a failure (LSODA's interpolant and its accepted state
                # disagree in the last digits there): integrate the chunk without events; the samples are checked.
                sol = solve_ivp(rhs, (t0, t1), y, method="LSODA", args=(q_ref,), rtol=rtol, atol=atol,
                                max_step=max_step_s, dense_output=True)
        except _StepBudgetExceeded as e:
            wall += time.perf_counter() - start
            failure = SimulationError(f"the integrator needed more than {budget:.0f} steps (a stiff collapse, "
                                      "usually a wheel sinking into very soft soil)", float(e.args[0])).args[0]
            break
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
            wall += time.perf_counter() - start
            failure = f"integrator error at t in [{t0:.2f}, {t1:.2f}] s: {e}"
            break
        wall += time.perf_counter() - start
        inside = times_all[(times_all >= t0 - 1e-12) & ((times_all < t1 - 1e-12) | (t1 >= duration_s))]
        if sol.status == 1:  # a terminal event: keep the samples up to it, then add the event's own state
            inside = np.append(inside[inside < sol.t[-1]], sol.t[-1])
        if not sol.success:
            failure = f"integrator failed after t = {sol.t[-1]:.3f} s ({sol.message})"
            inside = inside[inside <= sol.t[-1]]
        ys = [sol.sol(t) for t in inside] if inside.size else []
        samples = _sample(model, q_ref, inside, ys) if inside.size else None
        if samples is not None:
            bad = _failure(model, samples, inside)
            if bad is None and sol.status == 1:  # a terminal event fired: the last sample is the event state
                k = len(inside) - 1
                if len(sol.t_events[0]):
                    w = int(np.argmax(samples["sinkage_m"][k] / model.radii))
                    bad = (k, f"wheel sank to {samples['sinkage_m'][k][w]:.3f} m, its radius is "
                              f"{model.radii[w]:.3f} m", model.rover.wheels[w].joint)
                else:
                    bad = (k, f"the rover tipped over (pitch {math.degrees(samples['q'][k][2]):.0f} deg)", None)
            if bad is not None:
                k, reason, wheel = bad
                failure = SimulationError(reason, float(inside[k]), wheel).args[0]
                samples = {key: val[:k + 1] for key, val in samples.items()}
                inside = inside[:k + 1]
            for key, val in samples.items():
                collected.setdefault(key, []).append(val)
            collected.setdefault("t", []).append(inside)
        if failure:
            break
        y = sol.y[:, -1]
        t0 = t1
        if progress is not None:
            progress(t1 / duration_s)
    data = {k: np.concatenate(v) for k, v in collected.items()} if collected else {}
    nw = len(rover.wheels)
    empty = np.zeros((0, nw))
    return Run(**meta, t=data.get("t", np.zeros(0)), q=data.get("q", np.zeros((0, rover.model.nq))),
               v=data.get("v", np.zeros((0, rover.model.nv))), sinkage_m=data.get("sinkage_m", empty),
               slip=data.get("slip", empty), traction_N=data.get("traction_N", empty),
               compaction_resistance_N=data.get("compaction_resistance_N", empty),
               normal_N=data.get("normal_N", empty), resisting_torque_Nm=data.get("resisting_torque_Nm", empty),
               drive_torque_Nm=data.get("drive_torque_Nm", empty),
               forward_speed_m_s=data.get("forward_speed_m_s", np.zeros(0)), integration_wall_s=wall,
               rhs_calls=model.rhs_calls, partial=bool(failure), failure=failure)


def _drive_knots(drive):
    if isinstance(drive, SpeedDrive):
        return [drive.start_s, drive.start_s + drive.ramp_s]
    return list(drive.times_s)



"""Integrate a predictive run, detect failures, and summarise it against the observative model.

Integrator: scipy's LSODA (Adams for the smooth phases, BDF where slip at low speed makes the problem stiff,
switched automatically; 3-D runs use BDF throughout), with relative tolerance ``rtol`` (default 1e-3) and absolute tolerance ``atol``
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

from ..errors import OptionError, SimulationError
from .dynamics import PredictiveModel
from .runtable import coordinate_layout
from .summary import summarize  # noqa: F401 - re-exported: run files and studies summarise through here

TIP_LIMIT_RAD = math.radians(60.0)
SINK_LIMIT = 0.99
MAX_RHS_CALLS_PER_SIMULATED_S = 2_000
"""Backstop against a stiff collapse: more right-hand sides than this per simulated second fails the run."""


class _StepBudgetExceeded(Exception):
    pass


def _events(model: PredictiveModel, q_ref):
    """Terminal events on accepted steps: a wheel sinks to 99 % of its radius; the chassis tilts past 60 deg."""
    nv = model.nv

    def sink(t, y, *args):
        return float(np.min(SINK_LIMIT * model.radii - model.sinkage_m(model.configuration(q_ref, y[:nv], t))))

    def tip(t, y, *args):
        return TIP_LIMIT_RAD - model.tilt_rad(model.configuration(q_ref, y[:nv], t))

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
      the terrain under the chassis (3-D: along the chassis x axis in the terrain plane).
    * 3-D runs (``spatial``) also hold ``lateral_N`` F_y [N] along each wheel's left axis l (> 0 pushes it left),
      ``slip_angle_deg`` beta [deg] (> 0 sliding left) and ``com_in_world_m`` (samples, 3); ``q`` is then the
      free-flyer configuration (x, y, z [m], quaternion x, y, z, w, joints).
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
    spatial: bool = False
    lateral_N: np.ndarray | None = None
    slip_angle_deg: np.ndarray | None = None
    com_in_world_m: np.ndarray | None = None
    slide_speed_m_s: np.ndarray | None = None
    """(samples, wheels) [m/s]: how fast each rim slides over the ground, sqrt((r omega - v_t)^2 + v_l^2) (v_l = 0
    in the plane); None in runs that do not record it (batched runs, older run files)."""
    rut_depth_m: np.ndarray | None = None
    """(samples, wheels) [m]: the rut surface under each wheel, below the undisturbed one (0 on virgin soil), in
    multi-pass runs; None otherwise."""
    coordinates: list = field(default_factory=list)
    """The q and v layout, one entry per joint (:func:`.runtable.coordinate_layout`); empty in older run files."""
    summary_inputs: dict = field(default_factory=dict)
    """What the summary needs of the model (:func:`.summary.summary_inputs`); empty in older run files."""

    @property
    def drawbar_pull_N(self) -> np.ndarray:
        return self.traction_N - self.compaction_resistance_N


PLANAR_SERIES = ("q", "v", "sinkage_m", "slip", "traction_N", "compaction_resistance_N", "normal_N",
                 "resisting_torque_Nm", "drive_torque_Nm", "forward_speed_m_s")
OPTIONAL_SERIES = ("slide_speed_m_s", "rut_depth_m")
"""Series recorded where the model computes them (None in a run without them: batched runs, no multi-pass)."""


def _sample(model: PredictiveModel, q_ref, times, ys):
    """Per-sample configuration, velocity and wheel quantities (recomputed from the accepted states)."""
    nv = model.nv
    names = PLANAR_SERIES + model.run_series
    optional = OPTIONAL_SERIES
    rows = {k: [] for k in names + optional}
    for t, y in zip(times, ys):
        q = model.configuration(q_ref, y[:nv], t)
        a, state, v = model.acceleration(t, q, y[nv:])
        rows["q"].append(q)
        rows["v"].append(v)
        for key in ("sinkage_m", "slip", "traction_N", "compaction_resistance_N", "normal_N", "resisting_torque_Nm"):
            rows[key].append(getattr(state, key))  # R_c as applied: it opposes the travel (see dynamics)
        rows["drive_torque_Nm"].append(model.motor_torques(t, q, v, a, state))
        rows["forward_speed_m_s"].append(model.forward_speed(q, v))
        for key in optional:
            rows[key].append(getattr(state, key, None))
        for key, value in model.extra_samples(q, state).items():
            rows[key].append(value)
    out = {k: np.array(vals) for k, vals in rows.items() if k not in optional}
    for key in optional:
        if rows[key] and all(s is not None for s in rows[key]):
            out[key] = np.array(rows[key])
    return out


def first_failure(model: PredictiveModel, samples: dict, times) -> tuple[int, str, str | None] | None:
    """First failing sample (index, reason, wheel) or None."""
    radii = model.radii
    for k in range(len(times)):
        if not (np.all(np.isfinite(samples["q"][k])) and np.all(np.isfinite(samples["v"][k]))):
            return k, "the state became NaN or infinite", None
        sunk = samples["sinkage_m"][k] >= SINK_LIMIT * radii
        if sunk.any():
            return _sunk(model, samples, k)
        if model.tilt_rad(samples["q"][k]) > TIP_LIMIT_RAD:
            return _tipped(model, samples, k)
    return None


def _sunk(model, samples, k):
    w = int(np.argmax(samples["sinkage_m"][k] / model.radii))
    return (k, f"wheel sank to {samples['sinkage_m'][k][w]:.3f} m, its radius is {model.radii[w]:.3f} m",
            model.rover.wheels[w].joint)


def _tipped(model, samples, k):
    return k, f"the rover tipped over ({model.tilt_label} {math.degrees(model.tilt_rad(samples['q'][k])):.0f} deg)", None


def empty_series(model: PredictiveModel) -> dict:
    """A run's series with no samples (a run that failed before its first step)."""
    rover = model.rover
    nw = len(rover.wheels)
    out = {key: np.zeros((0, nw)) for key in PLANAR_SERIES}
    out.update(q=np.zeros((0, rover.model.nq)), v=np.zeros((0, rover.model.nv)), forward_speed_m_s=np.zeros(0),
               t=np.zeros(0), **model.empty_extra_series())
    return out


def make_run(model: PredictiveModel, meta: dict, series: dict, wall: float, failure: str) -> Run:
    from dataclasses import replace

    from .summary import summary_inputs

    spatial = {key: series[key] for key in model.run_series}
    run = Run(**meta, **{key: series[key] for key in PLANAR_SERIES}, t=series["t"], integration_wall_s=wall,
              rhs_calls=model.rhs_calls, partial=bool(failure), failure=failure, spatial=model.spatial,
              slide_speed_m_s=series.get("slide_speed_m_s"), rut_depth_m=series.get("rut_depth_m"), **spatial)
    return replace(run, summary_inputs=summary_inputs(model, run))


def run_meta(model: PredictiveModel, soil_dict=None, terrain_dict=None, drive_dict=None) -> dict:
    """A run's metadata: the rover (name, digest, URDF), the soil, terrain and drive records, the q/v layout."""
    rover = model.rover
    return dict(rover=rover.name, urdf_sha256=rover.digest, urdf_text=rover.urdf_text, soil=soil_dict or {},
                model=model.model, terrain=terrain_dict or {}, drive=drive_dict or {},
                wheel_joints=[w.joint for w in rover.wheels], total_mass_kg=rover.total_mass_kg,
                coordinates=coordinate_layout(rover.model))


def run_simulation(model: PredictiveModel, duration_s: float, x_m: float = 0.0, rate_hz: float = 50.0,
                   rtol: float = 1e-3, atol: float = 1e-5, max_step_s: float = 0.1, chunk_s: float | None = None,
                   progress=None, soil_dict=None, terrain_dict=None, drive_dict=None, y_m: float = 0.0,
                   method: str | None = None) -> Run:
    """Settle the rover at rest on the soil at x_m (and, 3-D, y_m) [m], then integrate for ``duration_s`` [s].

    The run is integrated in chunks (at the drive's kinks, and at least every ``chunk_s``: 15 s planar, 5 s 3-D);
    each chunk restarts from the last accepted state, with the configuration re-anchored there. ``method`` is
    scipy's integrator: LSODA for planar runs, BDF for 3-D runs by default (the lateral soil mode keeps a 3-D run
    stiff throughout, where LSODA's non-stiff phases cost twice the right-hand sides for the same result).

    Returns the :class:`Run` (``partial`` with ``failure`` set if it failed; nothing is raised for a failed run,
    so that the caller can write what was computed).
    """
    from ..limits import DURATION_S, RTOL, SAMPLE_RATE_HZ, SAMPLES, check_interval

    check_interval("duration_s", duration_s, DURATION_S, "s", "a simulated duration")
    check_interval("rate_hz", rate_hz, SAMPLE_RATE_HZ, "Hz", "an output sample rate")
    check_interval("rtol", rtol, RTOL, "", "an integrator's relative tolerance")
    if duration_s * rate_hz > SAMPLES:
        raise OptionError("rate_hz", rate_hz, f"gives {duration_s * rate_hz:.3g} samples over {duration_s:g} s; at "
                          f"most {SAMPLES:g} fit in a run (lower the rate)")
    meta = run_meta(model, soil_dict, terrain_dict, drive_dict)
    model.rhs_calls = 0
    try:
        q_ref = model.settle(x_m, y_m)
    except SimulationError as e:
        return make_run(model, meta, empty_series(model), 0.0, str(e))
    chunk_s = chunk_s or model.chunk_s
    times_all = np.arange(0.0, duration_s + 0.5 / rate_hz, 1.0 / rate_hz)
    times_all = times_all[times_all <= duration_s + 1e-12]
    # Chunk boundaries at the drive's kinks (the trapezoid's corners, the speed ramp), so that no step straddles
    # one, and at least every chunk_s.
    steering = getattr(model, "steering", None)
    knots = {float(k) for k in [*model.drive.knots_s, *(() if steering is None else steering.times_s)]
             if 0.0 < k < duration_s}
    knots |= set(np.arange(chunk_s, duration_s, chunk_s).tolist())
    budget = 20_000 + MAX_RHS_CALLS_PER_SIMULATED_S * duration_s  # normal runs need 100-300 per simulated second
    settings = dict(rtol=rtol, atol=atol, max_step=max_step_s, budget=budget,
                    method=method or model.integrator, jac=soil_jacobian(model))
    y = np.zeros(model.nv + len(model.independent))
    collected, wall, failure, t0 = [], 0.0, "", 0.0
    for t1 in sorted(knots | {duration_s}):
        sol, spent, failure = _integrate_chunk(model, q_ref, y, t0, t1, settings)
        wall += spent
        if sol is None:
            break
        inside = times_all[(times_all >= t0 - 1e-12) & ((times_all < t1 - 1e-12) | (t1 >= duration_s))]
        samples, inside, failure = _chunk_samples(model, q_ref, sol, inside, failure)
        if samples is not None:
            collected.append({**samples, "t": inside})
        if failure:
            break
        q_ref = model.configuration(q_ref, sol.y[:model.nv, -1], sol.t[-1])  # re-anchor: dq restarts at zero
        y = np.concatenate([np.zeros(model.nv), sol.y[model.nv:, -1]])
        t0 = t1
        if progress is not None:
            progress(t1 / duration_s)
    series = ({k: np.concatenate([c[k] for c in collected]) for k in collected[0] if all(k in c for c in collected)}
              if collected else empty_series(model))
    return make_run(model, meta, series, wall, failure)


def soil_jacobian(model: PredictiveModel):
    """The integrator's Jacobian for a planar model with a torque or speed drive: the soil part of d(dy/dt)/dy
    (:meth:`.batch_dynamics.BatchModel.jacobian`, the chain rule through each wheel's sinkage, speeds and spin, which
    holds the stiffness), one evaluation instead of LSODA's ny finite differences. None (finite differences) for
    other models. Call it after settling (it reads the damping)."""
    from ..errors import OptionError
    from .batch_dynamics import BatchModel

    try:
        batch, rows = BatchModel([model]), np.arange(1)
    except OptionError:  # a 3-D model, a drive or a schedule the batch model does not take: finite differences
        return None

    def jac(t, y, q_ref):
        model.rhs_calls += 1  # one right-hand side's worth, counted against the budget
        return batch.jacobian(batch.evaluate(np.array([t]), q_ref[None], y[None], rows))[0]

    return jac


def _integrate_chunk(model, q_ref, y, t0, t1, settings):
    """(solution or None, wall time [s], failure message) of one chunk."""
    from scipy.integrate import solve_ivp

    budget = settings["budget"]

    def rhs(t, y, q):
        if model.rhs_calls > budget:
            raise _StepBudgetExceeded(t)
        return model.rhs(t, y, q)

    options = dict(method=settings["method"], args=(q_ref,), rtol=settings["rtol"], atol=settings["atol"],
                   max_step=settings["max_step"], dense_output=True)
    if settings["jac"] is not None:
        options["jac"] = settings["jac"]
    start = time.perf_counter()
    try:
        try:
            sol = solve_ivp(rhs, (t0, t1), y, events=_events(model, q_ref), **options)
        except ValueError:
            # The event root find can fail right at a failure (LSODA's interpolant and its accepted state
            # disagree in the last digits there): integrate the chunk without events; the samples are checked.
            sol = solve_ivp(rhs, (t0, t1), y, **options)
    except _StepBudgetExceeded as e:
        return None, time.perf_counter() - start, SimulationError(
            f"the integrator needed more than {budget:.0f} steps (a stiff collapse, usually a wheel sinking into "
            "very soft soil)", float(e.args[0])).args[0]
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        return None, time.perf_counter() - start, f"integrator error at t in [{t0:.2f}, {t1:.2f}] s: {e}"
    failure = "" if sol.success else f"integrator failed after t = {sol.t[-1]:.3f} s ({sol.message})"
    return sol, time.perf_counter() - start, failure


def _chunk_samples(model, q_ref, sol, inside, failure):
    """(samples or None, sample times, failure) of an integrated chunk, cut at the first failing sample."""
    if sol.status == 1:  # a terminal event: keep the samples up to it, then add the event's own state
        inside = np.append(inside[inside < sol.t[-1]], sol.t[-1])
    if failure:
        inside = inside[inside <= sol.t[-1]]
    if not inside.size:
        return None, inside, failure
    samples = _sample(model, q_ref, inside, [sol.sol(t) for t in inside])
    bad = first_failure(model, samples, inside)
    if bad is None and sol.status == 1:  # a terminal event fired: the last sample is the event state
        k = len(inside) - 1
        bad = _sunk(model, samples, k) if len(sol.t_events[0]) else _tipped(model, samples, k)
    if bad is not None:
        k, reason, wheel = bad
        failure = SimulationError(reason, float(inside[k]), wheel).args[0]
        samples = {key: val[:k + 1] for key, val in samples.items()}
        inside = inside[:k + 1]
    return samples, inside, failure

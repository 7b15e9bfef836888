"""Many predictive runs of one planar rover, advanced in lockstep: :func:`simulate_batch`.

Each iteration, every running member takes one step of its own size from its own time, and all the members' right-hand
sides are one evaluation (:class:`.batch_dynamics.BatchModel`: Pinocchio per member, the soil forces of every wheel of
every member in one vectorised call).

Integrator: ROS34PW2 (:mod:`.rosenbrock`), a Rosenbrock W-method of order 3 with an embedded order-2 solution,
L-stable, which suits the stiff soil modes; W is the Jacobian of :meth:`.batch_dynamics.BatchModel.jacobian` at each
step's start. A step is accepted when the RMS of e / (atol + rtol max(|y|, |y_new|)) is at most 1 (scipy's norm, with
the single run's tolerances; e the embedded error estimate), and the next step is h 0.9 err^(-1/3), within
[0.2 h, 5 h] (no growth right after a rejection) and at most ``max_step_s`` (:data:`MAX_STEP_S`). Steps end exactly
on the drive's kinks and the chunk boundaries (where the configuration is re-anchored, as in
:func:`.simulate.run_simulation`). The output samples in between come from cubic Hermite interpolation of y over
the step (third order, as the step; LSODA's dense output plays this part in the single run), each then evaluated
for its soil state.

A member fails, and leaves the batch with the samples up to its failure, on the single run's checks at each sample and
each accepted step (a wheel sunk to 99 % of its radius, a chassis pitched beyond 60 deg, non-finite values; a step's
failing state is then the last sample, as the single run's terminal event adds it), when its step size falls below
1e-10 s, or when it exceeds the single run's budget of right-hand sides. The others go on.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import SimulationError
from .batch_dynamics import BatchModel
from .batch_rest import settle_batch
from .dynamics import PredictiveModel
from .rosenbrock import ROS34PW2, w_step
from ..terrain import Plane
from .simulate import (MAX_RHS_CALLS_PER_SIMULATED_S, SINK_LIMIT, TIP_LIMIT_RAD, Run, empty_series,
                       first_failure, make_run, run_meta)

FIRST_STEP_S = 1e-3
MAX_STEP_S = 0.5
"""Largest step [s]. The single run's 0.1 s keeps LSODA's events from stepping over a failure; here failures are
checked at every output sample, so only the error control limits the step. On 100 Monte Carlo soils 0.5 s takes a
third fewer steps than 0.1 s (median 124 against 207) and moves the mean accelerations by at most 3.4e-6 m/s^2,
below atol."""
MIN_STEP_S = 1e-10
SERIES = ("sinkage_m", "slip", "traction_N", "compaction_resistance_N", "normal_N", "resisting_torque_Nm")


def simulate_batch(rover, terrain, soils, drives, duration_s: float, model: str = "bekker", damping_ratio: float = 1.0,
                   **options) -> list[Run]:
    """B predictive runs of one planar rover on one terrain: soil b with drive b (one drive: the same for all).

    Args:
        rover: The planar :class:`~rover_pin.model.Rover`.
        terrain: The terrain.
        soils: B soils.
        drives: A :class:`~.drive.TorqueDrive` or :class:`~.drive.SpeedDrive`, or B of them (of one kind).
        duration_s: Simulated time [s].
        model: Terramechanics model, "bekker" or "wong-reece".
        damping_ratio: As :class:`~.dynamics.PredictiveModel`.
        **options: Of :func:`run_models`.

    Returns:
        One :class:`~.simulate.Run` per soil, in order; a failed member's is ``partial`` with its ``failure``.
    """
    soils = list(soils)
    drives = list(drives) if isinstance(drives, (list, tuple)) else [drives] * len(soils)
    models = [PredictiveModel(rover, terrain, s, d, model=model, damping_ratio=damping_ratio)
              for s, d in zip(soils, drives)]
    return run_models(models, duration_s, **options)


def run_models(models: list[PredictiveModel], duration_s: float, x_m: float = 0.0, rate_hz: float = 50.0,
               rtol: float = 1e-3, atol: float = 1e-5, max_step_s: float = MAX_STEP_S, chunk_s: float = 15.0,
               progress=None, metas: list[dict] | None = None) -> list[Run]:
    """Settle each model at x_m [m], then integrate all for ``duration_s`` [s] in lockstep (module docstring).

    ``metas`` are each run's soil, terrain and drive records (dicts with those keys), as run_simulation takes them.
    ``progress``, if given, is called after every lockstep iteration with the fraction of the work done, in [0, 1)
    and never decreasing (the steps tried against each running member's steps projected to the end).
    """
    metas = metas or [{}] * len(models)
    start = time.perf_counter()
    failures: dict = {}
    q_ref = settle_batch(models, x_m, failures)
    running = [b for b in range(len(models)) if b not in failures]
    stepper = (_Stepper(models, running, q_ref, duration_s, rate_hz, chunk_s, rtol, atol, max_step_s) if running
               else None)
    if stepper is not None:
        stepper.run(progress)
    wall = (time.perf_counter() - start) / len(models)
    runs = []
    for b, m in enumerate(models):
        meta = run_meta(m, **{f"{key}_dict": metas[b].get(key) for key in ("soil", "terrain", "drive")})
        if b in failures:
            runs.append(make_run(m, meta, empty_series(m), 0.0, failures[b]))
            continue
        series, failure = stepper.series(b)
        m.rhs_calls = int(stepper.calls[b])  # the member's right-hand sides, as a single run counts them
        run = make_run(m, meta, series, wall, failure)
        run.extras["batch"] = {"members": len(models), "wall_s": wall * len(models), "steps": int(stepper.steps[b]),
                               "rejected": int(stepper.rejected[b])}
        runs.append(run)
    return runs


class _Stepper:
    """The lockstep integration of the running members (module docstring). Row r of its arrays is member
    ``index[r]``."""

    def __init__(self, models, running, q_ref, duration_s, rate_hz, chunk_s, rtol, atol, max_step_s):
        self.models, self.batch = models, BatchModel([models[b] for b in running])
        self.index = np.array(running)
        self.duration, self.rtol, self.atol, self.max_step = duration_s, rtol, atol, max_step_s
        size, first = len(running), models[running[0]]
        self.nv, ny = first.nv, first.nv + len(first.independent)
        samples = np.arange(0.0, duration_s + 0.5 / rate_hz, 1.0 / rate_hz)
        self.samples = samples[samples <= duration_s + 1e-12]
        anchors = {float(k) for m in self.batch.models for k in m.drive.knots_s if 0.0 < k < duration_s}
        self.stops = np.array(sorted(anchors | set(np.arange(chunk_s, duration_s, chunk_s).tolist()) | {duration_s}))
        self.q_ref = np.array([q_ref[b] for b in running])
        self.y, self.t, self.h = np.zeros((size, ny)), np.zeros(size), np.full(size, FIRST_STEP_S)
        self.next_stop = np.zeros(size, dtype=int)
        self.next_sample = np.zeros(size, dtype=int)
        self.age = np.zeros(size, dtype=int)  # accepted steps since W was computed
        self.just_rejected = np.zeros(size, dtype=bool)
        self.budget = 20_000 + MAX_RHS_CALLS_PER_SIMULATED_S * duration_s
        self.steps, self.rejected, self.calls = (np.zeros(len(models), dtype=int) for _ in range(3))
        self.blocks: list = []  # recorded samples, one block per _record call: (members, arrays in NAMES order)
        self.assembled: dict | None = None
        self.failure = {b: "" for b in running}
        self.alive = np.ones(size, dtype=bool)
        self.done_fraction = 0.0
        rows = np.arange(size)
        ev = self._evaluate(self.t, self.q_ref, self.y, rows)
        self.dy, self.jac = ev.dy, self.batch.jacobian(ev)  # dy/dt and W at each member's current state
        self._record(rows, self.t.copy(), ev)
        self.next_sample[:] = 1

    def _evaluate(self, t, q_ref, y, rows):
        ev = self.batch.evaluate(t, q_ref, y, rows)
        np.add.at(self.calls, self.index[rows], 1)
        return ev

    def run(self, progress=None) -> None:
        while self.alive.any():
            with np.errstate(all="ignore"):  # a trial state may be wild; the error control rejects it
                try:
                    self._step(np.flatnonzero(self.alive))
                except np.linalg.LinAlgError as e:  # an exactly singular W or mass matrix: no member can go on
                    raise SimulationError(f"the batched integrator met a singular matrix ({e}); run the members "
                                          "one by one (run_simulation)", float(np.min(self.t[self.alive]))) from e
            if progress is not None:
                progress(self._progress())

    def _progress(self) -> float:
        """The fraction of the work done [0, 1): the steps tried so far, against each running member's steps
        projected to the end at its rate so far (its steps over its fraction of the simulated time). A bogged-down
        member steps 5 to 10 times as often as the others, so the simulated time alone would read 95 % with a third
        of the work left. Never decreasing."""
        tried = (self.steps + self.rejected)[self.index].astype(float)
        elapsed = np.clip(self.t / self.duration, 0.05, 1.0)  # (the first 5 % is a poor guide: a rest, then the ramp)
        projected = np.where(self.alive, np.maximum(tried / elapsed, tried), tried)
        self.done_fraction = max(self.done_fraction, min(float(tried.sum() / max(projected.sum(), 1.0)), 0.99))
        return self.done_fraction

    def _step(self, rows) -> None:
        t, y, q_ref = self.t[rows], self.y[rows], self.q_ref[rows]
        stop = self.stops[self.next_stop[rows]]
        lands = self.h[rows] >= stop - t
        h = np.where(lands, stop - t, self.h[rows])

        def fun(time_s, state):
            return self._evaluate(time_s, q_ref, state, rows).dy

        y_new, error = w_step(fun, t, y, self.dy[rows], self.jac[rows], h)
        scale = self.atol + self.rtol * np.maximum(np.abs(y), np.abs(y_new))
        err = np.sqrt(np.mean((error / scale) ** 2, axis=1))
        err = np.where(np.isfinite(err) & np.isfinite(y_new).all(axis=1), err, np.inf)
        accept = err <= 1.0
        factor = np.clip(0.9 * err ** (-1.0 / (ROS34PW2.embedded_order + 1)), 0.2, MAX_GROWTH)
        # no growth right after a rejection
        factor = np.where(self.just_rejected[rows], np.minimum(factor, 1.0), factor)
        self.just_rejected[rows] = ~accept
        # a step cut short to land on a stop does not shrink the next one
        self.h[rows] = np.where(accept, np.minimum(np.where(lands, self.h[rows], h) * factor, self.max_step),
                                h * factor)
        members = self.index[rows]
        self.steps[members] += accept
        self.rejected[members] += ~accept
        for row in rows[~accept]:
            if self.h[row] < MIN_STEP_S:
                self._fail(row, f"the step size fell below {MIN_STEP_S:g} s at t = {self.t[row]:.3f} s (a stiff "
                           "collapse, usually a wheel sinking into very soft soil)")
        done = rows[accept]
        if done.size:
            self._accepted(done, t[accept], y[accept], self.dy[done], np.where(lands, stop, t + h)[accept],
                           y_new[accept], h[accept], lands[accept])

    def _accepted(self, done, t0, y0, dy0, t1, y1, h, lands) -> None:
        """Move the members ``done`` to (t1, y1), record the samples in (t0, t1], re-anchor, refresh W."""
        self.t[done], self.y[done] = t1, y1
        ev = self._evaluate(t1, self.q_ref[done], y1, done)
        self.dy[done] = ev.dy
        self._samples(done, t0, y0, dy0, t1, y1, ev.dy, h)
        # between samples: record the failing state itself, as the single run's terminal event adds it
        for k in np.flatnonzero(self._failing(ev)):
            if self.alive[done[k]]:
                self._record(done[k:k + 1], t1[k:k + 1], _take(ev, [k]))
        bad = ~np.isfinite(ev.dy).all(axis=1)
        for row in done[bad]:
            self._fail(row, SimulationError("the state became NaN or infinite", float(self.t[row])).args[0])
        self.age[done] += 1
        refresh = (self.age[done] >= JACOBIAN_AGE) & ~bad
        if refresh.any():
            sub = np.flatnonzero(refresh)
            self.jac[done[sub]] = self.batch.jacobian(_take(ev, sub))
            self.age[done[sub]] = 0
        for k, row in enumerate(done):
            if lands[k]:
                if self.next_stop[row] == len(self.stops) - 1:
                    self.alive[row] = False
                self.next_stop[row] += 1
                self.q_ref[row] = ev.q[k]  # re-anchor: q_ref = the state, dq = 0 (dy/dt does not depend on dq)
                self.y[row, :self.nv] = 0.0
            if self.alive[row] and self.calls[self.index[row]] > self.budget:
                self._fail(row, f"the integrator needed more than {self.budget:.0f} steps (a stiff collapse, usually "
                           "a wheel sinking into very soft soil)")

    def _samples(self, done, t0, y0, dy0, t1, y1, dy1, h) -> None:
        """Evaluate and record the output samples in (t0, t1] by cubic Hermite interpolation of y (third order, as
        the step)."""
        last = np.searchsorted(self.samples, t1 + 1e-12, side="right")
        counts = np.maximum(last - self.next_sample[done], 0)
        if not counts.sum():
            return
        k = np.repeat(np.arange(done.size), counts)
        offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        ts = self.samples[np.repeat(self.next_sample[done], counts) + offsets]
        self.next_sample[done] = np.maximum(last, self.next_sample[done])
        theta = ((ts - t0[k]) / h[k])[:, None]
        hk = h[k][:, None]
        ys = ((2 * theta ** 3 - 3 * theta ** 2 + 1) * y0[k] + (theta ** 3 - 2 * theta ** 2 + theta) * hk * dy0[k]
              + (3 * theta ** 2 - 2 * theta ** 3) * y1[k] + (theta ** 3 - theta ** 2) * hk * dy1[k])
        rows = done[k]
        self._record(rows, ts, self._evaluate(ts, self.q_ref[rows], ys, rows))

    def _record(self, rows, ts, ev) -> None:
        """Store the samples (rows may repeat, in time order) and check each for failure (the single run's checks):
        a member's failing sample is its last."""
        keep = self.alive[rows].copy()
        for k in np.flatnonzero(self._failing(ev) & keep):
            row = rows[k]
            if not self.alive[row]:  # it failed at an earlier sample of this call
                continue
            b, t = self.index[row], float(ts[k])
            one = {"q": ev.q[k][None], "v": ev.v[k][None], "sinkage_m": ev.state.sinkage_m[k][None]}
            _, reason, wheel = first_failure(self.models[b], one, [t])  # the single run's check names the reason
            self._fail(row, SimulationError(reason, t, wheel).args[0])
            keep[(rows == row) & (np.arange(rows.size) > k)] = False
        if not keep.any():
            return
        arrays = (ts[keep], ev.q[keep], ev.v[keep], *(getattr(ev.state, name)[keep] for name in SERIES),
                  ev.motor_torques_Nm[keep], self._forward_speed(ev)[keep])
        self.blocks.append((self.index[rows[keep]], arrays))
        self.assembled = None

    def _failing(self, ev) -> np.ndarray:
        """Per evaluated state: does it fail the single run's checks (:func:`.simulate.first_failure`: a wheel sunk to
        SINK_LIMIT of its radius, the chassis tilted beyond TIP_LIMIT_RAD, non-finite values)?"""
        first = self.batch.first
        finite = np.isfinite(ev.q).all(axis=1) & np.isfinite(ev.v).all(axis=1)
        sunk = (ev.state.sinkage_m >= SINK_LIMIT * first.radii).any(axis=1)
        tipped = np.array([first.tilt_rad(q) > TIP_LIMIT_RAD for q in ev.q])
        return ~finite | sunk | tipped

    def _forward_speed(self, ev) -> np.ndarray:
        """COM velocity along the terrain tangent under the chassis root [m/s], per evaluated state."""
        first = self.batch.first
        vcom = np.einsum("bin,bn->bi", ev.com_jacobian, ev.v)[:, [0, 2]]
        if isinstance(first.terrain, Plane):
            return vcom @ first.terrain.frame_at(0.0)[0]
        return np.array([first.root.terrain_tangent(q) @ w for q, w in zip(ev.q, vcom)])

    def _fail(self, row, message: str) -> None:
        self.failure[self.index[row]] = message
        self.alive[row] = False

    def series(self, b) -> tuple[dict, str]:
        """The member's samples as run_simulation's series, and its failure message ('' if none)."""
        if not self.blocks:
            return empty_series(self.models[b]), self.failure[b]
        if self.assembled is None:  # every block at once, split by member (a stable sort keeps time order)
            members = np.concatenate([block[0] for block in self.blocks])
            order = np.argsort(members, kind="stable")
            starts = np.searchsorted(members[order], np.arange(len(self.models) + 1))
            columns = [np.concatenate([block[1][k] for block in self.blocks])[order] for k in range(len(NAMES))]
            self.assembled = {"starts": starts, "columns": columns}
        lo, hi = self.assembled["starts"][b], self.assembled["starts"][b + 1]
        if hi == lo:
            return empty_series(self.models[b]), self.failure[b]
        # (copies: each run owns its arrays, and the batch's columns can go once every member has its series)
        return {name: column[lo:hi].copy() for name, column in zip(NAMES, self.assembled["columns"])}, self.failure[b]


NAMES = ("t", "q", "v", *SERIES, "drive_torque_Nm", "forward_speed_m_s")
"""The recorded series, in the order of a block's arrays."""
JACOBIAN_AGE = 1
"""Accepted steps between two computations of W. A W-method keeps its order with an older W, but on the Monte Carlo
soils W at every step was fastest: 72 ms per member against 74, 77 and 87 with W kept for 2, 3 and 5 steps (fewer
rejections)."""
MAX_GROWTH = 5.0
"""Largest step growth. (Gustafsson's PI control halved the rejections on 100 Monte Carlo soils but took a quarter
more steps, 2193 soil evaluations per member against 1894: not used.)"""


def _take(ev, index):
    """The evaluation (or soil state) of the rows ``index``."""
    from dataclasses import fields, is_dataclass, replace

    return replace(ev, **{f.name: (_take(value, index) if is_dataclass(value) else None if value is None
                                   else value[index]) for f in fields(ev) for value in [getattr(ev, f.name)]})

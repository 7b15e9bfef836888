"""The members of a batch brought to rest together, before their lockstep run (:mod:`.batch`).

Each member's resting configuration is the single run's (:meth:`.dynamics.PredictiveModel.settle`: the wheels
pressed into the soil until the resting accelerations vanish), found for all members at once: Newton's method on all
their resting accelerations, from one rigid rest shared by the rover and terrain.
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from .batch_dynamics import BatchModel
from .dynamics import PredictiveModel


REST_ITERATIONS = 30
REST_TOLERANCE_M_S2 = 1e-10
REST_STEP = 1e-8
"""Forward-difference step of the resting refinement's unknowns (depth [m], pitch and passive joints [rad])."""


def settle_batch(models: list[PredictiveModel], x_m: float, failures: dict) -> list:
    """Each model's configuration at rest (:meth:`.dynamics.PredictiveModel.settle`), the refinements together.

    Newton's method on the resting accelerations of all members at once, with forward-difference Jacobians (steps of
    REST_STEP), from :meth:`~.dynamics.PlanarRoot.rest_start`, until every residual is below
    REST_TOLERANCE_M_S2 [m/s^2]. A member whose residual stays above the single run's 1e-6 m/s^2 is settled alone,
    by the single run's least squares. Failures go into ``failures`` (member -> message); the list holds None there.
    """
    q_ref: list = [None] * len(models)
    starts = {}
    try:
        rigid = models[0].root.rigid_rest(x_m)  # the same rover and terrain for every member
    except SimulationError as e:
        failures.update({b: str(e) for b in range(len(models))})
        return q_ref
    for b, m in enumerate(models):
        m.rhs_calls = 0
        try:
            starts[b] = m.root.rest_start(x_m, rigid)
        except SimulationError as e:
            failures[b] = str(e)
    members = sorted(starts)
    if not members:
        return q_ref
    first = models[members[0]]
    batch = BatchModel([models[b] for b in members])
    q0 = np.array([starts[b][0] for b in members])
    moves, balances = starts[members[0]][1:]
    count, nv = len(members), first.nv
    rows, zero_t = np.arange(count), np.zeros(count)

    def residual(x):
        y = np.zeros((count, nv + len(first.independent)))
        y[:, :nv] = x @ moves.T
        ev = batch.evaluate(zero_t, q0, y, rows)
        accel = ev.dy[:, nv:] if batch.identity else ev.dy[:, nv:] @ batch.G.T
        return accel @ balances.T, ev

    x = np.zeros((count, moves.shape[1]))
    with np.errstate(all="ignore"):
        for _ in range(REST_ITERATIONS):
            r, ev = residual(x)
            if np.all(np.abs(r) < REST_TOLERANCE_M_S2):
                break
            jac = np.empty((count,) + (r.shape[1],) * 2)
            for k in range(r.shape[1]):
                step = np.zeros_like(x)
                step[:, k] = REST_STEP
                jac[:, :, k] = (residual(x + step)[0] - r) / REST_STEP
            jac[~np.isfinite(jac).all(axis=(1, 2))] = np.eye(r.shape[1])  # a lost member: judged below
            x = x - np.einsum("bij,bj->bi", np.linalg.pinv(jac), np.nan_to_num(r))  # (pinv: a singular one too)
        r, ev = residual(x)
    for row, b in enumerate(members):
        if np.all(np.abs(r[row]) <= 1e-6) and np.all(ev.state.sinkage_m[row] > 0) and np.isfinite(ev.q[row]).all():
            q_ref[b] = ev.q[row]
            continue
        try:  # alone, as the single run settles
            q_ref[b] = models[b].settle(x_m)
        except SimulationError as e:
            failures[b] = str(e)
    return q_ref

"""The friction a rover needs under its best wheel torques: Thueer et al.'s minimum friction requirement.

At one state (an :class:`~rover_pin.observative.ObservativeResult`: the pose, its stance and the required motion),
the joint accelerations a are those the contacts impose (no slip, no penetration, the couplings, and the forward
acceleration of Eq. 18, or rest): they do not depend on how the drive torque is shared. The unknowns are then the
reactions lambda of the stance's wheels (per wheel, in its contact frame: tangential (, lateral), normal), each
driven wheel's torque tau_i (free: a standing rover holds with its brakes or motors, each wheel with whatever its
reaction needs) and the multipliers of the couplings of passive joints (a differential carries whatever it must):

    A^T lambda + C_p^T mu + S tau = M a - Q        (the dynamics; Q = external loads - Coriolis - gravity)

Wheels coupled to each other by ``<mimic>`` are driven together; with every driven wheel's torque free, the coupling
carries no torque of its own that a wheel's drive could not, so only the passive joints' couplings keep their
multiplier. An undriven wheel (none yet: every wheel of a rover-pin rover is driven) would keep tau_i = 0.

The equations leave an affine set lambda = lambda_0 + N z. ``min_required_friction`` mu* is the smallest mu for
which some z puts every stance wheel's force inside its exact Coulomb cone, ||(tangential, lateral)|| <= mu normal.
It is quasi-convex in mu: for each mu the largest smallest cone margin over z,

    s(mu) = max_z min_i ( mu normal_i(z) - ||(tangential_i(z), lateral_i(z))|| )   (capped at the rover's weight)

is a second-order cone program (Clarabel, an interior-point conic solver), increasing in mu, and mu* is its root,
found by Brent's method between 0 and the rover's own split's largest friction ratio (a point the split's reactions
already satisfy). The torques and forces reported are those of the maximiser at mu* (one of the optimal choices;
the wheels not at their cone's limit there could take others): ``binding_wheels`` are those at the limit.

Checks (tests/test_traction.py): on any plane the optimum puts every contact force parallel to the total one, so
mu* = sqrt(g^2 sin^2 s + a^2 + 2 a g sin s cos H) / (g cos s) exactly; mu* never exceeds the split's largest ratio;
on rough ground a brute-force search over the null space finds no better choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import OptionError, SpecificationError

MARGIN_CAP = 1.0
"""The margin s of the inner problem is capped at this fraction of the rover's weight [-]: internal forces that
raise every normal load together (wheels squeezing a valley) would make it unbounded otherwise."""
RATIO_RTOL = 1e-10
"""Relative tolerance of mu* [-] (Brent's method on s(mu)); the cone problem itself is solved to 1e-10."""


@dataclass(frozen=True)
class Traction:
    """The best torques' answer at one state (:func:`min_required_friction`).

    Attributes:
        min_required_friction: mu* [-], the smallest friction coefficient at which the motion is possible under the
            best wheel torques (0: no friction needed).
        drive_torques_Nm: (nw,) each wheel's drive torque there [N·m], about its URDF joint axis (0 for a lifted
            wheel).
        forces_in_contact_N: (nw, c) each wheel's reaction there in its contact frame [N] (tangential (, lateral),
            normal; rows of zeros for a lifted wheel).
        forces_in_world_N: (nw, 3) the same in the world frame [N] (the ground's force on the wheel).
        friction_ratios: (nw,) ||(tangential, lateral)|| / normal there [-] (None for a lifted wheel).
        binding: (nw,) bool, the stance wheels at their cone's limit (ratio within 1e-6 of mu*).
    """

    min_required_friction: float
    drive_torques_Nm: np.ndarray
    forces_in_contact_N: np.ndarray
    forces_in_world_N: np.ndarray
    friction_ratios: tuple
    binding: np.ndarray


def _equations(problem, result):
    """(E, h, reaction columns per stance wheel (s, c), torque columns (nw,), the stance's indices): the dynamics
    E u = h over u = [lambda (c per stance wheel); mu (couplings of passive joints); tau (wheels)]."""
    kin, rover = problem.kin, problem.rover
    c = kin.components
    stance = np.flatnonzero(problem.stance)
    rows = kin.reaction_rows[stance]  # (s, c) contact rows of the stance wheels
    wheel_v = {w.idx_v for w in rover.wheels}
    passive_couplings = [k for k, cp in enumerate(rover.couplings)
                         if problem.couplings.shape[0] and not (cp.idx_v_follower in wheel_v and cp.idx_v_leader in wheel_v)]
    a = np.asarray(result.joint_accelerations, dtype=float)
    h = kin.mass_matrix @ a - problem._forces  # M a - Q
    blocks = [kin.rows[rows.ravel()].T]  # A^T over the stance's reactions
    if passive_couplings:
        blocks.append(problem.couplings[passive_couplings].T)
    blocks.append(problem.selection)  # a forward drive torque per wheel (axis signs included)
    E = np.hstack(blocks)
    n_lambda = rows.size
    reaction_cols = np.arange(n_lambda).reshape(len(stance), c)
    torque_cols = np.arange(E.shape[1] - problem.nw, E.shape[1])
    return E, h, reaction_cols, torque_cols, stance


def min_required_friction(problem, result) -> Traction:
    """Thueer's minimum friction requirement at ``result``'s state (the module docstring).

    Args:
        problem: The :class:`~rover_pin.observative.ObservativeProblem` that gave ``result`` (its stance, KKT terms).
        result: Its :class:`~rover_pin.observative.ObservativeResult` (the motion: joint accelerations).

    Raises:
        SpecificationError: The dynamics have no solution with free wheel torques (the motion needs a force no
            wheel and no coupling can supply).
    """
    import clarabel

    E, h, reaction_cols, torque_cols, stance = _equations(problem, result)
    weight_N = problem.total_mass_kg * 9.81
    u0, *_ = np.linalg.lstsq(E, h, rcond=None)
    if np.linalg.norm(E @ u0 - h) > 1e-7 * max(np.linalg.norm(h), weight_N):
        raise SpecificationError(float(np.linalg.norm(E @ u0 - h) / weight_N), "no wheel torques and reactions give "
                                 "this motion: it needs a force that neither the ground nor a drive can supply")
    _, sv, vt = np.linalg.svd(E)
    rank = int(np.sum(sv > 1e-10 * max(sv[0], 1e-300)))
    N = vt[rank:].T  # (n_u, k)
    k = N.shape[1]
    lam0, lamN = u0[reaction_cols], N[reaction_cols]  # (s, c), (s, c, k)
    s_count, c = lam0.shape
    scale = weight_N

    def margin_problem(mu: float):
        """max s over (z, s) with (mu n_i - s, t_i) in the second-order cone for every stance wheel, s <= cap."""
        # Clarabel: minimise -s subject to A x + slack = b, slack in the cones; x = (z / scale, s / scale)
        rows_A, rows_b, cones = [], [], []
        for i in range(s_count):
            # rows of b - A x: (mu n_i - s, tangential_i (, lateral_i)) / scale, with z = y scale and s = sigma scale
            block = np.vstack([-np.r_[mu * lamN[i, -1], -1.0]] + [-np.r_[lamN[i, j], 0.0] for j in range(c - 1)])
            rows_A.append(block)
            rows_b.append(np.r_[mu * lam0[i, -1], lam0[i, :-1]] / scale)
            cones.append(clarabel.SecondOrderConeT(c))
        rows_A.append(np.r_[np.zeros(k), 1.0][None, :])  # s <= cap
        rows_b.append(np.array([MARGIN_CAP]))
        cones.append(clarabel.NonnegativeConeT(1))
        A = _csc(np.vstack(rows_A))
        b = np.concatenate(rows_b)
        q = np.r_[np.zeros(k), -1.0]
        P = _csc(np.zeros((k + 1, k + 1)))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-11
        solution = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
        x = np.asarray(solution.x, dtype=float)
        return float(x[-1]), x[:-1]

    def lam_of(z):
        return lam0 + np.einsum("sck,k->sc", lamN, z)

    split_ratio = max((w.friction_ratio for w in result.wheels if w.in_contact), default=0.0)
    if s_count == 0:
        raise SpecificationError(math.inf, "no wheel touches the ground")
    at_zero, z = margin_problem(0.0)
    if at_zero >= -1e-12:
        mu_star = 0.0
    else:
        hi = split_ratio if math.isfinite(split_ratio) and split_ratio > 0 else 1.0
        while margin_problem(hi)[0] < 0.0:
            hi *= 2.0
            if hi > 1e6:
                raise SpecificationError(math.inf, "no finite friction gives this motion")
        mu_star = _root(lambda mu: margin_problem(mu)[0], 0.0, at_zero, hi, margin_problem(hi)[0])
        # the maximiser just above mu*: inside every cone (to the solver's tolerance)
        z = margin_problem(mu_star * (1.0 + 10 * RATIO_RTOL))[1]
    lam = lam_of(z * scale)
    u = u0 + N @ (z * scale)
    nw, kin = problem.nw, problem.kin
    forces = np.zeros((nw, c))
    forces[stance] = lam
    ratios = [None] * nw
    for j, i in enumerate(stance):
        normal = lam[j, -1]
        ratios[i] = float(np.linalg.norm(lam[j, :-1]) / normal) if normal > 0 else math.inf
    axis_signs = np.array([w.axis_sign for w in problem.rover.wheels], dtype=float)
    torques = axis_signs * u[torque_cols]
    torques[~problem.stance] = 0.0
    world = (kin.frames_in_world @ forces[:, :, None])[:, :, 0]
    binding = np.zeros(nw, bool)
    for i in stance:
        binding[i] = ratios[i] is not None and ratios[i] >= mu_star * (1.0 - 1e-6) - 1e-12 and mu_star > 0.0
    for array in (torques, forces, world, binding):
        array.setflags(write=False)
    return Traction(float(mu_star), torques, forces, world, tuple(ratios), binding)


def _root(f, a: float, fa: float, b: float, fb: float) -> float:
    """The root of the increasing ``f`` in [a, b] (f(a) < 0 <= f(b)) to :data:`RATIO_RTOL` of b: the Illinois
    variant of regula falsi, which keeps a bracket and converges superlinearly (s(mu) is piecewise smooth); scipy's
    brentq would do the same, but importing scipy.optimize doubles analyze's start-up."""
    side = 0
    for _ in range(200):
        if b - a <= RATIO_RTOL * max(abs(b), 1e-12):
            break
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not a < c < b:
            c = 0.5 * (a + b)
        fc = f(c)
        if fc < 0.0:
            a, fa = c, fc
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb = c, fc
            if side == 1:
                fa *= 0.5
            side = 1
    return b


class _csc:  # noqa: N801 - a matrix type, named as scipy's
    """A dense matrix in compressed sparse columns, as Clarabel reads scipy's ``csc_matrix`` (the attributes it
    uses): the cone problems here are dense and tiny, and importing scipy.sparse costs analyze 80 ms."""

    has_canonical_format = True
    has_sorted_indices = True
    format = "csc"

    def __init__(self, dense: np.ndarray):
        dense = np.asarray(dense, dtype=float)
        self.shape = dense.shape
        rows, cols = np.nonzero(dense.T)  # column-major order: (column, row) pairs
        self.indices = cols.astype(np.int64)
        self.indptr = np.r_[0, np.cumsum(np.bincount(rows, minlength=dense.shape[1]))].astype(np.int64)
        self.data = dense.T[rows, cols].astype(float)
        self.nnz = int(self.data.size)


def check_friction_coefficient(mu) -> float:
    """A friction coefficient a user gives [-]: finite and > 0.

    Raises:
        OptionError: Zero, negative or not finite.
    """
    if mu is None or not isinstance(mu, (int, float)) or not math.isfinite(mu) or mu <= 0.0:
        raise OptionError("mu", mu, "a friction coefficient must be > 0 (a soil's is 0.3 to 1)")
    return float(mu)


def traction_fields(problem, result) -> tuple[dict, list[dict]]:
    """The ``analyze --json`` fields of :func:`min_required_friction`: (top-level fields, one dict per wheel).

    Top level: ``min_required_friction`` [-], ``binding_wheels`` (the wheels at their cone's limit at the optimum),
    ``min_required_friction_note``. Per wheel: ``optimal_drive_torque_Nm`` [N·m] about its URDF axis (at rest: the
    holding torque), ``optimal_friction_ratio`` [-] (None for a lifted wheel) and ``optimal_force_in_world_N`` [N]
    (the ground's force on the wheel, world frame)."""
    best = min_required_friction(problem, result)
    wheels = [{"optimal_drive_torque_Nm": float(best.drive_torques_Nm[i]),
               "optimal_friction_ratio": best.friction_ratios[i],
               "optimal_force_in_world_N": [float(v) for v in best.forces_in_world_N[i]]}
              for i in range(problem.nw)]
    top = {"min_required_friction": best.min_required_friction,
           "binding_wheels": [w.joint for w, b in zip(problem.rover.wheels, best.binding) if b],
           "min_required_friction_note": NOTE}
    return top, wheels


NOTE = ("the smallest friction coefficient at which this motion is possible under the best wheel torques (Thueer's "
        "minimum friction requirement; each driven wheel's torque free, the couplings carrying what they must); "
        "friction_ratio and max_friction_ratio are those of the rover's own split. The optimal torques and forces "
        "are one of the choices that reach it: those of the binding wheels are determined, the others may differ")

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
multiplier. An undriven wheel (:attr:`~rover_pin.model.Wheel.driven` False: a trailer's wheel, ``free_joints``)
keeps tau_i = 0: it has no torque column, and a coupling to it keeps its multiplier.

The equations leave an affine set lambda = lambda_0 + N z. ``min_required_friction`` mu* is the smallest mu for
which some z puts every stance wheel's force inside its exact Coulomb cone, ||(tangential, lateral)|| <= mu normal.
It is quasi-convex in mu: for each mu the largest smallest cone margin over z,

    s(mu) = max_z min_i ( mu normal_i(z) - ||(tangential_i(z), lateral_i(z))|| )   (capped at the rover's weight)

is a second-order cone program (Clarabel, an interior-point conic solver), increasing in mu, and mu* is its root,
found between 0 and the rover's own split's largest friction ratio (a point the split's reactions already satisfy)
by Newton's method on s from the total contact force's ratio (:func:`total_force_ratio`), with the slope ds/dmu
the cone program's duals give, safeguarded by regula falsi in the bracket: one cone program where the guess is mu*
(a plane), else two to four (two, mostly, in a map: :data:`NEWTON_PREDICTED_RTOL`). Many poses go to Clarabel as one
block-diagonal program per step (:func:`solve_batch`); one pose is a batch of one, so a map's cell and ``analyze``
solve the same problem.

Before any cone program, Newton's method on the problem's KKT conditions with every stance wheel at its cone's
limit (:func:`_certified_minimum`) gives mu* outright where its point carries a certificate of global optimality
(every multiplier positive): every one of 5 900 rocker-bogie poses measured on rough and gentle bumps and on the
bench DEM, about half of random problems. Its KKT residual is at most :data:`CERTIFICATE_ATOL` (1e-13 of the
weight; about 1e-15 where Newton converges), and it costs a tenth of the cone programs. The other poses go to the
cone programs. The torques and forces reported are those of the maximiser at mu* (one of the optimal choices; the
wheels not at their cone's limit there could take others): ``binding_wheels`` are those at the limit.

Checks (tests/test_traction.py): on any plane the optimum puts every contact force parallel to the total one, so
mu* = sqrt(g^2 sin^2 s + a^2 + 2 a g sin s cos phi) / (g cos s) exactly (phi the heading from uphill in the
plane, a the forward acceleration [m/s^2] along it, s the slope); mu* never exceeds the split's largest ratio;
on rough ground a brute-force search over the null space finds no better choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SpecificationError

MARGIN_CAP = 1.0
"""The margin s of the inner problem is capped at this fraction of the rover's weight [-]: internal forces that
raise every normal load together (wheels squeezing a valley) would make it unbounded otherwise."""
NEWTON_PREDICTED_RTOL = 1e-11
"""Where only mu* is wanted (a map: ``solve_batch(..., maximiser=False)``), a pose also stops once the error of
Newton's step from its last point c, predicted as |s''| / (2 s') step^2 with s'' the change of the slope between its
last two points, is below this fraction of c [-], and the step itself below :data:`NEWTON_STEP_RTOL` of c (s is
smooth there; the two points at least :data:`CURVATURE_SPAN_RTOL` apart): on rough bumps most poses then need two
cone programs instead of three (6 642 against 12 809 for 3 200 rocker-bogie poses), and mu* agrees with the full
rule's (``analyze``'s) to 1.6e-9, within mu*'s own precision (:data:`RATIO_RTOL`; the tests compare a map's cells
with analyze's to 1e-7 relative, tests/test_articulated.py)."""
NEWTON_STEP_RTOL = 1e-3
"""The largest Newton step [-, of c] :data:`NEWTON_PREDICTED_RTOL` takes on its prediction."""
CURVATURE_SPAN_RTOL = 1e-6
"""The least distance [-, of c] between the two points whose slopes give the curvature: the slopes (the cone
programs' duals) carry about 1e-6 of relative noise, so closer points give no curvature."""
RATIO_RTOL = 1e-10
"""Relative width [-] at which a pose's bracket on mu* counts as closed; Newton's steps usually stop first, once
|s| < 1e-11 of the weight. mu* itself is determined to about 2e-9 (absolute; 1e-8 relative at mu* 0.2, 4e-8 at
0.015): the cone programs ask for 1e-11 of the weight, but Clarabel often ends a block of many poses at its reduced
accuracy ("almost solved"), and the margin s at one mu then varies by up to 5e-10 of the weight from one block to
another (measured on a 10 deg plane, where mu* = tan 10 deg; the full rule and a map's differ by up to 1.6e-9 over
9 600 poses of three rovers on three terrains). The tests hold maps to the closed forms at 5e-9."""


CERTIFICATE_ATOL = 1e-13
"""The largest residual [in weights] of the KKT conditions at which :func:`_certified_minimum`'s Newton ends and
certifies a pose (Newton ends at 1e-15 where it converges, quadratically, in four to six steps)."""
CERTIFICATE_ITERATIONS = 30
"""The most Newton steps :func:`_certified_minimum` takes; a pose still open after them goes to the cone programs."""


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
    joint_accelerations: np.ndarray
    """(nv,) the motion held (:func:`imposed_motion`): at rest, zero but for what the terrain's curvature imposes."""
    drive_torques_Nm: np.ndarray
    forces_in_contact_N: np.ndarray
    forces_in_world_N: np.ndarray
    friction_ratios: tuple
    binding: np.ndarray


def imposed_motion(problem, result) -> np.ndarray:
    """The joint accelerations (nv,) the rest pose's stance, the couplings and ``result``'s forward acceleration
    impose (a lifted wheel does not spin up): the motion the best torques must hold, whatever they are.

    Raises:
        MechanismError: The stance and couplings leave a joint free: no motion is imposed, and the rover has no
            rest state there."""
    from .errors import MechanismError

    kin, rover = problem.kin, problem.rover
    rows = kin.reaction_rows[np.flatnonzero(problem.settled_stance)]
    lifted = np.zeros((int((~problem.settled_stance).sum()), problem.nv))
    for row, i in enumerate(np.flatnonzero(~problem.settled_stance)):
        lifted[row, rover.wheels[i].idx_v] = 1.0
    motion = np.vstack([kin.rows[rows.ravel()], problem.couplings, lifted, kin.forward_row[None, :]])
    target = np.r_[-kin.drift[rows.ravel()], np.zeros(problem.couplings.shape[0] + lifted.shape[0]),
                   result.accel_m_s2 - kin.forward_drift]
    _, sv, vt = np.linalg.svd(motion)
    held = int(np.sum(sv > 1e-10 * max(sv[0], 1e-300)))
    if held < problem.nv:
        free = [name for name in rover.passive_joints
                if np.linalg.norm(vt[held:, rover.model.joints[rover.model.getJointId(name)].idx_v]) > 1e-9]
        raise MechanismError(free or ["chassis"], "the wheels it rests on leave the mechanism free, so no motion is "
                             "imposed and the best torques are not defined")
    return np.linalg.lstsq(motion, target, rcond=None)[0]


def _equations(problem, result, a=None):
    """(E, h, reaction columns per stance wheel (s, c), torque columns (nw,; -1 for an undriven wheel), the stance's
    indices): the dynamics E u = h over u = [lambda (c per stance wheel); mu (couplings of passive joints); tau
    (driven wheels)], for the joint accelerations ``a`` (default :func:`imposed_motion`).

    The stance is the rest pose's (``settled_stance``), not the one the rover's own split may have lifted wheels
    from: under the best torques every wheel the rover rests on can push."""
    kin, rover = problem.kin, problem.rover
    c = kin.components
    stance = np.flatnonzero(problem.settled_stance)
    rows = kin.reaction_rows[stance]  # (s, c) contact rows of the stance wheels
    passive_couplings = passive_coupling_indices(rover) if problem.couplings.shape[0] else []
    a = imposed_motion(problem, result) if a is None else a
    h = kin.mass_matrix @ a - problem._forces  # M a - Q
    blocks = [kin.rows[rows.ravel()].T]  # A^T over the stance's reactions
    if passive_couplings:
        blocks.append(problem.couplings[passive_couplings].T)
    driven = np.flatnonzero(rover.driven)
    blocks.append(problem.selection[:, driven])  # a forward drive torque per driven wheel (axis signs included)
    E = np.hstack(blocks)
    n_lambda = rows.size
    reaction_cols = np.arange(n_lambda).reshape(len(stance), c)
    torque_cols = np.full(problem.nw, -1)  # an undriven wheel has no torque column (it rolls free: tau_i = 0)
    torque_cols[driven] = np.arange(E.shape[1] - driven.size, E.shape[1])
    return E, h, reaction_cols, torque_cols, stance


def passive_coupling_indices(rover) -> list[int]:
    """The couplings (indices into ``rover.couplings``) that keep their multiplier under the best torques: those
    of passive joints (a differential) and of undriven wheels, not those between driven wheels, whose drives carry
    any torque the coupling could."""
    wheel_v = {w.idx_v for w in rover.wheels if w.driven}
    return [k for k, cp in enumerate(rover.couplings)
            if not (cp.idx_v_follower in wheel_v and cp.idx_v_leader in wheel_v)]


def min_required_friction(problem, result) -> Traction:
    """Thueer's minimum friction requirement at ``result``'s state (the module docstring).

    Args:
        problem: The :class:`~rover_pin.observative.ObservativeProblem` that gave ``result`` (its stance, KKT terms).
        result: Its :class:`~rover_pin.observative.ObservativeResult` (the motion: joint accelerations).

    Raises:
        SpecificationError: The dynamics have no solution with free wheel torques (the motion needs a force no
            wheel and no coupling can supply).
    """
    motion = imposed_motion(problem, result)
    E, h, reaction_cols, torque_cols, stance = _equations(problem, result, motion)
    if stance.size == 0:
        raise SpecificationError(math.inf, "no wheel touches the ground")
    weight_N = problem.total_mass_kg * 9.81
    split_ratio = max((w.friction_ratio for w in result.wheels if w.in_contact), default=0.0)
    guess = total_force_ratio(np.asarray([w.force_in_world_N for w in result.wheels]),
                              problem.kin.frames_in_world[:, :, -1], problem.settled_stance)
    mu, u, ok = solve_batch(E[None], h[None], reaction_cols, np.array([weight_N]), np.array([split_ratio]),
                            np.array([guess]))
    if not ok[0]:
        raise SpecificationError(math.inf, "no wheel torques and reactions give this motion: it needs a force that "
                                 "neither the ground nor a drive can supply")
    mu_star, u = float(mu[0]), u[0]
    lam = u[reaction_cols]
    nw, kin = problem.nw, problem.kin
    c = lam.shape[1]
    forces = np.zeros((nw, c))
    forces[stance] = lam
    ratios = [None] * nw
    for j, i in enumerate(stance):
        normal = lam[j, -1]
        ratios[i] = float(np.linalg.norm(lam[j, :-1]) / normal) if normal > 0 else math.inf
    axis_signs = np.array([w.axis_sign for w in problem.rover.wheels], dtype=float)
    torques = np.where(torque_cols >= 0, axis_signs * u[np.maximum(torque_cols, 0)], 0.0)
    torques[~problem.settled_stance] = 0.0
    world = (kin.frames_in_world @ forces[:, :, None])[:, :, 0]
    binding = np.zeros(nw, bool)
    for i in stance:
        binding[i] = ratios[i] is not None and ratios[i] >= mu_star * (1.0 - 1e-6) - 1e-12 and mu_star > 0.0
    for array in (motion, torques, forces, world, binding):
        array.setflags(write=False)
    return Traction(mu_star, motion, torques, forces, world, tuple(ratios), binding)


def total_force_ratio(forces_in_world_N, normals_in_world, stance):
    """|F_t| / F_n of the total contact force about the stance's mean contact normal [-] (arrays (..., nw, 3),
    (..., nw, 3), (..., nw)): mu* on a plane exactly, a guess elsewhere (NaN where the total pushes no normal)."""
    on = np.asarray(stance, bool)[..., None]
    total = np.sum(np.where(on, forces_in_world_N, 0.0), axis=-2)
    mean = np.sum(np.where(on, normals_in_world, 0.0), axis=-2)
    mean = mean / np.linalg.norm(mean, axis=-1, keepdims=True)
    normal = np.sum(total * mean, axis=-1)
    tangential = np.linalg.norm(total - normal[..., None] * mean, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(normal > 0, tangential / np.where(normal > 0, normal, 1.0), np.nan)


def solve_batch(E, h, reaction_cols, weight_N, upper, estimate=None, maximiser=True
                ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """mu* of many poses that share one layout of unknowns: (mu* (P,), the optimum's unknowns u (P, m), solvable
    (P,) bool). Where a pose's dynamics have no solution, its mu* is NaN and ``solvable`` False.

    Args:
        E: (P, nv, m) the dynamics' matrices. h: (P, nv) their right-hand sides (:func:`_equations`).
        reaction_cols: (s, c) the columns of u that are each stance wheel's reaction (tangential (, lateral),
            normal), the same for every pose.
        weight_N: (P,) the rover's weight [N] (the scale of the forces). upper: (P,) a friction coefficient at
            which each pose is known to be feasible (the split's largest ratio), or inf / NaN where none is known.
        estimate: (P,) a guess of mu* to start from (:func:`total_force_ratio`: exact on a plane, close on gentle
            ground), or None to start from ``upper``.
        maximiser: False where only mu* is wanted (a map): u is then None, and a pose may stop one cone program
            earlier, on Newton's predicted error (:data:`NEWTON_PREDICTED_RTOL`), since no optimum's forces are
            needed at mu* itself.

    Each pose's affine set u = u0 + N z (its null space from an SVD) and the margin problem s(mu) of the module
    docstring; the poses' margin problems go to Clarabel as one block-diagonal cone program per step, and mu* is
    each pose's root of s (:func:`_minimum_friction`), all poses in step."""
    E, h = np.asarray(E, float), np.asarray(h, float)
    count, _, m = E.shape
    weight_N = np.asarray(weight_N, float)
    u0, rank, vt = _affine_sets(E, h)
    solvable = np.linalg.norm(np.einsum("pij,pj->pi", E, u0) - h, axis=1) <= 1e-7 * np.maximum(
        np.linalg.norm(h, axis=1), weight_N)
    mu_star = np.full(count, np.nan)
    u_best = np.full((count, m), np.nan)
    for r in np.unique(rank):  # poses of one rank share the null space's dimension
        group = np.flatnonzero((rank == r) & solvable)
        if not group.size:
            continue
        null = np.transpose(vt[group, r:, :], (0, 2, 1))  # (g, m, k)
        lam0 = u0[group][:, reaction_cols] / weight_N[group, None, None]  # (g, s, c), in weights
        lamN = null[:, reaction_cols, :]  # (g, s, c, k): per weight of z
        mu, z = _minimum_friction(lam0, lamN, np.asarray(upper, float)[group],
                                  None if estimate is None else np.asarray(estimate, float)[group], maximiser)
        mu_star[group] = mu
        if maximiser:
            u_best[group] = u0[group] + np.einsum("pmk,pk->pm", null, z) * weight_N[group, None]
    return mu_star, u_best if maximiser else None, solvable


def _affine_sets(E, h):
    """Each pose's least-squares solution u0 (P, m) of E u = h, the rank of E (P,) and an orthonormal basis (P, m, m)
    whose rows beyond the rank span E's null space (the rows before it, its row space).

    By a QR factorisation of E^T (E^T = Q R; four times cheaper than an SVD) where E has full row rank with room to
    spare (every |R_ii| above 1e-8 of the largest: R is then far from singular, the SVD's rank 1e-10 is met):
    u0 = Q_1 R_1^-T h, the minimum-norm solution, and the basis Q^T; by the SVD elsewhere (a rank to judge)."""
    count, n, m = E.shape
    u0, rank, basis = np.zeros((count, m)), np.full(count, n), np.zeros((count, m, m))
    regular = np.zeros(count, bool)
    if n <= m:
        q, r = np.linalg.qr(np.transpose(E, (0, 2, 1)), mode="complete")  # (P, m, m), (P, m, n)
        diagonal = np.abs(np.diagonal(r[:, :n, :], axis1=1, axis2=2))
        regular = diagonal.min(axis=1) > 1e-8 * np.maximum(diagonal.max(axis=1), 1e-300)
        if regular.any():
            r1 = r[regular][:, :n, :]
            y = np.linalg.solve(np.transpose(r1, (0, 2, 1)), h[regular][:, :, None])  # R_1^T y = h
            u0[regular] = (q[regular][:, :, :n] @ y)[:, :, 0]
            basis[regular] = np.transpose(q[regular], (0, 2, 1))
    rest = np.flatnonzero(~regular)
    if rest.size:
        left, sv, vt = np.linalg.svd(E[rest])
        rank[rest] = np.sum(sv > 1e-10 * np.maximum(sv[:, :1], 1e-300), axis=1)
        inverse = np.where(np.arange(sv.shape[1])[None] < rank[rest][:, None], 1.0 / np.where(sv > 0, sv, 1.0), 0.0)
        u0[rest] = np.einsum("pji,pj->pi", vt[:, :sv.shape[1], :], inverse * np.einsum("pij,pi->pj", left, h[rest]))
        basis[rest] = vt
    return u0, rank, basis


def _minimum_friction(lam0, lamN, upper, estimate=None, maximiser=True):
    """mu* and the maximiser z (in weights) for poses of one layout: lam0 (P, s, c), lamN (P, s, c, k).
    ``maximiser`` False: mu* only (:func:`solve_batch`), z that of the last cone program solved.

    ``upper`` is a friction known feasible (the split's ratio). Where it is tiny or unknown, s(0) is solved first
    (mu* = 0 where s(0) >= 0: every force can be normal to the ground); elsewhere the search starts at ``upper``
    with Newton's steps, and falls back on bisection (regula falsi once the low end's margin is known)."""
    count = lam0.shape[0]
    mu, z_best = np.full(count, np.nan), np.full((count, lamN.shape[-1]), np.nan)
    known = np.isfinite(upper) & (upper > 1e-9)
    lo, f_lo = np.zeros(count), np.full(count, np.nan)
    doubtful = np.flatnonzero(~known)
    if doubtful.size:
        zero, z_zero, _ = _margins(lam0[doubtful], lamN[doubtful], np.zeros(doubtful.size))
        done = zero >= -1e-12  # no friction needed: every wheel's force can be normal to the ground
        mu[doubtful[done]], z_best[doubtful[done]] = 0.0, z_zero[done]
        f_lo[doubtful] = zero
    todo = np.flatnonzero(np.isnan(mu))
    if not todo.size:
        return mu, z_best
    lo, f_lo = lo[todo], f_lo[todo]
    hi = np.where(known[todo], upper[todo], 1.0)
    start = hi.copy()
    if estimate is not None:  # start from the guess where it lies inside the bracket
        guess = estimate[todo]
        start = np.where(np.isfinite(guess) & (guess > lo) & (guess < hi), guess, hi)
    certain, mu_certain, z_certain = _certified_minimum(lam0[todo], lamN[todo], hi)
    mu[todo[certain]], z_best[todo[certain]] = mu_certain[certain], z_certain[certain]
    if certain.all():
        return mu, z_best
    todo, lo, f_lo, hi, start = (v[~certain] for v in (todo, lo, f_lo, hi, start))
    programs = _MarginPrograms(lam0[todo], lamN[todo])  # one program for the poses' steps, updated as mu moves
    f_start, z_start, slope_start = programs.solve(np.arange(todo.size), start)
    feasible = f_start >= 0.0
    lo = np.where(feasible, lo, start)
    f_lo = np.where(feasible, f_lo, f_start)
    f_hi = np.where(feasible, f_start, np.nan)  # the split's ratio is feasible; its margin is not yet known
    z_hi = np.where(feasible[:, None], z_start, np.nan)
    hi = np.where(feasible, start, hi)
    slope_hi = np.where(feasible, slope_start, np.nan)
    for _ in range(40):  # grow the bracket where no feasible friction was known
        short = np.flatnonzero(~known[todo] & ~(f_hi >= 0.0))
        if not short.size:
            break
        hi[short] = np.where(np.isnan(f_hi[short]), hi[short], 2.0 * hi[short])
        f_hi[short], z_hi[short], slope_hi[short] = programs.solve(short, hi[short])
    # Newton on s from the last point (s is smooth near mu*, nearly linear: two or three steps), kept inside the
    # bracket, else regula falsi (bisection while the low end's margin is unknown); a pose is done once |s| < 1e-11
    # of the weight (mu* is then within 1e-11 / slope of the point, corrected by that Newton step) or its bracket
    # has closed. The maximiser is the last point's (inside every cone to 1e-11 of the weight)
    last, f_last, slope_last, z_last = start.copy(), f_start.copy(), slope_start.copy(), z_start.copy()
    found = np.full(todo.size, np.nan)
    at_start = (np.abs(f_start) < 1e-11) & (slope_start > 0)  # the guess was mu* (a plane): no Newton step
    found[at_start] = start[at_start] - f_start[at_start] / slope_start[at_start]
    for _ in range(100):
        open_ = np.flatnonzero(np.isnan(found))
        if not open_.size:
            break
        a, b, fa, fb = lo[open_], hi[open_], f_lo[open_], f_hi[open_]
        usable = np.isfinite(fa) & np.isfinite(fb) & (fb != fa)
        falsi = np.where(usable, b - fb * (b - a) / np.where(usable, fb - fa, 1.0), 0.5 * (a + b))
        good = slope_last[open_] > 0
        newton = last[open_] - f_last[open_] / np.where(good, slope_last[open_], 1.0)
        c = np.where(good & (newton > a) & (newton < b), newton, falsi)
        c = np.where((c > a) & (c < b), c, 0.5 * (a + b))
        fc, zc, slope_c = programs.solve(open_, c)
        settled = np.zeros(open_.size, bool)
        if not maximiser:  # Newton's error from c, predicted by the curvature between the last two points
            with np.errstate(divide="ignore", invalid="ignore"):
                step = fc / slope_c
                curvature = (slope_c - slope_last[open_]) / (c - last[open_])
                predicted = 0.5 * np.abs(curvature / slope_c) * step**2
            settled = ((slope_c > 0) & (slope_last[open_] > 0) & np.isfinite(predicted)
                       & (predicted <= NEWTON_PREDICTED_RTOL * c) & (np.abs(step) <= NEWTON_STEP_RTOL * c)
                       & (np.abs(c - last[open_]) >= CURVATURE_SPAN_RTOL * c))
        below = fc < 0.0
        lo[open_] = np.where(below, c, a)
        f_lo[open_] = np.where(below, fc, fa)
        hi[open_] = np.where(below, b, c)
        f_hi[open_] = np.where(below, fb, fc)
        z_hi[open_] = np.where(below[:, None], z_hi[open_], zc)
        last[open_], f_last[open_], slope_last[open_], z_last[open_] = c, fc, slope_c, zc
        close = ((np.abs(fc) < 1e-11) & (slope_c > 0)) | settled
        found[open_[close]] = c[close] - fc[close] / slope_c[close]
        closed = ~close & (hi[open_] - lo[open_] <= RATIO_RTOL * np.maximum(hi[open_], 1e-12))
        found[open_[closed]] = hi[open_[closed]]
        z_last[open_[closed]] = z_hi[open_[closed]]
    unknown = np.flatnonzero(np.isnan(z_last).any(axis=1) | np.isnan(found))  # ended on an end never solved
    if unknown.size:
        _, z_last[unknown], _ = programs.solve(unknown, hi[unknown])
    hi = np.where(np.isnan(found), hi, np.maximum(found, lo))
    mu[todo] = hi
    z_best[todo] = z_last
    return mu, z_best


def _certified_minimum(lam0, lamN, upper):
    """mu* and its maximiser z (in weights) for poses of one layout (as :func:`_minimum_friction`), where every
    stance wheel is at its cone's limit at the optimum: (certified (P,) bool, mu* (P,), z (P, k)); the poses not
    certified are left to the cone programs.

    mu* minimises mu subject to g_i(z, mu) = ||t_i(z)|| - mu n_i(z) <= 0 for every stance wheel i (t_i its
    tangential (and lateral) reaction, n_i its normal one, both affine in z). Newton's method solves that
    problem's KKT conditions with every wheel binding,

        sum_i y_i grad_z g_i = 0,   sum_i y_i n_i = 1,   g_i = 0 (every i),

    in (z, mu, y), from the z that minimises sum_i ||t_i||^2 / n_i (its ratios are all equal on a plane: there it
    is the optimum). A pose is certified where Newton ends with every residual below :data:`CERTIFICATE_ATOL`,
    every multiplier y_i > 0, every normal n_i > 0, mu* > 0 and at most ``upper``, and where no z unloads every
    wheel at once. Such a point is the global optimum (the problem is not convex, so the certificate is needed):
    phi(z) = sum_i y_i (mu* n_i(z) - t_i(z^*) . t_i(z) / ||t_i(z^*)||) is affine in z with zero gradient, so it is 0
    everywhere (its value at z^*). A z feasible at mu' < mu* makes each term at least (mu* - mu') n_i(z) >= 0, so
    every n_i(z), hence every t_i(z), would be 0: a z that unloads every wheel, which there is not. The optimum is
    also the only one: every optimal z puts each wheel's force on the ray of z^*'s.

    Clarabel's interior point leaves mu* to about 2e-9 (:data:`RATIO_RTOL`); a certified pose's mu* is exact to
    Newton's residual (at most :data:`CERTIFICATE_ATOL`, about 1e-15 of the weight where it converges), and it
    costs about a tenth of the cone programs (tools/bench_map.py).
    """
    count, s, c, k = lamN.shape
    certified = np.zeros(count, bool)
    mu, z = np.full(count, np.nan), np.zeros((count, k))
    if c < 3 or count == 0:  # a planar rover's cones are |t| <= mu n: no curvature, left to the cone programs
        return certified, mu, z
    a_t, a_n = lam0[:, :, :-1], lam0[:, :, -1]
    B_t, b_n = lamN[:, :, :-1, :], lamN[:, :, -1, :]  # (P, s, c-1, k), (P, s, k)
    Bt_flat = B_t.reshape(count, s * (c - 1), k)
    BtB = np.einsum("psjk,psjl->pskl", B_t, B_t).reshape(count, s, k * k)
    Bta = np.einsum("psjk,psj->psk", B_t, a_t)
    bnb = (b_n[:, :, :, None] * b_n[:, :, None, :]).reshape(count, s, k * k)

    def reactions(idx, z):  # (t (P, s, c-1), n (P, s)) at z
        t = a_t[idx] + (Bt_flat[idx] @ z[:, :, None]).reshape(idx.size, s, c - 1)
        return t, a_n[idx] + (b_n[idx] @ z[:, :, None])[:, :, 0]

    everyone = np.arange(count)
    try:
        # the start: the least squares of sum_i (||t_i||^2 + 1e-3 (n_i - n_i')^2) / n_i', reweighted twice
        floor = 1e-3 / s
        nbar = np.maximum(a_n, floor)
        for _ in range(3):
            w = 1.0 / nbar
            H = (w[:, None, :] @ (BtB + 1e-3 * bnb)).reshape(count, k, k)
            g = (w[:, None, :] @ Bta)[:, 0] + 1e-3 * ((w * (a_n - nbar))[:, None, :] @ b_n)[:, 0]
            z = -np.linalg.solve(H, g[:, :, None])[:, :, 0]
            nbar = np.maximum(reactions(everyone, z)[1], floor)
        t, n = reactions(everyone, z)
        with np.errstate(divide="ignore", invalid="ignore"):
            tn = np.linalg.norm(t, axis=-1)
            mu = np.max(tn / n, axis=1)
            U = ((t / tn[..., None])[:, :, None, :] @ B_t)[:, :, 0, :]  # B_t^T t_hat (P, s, k)
            A = np.concatenate([np.transpose(U - mu[:, None, None] * b_n, (0, 2, 1)), n[:, None, :]], axis=1)
            y = np.linalg.solve(np.transpose(A, (0, 2, 1)) @ A + 1e-14 * np.eye(s), A[:, -1, :, None])[:, :, 0]
        m = k + 1 + s
        open_ = np.flatnonzero(np.isfinite(mu) & np.isfinite(y).all(axis=1) & (n.min(axis=1) > 0))
        residual = np.full(count, np.inf)
        for _ in range(CERTIFICATE_ITERATIONS):
            if not open_.size:
                break
            zo, muo, yo = z[open_], mu[open_], y[open_]
            t, n = reactions(open_, zo)
            tn = np.linalg.norm(t, axis=-1)
            U = ((t / tn[..., None])[:, :, None, :] @ B_t[open_])[:, :, 0, :]
            G = U - muo[:, None, None] * b_n[open_]  # grad_z g_i (P, s, k)
            R = np.concatenate([(yo[:, None, :] @ G)[:, 0], (1.0 - np.sum(yo * n, axis=1))[:, None],
                                tn - muo[:, None] * n], axis=1)
            residual[open_] = np.abs(R).max(axis=1)
            going = (residual[open_] > CERTIFICATE_ATOL) & (n.min(axis=1) > 0) & (tn.min(axis=1) > 0)
            if not going.any():
                break
            open_, zo, muo, yo, n, tn, U, G, R = (v[going] for v in (open_, zo, muo, yo, n, tn, U, G, R))
            w = yo / tn
            J = np.zeros((open_.size, m, m))
            J[:, :k, :k] = (w[:, None, :] @ BtB[open_]).reshape(-1, k, k) - np.transpose(U, (0, 2, 1)) @ (
                w[:, :, None] * U)  # sum_i y_i B_t^T (I - t_hat t_hat^T) B_t / ||t_i||
            J[:, :k, k] = J[:, k, :k] = -(yo[:, None, :] @ b_n[open_])[:, 0]
            J[:, :k, k + 1:] = np.transpose(G, (0, 2, 1))
            J[:, k + 1:, :k] = G
            J[:, k, k + 1:] = J[:, k + 1:, k] = -n
            step = np.linalg.solve(J, -R[:, :, None])[:, :, 0]
            z[open_], mu[open_], y[open_] = zo + step[:, :k], muo + step[:, k], yo + step[:, k + 1:]
        # no z unloads every wheel: the least squares of lambda(z) = 0 leaves a residual (the weight, in weights)
        flat = lamN.reshape(count, s * c, k)
        normal = np.transpose(flat, (0, 2, 1)) @ flat
        unload = -np.linalg.solve(normal + 1e-12 * np.eye(k), (np.transpose(flat, (0, 2, 1))
                                                              @ lam0.reshape(count, s * c, 1)))
        unloaded = np.linalg.norm(lam0.reshape(count, s * c) + (flat @ unload)[:, :, 0], axis=1)
    except np.linalg.LinAlgError:  # a singular system somewhere in the batch: every pose to the cone programs
        return np.zeros(count, bool), np.full(count, np.nan), np.zeros((count, k))
    t, n = reactions(everyone, z)
    with np.errstate(invalid="ignore"):
        certified = ((residual <= CERTIFICATE_ATOL) & (n.min(axis=1) > 0) & (mu > 1e-9)
                     & (mu <= np.where(np.isfinite(upper), upper, np.inf) * (1.0 + 1e-9))
                     & (y.min(axis=1) > 1e-9 * np.abs(y).max(axis=1)) & (unloaded > 1e-3))
    return certified, mu, z


def _margins(lam0, lamN, mu):
    """(s(mu), its maximiser z, ds/dmu) per pose (the module docstring's margin problem, in weights), all poses in one
    block-diagonal cone program (:class:`_MarginPrograms`, used once)."""
    return _MarginPrograms(lam0, lamN).solve(np.arange(lam0.shape[0]), mu)


class _MarginPrograms:
    """The margin problems of a set of poses at varying mu, as one block-diagonal cone program: pose p's variables
    (z_p, sigma_p), its cones (mu n_i - sigma, t_i) per wheel and sigma <= :data:`MARGIN_CAP`; maximising the sum of
    the sigmas maximises each.

    Clarabel's solver is kept between calls: where at least half of the poses are asked again, only mu's entries of
    the program change (``DefaultSolver.update``), which skips its setup (a third of a solve: equilibration, the KKT
    matrix's ordering and symbolic factorisation; the same margins to 4e-13 of the weight). Fewer poses are solved
    in a program of their own."""

    def __init__(self, lam0, lamN):
        self.lam0, self.lamN = lam0, lamN
        self.solver, self.mu = None, None

    def _data(self, lam0, lamN, mu):
        count, s, c, k = lamN.shape
        n_var, n_row = k + 1, s * c + 1
        blocks = np.zeros((count, n_row, n_var))  # A_p, with b_p - A_p x_p the cones' slacks
        b = np.zeros((count, n_row))
        rows = np.arange(s) * c
        blocks[:, rows, :k] = -mu[:, None, None] * lamN[:, :, -1, :]
        blocks[:, rows, k] = 1.0
        b[:, rows] = mu[:, None] * lam0[:, :, -1]
        for j in range(c - 1):
            blocks[:, rows + 1 + j, :k] = -lamN[:, :, j, :]
            b[:, rows + 1 + j] = lam0[:, :, j]
        blocks[:, -1, k] = 1.0
        b[:, -1] = MARGIN_CAP
        return _BlockDiagonal(blocks), b.ravel()

    @staticmethod
    def _settings(updatable: bool):
        import clarabel

        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-11
        # iterative refinement off: a third faster, the same margins to 6e-13 of the weight and slopes to 1e-10 on
        # 2 048 rough-bump poses, within the 5e-10 the blocks' reduced accuracy leaves anyway (RATIO_RTOL)
        settings.iterative_refinement_enable = False
        settings.presolve_enable = not updatable  # Clarabel updates no presolved program
        return settings

    def _new_solver(self, lam0, lamN, mu, updatable):
        import clarabel

        count, s, c, k = lamN.shape
        A, b = self._data(lam0, lamN, mu)
        q = np.zeros((count, k + 1))
        q[:, k] = -1.0
        cones = ([clarabel.SecondOrderConeT(c)] * s + [clarabel.NonnegativeConeT(1)]) * count
        return clarabel.DefaultSolver(_BlockDiagonal(np.zeros((count, k + 1, k + 1)), empty=True), q.ravel(), A, b,
                                      cones, self._settings(updatable))

    def solve(self, idx, mu):
        """(s(mu), its maximiser z, ds/dmu) of the poses ``idx`` (indices into the set) at ``mu`` (idx.size,)."""
        count = self.lam0.shape[0]
        if 2 * idx.size >= count and count > 1:  # the whole set's program, updated where it exists
            full = np.array(self.mu if self.mu is not None else np.zeros(count))
            full[idx] = mu
            if self.solver is None:
                self.solver = self._new_solver(self.lam0, self.lamN, full, True)
            else:
                A, b = self._data(self.lam0, self.lamN, full)
                self.solver.update(A=A.data, b=b)
            self.mu = full
            x, duals = self._solution(self.solver.solve(), count)
            return self._results(self.lam0[idx], self.lamN[idx], x[idx], duals[idx])
        lam0, lamN = self.lam0[idx], self.lamN[idx]
        x, duals = self._solution(self._new_solver(lam0, lamN, mu, False).solve(), idx.size)
        return self._results(lam0, lamN, x, duals)

    def _solution(self, solution, count):
        n_var = self.lamN.shape[-1] + 1
        return (np.asarray(solution.x, dtype=float).reshape(count, n_var),
                np.asarray(solution.z, dtype=float).reshape(count, -1))

    @staticmethod
    def _results(lam0, lamN, x, duals):
        k, c = lamN.shape[-1], lamN.shape[2]
        rows = np.arange(lamN.shape[1]) * c
        # ds/dmu by the envelope theorem: mu enters the first slack of each wheel's cone, mu n_i(z) - sigma, so
        # ds/dmu = sum_i y_i0 n_i(z), with y Clarabel's duals of the cones (checked against differences in the tests)
        normals = lam0[:, :, -1] + np.einsum("psk,pk->ps", lamN[:, :, -1, :], x[:, :k])
        slope = np.sum(duals[:, rows] * normals, axis=1)
        return x[:, k], x[:, :k], slope


class _BlockDiagonal:
    """A block-diagonal matrix of P dense blocks (P, rows, cols) in compressed sparse columns, as Clarabel reads
    scipy's ``csc_matrix`` (the attributes it uses): the poses' blocks never touch, and importing scipy.sparse
    would cost analyze 80 ms. ``empty``: no entries (a zero matrix of that shape)."""

    has_canonical_format = True
    has_sorted_indices = True
    format = "csc"

    def __init__(self, blocks: np.ndarray, empty: bool = False):
        count, n_row, n_col = blocks.shape
        self.shape = (count * n_row, count * n_col)
        if empty:
            self.indptr = np.zeros(count * n_col + 1, np.int64)
            self.indices = np.zeros(0, np.int64)
            self.data = np.zeros(0)
        else:  # every entry of every block, explicit zeros included (one fixed pattern)
            self.indptr = (np.arange(count * n_col + 1) * n_row).astype(np.int64)
            self.indices = (np.arange(count)[:, None, None] * n_row
                            + np.arange(n_row)[None, None, :] + np.zeros((1, n_col, 1), np.int64)).ravel()
            self.data = np.ascontiguousarray(np.transpose(blocks, (0, 2, 1))).ravel().astype(float)
        self.nnz = int(self.data.size)


def traction_fields(problem, result) -> tuple[dict, list[dict]]:
    """The ``analyze --json`` fields of :func:`min_required_friction`: (top-level fields, one dict per wheel); all
    None, with the reason in the note, for a mechanism its stance leaves free (``analyze --allow-moving``).

    Top level: ``min_required_friction`` [-], ``binding_wheels`` (the wheels at their cone's limit at the optimum),
    ``min_required_friction_note``. Per wheel: ``optimal_drive_torque_Nm`` [N·m] about its URDF axis (at rest: the
    holding torque), ``optimal_friction_ratio`` [-] (None for a lifted wheel) and ``optimal_force_in_world_N`` [N]
    (the ground's force on the wheel, world frame)."""
    from .errors import MechanismError

    try:
        best = min_required_friction(problem, result)
    except MechanismError as e:  # a mechanism that moves (allow_moving): the best torques are not defined
        return ({"min_required_friction": None, "binding_wheels": [],
                 "min_required_friction_note": f"not determined: {e}"},
                [{"optimal_drive_torque_Nm": None, "optimal_friction_ratio": None, "optimal_force_in_world_N": None}
                 for _ in range(problem.nw)])
    wheels = [{"optimal_drive_torque_Nm": float(best.drive_torques_Nm[i]),
               "optimal_friction_ratio": best.friction_ratios[i],
               "optimal_force_in_world_N": [float(v) for v in best.forces_in_world_N[i]]}
              for i in range(problem.nw)]
    top = {"min_required_friction": best.min_required_friction,
           "binding_wheels": [w.joint for w, b in zip(problem.rover.wheels, best.binding) if b],
           "min_required_friction_note": NOTE}
    if getattr(problem, "joint_stops", ()):  # a joint on its stop: the stop must still push under the optimum
        from .observative import _pushes

        points = np.array([w.contact_point_in_world_m for w in result.wheels])
        torques = problem.stop_torques_Nm(best.forces_in_world_N, points, best.drive_torques_Nm, result)
        top["optimal_stop_torques_Nm"] = {stop["joint"]: float(t) for stop, t in zip(problem.joint_stops, torques)}
        pulled = [stop["joint"] for stop, t in zip(problem.joint_stops, torques)
                  if not _pushes(stop, t, problem.total_mass_kg)]
        if pulled:
            top["min_required_friction_note"] = (
                f"a lower bound: the optimum's forces would need the stop of {', '.join(pulled)} to pull (the cone "
                "program leaves the stops' torques free); " + NOTE)
    return top, wheels


NOTE = ("the smallest friction coefficient at which this motion is possible under the best wheel torques (Thueer's "
        "minimum friction requirement; each driven wheel's torque free, the couplings carrying what they must); "
        "friction_ratio and max_friction_ratio are those of the rover's own split. The optimal torques and forces "
        "are one of the choices that reach it: those of the binding wheels are determined, the others may differ")

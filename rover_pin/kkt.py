"""The KKT solve shared by the planar and the 3-D observative analyses, with the determinacy analysis.

The system ``K x = r`` (dynamics, contact, coupling rows; see :mod:`rover_pin.observative`) may be rank deficient:
coupled wheels, left/right pairs on one contact line in the plane, four wheels on one rigid chassis in 3-D. Among
its solutions, this module returns

* without weights, the minimum-norm solution (the planar analysis, as the paper's model has it);
* with ``weights`` (one per unknown, 0 for unknowns that do not count), the solution that minimises
  ``sum_k weights_k x_k^2`` along the null space, then the norm of what is left. With weights 1/k_i on the reaction
  components of wheel i this is the elastic-energy minimum of contacts of stiffness k_i, equal and isotropic by
  default: the **equal-stiffness** resolution of the 3-D analysis.

Either way the solution is a fixed linear map of the right-hand side, ``x = P r``, computed once per state (one
SVD), so that any number of right-hand sides (splits, torques, gravity directions) costs one matrix product. A
combination ``c · x`` is *determinate* when it is the same in every solution: ``c`` is orthogonal to the null space.
"""

from __future__ import annotations

import math

import numpy as np

RANK_TOLERANCE = 1e-10
"""Singular values below this fraction of the largest count as zero [-]."""
DETERMINACY_TOLERANCE = 1e-7
"""A combination is determinate when its projection on the null space is below this fraction of its norm [-]."""


class KKT:
    """One factorisation of K, and the linear map to the chosen solution.

    Args:
        K: (n, n) matrix.
        weights: Optional (n,) non-negative weights of the resolution (see the module docstring).
        inputs: The problem's inputs, for the message of a matrix that cannot be solved ("x_m = 1e+05, ...").

    Attributes:
        solution_map: P, (n, n): x = P r.
        null_space: (n, k) orthonormal basis of the directions that change no equation.
    """

    def __init__(self, K: np.ndarray, weights=None, inputs: str = ""):
        from .errors import SpecificationError

        self.K = K
        given = f" ({inputs})" if inputs else ""
        if not np.all(np.isfinite(K)):
            raise SpecificationError(math.nan, f"the KKT matrix has non-finite entries: an input{given} or the "
                                     "rover's geometry is beyond the range the model can represent")
        try:
            U, sv, Vt = np.linalg.svd(K)
        except np.linalg.LinAlgError as e:
            raise SpecificationError(math.nan, f"the KKT matrix cannot be factored ({e}): an input{given} or the "
                                     "rover's geometry is beyond the range the model can represent") from None
        pinv, keep = _solution_maps(U[None], sv[None], Vt[None], weights)
        pinv, keep = pinv[0], keep[0]
        self.null_space = Vt[~keep].T
        self.solution_map = pinv

    @property
    def rank_deficiency(self) -> int:
        return int(self.null_space.shape[1])

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """x = P r for one right-hand side (n,) or many (n, m)."""
        return self.solution_map @ rhs

    def error(self, x: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """K x - r: nonzero only where the equations contradict each other."""
        return self.K @ x - rhs

    def determinate(self, combination: np.ndarray) -> bool:
        """Whether ``combination · x`` is the same in every solution."""
        if not self.null_space.shape[1]:
            return True
        norm = np.linalg.norm(combination)
        return bool(np.linalg.norm(combination @ self.null_space) <= DETERMINACY_TOLERANCE * max(norm, 1e-300))


def solution_maps(K: np.ndarray, weights=None) -> np.ndarray:
    """:class:`KKT`'s solution map P of each matrix of a stack K (N, n, n), in one batched SVD (no determinacy
    analysis, no checks: the caller's matrices are finite)."""
    U, sv, Vt = np.linalg.svd(K)
    return _solution_maps(U, sv, Vt, weights)[0]


def solve_stack(K: np.ndarray, rhs: np.ndarray, weights=None) -> np.ndarray:
    """x (N, n, k) = P rhs for a stack K (N, n, n) and right-hand sides rhs (N, n, k): :func:`solution_maps`'
    solutions without forming P (its n x n products cost five times the SVD's own time at n = 35, k = 7)."""
    U, sv, Vt = np.linalg.svd(K)
    keep, inverse = _kept(sv)
    x = np.transpose(Vt, (0, 2, 1)) @ (inverse[:, :, None] * (np.transpose(U, (0, 2, 1)) @ rhs))
    return x if weights is None else _weighted_minimum(x, Vt, keep, weights)


def _kept(sv):
    """(kept (N, n) bool, the kept singular values' inverses, 0 elsewhere): the rank rule of the module docstring."""
    keep = sv > RANK_TOLERANCE * sv[:, :1]
    return keep, np.where(keep, 1.0 / np.where(keep, sv, 1.0), 0.0)


def _weighted_minimum(x, Vt, keep, weights):
    """x (N, n, k), each column moved along its matrix's null space (the right singular vectors of the dropped
    values) to the weighted minimum of ||W^(1/2) x||, in place (the matrices grouped by their rank deficiency):
    x_p + N y with y = -(W^(1/2) N)^+ W^(1/2) x_p."""
    root = np.sqrt(np.asarray(weights, dtype=float))
    deficiency = (~keep).sum(axis=1)
    for k in np.unique(deficiency):
        if k == 0:
            continue
        members = np.flatnonzero(deficiency == k)
        null = np.transpose(Vt[members][:, -k:, :], (0, 2, 1))  # (m, n, k): the smallest singular values' vectors
        x[members] -= null @ (np.linalg.pinv(root[None, :, None] * null, rcond=1e-10) @ (root[None, :, None] *
                                                                                         x[members]))
    return x


def _solution_maps(U, sv, Vt, weights):
    """(P (N, n, n), kept singular values (N, n)) from the SVDs of a stack (module docstring): the minimum-norm
    map, then, with ``weights``, the weighted minimum along each matrix's null space (:func:`_weighted_minimum`
    of its columns)."""
    keep, inverse = _kept(sv)
    pinv = (np.transpose(Vt, (0, 2, 1)) * inverse[:, None, :]) @ np.transpose(U, (0, 2, 1))
    if weights is not None:
        _weighted_minimum(pinv, Vt, keep, weights)
    return pinv, keep


def assemble(mass_matrix, rows, couplings, generalized_force, drift, selection, lifted=None):
    """The KKT matrix and right-hand sides of an observative problem (see :mod:`rover_pin.observative`), for one
    state or a stack of them (leading dimensions on ``mass_matrix``, ``rows``, ``generalized_force`` and ``drift``;
    ``couplings`` and ``selection`` are shared).

    Unknowns x = [a (nv); lambda (rows); mu (couplings)]. Equations:
    ``M a - A^T lambda - C^T mu = Q + S tau`` (dynamics; Q = external forces - b, S the drive selection),
    ``A a = -drift``, ``C a = 0``. The dynamics rows are scaled by 1 / max(diag M) [1/kg] for conditioning.
    ``lifted`` (bool per row of A, or a stack of them): those rows are replaced by lambda_k = 0, a wheel off the
    ground (its reactions held at zero, the unknowns keeping their layout).

    Args:
        mass_matrix: M (..., nv, nv). rows: A (..., m, nv). couplings: C (c, nv). generalized_force: Q (..., nv).
        drift: (..., m). selection: S (nv, nw), the generalized force of a unit drive torque on each wheel.

    Returns:
        (K (..., n, n), r0 (..., n): the right-hand side without drive torque, torque_rhs (..., n, nw): per unit
        wheel torque).
    """
    mass_matrix, rows = np.asarray(mass_matrix, dtype=float), np.asarray(rows, dtype=float)
    batch = mass_matrix.shape[:-2]
    nv, m, c = mass_matrix.shape[-1], rows.shape[-2], couplings.shape[0]
    if lifted is not None:
        lifted = np.broadcast_to(np.asarray(lifted, bool), batch + (m,))
        rows = np.where(lifted[..., None], 0.0, rows)
        drift = np.where(lifted, 0.0, drift)
    scale = (1.0 / np.max(np.diagonal(mass_matrix, axis1=-2, axis2=-1), axis=-1))[..., None, None]
    n = nv + m + c
    K = np.zeros(batch + (n, n))
    K[..., :nv, :nv] = mass_matrix * scale
    K[..., :nv, nv:nv + m] = -np.swapaxes(rows, -1, -2) * scale
    K[..., :nv, nv + m:] = -couplings.T * scale
    K[..., nv:nv + m, :nv] = rows
    K[..., nv + m:, :nv] = couplings
    if lifted is not None:
        held = nv + np.arange(m)
        K[..., held, held] = np.where(lifted, 1.0, K[..., held, held])
    r0 = np.zeros(batch + (n,))
    r0[..., :nv] = generalized_force * scale[..., 0]
    r0[..., nv:nv + m] = -np.asarray(drift, dtype=float)
    torque_rhs = np.zeros(batch + (n, selection.shape[1]))
    torque_rhs[..., :nv, :] = selection * scale
    return K, r0, torque_rhs

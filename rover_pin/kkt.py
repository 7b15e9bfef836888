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
        keep = sv > RANK_TOLERANCE * sv[0]
        pinv = (Vt[keep].T / sv[keep]) @ U[:, keep].T
        self.null_space = Vt[~keep].T
        if weights is not None and self.null_space.shape[1]:
            root = np.sqrt(np.asarray(weights, dtype=float))[:, None]
            weighted_null = root * self.null_space
            # x = x_p + N y with y minimising ||W^(1/2) (x_p + N y)||: y = -(W^(1/2) N)^+ W^(1/2) x_p
            correction = self.null_space @ np.linalg.pinv(weighted_null, rcond=1e-10) @ (root * np.eye(len(root)))
            pinv = pinv - correction @ pinv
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


def assemble(mass_matrix, rows, couplings, generalized_force, drift, selection):
    """The KKT matrix and right-hand sides of an observative problem (see :mod:`rover_pin.observative`).

    Unknowns x = [a (nv); lambda (rows); mu (couplings)]. Equations:
    ``M a - A^T lambda - C^T mu = Q + S tau`` (dynamics; Q = external forces - b, S the drive selection),
    ``A a = -drift``, ``C a = 0``. The dynamics rows are scaled by 1 / max(diag M) [1/kg] for conditioning.

    Args:
        mass_matrix: M (nv, nv). rows: A (m, nv). couplings: C (c, nv). generalized_force: Q (nv,).
        drift: (m,). selection: S (nv, nw), the generalized force of a unit drive torque on each wheel.

    Returns:
        (K (n, n), r0 (n,): the right-hand side without drive torque, torque_rhs (n, nw): per unit wheel torque).
    """
    nv, m, c = mass_matrix.shape[0], rows.shape[0], couplings.shape[0]
    scale = 1.0 / float(np.max(np.diag(mass_matrix)))
    n = nv + m + c
    K = np.zeros((n, n))
    K[:nv, :nv] = mass_matrix * scale
    K[:nv, nv:nv + m] = -rows.T * scale
    K[:nv, nv + m:] = -couplings.T * scale
    K[nv:nv + m, :nv] = rows
    K[nv + m:, :nv] = couplings
    r0 = np.zeros(n)
    r0[:nv] = generalized_force * scale
    r0[nv:nv + m] = -drift
    torque_rhs = np.zeros((n, selection.shape[1]))
    torque_rhs[:nv] = selection * scale
    return K, r0, torque_rhs

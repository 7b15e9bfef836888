"""One step of a Rosenbrock W-method over a batch of systems, each with its own step size.

Form (Hairer and Wanner, Solving ODEs II, IV.7), with W an approximation of the Jacobian df/dy and stages k_i:

    (I - gamma h W) k_i = h f(t + c_i h, y + sum_{j<i} a_ij k_j) + h W sum_{j<i} gamma_ij k_j,
    y_new = y + sum_i b_i k_i,   error estimate e = sum_i (b_i - bhat_i) k_i,

(the time derivative term gamma_i h^2 df/dt of a non-autonomous f is left out; the drives are piecewise linear and the
steps end on their kinks). A W-method keeps its order for any W; the better W is, the more stable the step.

ROS34PW2 (Rang and Angermann 2005, BIT 45): four stages, order 3 with an embedded order-2 solution, L-stable and
stiffly accurate (b_i = a_4i + gamma_4i, b_4 = gamma). ``tests/test_batch.py`` measures the orders on a stiff
nonlinear test problem with a deliberately wrong W.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Tableau:
    """Coefficients of a Rosenbrock W-method: a (stages x stages, strictly lower), gamma_ij (strictly lower) and the
    diagonal gamma, the weights b and bhat, and the order of the embedded solution."""

    a: np.ndarray
    g: np.ndarray
    gamma: float
    b: np.ndarray
    bhat: np.ndarray
    embedded_order: int

    @property
    def c(self) -> np.ndarray:
        return self.a.sum(axis=1)


ROS34PW2 = Tableau(
    a=np.array([[0.0, 0.0, 0.0, 0.0],
                [8.7173304301691801e-1, 0.0, 0.0, 0.0],
                [8.4457060015369423e-1, -1.1299064236484185e-1, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0]]),
    g=np.array([[0.0, 0.0, 0.0, 0.0],
                [-8.7173304301691801e-1, 0.0, 0.0, 0.0],
                [-9.0338057013044082e-1, 5.4180672388095326e-2, 0.0, 0.0],
                [2.4212380706095346e-1, -1.2232505839045147, 5.4526025533510214e-1, 0.0]]),
    gamma=4.3586652150845900e-1,
    b=np.array([2.4212380706095346e-1, -1.2232505839045147, 1.5452602553351020, 4.3586652150845900e-1]),
    bhat=np.array([3.7810903145819369e-1, -9.6042292212423178e-2, 0.5, 2.1793326075422950e-1]),
    embedded_order=2,
)


def w_step(fun, t, y, dy, jac, h, tableau: Tableau = ROS34PW2):
    """One step of every system of the batch: (y_new, error estimate), each (systems, n).

    Args:
        fun: f(t (systems,), y (systems, n)) -> dy/dt (systems, n).
        t: (systems,) times [s]; y: (systems, n) states; dy: f(t, y), already known.
        jac: (systems, n, n) the matrices W.
        h: (systems,) step sizes [s].
    """
    n = y.shape[1]
    inverse = np.linalg.inv(np.eye(n)[None] - (tableau.gamma * h)[:, None, None] * jac)
    hc = h[:, None]
    stages = []
    for i in range(len(tableau.b)):
        slope = dy if i == 0 else fun(t + tableau.c[i] * h, y + sum(tableau.a[i, j] * stages[j] for j in range(i)))
        rhs = hc * slope
        if i:
            rhs += hc * np.einsum("bij,bj->bi", jac, sum(tableau.g[i, j] * stages[j] for j in range(i)))
        stages.append(np.einsum("bij,bj->bi", inverse, rhs))
    y_new = y + sum(b * k for b, k in zip(tableau.b, stages))
    error = sum((b - bh) * k for b, bh, k in zip(tableau.b, tableau.bhat, stages))
    return y_new, error

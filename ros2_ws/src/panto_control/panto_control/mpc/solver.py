"""Condensed Gauss-Newton solver of the horizon problem (real-time iteration by default).

Per iteration: one forward sweep with the exact step Jacobians and the tangent condensing
(:meth:`HorizonProblem.linearize`: J, the Gauss-Newton matrix H = J_r^T J_r + diag(Delta
Q_u) and the exact gradient g over the M controls), then the box-constrained quadratic
model min 1/2 du^T H du + g^T du, |u + du| <= u_max, solved exactly by a primal active set
(:func:`box_qp`, M ~ 25 variables). With ``max_iter = 1`` this is the real-time iteration
of Diehl et al. (acados' RTI): one Gauss-Newton step per sample from the shifted previous
solution; its fixed point along the receding horizon is the optimum, because the
warm start already carries the previous samples' iterations. With ``max_iter > 1`` the
iteration stops when max |du| <= ``tol`` and a step that raises J is halved (at most
``MAX_HALVINGS`` times).

Why Gauss-Newton: the residuals are small (F - F~ ~ 1 N) or nearly linear in u (the states,
the support moves by ~1 cm), so J_r^T J_r is close to the exact Hessian and the step is
close to Newton's; H is positive definite (Q_u > 0). ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Step halvings allowed when a multi-iteration step raises the cost.
MAX_HALVINGS = 4


def box_qp(H, g, lower, upper):
    """Minimize 1/2 x^T H x + g^T x subject to lower <= x <= upper (H SPD).

    Primal active set: solve on the free variables, fix the violated ones at their bound,
    release a fixed one whose multiplier has the wrong sign; finite for SPD H.

    Parameters
    ----------
    H : ndarray, shape (m, m)
    g, lower, upper : ndarray, shape (m,)

    Returns
    -------
    x : ndarray, shape (m,)
    """
    m = g.shape[0]
    x = np.zeros(m)
    at_lower = np.zeros(m, dtype=bool)
    at_upper = np.zeros(m, dtype=bool)
    for _ in range(3 * m + 3):
        fixed = at_lower | at_upper
        x[at_lower] = lower[at_lower]
        x[at_upper] = upper[at_upper]
        free = ~fixed
        if free.any():
            rhs = -(g[free] + H[np.ix_(free, fixed)] @ x[fixed])
            x[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
        low = free & (x < lower)
        high = free & (x > upper)
        if low.any() or high.any():
            at_lower |= low
            at_upper |= high
            continue
        grad = H @ x + g                      # multipliers of the fixed bounds
        wrong = np.where(at_lower, -grad, 0.0) + np.where(at_upper, grad, 0.0)
        worst = int(np.argmax(wrong))
        if wrong[worst] <= 1e-12 * (1.0 + np.abs(g).max()):
            return x
        at_lower[worst] = at_upper[worst] = False
    return x


@dataclass
class SolveResult:
    """Outcome of one sample's solve.

    Attributes
    ----------
    u : ndarray, shape (M,)
        Controls of the horizon [N].
    iterations : int
        Gauss-Newton iterations (linearizations) done.
    cost : float
        J at the last linearization point [-].
    step : float
        max |du| of the last step [N].
    converged : bool
        The last step was <= tol (always False for a single RTI step larger than tol).
    """

    u: np.ndarray
    iterations: int
    cost: float
    step: float
    converged: bool


class GaussNewtonSolver:
    """Solves a :class:`panto_control.mpc.horizon.HorizonProblem` from a warm start.

    Parameters
    ----------
    problem : HorizonProblem
    u_max : float
        Box |u_j| <= u_max [N].
    max_iter : int
        Iterations per sample (1 = real-time iteration).
    tol : float
        Step tolerance max |du| [N] of multi-iteration solves.
    """

    def __init__(self, problem, u_max: float, max_iter: int = 1, tol: float = 1e-3):
        self.problem = problem
        self.u_max = float(u_max)
        self.max_iter = int(max_iter)
        self.tol = float(tol)

    def solve(self, u_init, max_iter: int | None = None, tol: float | None = None):
        """Iterate from ``u_init`` (M,) on the horizon set in the problem; a SolveResult."""
        max_iter = self.max_iter if max_iter is None else int(max_iter)
        tol = self.tol if tol is None else float(tol)
        u = np.clip(np.asarray(u_init, dtype=float), -self.u_max, self.u_max)
        cost, step, converged, iterations = math.nan, math.inf, False, 0
        while iterations < max_iter:
            iterations += 1
            cost, H, g = self.problem.linearize(u)
            du = box_qp(H, g, -self.u_max - u, self.u_max - u)
            if max_iter > 1:
                du = self._safeguard(u, du, cost)
            u = u + du
            step = float(np.abs(du).max())
            if step <= tol:
                converged = True
                break
        return SolveResult(u=u, iterations=iterations, cost=cost, step=step,
                           converged=converged)

    def _safeguard(self, u, du, cost):
        """Halve a step that raises J (multi-iteration mode only)."""
        for _ in range(MAX_HALVINGS):
            if self.problem.cost(u + du) <= cost:
                break
            du = 0.5 * du
        return du

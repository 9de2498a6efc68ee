"""The cost of the feedforward problem: paper eqs. (73), (89)-(90) on the discrete grid.

Continuous problem (eq. 73)::

    J_c = h(z(T)) + int_0^T g(z, u, F) dt
    h = 1/2 (z - z~)^T Q_T (z - z~)                                          (eq. 89)
    g = 1/2 (z - z~)^T Q_z (z - z~) + 1/2 Q_u (u - u~)^2 + 1/2 Q_F (F - F~)^2  (eq. 90)

Discretization (``quadrature``), default the trapezoid rule on the state/force terms::

    J = dt sum_{k=0}^{N} w_k [g_z(z_k) + g_F(F_k)] + dt sum_{k=0}^{N-1} g_u(u_k) + h(z_N),
    w_0 = w_N = 1/2, w_k = 1 otherwise,   F_k = F(z_k, s(t_k), s_dot(t_k))

(eq. 88 at the nodes; g = g_z + g_u + g_F split as in eq. 90). The control part is the exact
integral of the piecewise-constant u: u_k is held over [t_k, t_k+1), so there is no u_N and
every u_k has the full weight dt. F_N (t = T) is penalized with weight 1/2. ``left``
(rectangle rule, w_N = 0, w_0 = 1) leaves F_N unpenalized, and its optimum exploits that (an
end artifact, see docs/feedforward.md). ``rk4`` integrates g with the RK4 stages of the state
step (the cost as an extra RK4 state, :mod:`panto_control.ocp.sweeps`).

The weights act on SI deviations (rad, m, rad/s, m/s, N), as in the paper; the cost itself
is dimensionless bookkeeping. ROS-free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Number of states of the pantograph, z = [theta1, theta2, theta3, x, their rates] (eq. 86).
N_STATE = 8
#: State names in z order (for messages and tables).
STATE_NAMES = ('theta1', 'theta2', 'theta3', 'x',
               'theta1_dot', 'theta2_dot', 'theta3_dot', 'x_dot')
STATE_UNITS = ('rad', 'rad', 'rad', 'm', 'rad/s', 'rad/s', 'rad/s', 'm/s')
#: Quadratures of the running cost: trapezoid (default), left rectangle, RK4 stages.
QUADRATURES = ('trapezoid', 'left', 'rk4')


@dataclass(frozen=True)
class QuadraticCost:
    """Diagonal quadratic tracking cost of eqs. (89)-(90) for an n-state, scalar-input system.

    Parameters
    ----------
    Q_T, Q_z : ndarray, shape (n,)
        Diagonals of the terminal and running state weights.
    Q_u, Q_F : float
        Control and contact-force weights.
    z_ref : ndarray, shape (n,)
        State reference z~ [SI].
    u_ref, F_ref : float
        Control reference u~ [N] and force reference F~ [N].
    quadrature : str
        ``'trapezoid'`` (default), ``'left'`` or ``'rk4'`` (see the module docstring). The
        node methods below use the trapezoid weights for ``'rk4'``: they then serve only
        reporting and the preconditioner; its cost and partials come from
        :func:`panto_control.ocp.sweeps.stage_sweep`.
    """

    Q_T: np.ndarray
    Q_z: np.ndarray
    Q_u: float
    Q_F: float
    z_ref: np.ndarray
    u_ref: float
    F_ref: float
    quadrature: str = 'trapezoid'

    def node_weights(self, n_steps: int) -> np.ndarray:
        """Quadrature weights w_k (N+1,) of the state/force terms, in units of dt."""
        w = np.ones(n_steps + 1)
        if self.quadrature == 'left':
            w[n_steps] = 0.0
        else:                                   # trapezoid (and the node view of 'rk4')
            w[0] = w[n_steps] = 0.5
        return w

    @property
    def n(self) -> int:
        return int(self.Q_z.shape[0])

    def evaluate(self, Z, U, F, dt):
        """Discrete cost J and its parts.

        Parameters
        ----------
        Z : ndarray, shape (N+1, n)
            States z_0..z_N.
        U : ndarray, shape (N,)
            Controls u_0..u_{N-1} (zero-order hold, so their integral is exact).
        F : ndarray, shape (N+1,)
            Force F_k at the nodes.
        dt : float
            Step [s].

        Returns
        -------
        dict
            ``J``, ``state`` (running state part), ``control``, ``force``, ``terminal``.
        """
        n_steps = U.shape[0]
        w = self.node_weights(n_steps)
        dz = Z - self.z_ref
        state = 0.5 * dt * float(w @ (dz * dz) @ self.Q_z)                        # eq. (90)
        control = 0.5 * dt * self.Q_u * float(np.sum((U - self.u_ref) ** 2))      # eq. (90)
        force = 0.5 * dt * self.Q_F * float(w @ (F - self.F_ref) ** 2)            # eq. (90)
        terminal = 0.5 * float(np.sum(self.Q_T * dz[n_steps] ** 2))               # eq. (89)
        return {'J': state + control + force + terminal, 'state': state,
                'control': control, 'force': force, 'terminal': terminal}

    def value(self, Z, U, F, dt) -> float:
        """The discrete cost J (see :meth:`evaluate`)."""
        return self.evaluate(Z, U, F, dt)['J']

    def partials(self, Z, U, F, dF, dt):
        """Partial derivatives of the discrete cost terms (eq. 78, discrete form).

        Parameters
        ----------
        Z, U, F, dt
            As in :meth:`evaluate`.
        dF : ndarray, shape (N+1, n)
            dF_k/dz_k.

        Returns
        -------
        phi : ndarray, shape (N, n)
            dJ_run/dz_k for k < N: w_k dt [Q_z (z_k - z~) + Q_F (F_k - F~) dF_k/dz_k].
        psi : ndarray, shape (N,)
            dJ/du_k = dt Q_u (u_k - u~) (F does not depend on u directly).
        eta : ndarray, shape (n,)
            dJ/dz_N = Q_T (z_N - z~) + the node-N running term (weight 1/2 for the trapezoid
            rule, zero for the left rule).
        """
        n_steps = U.shape[0]
        w = self.node_weights(n_steps)
        phi_all = (w * dt)[:, None] * (self.Q_z * (Z - self.z_ref)
                                       + (self.Q_F * (F - self.F_ref))[:, None] * dF)
        psi = dt * self.Q_u * (U - self.u_ref)
        eta = self.Q_T * (Z[n_steps] - self.z_ref) + phi_all[n_steps]
        return phi_all[:n_steps], psi, eta

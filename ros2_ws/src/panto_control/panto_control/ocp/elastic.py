"""The feedforward problem through the coupled pantograph + elastic-line model.

The discrete problem: the cost of eqs. (89)-(90) (:mod:`panto_control.ocp.cost`, the same
weights, quadrature and grids as :class:`panto_control.ocp.problem.PantographOCP`) with the
dynamics of the coupled step of :mod:`panto_sim.catenary.coupling` at every integration
step dt: the pantograph's RK4 + projection step, its support from the line's affine
prediction, F_{k+1} solved within the step (eq. 88, bilateral contact), and the line's
Newmark step with +F_{k+1} at the contact point (:class:`panto_control.ocp.line_model.
LinearLine`, the taut-dropper line). F_j of the cost is the coupled force of node j.

Exact discrete adjoint. With the step's outputs o_{j+1} = (z_{j+1}, F_{j+1}) and its exact
derivatives (:func:`panto_control.ocp.coupled_step.coupled_step_jacobian`) in z_j, u_j and
the line outputs y_j = (s_j, s_dot_j, s_free, s_dot_free) = Y_j l_j + const, and the line
step l_{j+1} = A l_j + b_{j+1} F_{j+1} (l = (d, v, a)), the costates run backward:

    mu_{j+1}  = dJ/dF_{j+1} + b_{j+1}^T lambda_l,{j+1}
    Lambda    = (lambda_z,{j+1}, mu_{j+1})                      (9,)
    G_k      += D_u^T Lambda                      (u_k held over the steps j of interval k)
    lambda_z,j = phi_j + D_z^T Lambda,    lambda_y = D_y^T Lambda
    lambda_l,j = A^T lambda_l,{j+1} + Y_j^T lambda_y            (one K_eff solve, transposed)

with lambda_z,M = eta (eq. 82 discrete), lambda_l,M = 0 (the cost does not see the line),
phi, eta the state partials of the cost. The gradient is exact to round-off for a fixed set
of taut droppers (the tests check it against central differences). ROS-free.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from panto_control.ocp.config import FeedforwardConfig
from panto_control.ocp.coupled_step import coupled_step_jacobian
from panto_control.ocp.line_model import (
    KERNEL_COEF,
    LinearLine,
    LineState,
    line_advance,
    line_force_adjoint,
    line_load,
    line_predict,
    line_transpose,
)
from panto_control.ocp.preconditioner import spectral_preconditioner
from panto_control.ocp.problem import HeldControls
from panto_sim.catenary.coupling import solve_contact
from panto_sim.model import kernels
from panto_sim.model.integrator import Integrator, SimulationError
from panto_sim.model.state import N_STATE

_jit = numba.njit(cache=True, fastmath=False, nogil=True)


@_jit
def coupled_forward(P, z0, held, dt, dep, ind, projection, with_jac, L, cidx, cN, cdN, prof,
                    Z, F, S, Dz, Du, Dy, d, v, a):
    """The coupled run from z0 and the line state (d, v, a) (advanced in place).

    Fills Z (M+1, 8), F (M+1,) [N], S (M+1, 2) (s, s_dot at the contact point) and, with
    ``with_jac``, the step derivatives Dz, Du, Dy of :func:`coupled_step_jacobian`.
    Returns (status, step).
    """
    n_steps = held.shape[0]
    n = d.shape[0]
    work = np.empty((3, n))
    d_free, g = np.empty(n), np.empty(n)
    y, p = np.empty(4), np.empty(6)
    out, z_jac = np.empty(8), np.empty(8)
    z = z0.copy()
    s = prof[0, 0]
    sd = 0.0
    for q in range(4):
        s += cN[0, q] * d[cidx[0, q]]
        sd += cN[0, q] * v[cidx[0, q]] + L[KERNEL_COEF][3] * cdN[0, q] * d[cidx[0, q]]
    sd += L[KERNEL_COEF][3] * prof[0, 1]
    force = kernels.contact_force(P, z, s, sd)
    Z[0] = z
    F[0] = force
    S[0, 0], S[0, 1] = s, sd
    for j in range(n_steps):
        c_s, c_sd = line_predict(L, cidx[j], cN[j], cdN[j], prof[j], cidx[j + 1], cN[j + 1],
                                 cdN[j + 1], prof[j + 1], d, v, a, work, d_free, g, y)
        p[0], p[1], p[2], p[3], p[4], p[5] = y[0], y[1], y[2], y[3], c_s, c_sd
        dep_in, ind_in = dep.copy(), ind.copy()
        status, force, _ = solve_contact(P, z, held[j], p, force, dt, dep, ind, projection,
                                         out)
        if status != kernels.STATUS_OK:
            return status, j
        if with_jac:
            status = coupled_step_jacobian(P, z, held[j], y, c_s, c_sd, force, dt, dep_in,
                                           ind_in, projection, z_jac, Dz[j], Du[j], Dy[j])
            if status != kernels.STATUS_OK:
                return status, j
        line_advance(L, d, v, a, d_free, g, force)
        z[:] = out
        Z[j + 1] = z
        F[j + 1] = force
        S[j + 1, 0] = y[2] + c_s * force
        S[j + 1, 1] = y[3] + c_sd * force
    return kernels.STATUS_OK, n_steps


@_jit
def coupled_backward(L, cidx, cN, cdN, Dz, Du, Dy, phi, phi_F, eta, psi, substeps, G):
    """The discrete adjoint of the coupled run (module docstring); G (N,) in place."""
    n_steps = Dz.shape[0]
    n = L[0].shape[0]
    lam_d, lam_v, lam_a = np.zeros(n), np.zeros(n), np.zeros(n)
    work = np.empty((3, n))
    g = np.empty(n)
    lam_z = eta.copy()
    Lam = np.empty(9)
    lam_y = np.empty(4)
    for k in range(G.shape[0]):
        G[k] = psi[k]
    for j in range(n_steps - 1, -1, -1):
        line_load(L, cidx[j + 1], cN[j + 1], g)
        for r in range(8):
            Lam[r] = lam_z[r]
        Lam[8] = phi_F[j + 1] + line_force_adjoint(L, lam_d, lam_v, lam_a, g)
        acc = 0.0
        for r in range(9):
            acc += Du[j, r] * Lam[r]
        G[j // substeps] += acc
        for c in range(4):
            acc = 0.0
            for r in range(9):
                acc += Dy[j, r, c] * Lam[r]
            lam_y[c] = acc
        for c in range(8):
            acc = phi[j, c]
            for r in range(9):
                acc += Dz[j, r, c] * Lam[r]
            lam_z[c] = acc
        line_transpose(L, cidx[j], cN[j], cdN[j], cidx[j + 1], cN[j + 1], cdN[j + 1], lam_d,
                       lam_v, lam_a, lam_y, work)


class ElasticOCP(HeldControls):
    """The discrete feedforward problem on the coupled pantograph + elastic line.

    Parameters
    ----------
    params : PantographParameters
        The pantograph model.
    config : FeedforwardConfig
        Weights, references, horizon, control_dt, dt (quadrature ``trapezoid`` or ``left``).
    line : LinearLine
        The line at step ``config.dt``, contact from its x0 at t = 0.
    z0 : ndarray (8,), optional
        Initial pantograph state (default: the parameter set's initial state).

    Implements the problem protocol of :func:`panto_control.ocp.optimizer.minimize` like
    :class:`panto_control.ocp.problem.PantographOCP`.
    """

    def __init__(self, params, config: FeedforwardConfig, line: LinearLine, z0=None):
        if config.quadrature == 'rk4':
            raise ValueError('the elastic-line problem has the node quadratures only '
                             '(trapezoid, left)')
        if abs(line.h - config.dt) > 1e-12 * config.dt:
            raise ValueError(f'the line steps h = {line.h:g} s, the problem dt = '
                             f'{config.dt:g} s')
        self.params, self.config, self.line = params, config, line
        self.dt, self.control_dt = config.dt, config.control_dt
        self.substeps, self.N = config.substeps, config.steps
        self.M = self.N * self.substeps
        self.projection = config.projection
        self.cost_function = config.cost()
        self._integrator = Integrator(params, dt=self.dt)
        self.P = self._integrator.P
        self.z0 = self._integrator.z0.copy() if z0 is None else np.array(z0, dtype=float)
        self._dep0, self._ind0 = self._integrator.dep.copy(), self._integrator.ind.copy()
        M = self.M
        self._Z = np.empty((M + 1, N_STATE))
        self._F = np.empty(M + 1)
        self._S = np.empty((M + 1, 2))
        self._Dz = np.empty((M, 9, N_STATE))
        self._Du = np.empty((M, 9))
        self._Dy = np.empty((M, 9, 4))
        self._table = line.contact_table(M)
        self.n_cost = 0
        self.n_gradient = 0
        self.final_line_state = None

    # -- forward sweep -----------------------------------------------------------------
    def _sweep(self, u, with_jac: bool):
        """The coupled run of the held u from the line at rest into the buffers."""
        n = self.line.n
        d, v, a = np.zeros(n), np.zeros(n), np.zeros(n)
        status, k = coupled_forward(self.P, self.z0, self.hold(u), self.dt, self._dep0.copy(),
                                    self._ind0.copy(), self.projection, with_jac,
                                    self.line.kernel, *self._table, self._Z, self._F, self._S,
                                    self._Dz, self._Du, self._Dy, d, v, a)
        self.final_line_state = LineState(d, v, a)
        return status, k

    def simulate(self, u):
        """States Z (M+1, 8) and the coupled contact force F (M+1,) [N] on the grid dt."""
        status, k = self._sweep(self._check(u), False)
        if status != kernels.STATUS_OK:
            raise SimulationError(status, k, k * self.dt)
        return self._Z.copy(), self._F.copy()

    def support(self):
        """s, s_dot [m, m/s] at the contact point of the last sweep, (M+1, 2)."""
        return self._S.copy()

    def cost(self, u) -> float:
        u = self._check(u)
        self.n_cost += 1
        status, _ = self._sweep(u, False)
        if status != kernels.STATUS_OK or not np.all(np.isfinite(self._F)):
            return math.inf
        return self.cost_function.value(self._Z, u, self._F, self.dt, self.control_dt)

    def cost_and_gradient(self, u):
        """J(u) and the exact dJ/du (N,) by the coupled discrete adjoint."""
        u = self._check(u)
        self.n_gradient += 1
        status, k = self._sweep(u, True)
        if status != kernels.STATUS_OK:
            raise SimulationError(status, k, k * self.dt)
        c, dt = self.cost_function, self.dt
        Z, F = self._Z, self._F
        J = c.value(Z, u, F, dt, self.control_dt)
        phi, psi, eta = c.partials(Z, u, F, np.zeros_like(Z), dt, self.control_dt)
        phi_F = c.node_weights(self.M) * dt * c.Q_F * (F - c.F_ref)
        G = np.empty(self.N)
        coupled_backward(self.line.kernel, *self._table[:3], self._Dz, self._Du, self._Dy,
                         np.ascontiguousarray(phi), phi_F, np.ascontiguousarray(eta), psi,
                         self.substeps, G)
        return J, G

    def build_preconditioner(self):
        """Spectral preconditioner from the pantograph's step response with the line's
        outputs held (the metric only; the direction stays the exact gradient)."""
        n, M = self.substeps, self.M
        X = np.zeros((M + 1, N_STATE))
        H = np.zeros(M + 1)
        x = np.zeros(N_STATE)
        for j in range(M):
            du = 1.0 if j < n else 0.0
            H[j + 1] = self._Dz[j, 8] @ x + self._Du[j, 8] * du
            x = self._Dz[j, :8] @ x + self._Du[j, :8] * du
            X[j + 1] = x
        return spectral_preconditioner(self.cost_function, X, H, self.N, n, self.dt)

    def evaluate(self, u) -> dict:
        """J, its parts, the controllable part and F statistics on the grid dt [N]."""
        u = self._check(u)
        Z, F = self.simulate(u)
        parts = self.cost_function.evaluate(Z, u, F, self.dt, self.control_dt)
        parts['controllable'] = parts['control'] + parts['force']
        parts.update(F_mean=float(F.mean()), F_std=float(F.std()), dt=self.dt,
                     F_std_control_nodes=float(F[::self.substeps].std()))
        return parts

"""The discrete pantograph feedforward problem (paper Sects. 5 and 6.3-6.4).

Discretization (the problem the optimizer actually solves):

* grid t_k = k dt, k = 0..N, N = T / dt; u piecewise constant, u_k held over [t_k, t_k+1);
* dynamics z_{k+1} = P(Phi_RK4(z_k, u_k)): one classical RK4 step of eq. (87) followed by the
  coordinate-partitioning projection P of Sect. 6.1 (exactly the simulator's step, so the
  optimized u is optimal for the model it is applied to). ``problem.projection: false`` drops
  P (plain RK4 with constraint drift, ~1 mm over 10 s);
* cost: :mod:`panto_control.ocp.cost` (eqs. 89-90 with the chosen quadrature);
* gradient: the exact discrete adjoint, :mod:`panto_control.ocp.adjoint`.

Measured optima and the independent direct solves it was checked against: docs/feedforward.md.
ROS-free.
"""

from __future__ import annotations

import math

import numpy as np

from panto_control.ocp.config import FeedforwardConfig
from panto_control.ocp.cost import N_STATE
from panto_control.ocp.sensitivities import simulate_sensitivities


class PantographOCP:
    """The discrete pantograph feedforward problem: cost and exact adjoint gradient of u.

    Parameters
    ----------
    params : panto_sim.model.params.PantographParameters
        Model parameter set (its own dt/duration are ignored; ``config`` sets the grid).
    config : FeedforwardConfig
        Weights, references, horizon, dt, quadrature and projection switch.

    Notes
    -----
    Implements the problem protocol of :func:`panto_control.ocp.optimizer.minimize`:
    ``cost(u)`` (forward sweep only), ``cost_and_gradient(u)`` (forward sweep with the
    exact step Jacobians, then the discrete adjoint of :mod:`panto_control.ocp.adjoint`)
    and ``build_preconditioner()``. The node quadratures (``trapezoid``, the default, and
    ``left``; projected or plain RK4) run on the simulator's
    :func:`panto_sim.model.kernels.simulate_loop` and on
    :func:`panto_control.ocp.sensitivities.simulate_sensitivities`; the ``rk4`` quadrature
    on :mod:`panto_control.ocp.sweeps`.
    """

    def __init__(self, params, config: FeedforwardConfig):
        from panto_sim.model import kernels
        from panto_sim.model.integrator import Integrator, support_stages

        self._kernels = kernels
        self.params = params
        self.config = config
        self.dt = config.dt
        self.N = config.steps
        self.projection = config.projection
        self.cost_function = config.cost()
        self.integrator = Integrator(params, dt=self.dt)   # z0 is projected in any case
        self.s_stage, self.sd_stage = support_stages(params, self.dt, self.N)
        n = N_STATE
        self._Z = np.empty((self.N + 1, n))
        self._F = np.empty(self.N + 1)
        self._viol = np.empty((self.N + 1, 2))
        self._dF = np.empty((self.N + 1, n))
        self._Jz = np.empty((self.N, n, n))
        self._Ju = np.empty((self.N, n))
        self._phi = np.empty((self.N, n))
        self._psi = np.empty(self.N)
        self._lam = np.empty((self.N + 1, n))
        self.n_cost = 0
        self.n_gradient = 0

    @property
    def size(self) -> int:
        """Number of optimization variables N."""
        return self.N

    def initial_guess(self) -> np.ndarray:
        """u^0: the constant ``config.u_initial`` [N], shape (N,)."""
        return np.full(self.N, self.config.u_initial)

    def _check(self, u) -> np.ndarray:
        u = np.ascontiguousarray(u, dtype=np.float64)
        if u.shape != (self.N,):
            raise ValueError(f'u must have shape ({self.N},), got {u.shape}')
        return u

    # -- forward sweeps (step 1) ---------------------------------------------------------
    def _sweep(self, u, with_jac):
        """Run the forward sweep into the buffers; returns (status, step, rk4 running cost)."""
        integ = self.integrator
        c = self.cost_function
        args = (integ.P, integ.z0, u, self.s_stage, self.sd_stage, self.dt, integ.dep,
                integ.ind)
        if c.quadrature == 'rk4':
            from panto_control.ocp.sweeps import stage_sweep
            return stage_sweep(*args, self.projection, c.Q_z, c.z_ref, c.Q_u, c.u_ref,
                               c.Q_F, c.F_ref, with_jac, self._Z, self._F, self._dF,
                               self._Jz, self._Ju, self._phi, self._psi)
        if not with_jac:
            status, k = self._kernels.simulate_loop(*args, self.projection, self._Z,
                                                    self._F, self._viol)
        else:
            status, k = simulate_sensitivities(
                *args, self.projection, self._Z, self._F, self._dF, self._Jz, self._Ju)
        return status, k, 0.0

    def _total(self, u, running) -> float:
        """J from the buffers (``running`` = RK4-stage running cost for that quadrature)."""
        c = self.cost_function
        if c.quadrature == 'rk4':
            dzN = self._Z[self.N] - c.z_ref
            return running + 0.5 * float(np.sum(c.Q_T * dzN * dzN))              # eq. (89)
        return c.value(self._Z, u, self._F, self.dt)

    def simulate(self, u):
        """Forward sweep: states Z (N+1, 8) and contact force F (N+1,) [N] at the nodes.

        Raises panto_sim.model.integrator.SimulationError if the integration fails.
        """
        from panto_sim.model.integrator import SimulationError

        u = self._check(u)
        status, k, _ = self._sweep(u, False)
        if status != self._kernels.STATUS_OK:
            raise SimulationError(status, k, k * self.dt)
        return self._Z.copy(), self._F.copy()

    def cost(self, u) -> float:
        """Discrete cost J(u); ``inf`` if the integration fails (the line search backs off)."""
        u = self._check(u)
        self.n_cost += 1
        status, _, running = self._sweep(u, False)
        if status != self._kernels.STATUS_OK or not np.all(np.isfinite(self._F)):
            return math.inf
        return self._total(u, running)

    def cost_and_gradient(self, u):
        """J(u) and the exact gradient dJ/du (N,) by the discrete adjoint (steps 1-3).

        Raises panto_sim.model.integrator.SimulationError if the integration fails.
        """
        from panto_sim.model.integrator import SimulationError

        from panto_control.ocp.adjoint import adjoint_gradient, backward_sweep

        u = self._check(u)
        self.n_gradient += 1
        status, k, running = self._sweep(u, True)                                 # step 1
        if status != self._kernels.STATUS_OK:
            raise SimulationError(status, k, k * self.dt)
        J = self._total(u, running)
        c = self.cost_function
        if c.quadrature == 'rk4':
            eta = c.Q_T * (self._Z[self.N] - c.z_ref)                             # eq. (78)
            G = np.empty(self.N)
            backward_sweep(self._Jz, self._Ju, eta, self._phi, self._psi, self._lam,
                           G)                                                      # steps 2-3
            return J, G
        return J, adjoint_gradient(c, self._Z, u, self._F, self._dF, self._Jz, self._Ju,
                                   self.dt)                                        # steps 2-3

    def build_preconditioner(self):
        """Spectral preconditioner from the step Jacobians of the last gradient sweep.

        The problem is nearly linear time-invariant (the support moves by ~1 cm), so its
        Hessian is close to the Gauss-Newton Toeplitz matrix dt [Q_u I + T_F^T Q_F T_F +
        sum_i T_i^T Q_z,i T_i], T being the convolutions by the impulse responses u -> F and
        u -> z_i. Those responses are computed exactly (tangent sweep of the step Jacobians
        from u_0, :func:`panto_control.ocp.adjoint.impulse_response`); the Toeplitz matrix is
        embedded in a circulant of length 2N (zero padding) with the symbol m(omega) =
        dt [Q_u + Q_F |H_F|^2 + sum_i Q_z,i |H_i|^2], which is inverted by FFT
        (:class:`panto_control.ocp.preconditioner.SpectralPreconditioner`). The search direction
        stays the (preconditioned) adjoint gradient; only the metric of CG changes.
        """
        from panto_control.ocp.adjoint import impulse_response
        from panto_control.ocp.preconditioner import SpectralPreconditioner

        c = self.cost_function
        X = np.empty((self.N + 1, N_STATE))
        H = np.empty(self.N + 1)
        impulse_response(self._Jz, self._Ju, self._dF, 0, X, H)
        L = 2 * self.N
        hF = np.fft.rfft(H[:self.N], L)
        hz = np.fft.rfft(X[:self.N], L, axis=0)
        symbol = self.dt * (c.Q_u + c.Q_F * np.abs(hF) ** 2 + (np.abs(hz) ** 2) @ c.Q_z)
        return SpectralPreconditioner(symbol, self.N, length=L)

    def evaluate(self, u) -> dict:
        """Cost J, its parts and the contact-force mean and std [N] over the N+1 nodes.

        Parts (``state``, ``control``, ``force``, ``terminal``) are those of the node
        quadrature; for ``quadrature: rk4`` J is the RK4-stage value and ``state`` + ``force``
        are replaced by ``running_state_force``.
        """
        u = self._check(u)
        Z, F = self.simulate(u)
        parts = self.cost_function.evaluate(Z, u, F, self.dt)
        if self.cost_function.quadrature == 'rk4':
            parts = {'J': self.cost(u), 'control': parts['control'],
                     'terminal': parts['terminal']}
            parts['running_state_force'] = parts['J'] - parts['control'] - parts['terminal']
        parts.update(F_mean=float(F.mean()), F_std=float(F.std()))
        return parts

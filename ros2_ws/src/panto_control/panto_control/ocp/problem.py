"""The optimal feedforward problem of the paper's Sect. 5 and Sects. 6.3-6.4.

Continuous problem (eq. 73)::

    J_c = h(z(T)) + int_0^T g(z, u, F) dt
    h = 1/2 (z - z~)^T Q_T (z - z~)                                          (eq. 89)
    g = 1/2 (z - z~)^T Q_z (z - z~) + 1/2 Q_u (u - u~)^2 + 1/2 Q_F (F - F~)^2  (eq. 90)

with the paper's weights and references of eqs. (91)-(92) as defaults.

Discretization (the problem the optimizer actually solves, stated once here):

* grid t_k = k dt, k = 0..N, N = T / dt; u piecewise constant, u_k held over [t_k, t_k+1);
* dynamics z_{k+1} = P(Phi_RK4(z_k, u_k)): one classical RK4 step of eq. (87) followed by the
  coordinate-partitioning projection P of Sect. 6.1 (exactly the simulator's step, so the
  optimized u is optimal for the model it is applied to). ``problem.projection: false`` drops
  P (plain RK4 with constraint drift, ~1 mm over 10 s);
* quadrature (``cost.quadrature``), default the trapezoid rule on the state/force terms

      J = dt sum_{k=0}^{N} w_k [g_z(z_k) + g_F(F_k)] + dt sum_{k=0}^{N-1} g_u(u_k) + h(z_N),
      w_0 = w_N = 1/2, w_k = 1 otherwise,   F_k = F(z_k, s(t_k), s_dot(t_k))

  (eq. 88 at the nodes; g = g_z + g_u + g_F split as in eq. 90). The control part is the
  exact integral of the piecewise-constant u: u_k is held over [t_k, t_k+1), so there is no
  u_N and every u_k has the full weight dt. This is the closest node quadrature of the
  integral of eq. (73); in particular F_N (t = T) is penalized (with weight 1/2). ``left``
  (rectangle rule, w_N = 0, w_0 = 1) leaves F_N unpenalized: F_N is affected only by
  u_{N-1}, and the left-rule optimum exploits that (F_N ~ -46 N, a final command ~73 N at
  dt = 0.02 s), an end artifact that dominates the node std of F (0.707 N vs 0.098 N
  without the last node). ``rk4`` integrates g with the RK4 stages of the state step (the
  cost as an extra RK4 state; stage values of F between the nodes are penalized).

Independent reference: a multiple-shooting IPOPT solve reached J* ~ 3927. That value is
reproduced (3926.88) with ``projection: false, quadrature: left``, i.e. it is the optimum of
the plain-RK4, left-rule transcription (the unprojected trapezoid problem gives 3928.59, also
within 0.05 %). With the projection and the default trapezoid rule the optimum is
J* ~ 3821.87 (3819.36 for the left rule).

The weights are applied to SI deviations (rad, m, rad/s, m/s, N), as in the paper; the cost
itself is dimensionless bookkeeping. Note that z~ = 0 with theta1 ~ 2.3 rad makes the state
term large (~3400 of J*); that is the paper's choice and is kept.

This module is ROS-free.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields

import numpy as np

from panto_sim.formats.feedforward import reference_feedforward_file
from panto_sim.model.params import package_share

from panto_control.ocp.optimizer import OptimizerSettings, SettingsError

#: Number of states of the pantograph, z = [theta1, theta2, theta3, x, their rates] (eq. 86).
N_STATE = 8
#: State names in z order (for messages and tables).
STATE_NAMES = ('theta1', 'theta2', 'theta3', 'x',
               'theta1_dot', 'theta2_dot', 'theta3_dot', 'x_dot')
STATE_UNITS = ('rad', 'rad', 'rad', 'm', 'rad/s', 'rad/s', 'rad/s', 'm/s')
#: Quadratures of the running cost: trapezoid (default), left rectangle, RK4 stages.
QUADRATURES = ('trapezoid', 'left', 'rk4')


class ConfigError(ValueError):
    """A feedforward configuration value that breaks a rule; names the key and the rule."""


# ---------------------------------------------------------------------------- cost function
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
        :func:`panto_control.sweeps.stage_sweep`.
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


# ---------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class FeedforwardConfig:
    """Weights, references, horizon and optimizer settings of the feedforward problem.

    Defaults are the paper's eqs. (91)-(92) with T = 10 s, dt = 0.02 s, u^0 = 0, the
    trapezoid quadrature and the projection on.
    """

    Q_T: tuple = (1e2,) * N_STATE
    Q_z: tuple = (1e2,) * N_STATE
    Q_u: float = 1e-2
    Q_F: float = 1e2
    z_ref: tuple = (0.0,) * N_STATE
    u_ref: float = 0.0
    F_ref: float = -30.0
    horizon: float = 10.0
    dt: float = 0.02
    u_initial: float = 0.0
    quadrature: str = 'trapezoid'
    projection: bool = True
    optimizer: OptimizerSettings = field(default_factory=OptimizerSettings)

    def __post_init__(self):
        for name in ('Q_T', 'Q_z', 'z_ref'):
            object.__setattr__(self, name, _vector(name, getattr(self, name)))
        for name in ('Q_u', 'Q_F', 'u_ref', 'F_ref', 'horizon', 'dt', 'u_initial'):
            object.__setattr__(self, name, _scalar(name, getattr(self, name)))
        for name in ('Q_T', 'Q_z'):
            for i, value in enumerate(getattr(self, name)):
                if value < 0.0:
                    raise ConfigError(f'{name}[{i}] ({STATE_NAMES[i]}) = {value:g}: weights '
                                      f'must be >= 0')
        if not self.Q_u > 0.0:
            raise ConfigError(f'Q_u = {self.Q_u:g}: must be > 0 (the control weight makes '
                              f'the problem well posed)')
        if self.Q_F < 0.0:
            raise ConfigError(f'Q_F = {self.Q_F:g}: must be >= 0')
        if not self.dt > 0.0:
            raise ConfigError(f'dt = {self.dt:g} s: must be > 0')
        if not self.horizon > 0.0:
            raise ConfigError(f'horizon = {self.horizon:g} s: must be > 0')
        steps = round(self.horizon / self.dt)
        if steps < 1 or abs(steps * self.dt - self.horizon) > 1e-9 * self.horizon:
            raise ConfigError(f'horizon = {self.horizon:g} s is not a whole number of steps '
                              f'of dt = {self.dt:g} s')
        if self.quadrature not in QUADRATURES:
            raise ConfigError(f'quadrature = {self.quadrature!r}: must be one of '
                              f'{", ".join(QUADRATURES)}')
        if not isinstance(self.projection, bool):
            raise ConfigError(f'projection = {self.projection!r}: expected true or false')
        if not isinstance(self.optimizer, OptimizerSettings):
            raise ConfigError('optimizer: expected an OptimizerSettings')

    @property
    def steps(self) -> int:
        """N = T / dt."""
        return int(round(self.horizon / self.dt))

    def cost(self) -> QuadraticCost:
        """The cost function object of eqs. (89)-(90)."""
        return QuadraticCost(Q_T=np.array(self.Q_T), Q_z=np.array(self.Q_z), Q_u=self.Q_u,
                             Q_F=self.Q_F, z_ref=np.array(self.z_ref), u_ref=self.u_ref,
                             F_ref=self.F_ref, quadrature=self.quadrature)

    def replace(self, **changes) -> 'FeedforwardConfig':
        """A validated copy; ``None`` values are ignored; optimizer keys go to the settings."""
        changes = {k: v for k, v in changes.items() if v is not None}
        opt_names = {f.name for f in fields(OptimizerSettings)}
        opt = {k: changes.pop(k) for k in list(changes) if k in opt_names}
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        if opt:
            try:
                values['optimizer'] = self.optimizer.replace(**opt)
            except SettingsError as exc:
                raise ConfigError(f'optimizer.{exc}') from None
        return FeedforwardConfig(**values)

    def weights_dict(self) -> dict:
        """Weights and references as plain lists/floats (for the file metadata)."""
        return {'Q_T': list(self.Q_T), 'Q_z': list(self.Q_z), 'Q_u': self.Q_u,
                'Q_F': self.Q_F, 'z_ref': list(self.z_ref), 'u_ref': self.u_ref,
                'F_ref': self.F_ref, 'quadrature': self.quadrature,
                'projection': self.projection}


def _scalar(name, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{name} = {value!r}: expected a number')
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f'{name} = {value}: must be finite')
    return value


def _vector(name, value) -> tuple:
    """A scalar (broadcast) or a list of N_STATE numbers, as a tuple of floats."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value] * N_STATE
    if not isinstance(value, (list, tuple)) or len(value) != N_STATE:
        raise ConfigError(f'{name} = {value!r}: expected a number or a list of {N_STATE} '
                          f'numbers ({", ".join(STATE_NAMES)})')
    return tuple(_scalar(f'{name}[{i}]', v) for i, v in enumerate(value))


#: Keys of the YAML sections and the FeedforwardConfig fields they set.
_SECTIONS = {
    'problem': ('horizon', 'dt', 'u_initial', 'projection'),
    'cost': ('Q_T', 'Q_z', 'Q_u', 'Q_F', 'z_ref', 'u_ref', 'F_ref', 'quadrature'),
}


def default_config_file() -> str:
    """Path of ``panto_control/config/feedforward.yaml``."""
    return os.path.join(package_share('panto_control'), 'config', 'feedforward.yaml')


def default_reference_file() -> str:
    """Path of the shipped reference feedforward ``config/feedforward_reference.csv``."""
    return reference_feedforward_file()


def load_config(path: str | None = None, **overrides) -> FeedforwardConfig:
    """Read and validate a feedforward YAML file (default: the package's feedforward.yaml).

    The file has the sections ``problem`` (horizon [s], dt [s], u_initial [N], projection),
    ``cost`` (Q_T, Q_z, Q_u, Q_F, z_ref, u_ref, F_ref, quadrature) and ``optimizer``
    (:class:`panto_control.optimizer.OptimizerSettings` fields); missing keys keep the
    defaults, unknown keys are errors. ``overrides`` (flat names, ``None`` ignored) win.

    Raises
    ------
    ConfigError
        With the file name, the key and the broken rule.
    """
    import yaml

    path = path or default_config_file()
    if not os.path.isfile(path):
        raise ConfigError(f'feedforward config {path!r} does not exist')
    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f'feedforward config {path!r} cannot be read: {exc}') from None
    except yaml.YAMLError as exc:
        text = str(exc).replace('\n', ' ')
        raise ConfigError(f'feedforward config {path!r} is not valid YAML: {text}') from None
    document = {} if document is None else document
    if not isinstance(document, dict):
        raise ConfigError(f'feedforward config {path!r}: expected a mapping with the sections '
                          f'{", ".join(list(_SECTIONS) + ["optimizer"])}')
    unknown = sorted(set(document) - set(_SECTIONS) - {'optimizer'})
    if unknown:
        raise ConfigError(f'feedforward config {path!r}: unknown section(s) '
                          f'{", ".join(map(str, unknown))}; known: '
                          f'{", ".join(list(_SECTIONS) + ["optimizer"])}')
    values = {}
    for section, keys in _SECTIONS.items():
        entries = document.get(section) or {}
        if not isinstance(entries, dict):
            raise ConfigError(f'feedforward config {path!r}: section {section!r} must be a '
                              f'mapping')
        bad = sorted(set(entries) - set(keys))
        if bad:
            raise ConfigError(f'feedforward config {path!r}: unknown key(s) '
                              f'{", ".join(f"{section}.{k}" for k in map(str, bad))}; known: '
                              f'{", ".join(keys)}')
        values.update(entries)
    opt_entries = document.get('optimizer') or {}
    if not isinstance(opt_entries, dict):
        raise ConfigError(f'feedforward config {path!r}: section \'optimizer\' must be a '
                          f'mapping')
    try:
        values['optimizer'] = OptimizerSettings.from_dict(opt_entries)
        config = FeedforwardConfig(**values)
        return config.replace(**overrides)
    except SettingsError as exc:
        raise ConfigError(f'feedforward config {path!r}: optimizer.{exc}') from None
    except ConfigError as exc:
        raise ConfigError(f'feedforward config {path!r}: {exc}') from None


# ---------------------------------------------------------------------------- problems
class PantographOCP:
    """The discrete pantograph feedforward problem: cost and exact adjoint gradient of u.

    Parameters
    ----------
    params : panto_sim.params.PantographParameters
        Model parameter set (its own dt/duration are ignored; ``config`` sets the grid).
    config : FeedforwardConfig
        Weights, references, horizon, dt, quadrature and projection switch.

    Notes
    -----
    Implements the problem protocol of :func:`panto_control.optimizer.minimize`:
    ``cost(u)`` (forward sweep only), ``cost_and_gradient(u)`` (forward sweep with the
    exact step Jacobians, then the discrete adjoint of :mod:`panto_control.adjoint`) and
    ``build_preconditioner()``. The node quadratures (``trapezoid``, the default, and
    ``left``; projected or plain RK4) run on the simulator's kernels :func:`panto_sim.kernels.simulate_loop` and
    :func:`panto_sim.kernels.simulate_sensitivities`; the ``rk4`` quadrature on
    :mod:`panto_control.sweeps`.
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
            status, k = self._kernels.simulate_sensitivities(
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

        Raises panto_sim.integrator.SimulationError if the integration fails.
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

        Raises panto_sim.integrator.SimulationError if the integration fails.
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
        from u_0, :func:`panto_control.adjoint.impulse_response`); the Toeplitz matrix is
        embedded in a circulant of length 2N (zero padding) with the symbol m(omega) =
        dt [Q_u + Q_F |H_F|^2 + sum_i Q_z,i |H_i|^2], which is inverted by FFT
        (:class:`panto_control.optimizer.SpectralPreconditioner`). The search direction
        stays the (preconditioned) adjoint gradient; only the metric of CG changes.
        """
        from panto_control.ocp.adjoint import impulse_response
        from panto_control.ocp.optimizer import SpectralPreconditioner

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


class LinearOCP:
    """A linear discrete system with the same cost form, for verification.

    z_{k+1} = A z_k + B u_k + w_k, F_k = C z_k + D_k, cost of :class:`QuadraticCost`.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Step matrix (e.g. the RK4 map of a linear ODE).
    B : ndarray, shape (n,)
        Input column of the step.
    C : ndarray, shape (n,)
        Force output row.
    z0 : ndarray, shape (n,)
    cost : QuadraticCost
    dt : float
    N : int
    w : ndarray, shape (N, n), optional
        Known disturbance per step (default zero).
    D : ndarray, shape (N+1,), optional
        Known force offset per node (default zero).
    """

    def __init__(self, A, B, C, z0, cost: QuadraticCost, dt, N, w=None, D=None):
        self.A = np.asarray(A, dtype=float)
        self.B = np.asarray(B, dtype=float)
        self.C = np.asarray(C, dtype=float)
        self.z0 = np.asarray(z0, dtype=float)
        self.cost_function = cost
        self.dt = float(dt)
        self.N = int(N)
        n = self.A.shape[0]
        self.w = np.zeros((self.N, n)) if w is None else np.asarray(w, dtype=float)
        self.D = np.zeros(self.N + 1) if D is None else np.asarray(D, dtype=float)
        self._Jz = np.ascontiguousarray(np.broadcast_to(self.A, (self.N, n, n)))
        self._Ju = np.ascontiguousarray(np.broadcast_to(self.B, (self.N, n)))
        self._dF = np.ascontiguousarray(np.broadcast_to(self.C, (self.N + 1, n)))

    @property
    def size(self) -> int:
        return self.N

    def simulate(self, u):
        """States Z (N+1, n) and outputs F (N+1,)."""
        Z = np.empty((self.N + 1, self.A.shape[0]))
        Z[0] = self.z0
        for k in range(self.N):
            Z[k + 1] = self.A @ Z[k] + self.B * u[k] + self.w[k]
        return Z, Z @ self.C + self.D

    def cost(self, u) -> float:
        u = np.asarray(u, dtype=float)
        Z, F = self.simulate(u)
        return self.cost_function.value(Z, u, F, self.dt)

    def cost_and_gradient(self, u):
        from panto_control.ocp.adjoint import adjoint_gradient

        u = np.asarray(u, dtype=float)
        Z, F = self.simulate(u)
        J = self.cost_function.value(Z, u, F, self.dt)
        return J, adjoint_gradient(self.cost_function, Z, u, F, self._dF, self._Jz, self._Ju,
                                   self.dt)

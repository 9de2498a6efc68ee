"""Nonlinear conjugate-gradient minimization of the adjoint method (paper Sect. 5.2, steps 4-7).

Generic core: :func:`minimize` works on any *problem* object with

* ``cost(u) -> float`` - forward sweep only (used by the line search), ``inf`` if it fails;
* ``cost_and_gradient(u) -> (float, ndarray)`` - forward sweep + exact adjoint gradient,

where u is a flat float array (the control history). The pantograph problem is
:class:`panto_control.ocp.PantographOCP`; :class:`panto_control.ocp.LinearOCP` is the
linear-quadratic verification problem.

Algorithm (per iteration k)
---------------------------
1-3. forward sweep, adjoint backward sweep, gradient G^k (the problem object);
4. search direction e^k = -M^-1 G^k + beta_k e^{k-1} (then u^{k+1} = u^k + alpha^k e^k, eq.
   84). Default variant **preconditioned Polak-Ribiere+** (``'PR+'``): beta = max(0,
   G_k^T (y_k - y_{k-1}) / G_{k-1}^T y_{k-1}), y = M^-1 G (Gilbert & Nocedal 1992); also
   ``'FR'`` (Fletcher-Reeves) and ``'SD'`` (steepest descent). Restarts e = -M^-1 G: when
   beta <= 0 (PR+), on Powell's test |G_k^T y_{k-1}| >= 0.2 G_k^T y_k, every
   ``restart_every`` iterations (default N, the problem size), and whenever e is not a
   descent direction. M is an optional SPD preconditioner (identity by default; the
   pantograph problem supplies a spectral one, see
   :meth:`panto_control.ocp.PantographOCP.build_preconditioner`);
5. Taylor-series initial step alpha_0 = -G^T e / c with the curvature c = kappa e^T M e,
   kappa = (G_k - G_{k-1})^T e_{k-1} / (alpha_{k-1} e_{k-1}^T M e_{k-1}) being the secant
   curvature of the previous step per unit of the metric (free: both gradients are known);
6. golden-section bracketing; 7. Brent (see :mod:`panto_control.line_search`).

Convergence: |G^k| <= gtol |G^0|, or a relative cost decrease (J_{k-1} - J_k) / |J_k| <= ftol
on ``patience`` consecutive iterations; nothing else sets ``converged``. A line search that
finds no decrease (also along -M^-1 G) ends the iteration with ``converged`` False and a
message saying so. The cost decreases monotonically: a step is only accepted if it lowers J.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field, fields, replace

import numpy as np

from panto_control.ocp.line_search import line_search

VARIANTS = ('PR+', 'FR', 'SD')


class SettingsError(ValueError):
    """A bad optimizer setting; the message starts with the setting name."""


@dataclass(frozen=True)
class OptimizerSettings:
    """Settings of :func:`minimize` (YAML section ``optimizer`` of feedforward.yaml).

    Attributes
    ----------
    max_iter : int
        Iteration limit (one gradient per iteration).
    ftol : float
        Relative cost-decrease tolerance (see ``patience``).
    gtol : float
        Gradient-norm tolerance relative to |G^0|.
    patience : int
        Consecutive iterations with a relative decrease <= ftol needed to stop.
    variant : str
        Conjugate-gradient formula, one of ``VARIANTS``.
    restart_every : int
        Periodic restart interval; 0 = the problem size.
    powell : float
        Powell restart threshold on |G_k^T G_{k-1}| / |G_k|^2 (0 disables).
    line_rtol : float
        Relative tolerance of the Brent line search on alpha.
    line_max_eval : int
        Cost evaluations allowed per line search.
    """

    max_iter: int = 1000
    ftol: float = 1e-9
    gtol: float = 1e-5
    patience: int = 3
    variant: str = 'PR+'
    restart_every: int = 0
    powell: float = 0.2
    line_rtol: float = 1e-3
    line_max_eval: int = 40
    precondition: bool = True

    def __post_init__(self):
        for name, lo in (('max_iter', 0), ('patience', 1), ('restart_every', 0),
                         ('line_max_eval', 3)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                    and not (isinstance(value, float) and value.is_integer()):
                raise SettingsError(f'{name} = {value!r}: expected an integer')
            if int(value) < lo:
                raise SettingsError(f'{name} = {value!r}: must be >= {lo}')
            object.__setattr__(self, name, int(value))
        for name in ('ftol', 'gtol', 'powell', 'line_rtol'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SettingsError(f'{name} = {value!r}: expected a number')
            if not (math.isfinite(value) and value >= 0.0):
                raise SettingsError(f'{name} = {value!r}: must be a finite number >= 0')
            object.__setattr__(self, name, float(value))
        if not isinstance(self.precondition, bool):
            raise SettingsError(f'precondition = {self.precondition!r}: expected true or false')
        if not 0.0 < self.line_rtol < 1.0:
            raise SettingsError(f'line_rtol = {self.line_rtol!r}: must be in (0, 1)')
        if self.variant not in VARIANTS:
            raise SettingsError(f'variant = {self.variant!r}: must be one of '
                                f'{", ".join(VARIANTS)}')

    @classmethod
    def from_dict(cls, values: dict) -> 'OptimizerSettings':
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise SettingsError(f'{", ".join(map(str, unknown))}: unknown setting(s); known: '
                                f'{", ".join(known)}')
        return cls(**values)

    def replace(self, **changes) -> 'OptimizerSettings':
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass
class OptimizationResult:
    """Outcome of :func:`minimize`.

    Attributes
    ----------
    u : ndarray, shape (N,)
        Best control history found.
    cost : float
        J(u).
    grad_norm : float
        |G| (Euclidean) at u.
    iterations : int
        CG iterations done (gradient evaluations - 1).
    converged : bool
        The gtol test passed, or the ftol test on ``patience`` consecutive iterations (a
        failed line search or the iteration limit leaves it False).
    message : str
        Why the iteration stopped.
    history : list of dict
        One row per iteration (0 = initial guess): iteration, cost, grad_norm, alpha,
        evaluations (line-search cost evaluations), restart (bool).
    cost_evaluations, gradient_evaluations : int
    wall_time : float
        Seconds spent in :func:`minimize`.
    """

    u: np.ndarray
    cost: float
    grad_norm: float
    iterations: int
    converged: bool
    message: str
    history: list = field(default_factory=list)
    cost_evaluations: int = 0
    gradient_evaluations: int = 0
    wall_time: float = 0.0

    def cost_history(self) -> np.ndarray:
        """J per iteration, shape (iterations + 1,)."""
        return np.array([row['cost'] for row in self.history])

    def history_table(self) -> np.ndarray:
        """Columns iteration, cost, grad_norm, alpha, evaluations, restart; (iters+1, 6)."""
        return np.array([[row['iteration'], row['cost'], row['grad_norm'], row['alpha'],
                          row['evaluations'], float(row['restart'])] for row in self.history])

    HISTORY_HEADER = 'iteration,cost,grad_norm,alpha,evaluations,restart'

    def write_history(self, path: str) -> None:
        """The history table as CSV with HISTORY_HEADER."""
        np.savetxt(path, self.history_table(), delimiter=',', header=self.HISTORY_HEADER,
                   comments='', fmt=['%d', '%.17g', '%.17g', '%.17g', '%d', '%d'])


class IdentityPreconditioner:
    """No preconditioning: M^-1 = I, metric |e|^2."""

    def apply(self, g):
        return g

    def metric(self, e) -> float:
        return float(e @ e)


class SpectralPreconditioner:
    """Zero-padded circulant (FFT) approximation of the inverse Hessian of an LTI problem.

    For a nearly linear time-invariant system the Hessian of the discrete cost is close to a
    Toeplitz matrix H_jk = c(j - k). Embedding it in a circulant C of length L >= 2N (the
    impulse responses zero-padded, so no wrap-around couples the two ends of the horizon),
    C is diagonal in the discrete Fourier basis with the symbol m(omega) > 0, and

        M^-1 g = R C^-1 R^T g = irfft(rfft(g, L) / m, L)[:N]

    (R restricts to the first N samples) approximates H^-1. ``metric`` returns the matching
    curvature norm e^T R C R^T e (for the Taylor step). Both operators are symmetric positive
    definite, so preconditioned CG stays a descent method whatever the approximation quality.

    Parameters
    ----------
    symbol : ndarray, shape (L // 2 + 1,)
        m(omega_j) at the rfft frequencies of length L, all > 0.
    size : int
        N, the number of variables.
    length : int, optional
        L (default 2N).
    """

    def __init__(self, symbol, size, length=None):
        self.symbol = np.asarray(symbol, dtype=float)
        self.size = int(size)
        self.length = int(length or 2 * self.size)
        if self.length < self.size:
            raise ValueError('the circulant length must be >= N')
        if self.symbol.shape != (self.length // 2 + 1,) or not np.all(self.symbol > 0):
            raise ValueError('symbol must have shape (L // 2 + 1,) and be positive')

    def apply(self, g):
        L = self.length
        return np.fft.irfft(np.fft.rfft(g, L) / self.symbol, L)[:self.size]

    def metric(self, e) -> float:
        L = self.length
        return float(e @ np.fft.irfft(np.fft.rfft(e, L) * self.symbol, L)[:self.size])


def _beta(variant, G_new, y_new, G_old, y_old, gy_old, powell):
    """Conjugate-gradient coefficient beta_k (step 4) and whether it is a restart.

    ``y = M^-1 G`` are the preconditioned gradients, ``gy_old = G_old^T y_old``.
    """
    if variant == 'SD':
        return 0.0, True
    gy_new = float(G_new @ y_new)
    if powell > 0.0 and abs(float(G_new @ y_old)) >= powell * gy_new:
        return 0.0, True                                           # Powell restart
    if variant == 'FR':
        beta = gy_new / gy_old
    else:                                                          # Polak-Ribiere+
        beta = max(0.0, float(G_new @ (y_new - y_old)) / gy_old)
    return beta, beta == 0.0


def minimize(problem, u0=None, settings: OptimizerSettings | None = None, progress=False,
             callback=None, preconditioner=None) -> OptimizationResult:
    """Nonlinear CG with Taylor step, golden bracketing and Brent line search (steps 1-7).

    Parameters
    ----------
    problem : object
        Provides ``cost(u)`` and ``cost_and_gradient(u)`` (see the module docstring) and,
        if ``u0`` is None, ``initial_guess()``. If ``settings.precondition`` is true, no
        ``preconditioner`` is given and the problem has ``build_preconditioner()``, that is
        called right after the first gradient evaluation (it may use that sweep's data).
    u0 : ndarray, shape (N,), optional
        Initial control history u^0.
    settings : OptimizerSettings, optional
    progress : bool or None
        Show a tqdm progress bar on stderr (iteration, cost, |G|); None: only on a terminal.
    callback : callable, optional
        ``callback(iteration, u, cost, grad)`` after every iteration.
    preconditioner : object, optional
        With ``apply(g) -> M^-1 g`` and ``metric(e) -> e^T M e`` (SPD); default: the
        problem's (see above) or none.

    Returns
    -------
    OptimizationResult
    """
    start = time.perf_counter()
    settings = settings or OptimizerSettings()
    u = np.array(problem.initial_guess() if u0 is None else u0, dtype=np.float64)
    n_var = u.shape[0]
    restart_every = settings.restart_every or n_var
    n_cost = 0

    def phi_factory(base, direction):
        def phi(alpha):
            nonlocal n_cost
            n_cost += 1
            return problem.cost(base + alpha * direction)
        return phi

    J, G = problem.cost_and_gradient(u)                                  # steps 1-3
    n_grad = 1
    if preconditioner is None:
        if settings.precondition and hasattr(problem, 'build_preconditioner'):
            preconditioner = problem.build_preconditioner()
        else:
            preconditioner = IdentityPreconditioner()
    g_norm0 = g_norm = float(np.linalg.norm(G))
    history = [dict(iteration=0, cost=J, grad_norm=g_norm, alpha=0.0, evaluations=0,
                    restart=True)]
    y = preconditioner.apply(G)                                          # M^-1 G
    gy = float(G @ y)
    e = -y
    kappa = None
    since_restart = 0
    small_steps = 0
    converged, message = False, f'iteration limit {settings.max_iter} reached'
    if g_norm0 == 0.0:
        converged, message = True, 'zero gradient at the initial guess'
    bar = None
    if progress or progress is None:
        from tqdm import tqdm
        bar = tqdm(total=settings.max_iter, desc='optimize', unit='it', file=sys.stderr,
                   dynamic_ncols=True, leave=True, mininterval=0.2,
                   disable=None if progress is None else False)
    iteration = 0
    try:
        while not converged and iteration < settings.max_iter:
            iteration += 1
            slope = float(G @ e)                                         # phi'(0) = G^T e
            restarted = since_restart == 0
            if not slope < 0.0:                                          # not descent
                e, slope, restarted = -y, -gy, True
            metric = preconditioner.metric(e)
            curvature = kappa * metric if kappa else None                # step 5 model
            ls = line_search(phi_factory(u, e), J, slope, curvature=curvature,
                             rtol=settings.line_rtol, max_eval=settings.line_max_eval)
            if not ls.success and not restarted:                         # retry along -M^-1 G
                e, slope, restarted = -y, -gy, True
                metric = preconditioner.metric(e)
                curvature = kappa * metric if kappa else None
                ls2 = line_search(phi_factory(u, e), J, slope, curvature=curvature,
                                  rtol=settings.line_rtol, max_eval=settings.line_max_eval)
                ls2.evaluations += ls.evaluations
                ls = ls2
            if not ls.success:
                # No stopping test has passed (or the loop would have ended): this is not
                # convergence, whatever the earlier decreases were. ``converged`` means only
                # the gtol test or ftol on ``patience`` consecutive iterations.
                iteration -= 1
                converged = False
                message = (f'line search failed: no decrease along the steepest-descent '
                           f'direction after iteration {iteration} (|G| = {g_norm:.3e} > '
                           f'gtol {settings.gtol:g} x initial {g_norm0:.3e}; relative '
                           f'decrease <= ftol {settings.ftol:g} on {small_steps} of '
                           f'{settings.patience} consecutive iterations); not converged')
                break
            u_new = u + ls.alpha * e                                     # eq. (84)
            J_new, G_new = problem.cost_and_gradient(u_new)              # steps 1-3
            n_grad += 1
            # Secant curvature of phi along e, per unit of the metric e^T M e (step 5).
            secant = (float(G_new @ e) - slope) / ls.alpha
            if secant > 0.0 and math.isfinite(secant) and metric > 0.0:
                kappa = secant / metric
            y_new = preconditioner.apply(G_new)
            beta, is_restart = _beta(settings.variant, G_new, y_new, G, y, gy,
                                     settings.powell)
            since_restart += 1
            if since_restart >= restart_every:
                beta, is_restart = 0.0, True
            if is_restart:
                since_restart = 0
            decrease = J - J_new
            u, G, J, y = u_new, G_new, J_new, y_new
            gy = float(G @ y)
            g_norm = float(np.linalg.norm(G))
            e = -y + beta * e                                            # step 4
            history.append(dict(iteration=iteration, cost=J, grad_norm=g_norm,
                                alpha=ls.alpha, evaluations=ls.evaluations,
                                restart=bool(restarted)))
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f'J={J:.6g} |G|={g_norm:.3e}', refresh=False)
            if callback is not None:
                callback(iteration, u, J, G)
            if g_norm <= settings.gtol * g_norm0:
                converged = True
                message = (f'gradient norm {g_norm:.3e} <= gtol {settings.gtol:g} x '
                           f'initial {g_norm0:.3e}')
            elif decrease <= settings.ftol * max(abs(J), 1e-300):
                small_steps += 1
                if small_steps >= settings.patience:
                    converged = True
                    message = (f'relative cost decrease <= ftol {settings.ftol:g} on '
                               f'{settings.patience} consecutive iterations')
            else:
                small_steps = 0
    finally:
        if bar is not None:
            bar.close()
    return OptimizationResult(u=u, cost=J, grad_norm=g_norm, iterations=iteration,
                              converged=converged, message=message, history=history,
                              cost_evaluations=n_cost, gradient_evaluations=n_grad,
                              wall_time=time.perf_counter() - start)

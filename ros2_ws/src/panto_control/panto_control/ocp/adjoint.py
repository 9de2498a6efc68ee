"""Exact discrete adjoint gradient of the feedforward cost (paper eqs. 78-83, discrete form).

Which form and why
------------------
The paper derives the continuous adjoint: the costate ODE v_dot = -A_c^T v - phi^T (eq. 80)
with v(T) = eta (eq. 82), integrated backward, and the gradient G_c = B_c^T v + psi^T
(eq. 83). Discretizing that ODE separately ("optimize-then-discretize") gives a gradient that
is only O(dt^p)-consistent with the discrete cost the optimizer actually evaluates, so line
searches and the convergence test on |G| see a mismatch that grows as the optimum is
approached. Here the adjoint of the *discrete* problem is used instead
("discretize-then-optimize"): with the step map z_{k+1} = P(Phi_RK4(z_k, u_k)) (RK4 + the
coordinate-partitioning projection) and its exact Jacobians Jz_k = dz_{k+1}/dz_k (8x8),
Ju_k = dz_{k+1}/du_k (8,), and ``J = sum_{k<N} dt g_k + h(z_N)``, the Lagrangian
stationarity conditions give the backward sweep

    lambda_N = dh/dz_N = Q_T (z_N - z~)                          (discrete eq. 82, v(T) = eta)
    lambda_k = Jz_k^T lambda_{k+1} + d(dt g_k)/dz_k               (discrete eq. 80)
    G_k      = Ju_k^T lambda_{k+1} + d(dt g_k)/du_k               (discrete eq. 83)

and G is the exact gradient dJ/du of the discrete cost (to round-off), which the tests check
against central finite differences. lambda_k / dt tends to the paper's costate v(t_k) and
G_k / dt to G_c(t_k) as dt -> 0 (Jz_k = I + dt A_c + O(dt^2), Ju_k = dt B_c + O(dt^2)).

The step Jacobians come from :func:`panto_control.ocp.sensitivities.simulate_sensitivities` (analytic: the
RK4 stages differentiated with the symbolic A_c = dn/dz, B_c = dn/du of eq. 78 and the
differentiated projection); no finite differences are used.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def backward_sweep(Jz, Ju, eta, phi, psi, lam, G):
    """Discrete costate recursion and gradient (in place).

    Parameters
    ----------
    Jz : ndarray, shape (N, n, n)
        dz_{k+1}/dz_k.
    Ju : ndarray, shape (N, n)
        dz_{k+1}/du_k.
    eta : ndarray, shape (n,)
        dh/dz_N.
    phi : ndarray, shape (N, n)
        d(dt g_k)/dz_k.
    psi : ndarray, shape (N,)
        d(dt g_k)/du_k.
    lam : ndarray, shape (N+1, n)
        Output costates lambda_0..lambda_N.
    G : ndarray, shape (N,)
        Output gradient dJ/du_k.
    """
    n_steps, n = phi.shape
    for i in range(n):
        lam[n_steps, i] = eta[i]                                          # lambda_N = eta
    for k in range(n_steps - 1, -1, -1):
        acc = psi[k]
        for i in range(n):
            acc += Ju[k, i] * lam[k + 1, i]
        G[k] = acc                                                        # eq. (83)
        for j in range(n):
            s = phi[k, j]
            for i in range(n):
                s += Jz[k, i, j] * lam[k + 1, i]
            lam[k, j] = s                                                 # eq. (80)


def adjoint_gradient(cost, Z, U, F, dF, Jz, Ju, dt, return_costate=False):
    """Exact gradient dJ/du of the discrete cost by the backward sweep.

    Parameters
    ----------
    cost : panto_control.ocp.cost.QuadraticCost
    Z : ndarray, shape (N+1, n)
        Forward trajectory.
    U : ndarray, shape (N,)
        Controls [N].
    F : ndarray, shape (N+1,)
        Contact force at the nodes [N].
    dF : ndarray, shape (N+1, n)
        dF_k/dz_k (F has no direct u dependence).
    Jz, Ju : ndarray, shapes (N, n, n) and (N, n)
        Exact step Jacobians.
    dt : float
        Step [s].
    return_costate : bool
        Also return the costates lambda (N+1, n).

    Returns
    -------
    G : ndarray, shape (N,)
        dJ/du_k.
    lam : ndarray, shape (N+1, n)
        Only with ``return_costate``.
    """
    phi, psi, eta = cost.partials(Z, U, F, dF, dt)                        # eq. (78)
    n_steps, n = phi.shape
    lam = np.empty((n_steps + 1, n))
    G = np.empty(n_steps)
    backward_sweep(np.ascontiguousarray(Jz), np.ascontiguousarray(Ju),
                   np.ascontiguousarray(eta), np.ascontiguousarray(phi),
                   np.ascontiguousarray(psi), lam, G)
    if return_costate:
        return G, lam
    return G


@numba.njit(cache=True, nogil=True)
def impulse_response(Jz, Ju, dF, k0, X, H):
    """Tangent (forward) sweep of a unit impulse in u_{k0}.

    Fills X (N-k0+1, n), the state sensitivities dz_{k0+m}/du_{k0}, and H (N-k0+1,), the
    force sensitivities dF_{k0+m}/du_{k0}, m = 0..N-k0 (X[0] = 0, H[0] = 0: u_k acts from
    z_{k+1} on). Used to build the spectral preconditioner.
    """
    n_steps, n = Ju.shape
    for i in range(n):
        X[0, i] = 0.0
        X[1, i] = Ju[k0, i]
    H[0] = 0.0
    for m in range(1, n_steps - k0 + 1):
        k = k0 + m
        if m > 1:
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += Jz[k - 1, i, j] * X[m - 1, j]
                X[m, i] = acc
        acc = 0.0
        for i in range(n):
            acc += dF[k, i] * X[m, i]
        H[m] = acc

"""Compiled forward sweep for the RK4-stage quadrature variant of the discrete problem.

(The node sweeps, with or without the projection, are
:func:`panto_sim.kernels.simulate_sensitivities`.) The running cost can also be integrated
by the *same* RK4 scheme as the state (the cost integral as an extra, unprojected state
c_dot = g(z, u, F), the usual multiple-shooting formulation):

    c_{k+1} - c_k = dt/6 (g(y1) + 2 g(y2) + 2 g(y3) + g(y4))
    y1 = z_k, y2 = z_k + dt/2 k1, y3 = z_k + dt/2 k2, y4 = z_k + dt k3       (RK4 stages)

with F(y_i) of eq. (88) at the stage times. :func:`stage_sweep` performs the forward sweep of
the projected RK4 step (bit-for-bit the simulator's :func:`panto_sim.kernels.rk4_step`),
accumulates this quadrature and, on request, the exact step Jacobians Jz_k, Ju_k and the
exact partials d(cost_k)/dz_k, d(cost_k)/du_k (the stage states differentiated through the
RK4 recursion with the analytic A_c = dn/dz, B_c = dn/du of eq. 78).
"""

from __future__ import annotations

import numba
import numpy as np
from panto_sim.model import kernels

_jit = numba.njit(cache=True, nogil=True)
_state_function = kernels.state_function
_state_function_jacobian = kernels.state_function_jacobian
_project = kernels.project
_contact_force = kernels.contact_force
_contact_force_gradient = kernels.contact_force_gradient


@_jit
def _stage_g(P, y, s, sd, Qz, zr, QF, Fr, with_grad, dg):
    """State + force part of g (eq. 90) at a stage state y; its y-gradient into dg."""
    F = _contact_force(P, y, s, sd)
    val = 0.0
    for i in range(8):
        d = y[i] - zr[i]
        val += Qz[i] * d * d
    e = F - Fr
    val = 0.5 * (val + QF * e * e)
    if with_grad:
        dFs = np.empty(2)
        _contact_force_gradient(P, y, s, sd, dg, dFs)
        for i in range(8):
            dg[i] = Qz[i] * (y[i] - zr[i]) + QF * e * dg[i]
    return val


@_jit
def stage_sweep(P, z0, u, s_stage, sd_stage, dt, dep, ind, projection, Qz, zr, Qu, ur, QF,
                Fr, with_jac, Z, F, dF, Jz, Ju, phi, psi):
    """Forward sweep with the RK4-stage quadrature of the running cost.

    Parameters
    ----------
    P : ndarray
        Kernel parameter vector (:func:`panto_sim.kernels.parameter_vector`).
    z0 : ndarray, shape (8,)
        Projected initial state.
    u : ndarray, shape (N,)
        Controls [N].
    s_stage, sd_stage : ndarray, shape (N, 3)
        Support at the stage times.
    dt : float
    dep, ind : ndarray of int64, shape (2,)
        Coordinate partition.
    projection : bool
        Apply the coordinate-partitioning projection after each step.
    Qz, zr : ndarray, shape (8,)
    Qu, ur, QF, Fr : float
    with_jac : bool
        Also fill Jz, Ju, phi, psi.
    Z : ndarray, shape (N+1, 8)
    F : ndarray, shape (N+1,)
        Contact force at the nodes (eq. 88).
    dF : ndarray, shape (N+1, 8)
        dF/dz at the nodes (filled with ``with_jac``).
    Jz : ndarray, shape (N, 8, 8)
    Ju : ndarray, shape (N, 8)
    phi : ndarray, shape (N, 8)
        d(running cost of step k)/dz_k.
    psi : ndarray, shape (N,)
        d(running cost of step k)/du_k.

    Returns
    -------
    (status, step, running_cost)
    """
    n = u.shape[0]
    eye = np.eye(8)
    k1 = np.empty(8)
    k2 = np.empty(8)
    k3 = np.empty(8)
    k4 = np.empty(8)
    y = np.empty(8)
    dg = np.empty(8)
    Nz = np.empty((8, 8))
    Nu = np.empty(8)
    dFs = np.empty(2)
    running = 0.0
    for i in range(8):
        Z[0, i] = z0[i]
    for k in range(n):
        z = Z[k]
        uk = u[k]
        s3 = s_stage[k]
        sd3 = sd_stage[k]
        F[k] = _contact_force(P, z, s3[0], sd3[0])
        if with_jac:
            _contact_force_gradient(P, z, s3[0], sd3[0], dF[k], dFs)
        # stage 1
        ok = _state_function(P, z, uk, s3[0], sd3[0], k1)
        g1 = _stage_g(P, z, s3[0], sd3[0], Qz, zr, QF, Fr, with_jac, dg)
        if with_jac:
            _state_function_jacobian(P, z, uk, s3[0], sd3[0], Nz, Nu)
            K1 = Nz.copy()
            Ku1 = Nu.copy()
            gz = dg.copy()                           # dy1/dz = I, dy1/du = 0
            gu = 0.0
        # stage 2
        for i in range(8):
            y[i] = z[i] + 0.5 * dt * k1[i]
        ok &= _state_function(P, y, uk, s3[1], sd3[1], k2)
        g2 = _stage_g(P, y, s3[1], sd3[1], Qz, zr, QF, Fr, with_jac, dg)
        if with_jac:
            Y = eye + 0.5 * dt * K1                  # dy2/dz
            Yu = 0.5 * dt * Ku1                      # dy2/du
            gz += 2.0 * (Y.T @ dg)
            gu += 2.0 * (Yu @ dg)
            _state_function_jacobian(P, y, uk, s3[1], sd3[1], Nz, Nu)
            K2 = Nz @ Y
            Ku2 = Nz @ Yu + Nu
        # stage 3
        for i in range(8):
            y[i] = z[i] + 0.5 * dt * k2[i]
        ok &= _state_function(P, y, uk, s3[1], sd3[1], k3)
        g3 = _stage_g(P, y, s3[1], sd3[1], Qz, zr, QF, Fr, with_jac, dg)
        if with_jac:
            Y = eye + 0.5 * dt * K2
            Yu = 0.5 * dt * Ku2
            gz += 2.0 * (Y.T @ dg)
            gu += 2.0 * (Yu @ dg)
            _state_function_jacobian(P, y, uk, s3[1], sd3[1], Nz, Nu)
            K3 = Nz @ Y
            Ku3 = Nz @ Yu + Nu
        # stage 4
        for i in range(8):
            y[i] = z[i] + dt * k3[i]
        ok &= _state_function(P, y, uk, s3[2], sd3[2], k4)
        g4 = _stage_g(P, y, s3[2], sd3[2], Qz, zr, QF, Fr, with_jac, dg)
        if with_jac:
            Y = eye + dt * K3
            Yu = dt * Ku3
            gz += Y.T @ dg
            gu += Yu @ dg
            _state_function_jacobian(P, y, uk, s3[2], sd3[2], Nz, Nu)
            K4 = Nz @ Y
            Ku4 = Nz @ Yu + Nu
        du = uk - ur
        running += dt / 6.0 * (g1 + 2.0 * g2 + 2.0 * g3 + g4) + 0.5 * dt * Qu * du * du
        out = Z[k + 1]
        for i in range(8):
            out[i] = z[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        if not ok or not kernels.finite(out):                   # noqa: SLF001
            return kernels.STATUS_NONFINITE, k, running
        if projection:
            status = _project(P, out, dep, ind)
            if status != kernels.STATUS_OK:
                return status, k, running
        if with_jac:
            for i in range(8):
                phi[k, i] = dt / 6.0 * gz[i]
            psi[k] = dt / 6.0 * gu + dt * Qu * du
            Phi_z = eye + dt / 6.0 * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
            Phi_u = dt / 6.0 * (Ku1 + 2.0 * Ku2 + 2.0 * Ku3 + Ku4)
            kernels.chain_projection(P, out, dep, ind, projection, Phi_z, Phi_u, Jz[k], Ju[k])
    F[n] = _contact_force(P, Z[n], s_stage[n - 1, 2], sd_stage[n - 1, 2])
    if with_jac:
        _contact_force_gradient(P, Z[n], s_stage[n - 1, 2], sd_stage[n - 1, 2], dF[n], dFs)
    return kernels.STATUS_OK, n, running

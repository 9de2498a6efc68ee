"""Compiled (numba) fast path of the model, the integrator and the step sensitivities.

The scalar model terms come from :mod:`panto_sim._generated` (sympy, see
``scripts/generate_kernels``); this module adds the Udwadia-Kalaba solve (eqs. 51-56), the
RK4 step with generalized coordinate partitioning (Sect. 6.1) and, for the optimizer, the
exact Jacobians of one discrete step. :mod:`panto_sim.model` is the readable reference these
kernels are tested against.

Status codes returned by the loops: see ``STATUS_*``.
"""

from __future__ import annotations

import numba
import numpy as np

from panto_sim.model import _generated as gen

STATUS_OK = 0
STATUS_NEWTON = 1        # Newton-Raphson projection did not converge
STATUS_SINGULAR = 2      # dependent-coordinate Jacobian A_d (near) singular
STATUS_NONFINITE = 3     # NaN/Inf in the state
STATUS_MESSAGES = {
    STATUS_OK: 'ok',
    STATUS_NEWTON: 'Newton-Raphson projection onto f(q) = 0 did not converge',
    STATUS_SINGULAR: 'singular coordinate partition (dependent Jacobian A_d is singular)',
    STATUS_NONFINITE: 'non-finite state (NaN or Inf)',
}

#: Newton-Raphson tolerance on ||f|| [m] and iteration limit of the position projection.
NEWTON_TOL = 1e-13
NEWTON_MAXIT = 25
#: |det A_d| / (|a_i| |a_j|) = |sin(theta_i - theta_j)| below this is a singular partition.
PARTITION_MIN_SINE = 1e-6
#: Below this normalized |det A_d| the partition is re-chosen (best conditioned pair).
REPARTITION_SINE = 0.2

_jit = numba.njit(cache=True, fastmath=False, nogil=True)

_dynamics_terms = _jit(gen.dynamics_terms)
_constraint_terms = _jit(gen.constraint_terms)
_contact_force = _jit(gen.contact_force)
_contact_force_gradient = _jit(gen.contact_force_gradient)
_kkt_residual_jacobian = _jit(gen.kkt_residual_jacobian)


def parameter_vector(params) -> np.ndarray:
    """Pack a PantographParameters into the kernel parameter vector P."""
    return np.array([getattr(params, name) for name in gen.PARAM_NAMES], dtype=np.float64)


# ---------------------------------------------------------------------------- small algebra
@_jit
def _cholesky4(M, Lc):
    """Cholesky factor of the SPD 4x4 mass matrix; returns False if not positive definite."""
    for i in range(4):
        for j in range(i + 1):
            acc = M[i, j]
            for k in range(j):
                acc -= Lc[i, k] * Lc[j, k]
            if i == j:
                if acc <= 0.0:
                    return False
                Lc[i, i] = np.sqrt(acc)
            else:
                Lc[i, j] = acc / Lc[j, j]
    return True


@_jit
def _chol_solve4(Lc, rhs, out):
    y = np.empty(4)
    for i in range(4):
        acc = rhs[i]
        for k in range(i):
            acc -= Lc[i, k] * y[k]
        y[i] = acc / Lc[i, i]
    for i in range(3, -1, -1):
        acc = y[i]
        for k in range(i + 1, 4):
            acc -= Lc[k, i] * out[k]
        out[i] = acc / Lc[i, i]


@_jit
def udwadia_kalaba(P, z, u, s, sd, qdd, qc):
    """Constrained accelerations q_ddot = a + F e and constraint forces Q_c = G e.

    Eqs. (51)-(56): a = M^-1 Q, e = b - A a, B = M^-1 A^T, D = (A M^-1 A^T)^-1,
    F = B D, G = A^T D. Fills ``qdd`` (4,) and ``qc`` (4,); returns False if M is not SPD.
    """
    M = np.empty((4, 4))
    Q = np.empty(4)
    A = np.empty((2, 4))
    b = np.empty(2)
    _dynamics_terms(P, z, s, sd, u, M, Q, A, b)
    Lc = np.zeros((4, 4))
    if not _cholesky4(M, Lc):
        return False
    a = np.empty(4)
    _chol_solve4(Lc, Q, a)                                  # eq. (52)
    Bm = np.empty((4, 2))
    col = np.empty(4)
    rhs = np.empty(4)
    for j in range(2):
        for i in range(4):
            rhs[i] = A[j, i]
        _chol_solve4(Lc, rhs, col)                          # B = M^-1 A^T, eq. (55)
        for i in range(4):
            Bm[i, j] = col[i]
    e0 = b[0] - (A[0, 0] * a[0] + A[0, 1] * a[1] + A[0, 2] * a[2] + A[0, 3] * a[3])
    e1 = b[1] - (A[1, 0] * a[0] + A[1, 1] * a[1] + A[1, 2] * a[2] + A[1, 3] * a[3])  # (53)
    s00 = s01 = s10 = s11 = 0.0
    for i in range(4):
        s00 += A[0, i] * Bm[i, 0]
        s01 += A[0, i] * Bm[i, 1]
        s10 += A[1, i] * Bm[i, 0]
        s11 += A[1, i] * Bm[i, 1]
    det = s00 * s11 - s01 * s10
    d00, d01, d10, d11 = s11 / det, -s01 / det, -s10 / det, s00 / det  # D, eq. (55)
    y0 = d00 * e0 + d01 * e1
    y1 = d10 * e0 + d11 * e1                                # D e
    for i in range(4):
        qdd[i] = a[i] + Bm[i, 0] * y0 + Bm[i, 1] * y1       # a + B D e, eqs. (51), (54)
        qc[i] = A[0, i] * y0 + A[1, i] * y1                 # A^T D e, eqs. (56), (69)
    return True


@_jit
def state_function(P, z, u, s, sd, out):
    """n(z, u, t) = [q_dot, a + F e] of eq. (87) into ``out`` (8,); False if M not SPD."""
    qdd = np.empty(4)
    qc = np.empty(4)
    ok = udwadia_kalaba(P, z, u, s, sd, qdd, qc)
    for i in range(4):
        out[i] = z[4 + i]
        out[4 + i] = qdd[i]
    return ok


# ---------------------------------------------------------------------------- partitioning
@_jit
def choose_dependent(z, dep, ind):
    """Re-choose (in place) the dependent pair with the largest |sin(theta_a - theta_b)|.

    Column j of A is 2 L_j [-sin, cos](theta_j), so that is the normalized |det A_d|; x never
    enters the constraints and stays independent.
    """
    best, b0, b1 = -1.0, 0, 1
    for a0, a1 in ((0, 1), (1, 2), (0, 2)):
        value = abs(np.sin(z[a0] - z[a1]))
        if value > best:
            best, b0, b1 = value, a0, a1
    dep[0], dep[1] = b0, b1
    ind[0] = 3 - b0 - b1
    ind[1] = 3


@_jit
def project(P, z, dep, ind):
    """Generalized coordinate partitioning (Sect. 6.1), in place on z (8,).

    Newton-Raphson on the dependent coordinates q_d until ||f|| < NEWTON_TOL, then the
    dependent velocities from A_d q_d_dot = -A_i q_i_dot (2x2 LU). If the partition ``dep``
    has become ill-conditioned (normalized |det A_d| < REPARTITION_SINE) it is re-chosen in
    place first. Returns a status code.
    """
    if abs(np.sin(z[dep[0]] - z[dep[1]])) < REPARTITION_SINE:
        choose_dependent(z, dep, ind)
    f = np.empty(2)
    A = np.empty((2, 4))
    i0, i1 = dep[0], dep[1]
    converged = False
    for _ in range(NEWTON_MAXIT):
        _constraint_terms(P, z, f, A)
        if abs(f[0]) + abs(f[1]) < NEWTON_TOL:
            converged = True
            break
        det = A[0, i0] * A[1, i1] - A[0, i1] * A[1, i0]
        scale = np.sqrt((A[0, i0] ** 2 + A[1, i0] ** 2) * (A[0, i1] ** 2 + A[1, i1] ** 2))
        if not abs(det) > PARTITION_MIN_SINE * scale:
            return STATUS_SINGULAR
        dq0 = (A[1, i1] * f[0] - A[0, i1] * f[1]) / det
        dq1 = (-A[1, i0] * f[0] + A[0, i0] * f[1]) / det
        z[i0] -= dq0
        z[i1] -= dq1
    if not converged:
        return STATUS_NEWTON
    det = A[0, i0] * A[1, i1] - A[0, i1] * A[1, i0]
    scale = np.sqrt((A[0, i0] ** 2 + A[1, i0] ** 2) * (A[0, i1] ** 2 + A[1, i1] ** 2))
    if not abs(det) > PARTITION_MIN_SINE * scale:
        return STATUS_SINGULAR
    j0, j1 = ind[0], ind[1]
    r0 = -(A[0, j0] * z[4 + j0] + A[0, j1] * z[4 + j1])
    r1 = -(A[1, j0] * z[4 + j0] + A[1, j1] * z[4 + j1])
    z[4 + i0] = (A[1, i1] * r0 - A[0, i1] * r1) / det
    z[4 + i1] = (-A[1, i0] * r0 + A[0, i0] * r1) / det
    return STATUS_OK


@_jit
def constraint_violation(P, z):
    """(||f(q)||, ||A q_dot||): position [m] and velocity [m/s] constraint violations."""
    f = np.empty(2)
    A = np.empty((2, 4))
    _constraint_terms(P, z, f, A)
    v0 = A[0, 0] * z[4] + A[0, 1] * z[5] + A[0, 2] * z[6] + A[0, 3] * z[7]
    v1 = A[1, 0] * z[4] + A[1, 1] * z[5] + A[1, 2] * z[6] + A[1, 3] * z[7]
    return np.sqrt(f[0] ** 2 + f[1] ** 2), np.sqrt(v0 ** 2 + v1 ** 2)


# ---------------------------------------------------------------------------- RK4
@_jit
def _finite(z):
    for i in range(z.shape[0]):
        if not np.isfinite(z[i]):
            return False
    return True


@_jit
def rk4_step(P, z, u, s3, sd3, dt, dep, ind, projection, out):
    """One classical RK4 step from z (8,) into ``out`` (8,), then the projection.

    ``s3``/``sd3`` (3,) are the support displacement/velocity at t, t + dt/2 and t + dt (the
    stage times); u is held over the step. Returns a status code.
    """
    k1 = np.empty(8)
    k2 = np.empty(8)
    k3 = np.empty(8)
    k4 = np.empty(8)
    zs = np.empty(8)
    ok = state_function(P, z, u, s3[0], sd3[0], k1)
    for i in range(8):
        zs[i] = z[i] + 0.5 * dt * k1[i]
    ok &= state_function(P, zs, u, s3[1], sd3[1], k2)
    for i in range(8):
        zs[i] = z[i] + 0.5 * dt * k2[i]
    ok &= state_function(P, zs, u, s3[1], sd3[1], k3)
    for i in range(8):
        zs[i] = z[i] + dt * k3[i]
    ok &= state_function(P, zs, u, s3[2], sd3[2], k4)
    for i in range(8):
        out[i] = z[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if not ok or not _finite(out):
        return STATUS_NONFINITE
    if projection:
        return project(P, out, dep, ind)
    return STATUS_OK


@_jit
def simulate_loop(P, z0, u, s_stage, sd_stage, dt, dep, ind, projection, Z, F, viol):
    """Integrate N = len(u) steps from z0; fill Z (N+1, 8), F (N+1,), viol (N+1, 2).

    ``s_stage``/``sd_stage`` (N, 3): support at the stage times of each step. Returns
    (status, step index at which it failed or N).
    """
    n = u.shape[0]
    for i in range(8):
        Z[0, i] = z0[i]
    for k in range(n):
        F[k] = _contact_force(P, Z[k], s_stage[k, 0], sd_stage[k, 0])
        viol[k, 0], viol[k, 1] = constraint_violation(P, Z[k])
        status = rk4_step(P, Z[k], u[k], s_stage[k], sd_stage[k], dt, dep, ind, projection,
                          Z[k + 1])
        if status != STATUS_OK:
            return status, k
    F[n] = _contact_force(P, Z[n], s_stage[n - 1, 2], sd_stage[n - 1, 2])
    viol[n, 0], viol[n, 1] = constraint_violation(P, Z[n])
    return STATUS_OK, n


@_jit
def contact_force(P, z, s, sd):
    """F of eq. (88) [N] for state z (8,)."""
    return _contact_force(P, z, s, sd)


@_jit
def contact_force_gradient(P, z, s, sd, dF, dFs):
    """dF/dz (8,) and dF/d(s, s_dot) (2,) of eq. (88), filled in place."""
    _contact_force_gradient(P, z, s, sd, dF, dFs)


#: Public name of the finiteness check used after every step.
finite = _finite


# ---------------------------------------------------------------------------- sensitivities
@_jit
def state_function_jacobian(P, z, u, s, sd, Nz, Nu):
    """Exact A_c = dn/dz (8x8) and B_c = dn/du (8,) of eq. (78) at (z, u).

    Implicit differentiation of the KKT system of eq. (50), K w = [Q; b] with w = [q_ddot,
    mu]: dw/dz = -K^-1 dr/dz, where r is the KKT residual (symbolic partials, generated).
    The Udwadia-Kalaba and the KKT accelerations coincide (M SPD, A full row rank).
    """
    M = np.empty((4, 4))
    Q = np.empty(4)
    A = np.empty((2, 4))
    b = np.empty(2)
    _dynamics_terms(P, z, s, sd, u, M, Q, A, b)
    K = np.zeros((6, 6))
    rhs = np.empty(6)
    for i in range(4):
        for j in range(4):
            K[i, j] = M[i, j]
        for j in range(2):
            K[i, 4 + j] = A[j, i]
            K[4 + j, i] = A[j, i]
        rhs[i] = Q[i]
    rhs[4] = b[0]
    rhs[5] = b[1]
    w = np.linalg.solve(K, rhs)
    Rz = np.empty((6, 8))
    Ru = np.empty(6)
    Rs = np.empty((6, 2))
    _kkt_residual_jacobian(P, z, w, s, sd, u, Rz, Ru, Rs)
    rhs_all = np.empty((6, 9))
    for i in range(6):
        for j in range(8):
            rhs_all[i, j] = -Rz[i, j]
        rhs_all[i, 8] = -Ru[i]
    dw = np.linalg.solve(K, rhs_all)
    for i in range(8):
        for j in range(8):
            Nz[i, j] = 0.0
        Nu[i] = 0.0
    for i in range(4):
        Nz[i, 4 + i] = 1.0
        for j in range(8):
            Nz[4 + i, j] = dw[i, j]
        Nu[4 + i] = dw[i, 8]


@_jit
def projection_jacobian(P, z, dep, ind, Pz):
    """d(projected state)/d(unprojected state) (8x8) at a projected state z.

    q_d = phi(q_i) on f = 0: dq_d/dq_i = S = -A_d^-1 A_i; q_d_dot = S q_i_dot, whose
    q-derivative is -A_d^-1 (dA/dq_k) q_dot (Sect. 6.1 partitioning, differentiated).
    """
    f = np.empty(2)
    A = np.empty((2, 4))
    _constraint_terms(P, z, f, A)
    i0, i1 = dep[0], dep[1]
    det = A[0, i0] * A[1, i1] - A[0, i1] * A[1, i0]
    inv = np.empty((2, 2))
    inv[0, 0], inv[0, 1] = A[1, i1] / det, -A[0, i1] / det
    inv[1, 0], inv[1, 1] = -A[1, i0] / det, A[0, i0] / det
    S = np.empty((2, 2))                                    # dq_d / dq_i
    for r in range(2):
        for c in range(2):
            S[r, c] = -(inv[r, 0] * A[0, ind[c]] + inv[r, 1] * A[1, ind[c]])
    dq = np.zeros((4, 4))                                   # d q_proj / d q_in
    for c in range(2):
        dq[ind[c], ind[c]] = 1.0
        for r in range(2):
            dq[dep[r], ind[c]] = S[r, c]
    # dA/dq_k q_dot: column k of A is 2 L_k [-sin, cos](theta_k) -> 2 L_k [-cos, -sin] th_k'
    lengths = np.array([2.0 * P[0], 2.0 * P[1], 2.0 * P[2], 0.0])
    dvd_dq = np.zeros((2, 4))                               # d v_d / d q_proj
    for k in range(3):
        g0 = -lengths[k] * np.cos(z[k]) * z[4 + k]
        g1 = -lengths[k] * np.sin(z[k]) * z[4 + k]
        for r in range(2):
            dvd_dq[r, k] = -(inv[r, 0] * g0 + inv[r, 1] * g1)
    for i in range(8):
        for j in range(8):
            Pz[i, j] = 0.0
    for i in range(4):
        for j in range(4):
            Pz[i, j] = dq[i, j]
    for c in range(2):
        Pz[4 + ind[c], 4 + ind[c]] = 1.0
        for r in range(2):
            Pz[4 + dep[r], 4 + ind[c]] = S[r, c]
    for r in range(2):
        for j in range(4):
            acc = 0.0
            for k in range(4):
                acc += dvd_dq[r, k] * dq[k, j]
            Pz[4 + dep[r], j] = acc


@_jit
def chain_projection(P, z_next, dep, ind, projection, Phi_z, Phi_u, Jz, Ju):
    """Jacobians of the projected step: Jz = P' Phi_z, Ju = P' Phi_u (P' = I unprojected)."""
    if projection:
        Pz = np.empty((8, 8))
        projection_jacobian(P, z_next, dep, ind, Pz)
        Jz[:, :] = Pz @ Phi_z
        Ju[:] = Pz @ Phi_u
    else:
        Jz[:, :] = Phi_z
        Ju[:] = Phi_u


@_jit
def rk4_step_jacobian(P, z, u, s3, sd3, dt, Jz, Ju):
    """Exact Jacobians of the (unprojected) RK4 step map w.r.t. z (8x8) and u (8,)."""
    eye = np.eye(8)
    k = np.empty(8)
    zs = np.empty(8)
    N1 = np.empty((8, 8))
    Nu = np.empty(8)
    # stage 1
    state_function(P, z, u, s3[0], sd3[0], k)
    state_function_jacobian(P, z, u, s3[0], sd3[0], N1, Nu)
    K1 = N1.copy()
    Ku1 = Nu.copy()
    # stage 2
    for i in range(8):
        zs[i] = z[i] + 0.5 * dt * k[i]
    state_function(P, zs, u, s3[1], sd3[1], k)
    state_function_jacobian(P, zs, u, s3[1], sd3[1], N1, Nu)
    K2 = N1 @ (eye + 0.5 * dt * K1)
    Ku2 = N1 @ (0.5 * dt * Ku1) + Nu
    # stage 3
    for i in range(8):
        zs[i] = z[i] + 0.5 * dt * k[i]
    state_function(P, zs, u, s3[1], sd3[1], k)
    state_function_jacobian(P, zs, u, s3[1], sd3[1], N1, Nu)
    K3 = N1 @ (eye + 0.5 * dt * K2)
    Ku3 = N1 @ (0.5 * dt * Ku2) + Nu
    # stage 4
    for i in range(8):
        zs[i] = z[i] + dt * k[i]
    state_function_jacobian(P, zs, u, s3[2], sd3[2], N1, Nu)
    K4 = N1 @ (eye + dt * K3)
    Ku4 = N1 @ (dt * Ku3) + Nu
    Jz[:, :] = eye + dt / 6.0 * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
    Ju[:] = dt / 6.0 * (Ku1 + 2.0 * Ku2 + 2.0 * Ku3 + Ku4)


@_jit
def simulate_sensitivities(P, z0, u, s_stage, sd_stage, dt, dep, ind, projection, Z, F, dF,
                           Jz, Ju):
    """Forward sweep of the discrete optimal control problem.

    Fills the trajectory Z (N+1, 8), the contact force F (N+1,), its gradient dF/dz
    (N+1, 8), and the exact Jacobians of each step z_{k+1} = P(Phi(z_k, u_k)) (P the
    projection, or the identity with ``projection`` False): Jz (N, 8, 8) and Ju (N, 8).
    Returns (status, step).
    """
    n = u.shape[0]
    dFs = np.empty(2)
    Phi_z = np.empty((8, 8))
    Phi_u = np.empty(8)
    for i in range(8):
        Z[0, i] = z0[i]
    for k in range(n):
        F[k] = _contact_force(P, Z[k], s_stage[k, 0], sd_stage[k, 0])
        _contact_force_gradient(P, Z[k], s_stage[k, 0], sd_stage[k, 0], dF[k], dFs)
        status = rk4_step(P, Z[k], u[k], s_stage[k], sd_stage[k], dt, dep, ind, projection,
                          Z[k + 1])
        if status != STATUS_OK:
            return status, k
        rk4_step_jacobian(P, Z[k], u[k], s_stage[k], sd_stage[k], dt, Phi_z, Phi_u)
        chain_projection(P, Z[k + 1], dep, ind, projection, Phi_z, Phi_u, Jz[k], Ju[k])
    F[n] = _contact_force(P, Z[n], s_stage[n - 1, 2], sd_stage[n - 1, 2])
    _contact_force_gradient(P, Z[n], s_stage[n - 1, 2], sd_stage[n - 1, 2], dF[n], dFs)
    return STATUS_OK, n

"""Compiled (numba) fast path of the model and the integrator step.

The scalar model terms come from :mod:`panto_sim.model._generated` (sympy, see
``scripts/generate_kernels``); this module adds the Udwadia-Kalaba solve (eqs. 51-56) and the
RK4 step with generalized coordinate partitioning (Sect. 6.1), its tableau written once
(``RK4_*``, :func:`rk4_stages`). :mod:`panto_sim.model.reference` is the readable reference
these kernels are tested against.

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


cholesky4 = _cholesky4      # for other kernels (the MPC's KKT solve)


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
def dynamics_terms(P, z, u, s, sd):
    """Mass matrix M (4x4), applied forces Q (4,), constraint Jacobian A (2x4) and the
    constraint right-hand side b (2,) of eq. (50) at state z (8,) (the generated terms)."""
    M = np.empty((4, 4))
    Q = np.empty(4)
    A = np.empty((2, 4))
    b = np.empty(2)
    _dynamics_terms(P, z, s, sd, u, M, Q, A, b)
    return M, Q, A, b


@_jit
def udwadia_kalaba(P, z, u, s, sd, qdd, qc):
    """Constrained accelerations q_ddot = a + F e and constraint forces Q_c = G e.

    Eqs. (51)-(56): a = M^-1 Q, e = b - A a, B = M^-1 A^T, D = (A M^-1 A^T)^-1,
    F = B D, G = A^T D. Fills ``qdd`` (4,) and ``qc`` (4,); returns False if M is not SPD.
    """
    M, Q, A, b = dynamics_terms(P, z, u, s, sd)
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


#: The classical RK4 tableau of the step (Sect. 6.1), the one place it is written: stage i
#: evaluates n of eq. (87) at y_i = z + RK4_C[i] dt k_{i-1} (y_0 = z) with the support
#: sample RK4_SAMPLE[i] of (t, t + dt/2, t + dt); the step is z + dt/6 (k_0 + 2 k_1 + 2 k_2
#: + k_3) (weights RK4_WEIGHTS / 6).
RK4_C = (0.0, 0.5, 0.5, 1.0)
RK4_SAMPLE = (0, 1, 1, 2)
RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)


@_jit
def rk4_stage_state(z, k_prev, stage, dt, y):
    """Stage state y_i = z + RK4_C[i] dt k_{i-1} into ``y`` (8,); y_0 = z (k_prev unused)."""
    if stage == 0:
        for i in range(8):
            y[i] = z[i]
    else:
        c = RK4_C[stage] * dt
        for i in range(8):
            y[i] = z[i] + c * k_prev[i]


@_jit
def rk4_stages(P, z, u, s3, sd3, dt, Y, K):
    """The four RK4 stages from z (8,): stage states Y (4, 8) and slopes K (4, 8) = n(Y_i).

    ``s3``/``sd3`` (3,): support displacement/velocity at t, t + dt/2, t + dt; u is held.
    Returns False if a mass matrix was not SPD.
    """
    ok = True
    for stage in range(4):
        rk4_stage_state(z, K[stage - 1], stage, dt, Y[stage])
        j = RK4_SAMPLE[stage]
        ok &= state_function(P, Y[stage], u, s3[j], sd3[j], K[stage])
    return ok


@_jit
def rk4_combine(z, K, dt, out):
    """out = z + dt/6 sum_i RK4_WEIGHTS[i] k_i, the RK4 update from the slopes K (4, 8)."""
    for i in range(8):
        acc = 0.0
        for stage in range(4):
            acc += RK4_WEIGHTS[stage] * K[stage, i]
        out[i] = z[i] + dt / 6.0 * acc


@_jit
def rk4_step_stages(P, z, u, s3, sd3, dt, dep, ind, projection, out, Y, K):
    """:func:`rk4_step` into caller buffers Y, K (4, 8) that keep its stages (:func:`rk4_stages`).

    The optimizer's sensitivities differentiate the step from these stages.
    """
    ok = rk4_stages(P, z, u, s3, sd3, dt, Y, K)
    rk4_combine(z, K, dt, out)
    if not ok or not _finite(out):
        return STATUS_NONFINITE
    if projection:
        return project(P, out, dep, ind)
    return STATUS_OK


@_jit
def rk4_step(P, z, u, s3, sd3, dt, dep, ind, projection, out):
    """One classical RK4 step from z (8,) into ``out`` (8,), then the projection.

    ``s3``/``sd3`` (3,) are the support displacement/velocity at t, t + dt/2 and t + dt (the
    stage times); u is held over the step. Returns a status code.
    """
    return rk4_step_stages(P, z, u, s3, sd3, dt, dep, ind, projection, out,
                           np.empty((4, 8)), np.empty((4, 8)))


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

"""Compiled (numba) Newmark step of the elastic line: the fast path of
:class:`panto_sim.catenary.line.ElasticLine` (the numpy path there is the readable reference
these kernels are tested against).

One step costs one banded mat-vec (M w), one banded Cholesky solve and a few vector
updates: with the equation of motion at t_k, M a_k = f_k - C v_k - K u_k, and
K = (A - c_M M) / c_K (A = c_K K + c_M M, c_K = 1 + 2 beta/dt, c_M = 4/dt^2 + 2 alpha/dt),
Newmark's right-hand side becomes

    A^-1 r_k = gamma u_k + A^-1 M w_k + A^-1 f_k,   w_k = c_M (1 - gamma) u_k + 4/dt v_k,
    gamma = (2 beta/dt - 1) / c_K,

and A^-1 f_k = u_k - base_{k-1} is the force response the previous step already solved
for (``force_response``): the base of step k is base_k = A^-1 r_k, and
u_{k+1} = base_k + A^-1 f_{k+1}. The contact-point response
z = A^-1 N and the slack droppers' responses are *local*: A = K + 2/dt C + 4/dt^2 M is
dominated by its mass term, so A^-1 e_j decays by orders of magnitude per element away
from DOF j (about 1e-18 within 4 m at dt = 1 ms). :func:`local_solve` runs both sweeps only
where the solution is above ``LOCAL_TOLERANCE`` times its peak, so z costs ~100 rows instead
of n.

Band matrices arrive transposed to row-major, ``t[j, k] = A[j + k, j]`` (k = 0..b), so
that a row's entries are contiguous; the Cholesky factor is the ``rows``/``cols`` pair of
:mod:`panto_sim.catenary.banded`.
"""

from __future__ import annotations

import numba
import numpy as np

from panto_sim.catenary.banded import solve_into

_jit = numba.njit(cache=True, fastmath=False, nogil=True)
#: IEEE arithmetic except that a * b + c may be one fused multiply-add.
_contract = numba.njit(cache=True, fastmath={'contract'}, nogil=True)

#: Relative size below which a local solve treats its solution as zero (b rows in a row).
LOCAL_TOLERANCE = 1e-20


@_contract
def base5(mt, rs, cs, inv_diag, u, v, force_response, c_wu, c_wv, gamma, x):
    """x = gamma u + A^-1 M w + force_response, w = c_wu u + c_wv v (half-bandwidth 5).

    The band mat-vec runs column by column with the five pending lower-part sums and the
    window w_j..w_{j+5} in registers (every entry of M is read once); row j's forward
    substitution follows as soon as its right-hand side is complete. ``rs``/``cs`` are the
    factor's rows/cols with the off-diagonal entries divided by the diagonal, so the chain
    from one row to the next is one multiply-add.
    """
    n = u.shape[0]
    w0 = w1 = w2 = w3 = w4 = 0.0
    if n > 0:
        w0 = c_wu * u[0] + c_wv * v[0]
    if n > 1:
        w1 = c_wu * u[1] + c_wv * v[1]
    if n > 2:
        w2 = c_wu * u[2] + c_wv * v[2]
    if n > 3:
        w3 = c_wu * u[3] + c_wv * v[3]
    if n > 4:
        w4 = c_wu * u[4] + c_wv * v[4]
    s1 = s2 = s3 = s4 = s5 = 0.0        # lower-part sums of rows j+1..j+5
    y1 = y2 = y3 = y4 = y5 = 0.0        # y_{j-1}..y_{j-5}
    for j in range(n):
        jj = j + 5
        w5 = c_wu * u[jj] + c_wv * v[jj] if jj < n else 0.0
        rhs = s1 + mt[j, 0] * w0 + mt[j, 1] * w1 + mt[j, 2] * w2 + mt[j, 3] * w3 \
            + mt[j, 4] * w4 + mt[j, 5] * w5
        s1 = s2 + mt[j, 1] * w0
        s2 = s3 + mt[j, 2] * w0
        s3 = s4 + mt[j, 3] * w0
        s4 = s5 + mt[j, 4] * w0
        s5 = mt[j, 5] * w0
        w0 = w1
        w1 = w2
        w2 = w3
        w3 = w4
        w4 = w5
        t = rhs * inv_diag[j] - rs[j, 0] * y5 - rs[j, 1] * y4 - rs[j, 2] * y3 - rs[j, 3] * y2
        y = t - rs[j, 4] * y1
        x[j] = y
        y5 = y4
        y4 = y3
        y3 = y2
        y2 = y1
        y1 = y
    y1 = y2 = y3 = y4 = y5 = 0.0
    for i in range(n - 1, -1, -1):
        t = x[i] * inv_diag[i] - cs[i, 5] * y5 - cs[i, 4] * y4 - cs[i, 3] * y3 \
            - cs[i, 2] * y2
        y = t - cs[i, 1] * y1
        x[i] = y + gamma * u[i] + force_response[i]
        y5 = y4
        y4 = y3
        y3 = y2
        y2 = y1
        y1 = y


@_jit
def base_banded(mt, rows, cols, inv_diag, u, v, force_response, c_wu, c_wv, gamma, w, x):
    """:func:`base5` for any half-bandwidth (two plain passes and the generic solve)."""
    n = u.shape[0]
    b = mt.shape[1] - 1
    for i in range(n):
        w[i] = c_wu * u[i] + c_wv * v[i]
    for i in range(n):
        acc = mt[i, 0] * w[i]
        for k in range(1, b + 1):
            if i - k >= 0:
                acc += mt[i - k, k] * w[i - k]
            if i + k < n:
                acc += mt[i, k] * w[i + k]
        x[i] = acc
    solve_into(rows, cols, inv_diag, x, x)
    for i in range(n):
        x[i] += gamma * u[i] + force_response[i]


def scaled_factor(rows, cols, inv_diag):
    """The factor's rows/cols with the off-diagonal entries divided by the diagonal."""
    b = rows.shape[1] - 1
    rs = rows.copy()
    rs[:, :b] *= inv_diag[:, None]
    cs = cols.copy()
    cs[:, 1:] *= inv_diag[:, None]
    return rs, cs


@_jit
def local_solve(rows, cols, inv_diag, dofs, weights, out, span):
    """out = A^-1 (sum weights e_dofs), computed and written only where it is not ~0.

    ``out`` must be zero outside ``span`` of the previous call (it is cleared there first);
    on return ``span = [lo, hi)`` bounds the nonzero entries. Entries of weight 0 load
    nothing (the padding of a contact table).
    """
    n = rows.shape[0]
    b = rows.shape[1] - 1
    for i in range(span[0], span[1]):
        out[i] = 0.0
    first = n
    last = -1
    for m in range(dofs.shape[0]):
        if weights[m] == 0.0:
            continue
        out[dofs[m]] += weights[m]
        first = min(first, dofs[m])
        last = max(last, dofs[m])
    # forward sweep from the first loaded row until b rows in a row are negligible
    peak = 0.0
    quiet = 0
    end = n
    for i in range(first, n):
        acc = out[i]
        for j in range(max(first, i - b), i):
            acc -= rows[i, j - i + b] * out[j]
        acc *= inv_diag[i]
        out[i] = acc
        peak = max(peak, abs(acc))
        if i > last and abs(acc) <= LOCAL_TOLERANCE * peak:
            quiet += 1
            if quiet >= b:
                end = i + 1
                break
        else:
            quiet = 0
    end_nonzero = n
    if end < n:                         # the quiet tail is zero in this approximation
        end_nonzero = end - b
        for i in range(end_nonzero, end):
            out[i] = 0.0
    # backward sweep from there down until b rows in a row are negligible
    peak = 0.0
    quiet = 0
    start = 0
    for i in range(end_nonzero - 1, -1, -1):
        acc = out[i] if i >= first else 0.0
        for j in range(i + 1, min(end_nonzero - 1, i + b) + 1):
            acc -= cols[i, j - i] * out[j]
        acc *= inv_diag[i]
        out[i] = acc
        peak = max(peak, abs(acc))
        if i < first and abs(acc) <= LOCAL_TOLERANCE * peak:
            quiet += 1
            if quiet >= b:
                start = i
                break
        else:
            quiet = 0
    if start > 0:
        for i in range(start, start + b):
            out[i] = 0.0
        start += b
    span[0] = start
    span[1] = end_nonzero


@_jit
def commit(u, v, a, force_response, base, u_free, z, z_lo, z_hi, force, dt):
    """u_{k+1} = u_free + F z; v, a by Newmark's average acceleration rule and the force
    response u_{k+1} - base of the next step (all in place)."""
    c1 = 2.0 / dt
    c2 = 4.0 / (dt * dt)
    c3 = 4.0 / dt
    n = u.shape[0]
    for i in range(n):
        un = u_free[i]
        if z_lo <= i < z_hi:
            un += force * z[i]
        du = un - u[i]
        vi = v[i]
        v[i] = c1 * du - vi
        a[i] = c2 * du - c3 * vi - a[i]
        u[i] = un
        force_response[i] = un - base[i]


@_jit
def contact_shape(x, nodes, element_dofs, hermite, dofs, n, dn):
    """Shape functions of the contact wire at x: fills dofs, N, dN/dx; returns their count."""
    last = nodes.shape[0] - 2
    e = np.searchsorted(nodes, x, side='right') - 1
    e = min(max(e, 0), last)
    h = nodes[e + 1] - nodes[e]
    xi = min(max((x - nodes[e]) / h, 0.0), 1.0)
    if hermite:
        values = (1 - 3 * xi ** 2 + 2 * xi ** 3, h * (xi - 2 * xi ** 2 + xi ** 3),
                  3 * xi ** 2 - 2 * xi ** 3, h * (-xi ** 2 + xi ** 3))
        slopes = ((-6 * xi + 6 * xi ** 2) / h, 1 - 4 * xi + 3 * xi ** 2,
                  (6 * xi - 6 * xi ** 2) / h, -2 * xi + 3 * xi ** 2)
        size = 4
    else:
        values = (1 - xi, xi, 0.0, 0.0)
        slopes = (-1 / h, 1 / h, 0.0, 0.0)
        size = 2
    count = 0
    for m in range(size):
        d = element_dofs[e, m]
        if d >= 0:
            dofs[count] = d
            n[count] = values[m]
            dn[count] = slopes[m]
            count += 1
    return count


@_jit
def contact_values(dofs, n, dn, count, u_static, u, v, speed):
    """(s, s_dot) at the shape functions: N.(u_s + u) and N.v + speed N'.(u_s + u)."""
    s = 0.0
    slope = 0.0
    rate = 0.0
    for m in range(count):
        total = u_static[dofs[m]] + u[dofs[m]]
        s += n[m] * total
        slope += dn[m] * total
        rate += n[m] * v[dofs[m]]
    return s, rate + speed * slope


@_jit
def free_values(dofs, n, dn, count, u_static, u_free, z, u, v, speed, dt):
    """(s_free, s_dot_free, c_s, c_s_dot) of the step at the shape functions."""
    s = 0.0
    slope = 0.0
    rate = 0.0
    c = 0.0
    c_slope = 0.0
    for m in range(count):
        d = dofs[m]
        total = u_static[d] + u_free[d]
        s += n[m] * total
        slope += dn[m] * total
        rate += n[m] * (2.0 / dt * (u_free[d] - u[d]) - v[d])
        c += n[m] * z[d]
        c_slope += dn[m] * z[d]
    return s, rate + speed * slope, c, 2.0 / dt * c + speed * c_slope


@_jit
def slack_after(u_free, z, z_lo, z_hi, force, dropper_c, dropper_m, tension0, stiffness,
                slack_out):
    """The dropper set after the step u_free + F z (slack: T + k d.u < 0); True if changed."""
    changed = False
    for i in range(dropper_c.shape[0]):
        c = dropper_c[i]
        m = dropper_m[i]
        uc = u_free[c] + (force * z[c] if z_lo <= c < z_hi else 0.0)
        um = u_free[m] + (force * z[m] if z_lo <= m < z_hi else 0.0)
        slack = tension0[i] + stiffness[i] * (um - uc) < 0.0
        if slack != slack_out[i]:
            changed = True
        slack_out[i] = slack
    return changed


@_jit
def prepare_step(mt, rs, cs, rows, cols, inv_diag, u, v, force_response, c_wu, c_wv, gamma,
                 work, base, x_next, x_now, nodes, element_dofs, hermite, dofs, n, dn,
                 dofs_now, n_now, dn_now, z, z_span, u_static, speed, dt, out):
    """The step's base, the contact response z and the prediction without slack droppers.

    out = (s_free, s_dot_free, c_s, c_s_dot, s, s_dot); returns the number of shape
    functions at x_next (in dofs, n, dn).
    """
    if rs.shape[1] == 6:
        base5(mt, rs, cs, inv_diag, u, v, force_response, c_wu, c_wv, gamma, base)
    else:
        base_banded(mt, rows, cols, inv_diag, u, v, force_response, c_wu, c_wv, gamma, work,
                    base)
    count = contact_shape(x_next, nodes, element_dofs, hermite, dofs, n, dn)
    local_solve(rows, cols, inv_diag, dofs[:count], n[:count], z, z_span)
    out[0], out[1], out[2], out[3] = free_values(dofs, n, dn, count, u_static, base, z, u, v,
                                                 speed, dt)
    count_now = contact_shape(x_now, nodes, element_dofs, hermite, dofs_now, n_now, dn_now)
    out[4], out[5] = contact_values(dofs_now, n_now, dn_now, count_now, u_static, u, v, speed)
    return count


@_jit
def finish_step(u, v, a, force_response, base, u_free, z, z_lo, z_hi, force, dt, dropper_c,
                dropper_m, tension0, stiffness, slack, new_slack, check):
    """Commit the step unless (``check``) it changes the dropper set: then return True with
    the new set in ``new_slack`` and the state untouched."""
    if check and dropper_c.shape[0] > 0:
        new_slack[:] = slack
        if slack_after(u_free, z, z_lo, z_hi, force, dropper_c, dropper_m, tension0,
                       stiffness, new_slack):
            return True
    commit(u, v, a, force_response, base, u_free, z, z_lo, z_hi, force, dt)
    return False


@_jit
def _window_value(z, z_lo, z_hi, i):
    return z[i] if z_lo <= i < z_hi else 0.0


@_jit
def _map_pass(mt, y_n, y_dn, lo, hi, work, slope, u_free, z, z_lo, z_hi, base, u, v,
              u_static, dofs1, n1, dn1, count1, dofs2, n2, dn2, count2, c_wu, c_wv, gamma,
              speed, dt, out, at):
    """One row of :func:`next_map`: the state at t_{k+1} for F = 0 (``slope`` False) or
    per unit F (True), and the prediction of the step k+1 -> k+2 from it (4 values);
    [lo, hi) holds both adjoints, ``work`` w(u1, v1) around it."""
    b = mt.shape[1] - 1
    n = mt.shape[0]
    static = 0.0 if slope else 1.0
    j0 = max(0, lo - b)
    j1 = min(n, hi + b)
    if slope:
        for j in range(j0, j1):
            zj = _window_value(z, z_lo, z_hi, j)
            work[j - j0] = c_wu * zj + c_wv * 2.0 / dt * zj
    else:
        for j in range(j0, j1):
            work[j - j0] = c_wu * u_free[j] + c_wv * (2.0 / dt * (u_free[j] - u[j]) - v[j])
    at_n = 0.0
    at_dn = 0.0
    for i in range(lo, hi):                # y . M w(u1, v1)
        mw = mt[i, 0] * work[i - j0]
        for k in range(1, b + 1):
            if i - k >= j0:
                mw += mt[i - k, k] * work[i - k - j0]
            if i + k < j1:
                mw += mt[i, k] * work[i + k - j0]
        at_n += y_n[i] * mw
        at_dn += y_dn[i] * mw
    for m in range(count2):
        d = dofs2[m]
        if slope:
            u1 = _window_value(z, z_lo, z_hi, d)
            response = u1
        else:
            u1 = u_free[d]
            response = u_free[d] - base[d]
        at_n += n2[m] * (gamma * u1 + response)
        at_dn += dn2[m] * (gamma * u1 + response)
    base_at = (at_n, at_dn)
    total2 = 0.0
    slope2 = 0.0
    n_u1 = 0.0
    n_v1 = 0.0
    for m in range(count2):
        d = dofs2[m]
        total2 += n2[m] * static * u_static[d]
        slope2 += dn2[m] * static * u_static[d]
        if slope:
            u1 = _window_value(z, z_lo, z_hi, d)
            v1 = 2.0 / dt * u1
        else:
            u1 = u_free[d]
            v1 = 2.0 / dt * (u_free[d] - u[d]) - v[d]
        n_u1 += n2[m] * u1
        n_v1 += n2[m] * v1
    s_free = total2 + base_at[0]
    s_dot_free = 2.0 / dt * (base_at[0] - n_u1) - n_v1 + speed * (slope2 + base_at[1])
    s1 = 0.0
    s1_slope = 0.0
    s1_rate = 0.0
    for m in range(count1):
        d = dofs1[m]
        if slope:
            u1 = _window_value(z, z_lo, z_hi, d)
            v1 = 2.0 / dt * u1
        else:
            u1 = u_free[d]
            v1 = 2.0 / dt * (u_free[d] - u[d]) - v[d]
        total1 = u1 + static * u_static[d]
        s1 += n1[m] * total1
        s1_slope += dn1[m] * total1
        s1_rate += n1[m] * v1
    out[at] = s1
    out[at + 1] = s1_rate + speed * s1_slope
    out[at + 2] = s_free
    out[at + 3] = s_dot_free


@_jit
def next_map(mt, rows, cols, inv_diag, u_free, z, z_lo, z_hi, base, u, v, u_static,
             dofs1, n1, dn1, count1, x2, nodes, element_dofs, hermite, dofs2, n2, dn2,
             y_n, n_span, y_dn, dn_span, c_wu, c_wv, gamma, speed, dt, out):
    """The prediction of the step k+1 -> k+2 as offset + F_{k+1} slope, no slack dropper.

    The state at t_{k+1} is u1 = u_free + F z (v1 = 2/dt (u1 - u) - v) on the prepared step
    (``dofs1``, ``n1``, ``dn1``: the shape functions at x_c(t_{k+1})); the next step's base
    gamma u1 + A^-1 M w(u1, v1) + (u1 - base) is needed only at x_c(t_{k+2}) = ``x2``, so
    N . A^-1 M w = (A^-1 N) . M w with the local adjoint A^-1 N (``y_n``, and A^-1 dN/dx in
    ``y_dn``; both as for :func:`local_solve`). out (12,) = offset (s, s_dot, s_free,
    s_dot_free, c_s, c_s_dot) then slope (c_s, c_s_dot do not depend on F: 0).
    """
    count2 = contact_shape(x2, nodes, element_dofs, hermite, dofs2, n2, dn2)
    local_solve(rows, cols, inv_diag, dofs2[:count2], n2[:count2], y_n, n_span)
    local_solve(rows, cols, inv_diag, dofs2[:count2], dn2[:count2], y_dn, dn_span)
    lo = min(n_span[0], dn_span[0])
    hi = max(n_span[1], dn_span[1])
    work = np.empty(hi - lo + 2 * mt.shape[1])
    _map_pass(mt, y_n, y_dn, lo, hi, work, False, u_free, z, z_lo, z_hi, base, u, v,
              u_static, dofs1, n1, dn1, count1, dofs2, n2, dn2, count2, c_wu, c_wv, gamma,
              speed, dt, out, 0)
    _map_pass(mt, y_n, y_dn, lo, hi, work, True, u_free, z, z_lo, z_hi, base, u, v,
              u_static, dofs1, n1, dn1, count1, dofs2, n2, dn2, count2, c_wu, c_wv, gamma,
              speed, dt, out, 6)
    c_s = 0.0
    c_slope = 0.0
    for m in range(count2):
        c_s += n2[m] * y_n[dofs2[m]]
        c_slope += dn2[m] * y_n[dofs2[m]]
    out[4] = c_s
    out[5] = 2.0 / dt * c_s + speed * c_slope
    out[10] = 0.0
    out[11] = 0.0

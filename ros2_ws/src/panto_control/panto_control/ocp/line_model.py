"""The elastic line as the optimizer sees it: a linear Newmark step and its transpose.

For a fixed set of taut droppers the line is linear about its static state:

    M a + C v + K d = e(x_c) F,       e(x) the Hermite load vector of the contact wire at x,

integrated by the implicit Newmark average-acceleration rule at the step h (the simulator's
scheme, :mod:`panto_sim.catenary`), with K_eff = K + (2/h) C + (4/h^2) M
factorized once (banded Cholesky after a reverse Cuthill-McKee ordering):

    d_free = K_eff^-1 [M (4/h^2 d + 4/h v + a) + C (2/h d + v)],   g = K_eff^-1 e(x_{k+1})
    d_{k+1} = d_free + g F_{k+1},  v_{k+1} = 2/h (d_{k+1} - d_k) - v_k,
    a_{k+1} = 4/h^2 (d_{k+1} - d_k) - 4/h v_k - a_k.

The damping is Rayleigh's, C = alpha M + beta K, so with K_eff = c_k K + c_m M
(c_k = 1 + 2 beta/h, c_m = 4/h^2 + 2 alpha/h) the step needs one product with M:

    K_eff^-1 [M x1 + C x2] = K_eff^-1 M (x1 + q x2) + r x2,   q = alpha - beta c_m / c_k,
    r = beta / c_k,

and the transposed step C w = q M w + r K_eff w (the simulator's kernels use the same
identity, :func:`panto_sim.catenary.kernels.prepare_step`).

The contact point: s = s_0(x) + e(x)^T d (s_0 the static profile), s_dot = e^T v + V (s_0'
+ e'^T d) (the convective term at speed V). :meth:`LinearLine.prediction` gives the affine
map of the step in F_{k+1} that the coupled step of :mod:`panto_sim.catenary.coupling` uses,
:meth:`LinearLine.transpose_step` the adjoint of one step (K_eff, M, C symmetric, so the
transposed factorization is the same one). ROS-free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from panto_sim.catenary.banded import (
    BandedCholesky,
    band_to_sparse,
    lower_band,
    solve_into,
    symv_into,
)
from panto_sim.catenary.kernels import local_solve

_jit = numba.njit(cache=True, fastmath=False, nogil=True)

#: Position of the step coefficients (a1, a2, b1, V, q, r) in :attr:`LinearLine.kernel`.
KERNEL_COEF = 4


@_jit
def local_band_solve(rows, cols, inv_diag, idx, weights, out):
    """out = K_eff^-1 e for e = sum weights e_idx (zero weights: padding), zero where the
    solution is ~0 (:func:`panto_sim.catenary.kernels.local_solve`: K_eff is dominated by
    4/h^2 M, so its inverse applied to a point load decays by orders of magnitude per
    element)."""
    out[:] = 0.0
    local_solve(rows, cols, inv_diag, idx, weights, out, np.zeros(2, dtype=np.int64))


@_jit
def _dot4(idx, N, x):
    acc = 0.0
    for q in range(idx.shape[0]):
        acc += N[q] * x[idx[q]]
    return acc


@_jit
def line_predict(L, i0, N0, dN0, p0, i1, N1, dN1, p1, d, v, a, work, d_free, g, y):
    """The prediction of one step (permuted DOF): y (4,) = (s_k, s_dot_k, s_free,
    s_dot_free), d_free and g = K_eff^-1 e(x_{k+1}); returns (c_s, c_s_dot).

    ``L`` = (K_eff's factor rows, cols, inv_diag; M in lower band form; (a1, a2, b1, V, q,
    r)); i/N/dN: the contact wire's DOF, shape values and slopes at x_k (0) and x_{k+1}
    (1); p0/p1: the static profile (s_0, s_0') there; ``work`` (3, n) scratch.
    """
    rows, cols, inv_diag, band_m, coef = L
    a1, a2, b1, V, q_mix, r_mix = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5]
    n = d.shape[0]
    for q in range(n):
        x2 = b1 * d[q] + v[q]
        work[0, q] = a1 * d[q] + a2 * v[q] + a[q] + q_mix * x2
        work[1, q] = r_mix * x2
    symv_into(band_m, work[0], work[2])
    solve_into(rows, cols, inv_diag, work[2], d_free)
    for q in range(n):
        d_free[q] += work[1, q]
    local_band_solve(rows, cols, inv_diag, i1, N1, g)
    y[0] = p0[0] + _dot4(i0, N0, d)
    y[1] = _dot4(i0, N0, v) + V * (p0[1] + _dot4(i0, dN0, d))
    y[2] = p1[0] + _dot4(i1, N1, d_free)
    vf = 0.0
    for q in range(i1.shape[0]):
        j = i1[q]
        vf += N1[q] * (b1 * (d_free[j] - d[j]) - v[j])
    y[3] = vf + V * (p1[1] + _dot4(i1, dN1, d_free))
    c_s = _dot4(i1, N1, g)
    return c_s, b1 * c_s + V * _dot4(i1, dN1, g)


@_jit
def line_advance(L, d, v, a, d_free, g, force):
    """The state at k+1 in place with F_{k+1} = ``force`` on the wire."""
    coef = L[KERNEL_COEF]
    a1, a2, b1 = coef[0], coef[1], coef[2]
    for q in range(d.shape[0]):
        d1 = d_free[q] + g[q] * force
        dd = d1 - d[q]
        a[q] = a1 * dd - a2 * v[q] - a[q]
        v[q] = b1 * dd - v[q]
        d[q] = d1


@_jit
def line_force_adjoint(L, lam_d, lam_v, lam_a, g):
    """dJ/dF_{k+1} through the line: (lam_d + 2/h lam_v + 4/h^2 lam_a)^T g."""
    coef = L[KERNEL_COEF]
    acc = 0.0
    for q in range(g.shape[0]):
        acc += (lam_d[q] + coef[2] * lam_v[q] + coef[0] * lam_a[q]) * g[q]
    return acc


@_jit
def line_transpose(L, i0, N0, dN0, i1, N1, dN1, lam_d, lam_v, lam_a, lam_y, work):
    """Adjoint of one step and of its outputs y_k, in place (lam at k+1 -> at k).

    One K_eff solve (K_eff, M, C symmetric: the transposed factorization is the same).
    """
    rows, cols, inv_diag, band_m, coef = L
    a1, a2, b1, V, q_mix, r_mix = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5]
    n = lam_d.shape[0]
    for q in range(n):
        work[0, q] = lam_d[q] + b1 * lam_v[q] + a1 * lam_a[q]
    for q in range(i1.shape[0]):
        work[0, i1[q]] += (lam_y[2] + b1 * lam_y[3]) * N1[q] + V * lam_y[3] * dN1[q]
    solve_into(rows, cols, inv_diag, work[0], work[1])       # w = K_eff^-1 t
    symv_into(band_m, work[1], work[2])                      # M w
    for q in range(n):
        Mw = work[2, q]
        Cw = q_mix * Mw + r_mix * work[0, q]                 # C w = q M w + r t
        lv, la = lam_v[q], lam_a[q]
        lam_d[q] = a1 * Mw + b1 * Cw - b1 * lv - a1 * la
        lam_v[q] = a2 * Mw + Cw - lv - a2 * la
        lam_a[q] = Mw - la
    for q in range(i0.shape[0]):
        lam_d[i0[q]] += lam_y[0] * N0[q] + V * lam_y[1] * dN0[q]
        lam_v[i0[q]] += lam_y[1] * N0[q]
    for q in range(i1.shape[0]):
        lam_d[i1[q]] -= b1 * lam_y[3] * N1[q]
        lam_v[i1[q]] -= lam_y[3] * N1[q]


@_jit
def line_load(L, i1, N1, g):
    """g = K_eff^-1 e(x) for the contact vector (i1, N1)."""
    local_band_solve(L[0], L[1], L[2], i1, N1, g)


@dataclass
class LineState:
    """Displacement d, velocity v, acceleration a about the static state (n,) each [SI]."""

    d: np.ndarray
    v: np.ndarray
    a: np.ndarray

    @classmethod
    def rest(cls, n: int) -> 'LineState':
        return cls(np.zeros(n), np.zeros(n), np.zeros(n))

    def copy(self) -> 'LineState':
        return LineState(self.d.copy(), self.v.copy(), self.a.copy())


def _bandwidth(A) -> int:
    A = A.tocoo()
    return int(np.max(np.abs(A.row - A.col))) if A.nnz else 0


class LinearLine:
    """A linear line (M, K, Rayleigh damping) with a moving contact point, Newmark-integrated
    at step h.

    Parameters
    ----------
    M, K : sparse or dense (n, n), symmetric
        Mass and stiffness of the free DOF (taut droppers included in K).
    h : float
        Time step [s].
    contact : callable
        ``contact(x) -> (index, N, dN)``: the DOF indices of the contact wire's element at x
        [m] and the Hermite shape values N(x) and slopes dN/dx there (w = N^T d[index]).
    alpha, beta : float
        Rayleigh damping C = alpha M + beta K [1/s, s].
    x0, speed : float
        Contact position at t = 0 [m] and speed V [m/s]: x_c(t_k) = x0 + V k h.
    profile : callable, optional
        ``profile(x) -> (s_0, s_0')``: the static height of the contact wire at x relative to
        its design height [m] and its slope; default 0.

    States (:class:`LineState`) are in the line's own DOF order (a reverse Cuthill-McKee
    permutation of the given one, :attr:`perm`), the order of the compiled kernels.
    """

    def __init__(self, M, K, h, contact, alpha=0.0, beta=0.0, x0=0.0, speed=0.0,
                 profile=None):
        M, K = (sp.csr_matrix(np.asarray(a) if not sp.issparse(a) else a) for a in (M, K))
        self.n = M.shape[0]
        self.h = float(h)
        self.alpha, self.beta = float(alpha), float(beta)
        self.alpha1, self.alpha2, self.beta1 = 4.0 / h ** 2, 4.0 / h, 2.0 / h
        C = (self.alpha * M + self.beta * K).tocsr()
        K_eff = (K + self.beta1 * C + self.alpha1 * M).tocsr()
        perm = reverse_cuthill_mckee(K_eff, symmetric_mode=True).astype(np.int64)
        K_perm, original = K_eff[perm][:, perm], _bandwidth(K_eff)
        bandwidth = _bandwidth(K_perm)
        if bandwidth >= original:                              # already banded: keep it
            perm, K_perm, bandwidth = np.arange(self.n, dtype=np.int64), K_eff, original
        self.perm = perm
        self.inv_perm = np.empty_like(perm)
        self.inv_perm[perm] = np.arange(self.n)
        self.M, self.C, self.K = (A[perm][:, perm].tocsr() for A in (M, C, K))
        self.bandwidth = bandwidth
        factor = BandedCholesky(lower_band(K_perm, bandwidth))
        self.x0, self.speed = float(x0), float(speed)
        self._contact, self._profile = contact, profile
        c_k = 1.0 + self.beta1 * self.beta
        c_m = self.alpha1 + self.beta1 * self.alpha
        coef = np.array([self.alpha1, self.alpha2, self.beta1, self.speed,
                         self.alpha - self.beta * c_m / c_k, self.beta / c_k])
        self.kernel = (factor.rows, factor.cols, factor.inv_diag, lower_band(self.M, bandwidth),
                       coef)
        self._work = np.empty((3, self.n))

    # -- geometry ----------------------------------------------------------------------
    def contact_x(self, k) -> float:
        """x_c(t_k) = x0 + V k h [m]."""
        return self.x0 + self.speed * k * self.h

    def contact(self, x):
        """(index, N, dN) of the contact wire at x, in the line's DOF order."""
        idx, N, dN = self._contact(x)
        return (self.inv_perm[np.asarray(idx, dtype=np.int64)],
                np.asarray(N, dtype=float), np.asarray(dN, dtype=float))

    def profile(self, x):
        """(s_0, s_0') static height [m] and slope of the contact wire at x."""
        return (0.0, 0.0) if self._profile is None else tuple(map(float, self._profile(x)))

    def contact_table(self, steps: int):
        """Contact vectors and profile at x_c(t_k), k = 0..steps: (index (steps+1, 4) int64,
        N, dN (steps+1, 4), profile (steps+1, 2)); missing entries (pinned DOF) are 0."""
        idx = np.zeros((steps + 1, 4), dtype=np.int64)
        N, dN = np.zeros((steps + 1, 4)), np.zeros((steps + 1, 4))
        prof = np.zeros((steps + 1, 2))
        for k in range(steps + 1):
            x = self.contact_x(k)
            i, n_, dn = self.contact(x)
            idx[k, :i.size], N[k, :i.size], dN[k, :i.size] = i, n_, dn
            prof[k] = self.profile(x)
        return idx, N, dN, prof

    def load_vector(self, x) -> np.ndarray:
        """e(x) (n,): the Hermite load vector of a unit upward force at x."""
        e = np.zeros(self.n)
        idx, N, _ = self.contact(x)
        np.add.at(e, idx, N)
        return e

    def solve(self, b) -> np.ndarray:
        """K_eff^-1 b (K_eff symmetric: also the transposed solve)."""
        out = np.empty(self.n)
        solve_into(*self.kernel[:3], np.ascontiguousarray(b, dtype=float), out)
        return out

    def contact_point(self, state: LineState, x):
        """(s, s_dot) at x for the line state (static profile plus dynamic part)."""
        idx, N, dN = self.contact(x)
        s0, ds0 = self.profile(x)
        return (s0 + N @ state.d[idx],
                N @ state.v[idx] + self.speed * (ds0 + dN @ state.d[idx]))

    def _at(self, k):
        idx, N, dN = self.contact(self.contact_x(k))
        return idx, N, dN, np.array(self.profile(self.contact_x(k)))

    # -- the step ----------------------------------------------------------------------
    def prediction(self, state: LineState, k: int):
        """The affine prediction of the step k -> k+1.

        Returns ``(y, c_s, c_s_dot, d_free, g)``: y = (s_k, s_dot_k, s_free, s_dot_free)
        (4,), the compliances d s_{k+1}/dF, d s_dot_{k+1}/dF, and the free displacement and
        g = K_eff^-1 e(x_{k+1}) for :meth:`advance`.
        """
        i0, N0, dN0, p0 = self._at(k)
        i1, N1, dN1, p1 = self._at(k + 1)
        d_free, g, y = np.empty(self.n), np.empty(self.n), np.empty(4)
        c_s, c_sd = line_predict(self.kernel, i0, N0, dN0, p0, i1, N1, dN1, p1, state.d,
                                 state.v, state.a, self._work, d_free, g, y)
        return y, c_s, c_sd, d_free, g

    def prediction_g(self, k: int) -> np.ndarray:
        """g = K_eff^-1 e(x_{k+1}) of the step k -> k+1 alone."""
        return self.solve(self.load_vector(self.contact_x(k + 1)))

    def advance(self, state: LineState, d_free, g, force) -> LineState:
        """The state at k+1 with F_{k+1} = ``force`` [N] on the wire (upward positive)."""
        new = state.copy()
        line_advance(self.kernel, new.d, new.v, new.a, d_free, g, float(force))
        return new

    def transpose_step(self, lam: LineState, lam_y, k: int) -> LineState:
        """Adjoint of the step k -> k+1 and of its inputs y_k (one solve).

        ``lam`` = dJ/d(line state at k+1) (total), ``lam_y`` (4,) = dJ/dy_k (y of
        :meth:`prediction`). Returns dJ/d(line state at k) through the step's free response
        and the outputs y_k; the force's share is :meth:`force_adjoint`.
        """
        i0, N0, dN0, _ = self._at(k)
        i1, N1, dN1, _ = self._at(k + 1)
        new = lam.copy()
        line_transpose(self.kernel, i0, N0, dN0, i1, N1, dN1, new.d, new.v, new.a,
                       np.asarray(lam_y, dtype=float), self._work)
        return new

    def force_adjoint(self, lam: LineState, g) -> float:
        """dJ/dF_{k+1} through the line: (lam_d + 2/h lam_v + 4/h^2 lam_a)^T g_{k+1}
        (``lam`` at k+1, g = K_eff^-1 e(x_{k+1}) of :meth:`prediction`)."""
        return line_force_adjoint(self.kernel, lam.d, lam.v, lam.a, g)


def linear_line_of(line) -> LinearLine:
    """The taut-dropper LinearLine of a :class:`panto_sim.catenary.line.ElasticLine`.

    Its matrices (M, K; C = alpha M + beta K), step dt, contact start and speed, the
    contact wire's Hermite interpolation and the static profile (the static displacement
    interpolated the same way): the same Newmark step as the line's while no dropper is
    slack.
    """
    M, K = band_to_sparse(line.M).tocsr(), band_to_sparse(line.K).tocsr()
    structure, u_static = line.structure, line.u_static

    def contact(x):
        return structure.interpolation(structure.contact, x)

    def profile(x):
        dofs, n, dn = contact(x)
        return float(n @ u_static[dofs]), float(dn @ u_static[dofs])

    return LinearLine(M, K, line.dt, contact, alpha=line.alpha, beta=line.beta, x0=line.x0,
                      speed=line.speed, profile=profile)

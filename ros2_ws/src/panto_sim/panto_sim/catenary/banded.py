"""Compiled (numba) banded linear algebra of the elastic line.

Symmetric matrices are stored in the lower band form ``ab[k, j] = A[j + k, j]``
(k = 0..b, the LAPACK/scipy ``lower=True`` layout). The Cholesky factor A = L L^T is kept
in two row-major copies for the two triangular sweeps:

* ``rows[i, m] = L[i, i - b + m]`` (m = 0..b; ``rows[i, b]`` is the diagonal) - forward;
* ``cols[i, k] = L[i + k, i]`` (k = 0..b; ``cols[i, 0]`` is the diagonal) - backward;

and the reciprocal diagonal ``inv_diag``. Cost of one solve: 2 n (b + 1) multiply-adds.
"""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, fastmath=False, nogil=True)


@_jit
def _cholesky(ab, rows):
    """Banded Cholesky: fills ``rows`` (see module doc); returns the first bad pivot or -1."""
    b = ab.shape[0] - 1
    n = ab.shape[1]
    for i in range(n):
        for m in range(b + 1):
            rows[i, m] = 0.0
    for i in range(n):
        lo = max(0, i - b)
        for j in range(lo, i + 1):
            acc = ab[i - j, j]
            # sum over k of L[i, k] L[j, k], k from max(i, j) - b = i - b to j - 1
            for k in range(lo, j):
                acc -= rows[i, k - i + b] * rows[j, k - j + b]
            if j == i:
                if not acc > 0.0:
                    return i
                rows[i, b] = np.sqrt(acc)
            else:
                rows[i, j - i + b] = acc / rows[j, b]
    return -1


@_jit
def _columns(rows, cols):
    b = rows.shape[1] - 1
    n = rows.shape[0]
    for i in range(n):
        for k in range(b + 1):
            cols[i, k] = rows[i + k, b - k] if i + k < n else 0.0


@_jit
def solve_into(rows, cols, inv_diag, rhs, out):
    """out = A^-1 rhs with the factor of :func:`factorize` (``out`` may be ``rhs``)."""
    b = rows.shape[1] - 1
    n = rows.shape[0]
    for i in range(n):
        acc = rhs[i]
        lo = max(0, i - b)
        for j in range(lo, i):
            acc -= rows[i, j - i + b] * out[j]
        out[i] = acc * inv_diag[i]
    for i in range(n - 1, -1, -1):
        acc = out[i]
        hi = min(n - 1, i + b)
        for j in range(i + 1, hi + 1):
            acc -= cols[i, j - i] * out[j]
        out[i] = acc * inv_diag[i]


@_jit
def symv_into(ab, x, out):
    """out = A x for a symmetric band matrix in lower form ``ab`` (``out`` is not ``x``)."""
    b = ab.shape[0] - 1
    n = ab.shape[1]
    for i in range(n):
        out[i] = ab[0, i] * x[i]
    for k in range(1, b + 1):
        for j in range(n - k):
            a = ab[k, j]
            out[j + k] += a * x[j]
            out[j] += a * x[j + k]


def lower_band(A, bandwidth: int) -> np.ndarray:
    """The lower band form (bandwidth + 1, n) of a symmetric sparse or dense matrix whose
    entries all lie within ``bandwidth`` of the diagonal."""
    import scipy.sparse as sp

    A = sp.coo_matrix(A)
    lower = A.row >= A.col
    if np.any(np.abs(A.row - A.col) > bandwidth):
        raise ValueError(f'matrix entries beyond the bandwidth {bandwidth}')
    ab = np.zeros((bandwidth + 1, A.shape[0]))
    np.add.at(ab, (A.row[lower] - A.col[lower], A.col[lower]), A.data[lower])
    return ab


class BandedCholesky:
    """The Cholesky factor of a symmetric positive definite band matrix (lower form)."""

    def __init__(self, ab: np.ndarray):
        ab = np.ascontiguousarray(ab, dtype=np.float64)
        n = ab.shape[1]
        b = ab.shape[0] - 1
        self.n, self.bandwidth = n, b
        self.rows = np.zeros((n, b + 1))
        bad = _cholesky(ab, self.rows)
        if bad >= 0:
            raise np.linalg.LinAlgError(f'band matrix not positive definite (pivot {bad})')
        self.cols = np.zeros((n, b + 1))
        _columns(self.rows, self.cols)
        self.inv_diag = 1.0 / self.rows[:, b]

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """A^-1 rhs for a vector or, column by column, a (n, m) array."""
        rhs = np.asarray(rhs, dtype=np.float64)
        if rhs.ndim == 1:
            out = np.empty(self.n)
            solve_into(self.rows, self.cols, self.inv_diag, np.ascontiguousarray(rhs), out)
            return out
        out = np.empty_like(rhs)
        column = np.empty(self.n)
        for m in range(rhs.shape[1]):
            solve_into(self.rows, self.cols, self.inv_diag, np.ascontiguousarray(rhs[:, m]),
                       column)
            out[:, m] = column
        return out


def symv(ab: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x for a symmetric band matrix in lower form."""
    out = np.empty(ab.shape[1])
    symv_into(ab, np.ascontiguousarray(x, dtype=np.float64), out)
    return out


def band_to_sparse(ab: np.ndarray):
    """The full symmetric matrix of a lower band form, as scipy CSC (tests, baselines)."""
    import scipy.sparse as sp

    b, n = ab.shape[0] - 1, ab.shape[1]
    diagonals = [ab[0]] + [ab[k, :n - k] for k in range(1, b + 1)]
    lower = sp.diags(diagonals, [-k for k in range(b + 1)], shape=(n, n), format='csc')
    return (lower + sp.triu(lower.T, 1)).tocsc()

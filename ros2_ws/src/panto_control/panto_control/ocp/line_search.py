"""Line search of the adjoint method: steps 5-7 of the paper's Sect. 5.2 (eq. 85).

Minimizes phi(alpha) = J(u + alpha e) along a descent direction e (phi'(0) = G^T e < 0):

* step 5, Taylor-series initial step (:func:`taylor_step`): the second-order Taylor model
  phi(alpha) ~ phi(0) + alpha phi'(0) + alpha^2 c / 2 with the exact directional derivative
  phi'(0) from the adjoint gradient and a curvature estimate c (from the previous iteration,
  see :mod:`panto_control.ocp.optimizer`) gives alpha_0 = -phi'(0) / c. One evaluation at alpha_0
  then refits c from the observed value, so for a quadratic J the refitted minimizer is exact;
* step 6, bracketing (:func:`bracket`): golden-section expansion with parabolic extrapolation
  (Numerical Recipes' ``mnbrak`` scheme) seeded with the Taylor points, or back-tracking by the
  refitted model when phi(alpha_0) >= phi(0), until a < b < c with phi(b) < phi(a), phi(c);
* step 7, minimization (:func:`brent`): Brent's method (golden section + inverse parabolic
  interpolation, R. P. Brent 1973) on the bracket, started from the three bracket points so
  that its first step is already parabolic.

All functions are generic (any scalar function of one variable) and ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Golden ratio 1.618... used for the expansion; its conjugate 0.381966 for golden sections.
GOLD = 0.5 * (1.0 + math.sqrt(5.0))
CGOLD = 0.5 * (3.0 - math.sqrt(5.0))
#: Largest parabolic extrapolation, in units of the current bracket width.
GLIMIT = 100.0
#: Smallest Taylor back-tracking factor per back-track (keeps the shrink geometric).
SHRINK_MIN = 0.05
TINY = 1e-300


class LineSearchError(RuntimeError):
    """No decrease of the function could be found along the direction."""


@dataclass
class LineSearchResult:
    """Outcome of :func:`line_search`.

    Attributes
    ----------
    alpha : float
        Accepted step (phi(alpha) < phi(0) whenever ``success``).
    value : float
        phi(alpha).
    evaluations : int
        Function evaluations spent (Taylor trial, bracketing and Brent).
    alpha0 : float
        The Taylor-series initial step of step 5.
    success : bool
        False when no point with phi < phi(0) was found.
    """

    alpha: float
    value: float
    evaluations: int
    alpha0: float
    success: bool


class _Counted:
    """phi with an evaluation counter and a hard limit."""

    def __init__(self, phi, limit):
        self.phi, self.limit, self.count = phi, limit, 0

    def __call__(self, alpha):
        self.count += 1
        value = float(self.phi(alpha))
        return value if math.isfinite(value) else math.inf

    @property
    def exhausted(self):
        return self.count >= self.limit


def taylor_step(slope: float, curvature: float) -> float:
    """Minimizer -phi'(0)/c of the second-order Taylor model (step 5); inf if c <= 0."""
    if not (curvature > 0.0 and math.isfinite(curvature)):
        return math.inf
    return -slope / curvature


def fitted_curvature(f0: float, slope: float, alpha: float, f_alpha: float) -> float:
    """c of the parabola through (0, f0) with slope phi'(0) = slope and (alpha, f_alpha)."""
    return 2.0 * (f_alpha - f0 - alpha * slope) / (alpha * alpha)


def bracket(phi, a, fa, b, fb, c=None, max_eval=50):
    """Golden-section expansion (step 6) from a, b with fb < fa, toward b.

    Parameters
    ----------
    phi : callable
        Function of one variable.
    a, fa, b, fb : float
        Start points and values, fb < fa.
    c : float, optional
        First trial beyond b (default b + GOLD (b - a)); must lie beyond b.
    max_eval : int
        Evaluation limit.

    Returns
    -------
    (a, b, c, fa, fb, fc, evaluations)
        A bracket: b between a and c, fb < fa and fb <= fc.

    Raises
    ------
    LineSearchError
        If no bracket is found within ``max_eval`` evaluations (e.g. unbounded below).
    """
    if not fb < fa:
        raise ValueError('bracket needs fb < fa')
    count = 0
    if c is None or not (c - b) * (b - a) > 0.0:
        c = b + GOLD * (b - a)
    fc = phi(c)
    count += 1
    while not fb <= fc:
        if count >= max_eval:
            raise LineSearchError(f'no bracket of the minimum within {max_eval} evaluations '
                                  f'(function decreasing up to step {c:.3e})')
        # Parabolic extrapolation through a, b, c, limited to GLIMIT widths.
        r = (b - a) * (fb - fc)
        q = (b - c) * (fb - fa)
        denom = 2.0 * math.copysign(max(abs(q - r), TINY), q - r)
        x = b - ((b - c) * q - (b - a) * r) / denom
        xlim = b + GLIMIT * (c - b)
        if (b - x) * (x - c) > 0.0:                 # parabolic x between b and c
            fx = phi(x)
            count += 1
            if fx < fc:                              # minimum between b and c
                return b, x, c, fb, fx, fc, count
            if fx > fb:                              # minimum between a and x
                return a, b, x, fa, fb, fx, count
            x = c + GOLD * (c - b)                   # parabola useless: golden step
            fx = phi(x)
            count += 1
        elif (c - x) * (x - xlim) > 0.0:            # x between c and the limit
            fx = phi(x)
            count += 1
            if fx < fc:
                b, c, x = c, x, x + GOLD * (x - c)
                fb, fc, fx = fc, fx, phi(x)
                count += 1
        elif (x - xlim) * (xlim - c) >= 0.0:        # beyond the limit: clip
            x = xlim
            fx = phi(x)
            count += 1
        else:                                        # wrong side: golden step
            x = c + GOLD * (c - b)
            fx = phi(x)
            count += 1
        a, b, c = b, c, x
        fa, fb, fc = fb, fc, fx
    return a, b, c, fa, fb, fc, count


def brent(phi, a, b, c, fa, fb, fc, rtol=1e-4, atol=1e-12, max_eval=50,
          parabolic_exit=True):
    """Brent's method (step 7) on the bracket a, b, c (b between, fb < fa, fb <= fc).

    Stops when the bracket around the best point x is within 2 tol of x, tol = rtol |x| +
    atol, or after ``max_eval`` evaluations. The first step is the parabola through the three
    bracket points (exact for a quadratic). With ``parabolic_exit`` it also stops as soon as
    an (accepted) parabolic step is shorter than tol: x is then within tol of the vertex of
    the parabola through its best three points, and Brent's remaining steps would only
    shrink the bracket around it (they cost evaluations without moving x by more than tol).

    Returns
    -------
    (x, fx, evaluations)
    """
    lo, hi = (a, c) if a < c else (c, a)
    # best x, second best w, previous w: v.
    x, fx = b, fb
    (fw, w), (fv, v) = sorted([(fa, a), (fc, c)])
    e = hi - lo                 # distance moved on the step before last (allows a parabola)
    d = 0.0
    count = 0
    while True:
        xm = 0.5 * (lo + hi)
        tol1 = rtol * abs(x) + atol
        tol2 = 2.0 * tol1
        if abs(x - xm) <= tol2 - 0.5 * (hi - lo) or count >= max_eval:
            return x, fx, count
        take_golden = True
        if abs(e) > tol1:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            e_old = e
            e = d
            if abs(p) < abs(0.5 * q * e_old) and q * (lo - x) < p < q * (hi - x):
                d = p / q                            # parabolic step
                if parabolic_exit and abs(d) < tol1:
                    return x, fx, count
                trial = x + d
                if trial - lo < tol2 or hi - trial < tol2:
                    d = math.copysign(tol1, xm - x)
                take_golden = False
        if take_golden:
            e = (lo - x) if x >= xm else (hi - x)
            d = CGOLD * e
        trial = x + d if abs(d) >= tol1 else x + math.copysign(tol1, d)
        ft = phi(trial)
        count += 1
        if ft <= fx:
            if trial >= x:
                lo = x
            else:
                hi = x
            v, w, x = w, x, trial
            fv, fw, fx = fw, fx, ft
        else:
            if trial < x:
                lo = trial
            else:
                hi = trial
            if ft <= fw or w == x:
                v, w = w, trial
                fv, fw = fw, ft
            elif ft <= fv or v == x or v == w:
                v, fv = trial, ft


def line_search(phi, f0, slope, curvature=None, alpha_trial=None, rtol=1e-4, max_eval=40):
    """Steps 5-7: Taylor initial step, bracketing, Brent minimization of phi(alpha).

    Parameters
    ----------
    phi : callable
        phi(alpha) = J(u + alpha e); may return inf where the model cannot be evaluated.
    f0 : float
        phi(0).
    slope : float
        phi'(0) = G^T e < 0 (exact, from the adjoint gradient).
    curvature : float, optional
        Estimate of phi''(0) for the Taylor step alpha_0 = -slope / curvature.
    alpha_trial : float, optional
        Used when no positive curvature is given; default |f0| / |slope| (the step at which
        the linear model reaches zero cost; for a non-negative cost the line minimum lies
        below 2 |f0 - min| / |slope|).
    rtol : float
        Relative tolerance of Brent on alpha.
    max_eval : int
        Evaluation limit of the whole search.

    Returns
    -------
    LineSearchResult
    """
    if not slope < 0.0:
        raise ValueError(f'not a descent direction: phi\'(0) = {slope:g} >= 0')
    fun = _Counted(phi, max_eval)
    alpha0 = taylor_step(slope, curvature) if curvature is not None else math.inf
    if not math.isfinite(alpha0) or alpha0 <= 0.0:
        alpha0 = alpha_trial if alpha_trial else max(abs(f0), 1e-12) / -slope
    # Step 5: Taylor trial, refit of the curvature with the observed value.
    a_t = alpha0
    f_t = fun(a_t)
    while not math.isfinite(f_t):                   # integration failed: back off
        if fun.exhausted:
            return LineSearchResult(0.0, f0, fun.count, alpha0, False)
        a_t *= 0.1
        f_t = fun(a_t)
    # Step 6: bracketing.
    if f_t >= f0:
        # Minimum inside (0, a_t): back-track with the refitted Taylor model.
        hi, f_hi = a_t, f_t
        while True:
            c_fit = fitted_curvature(f0, slope, hi, f_hi)
            x = taylor_step(slope, c_fit)
            x = min(max(x, SHRINK_MIN * hi), 0.5 * hi) if math.isfinite(x) else 0.5 * hi
            fx = fun(x)
            if fx < f0:
                a, b, c, fa, fb, fc = 0.0, x, hi, f0, fx, f_hi
                break
            if fun.exhausted or x <= 1e-16 * alpha0:
                return LineSearchResult(0.0, f0, fun.count, alpha0, False)
            hi, f_hi = x, fx
    else:
        c_fit = fitted_curvature(f0, slope, a_t, f_t)
        x = taylor_step(slope, c_fit)
        if math.isfinite(x) and x < a_t:
            # Refitted minimizer inside (0, a_t).
            x = max(x, SHRINK_MIN * a_t)
            fx = fun(x)
            if fx <= f_t:
                a, b, c, fa, fb, fc = 0.0, x, a_t, f0, fx, f_t
            else:
                try:
                    a, b, c, fa, fb, fc, _ = bracket(fun, x, fx, a_t, f_t,
                                                     max_eval=max(max_eval - fun.count, 1))
                except LineSearchError:
                    return LineSearchResult(a_t, f_t, fun.count, alpha0, True)
        else:
            # Minimizer beyond a_t: first trial past the symmetric point of the parabola.
            first = a_t + (1.0 + GOLD) * (x - a_t) if math.isfinite(x) else None
            if first is not None:
                first = min(first, a_t + GLIMIT * a_t)
            try:
                a, b, c, fa, fb, fc, _ = bracket(fun, 0.0, f0, a_t, f_t, c=first,
                                                 max_eval=max(max_eval - fun.count, 1))
            except LineSearchError:
                return LineSearchResult(a_t, f_t, fun.count, alpha0, True)
    # Step 7: Brent on the bracket.
    x, fx, _ = brent(fun, a, b, c, fa, fb, fc, rtol=rtol, atol=1e-14 * abs(b),
                     max_eval=max(max_eval - fun.count, 0))
    if fx >= f0:
        return LineSearchResult(0.0, f0, fun.count, alpha0, False)
    return LineSearchResult(x, fx, fun.count, alpha0, True)

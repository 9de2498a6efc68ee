"""The line search of the adjoint method (steps 5-7) against scipy's scalar minimizers.

Differential test: on the same smooth 1-D functions, our bracketing + Brent and the whole
Taylor/bracket/Brent line search land on the minimizer that ``scipy.optimize.brent`` and
``scipy.optimize.minimize_scalar(method='brent')`` find (an independent implementation of
the same method, R. P. Brent 1973).
"""

import math

import numpy as np
import pytest
from scipy import optimize

from panto_control.ocp.line_search import bracket, brent, line_search

#: name, phi(alpha), phi'(alpha): unimodal on alpha > 0, minimum away from 0, not quadratic.
FUNCTIONS = {
    'exp-linear': (lambda a: math.exp(a) - 3.0 * a, lambda a: math.exp(a) - 3.0),
    'shifted-quartic': (lambda a: (a - 1.7) ** 4 + 0.2 * (a - 1.7) ** 2,
                        lambda a: 4 * (a - 1.7) ** 3 + 0.4 * (a - 1.7)),
    'cosh': (lambda a: math.cosh(2.0 * (a - 0.35)) + 0.1 * a,
             lambda a: 2.0 * math.sinh(2.0 * (a - 0.35)) + 0.1),
    'gamma-like': (lambda a: -a * math.exp(-a) + 0.05 * a,
                   lambda a: (a - 1.0) * math.exp(-a) + 0.05),
    'log-barrier': (lambda a: (a - 4.0) ** 2 / 8.0 - math.log(a + 0.5),
                    lambda a: (a - 4.0) / 4.0 - 1.0 / (a + 0.5)),
    'stiff-rational': (lambda a: 1e3 * (a - 0.002) ** 2 / (1.0 + 50.0 * a * a),
                       None),
}


def finite_or_inf(phi):
    """phi with the cost's contract: inf where it cannot be evaluated (overflow)."""
    def wrapped(a):
        try:
            return phi(a)
        except OverflowError:
            return math.inf
    return wrapped


def scipy_minimizer(phi, brack=(0.0, 1e-3)):
    """x* by scipy's Brent (tight tolerance) and by minimize_scalar; they must agree.

    ``brack``: two start points (scipy brackets downhill from them) or a bracket triple.
    """
    x1 = optimize.brent(phi, brack=brack, tol=1e-10)
    x2 = optimize.minimize_scalar(phi, bracket=brack, method='brent',
                                  options={'xtol': 1e-10}).x
    assert abs(x1 - x2) <= 1e-7 * max(1.0, abs(x1))
    return x1


@pytest.mark.parametrize('name', sorted(FUNCTIONS))
def test_bracket_and_brent_match_scipy(name):
    phi, _ = FUNCTIONS[name]
    a, b, c, fa, fb, fc, _ = bracket(phi, 0.0, phi(0.0), 1e-3, phi(1e-3))
    assert min(a, c) < b < max(a, c) and fb < fa and fb <= fc
    reference = scipy_minimizer(phi, (a, b, c))
    x, fx, _ = brent(phi, a, b, c, fa, fb, fc, rtol=1e-10, parabolic_exit=False)
    assert abs(x - reference) <= 1e-6 * max(1.0, abs(reference))
    assert fx <= phi(reference) + 1e-12 * max(1.0, abs(fx))
    # scipy's own bracket contains the same minimizer
    sa, sb, sc, *_ = optimize.bracket(phi, 0.0, 1e-3)
    assert min(sa, sc) <= reference <= max(sa, sc)


@pytest.mark.parametrize('curvature', [None, 1e-4, 1.0, 1e4])
@pytest.mark.parametrize('name', sorted(FUNCTIONS))
def test_line_search_matches_scipy(name, curvature):
    """The whole steps 5-7, whatever the Taylor curvature guess, lands on scipy's x*."""
    phi, dphi = FUNCTIONS[name]
    phi = finite_or_inf(phi)
    slope = dphi(0.0) if dphi else (phi(1e-7) - phi(-1e-7)) / 2e-7
    reference = scipy_minimizer(phi)
    rtol = 1e-7
    res = line_search(phi, phi(0.0), slope, curvature=curvature, rtol=rtol, max_eval=80)
    assert res.success
    assert res.value < phi(0.0)
    # Brent's stop: x within a few tol of the minimizer (tol = rtol |x| + atol); the cost
    # at least as low as scipy's to the second order of that distance.
    assert abs(res.alpha - reference) <= 1e-4 * max(abs(reference), 1e-3)
    assert res.value <= phi(reference) + 1e-8 * max(1.0, abs(phi(reference)))


def test_scipy_and_ours_agree_on_a_random_quartic_family():
    """Random unimodal quartics p(a) = (a - m)^4 + q (a - m)^2 + r a (q > 0)."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        m, q, r = rng.uniform(0.3, 5.0), rng.uniform(0.01, 3.0), rng.uniform(-0.5, 0.5)

        def phi(a, m=m, q=q, r=r):
            return (a - m) ** 4 + q * (a - m) ** 2 + r * a
        slope = -4 * m ** 3 - 2 * q * m + r
        reference = scipy_minimizer(phi)
        res = line_search(phi, phi(0.0), slope, rtol=1e-8, max_eval=80)
        assert res.success
        assert abs(res.alpha - reference) <= 1e-5 * reference

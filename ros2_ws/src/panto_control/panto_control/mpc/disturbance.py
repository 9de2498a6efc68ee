"""Disturbances of the model as linear functions of the support: recursive least squares.

When the plant's masses, springs or dampers differ from the model's, the model's one-step
prediction misses by a generalized force that, in the periodic regime the support imposes,
varies with the line's harmonics (a heavier pan-head: its inertia times its acceleration).
A constant disturbance removes only the static part; the dynamic part is what limits a
model-based controller. Here each disturbance channel c (uplift d_p, actuator d_u [N],
force offset F_d [N]) is modelled as

    d_c(t) = theta_c^T phi(t),
    phi(t) = [1, s(t)/S, s_dot(t)/(S w), s(t - D)/S, s_dot(t - D)/(S w)]

(S = SCALE_S, w = SCALE_W, D = ``delay``): a constant plus a linear filter of the support
with four free coefficients, enough for an arbitrary gain and phase at two harmonics
(eq. 1) without knowing their frequencies: the features come from the support preview,
so a span, dropper-pitch or speed error changes nothing. theta is fitted by recursive
least squares with exponential forgetting (memory ``memory`` [s]) and a bound on the
covariance (no wind-up on a quiet line); the horizon problem then gets d(t) over its
horizon from the previewed support. With the exact model every residual is zero and
theta stays exactly zero. ROS-free.
"""

from __future__ import annotations

import numpy as np

#: Feature scales: support amplitude [m] and angular frequency [rad/s].
SCALE_S = 0.01
SCALE_W = 2.0 * np.pi * 5.0
#: Initial covariance of the constant and of the support coefficients (a prior: no dynamic
#: disturbance until the data show one), and the bound of the covariance (trace per feature).
P_INITIAL_CONSTANT = 1e4
P_INITIAL_DYNAMIC = 1e0
P_MAX = 1e6


class SupportRegression:
    """Recursive least squares of a few outputs on the support features phi(t).

    Parameters
    ----------
    support : SupportPredictor
        Source of s, s_dot at any time (preview samples or the model).
    outputs : int
        Number of channels fitted jointly (they share the regressor).
    delay : float
        D of the delayed features [s].
    memory : float
        Forgetting time constant [s] (lambda = 1 - dt / memory per update).
    dt : float
        Time between updates [s].
    """

    def __init__(self, support, outputs: int, delay: float, memory: float, dt: float):
        self.support = support
        self.outputs = outputs
        self.delay = float(delay)
        self.forgetting = 1.0 - dt / memory
        self.n = 5
        self.reset()

    def reset(self):
        self.theta = np.zeros((self.outputs, self.n))
        self.P = np.diag([P_INITIAL_CONSTANT] + [P_INITIAL_DYNAMIC] * (self.n - 1))
        self.updates = 0

    def features(self, times) -> np.ndarray:
        """phi at ``times`` (m,): shape (m, 5)."""
        times = np.asarray(times, dtype=float)
        s, sd = self.support.values(times)
        s_d, sd_d = self.support.values(times - self.delay)
        return np.column_stack([np.ones(times.shape[0]), s / SCALE_S, sd / (SCALE_S * SCALE_W),
                                s_d / SCALE_S, sd_d / (SCALE_S * SCALE_W)])

    def feature(self, t: float) -> np.ndarray:
        """phi at one time t, shape (5,) (the scalar path: one step's observation)."""
        s, sd = self.support.value(t)
        s_d, sd_d = self.support.value(t - self.delay)
        return np.array([1.0, s / SCALE_S, sd / (SCALE_S * SCALE_W), s_d / SCALE_S,
                         sd_d / (SCALE_S * SCALE_W)])

    def value(self, t: float) -> np.ndarray:
        """d(t) at one time, shape (outputs,)."""
        if not self.theta.any():
            return np.zeros(self.outputs)
        return self.theta @ self.feature(t)

    def update(self, t: float, values) -> None:
        """One observation y (outputs,) at time t."""
        phi = self.feature(t)
        values = np.asarray(values, dtype=float)
        Pphi = self.P @ phi
        gain = Pphi / (self.forgetting + phi @ Pphi)
        residual = values - self.theta @ phi
        self.theta += np.outer(residual, gain)
        self.P = (self.P - np.outer(gain, Pphi)) / self.forgetting
        trace = np.trace(self.P)
        if trace > P_MAX * self.n:
            self.P *= P_MAX * self.n / trace
        self.updates += 1

    def predict(self, times) -> np.ndarray:
        """d(t) at ``times`` (m,): shape (m, outputs)."""
        if not self.theta.any():
            return np.zeros((len(times), self.outputs))
        return self.features(times) @ self.theta.T

    @property
    def constant(self) -> np.ndarray:
        """The constant parts theta[:, 0] (the static disturbances), shape (outputs,)."""
        return self.theta[:, 0].copy()

"""The MPC's preview on the elastic line: a reduced model identified from the catenary model.

On the elastic line the support is not known ahead: it answers the contact force. The
controller models the contact point of its own catenary description (never the plant's
pantograph) as the moving-load response plus a linear, time-invariant receptance:

    s(t_k) = s_ref(t_k) + sum_{m >= 1} h_s[m] (F_{k-m+1} - F_ref),
    s_dot(t_k) = s_dot_ref(t_k) + sum_{m >= 1} h_v[m] (F_{k-m+1} - F_ref),

(F_{j} is the force the line receives at t_j, the coupled step's F_{k+1} for the step
k -> k+1). Identified offline (:func:`identify`) on the controller's line at the plant step:

* s_ref, s_dot_ref: the contact point of the line under the constant force F_ref (the set
  point) moving with the pantograph, at the RK4 stage times of every plant step (the
  coupled step's Hermite stages);
* h_s, h_v: the response of the contact point to a unit force pulse, averaged over
  ``positions`` contact positions spread over two dropper pitches of the middle span,
  ``memory`` plant steps long (the line's state saved and restored around every pulse).

Per plan (:meth:`CatenaryPreview.refresh`) the past forces are the measured ones and the
future ones F_ref: the preview is the line's response to what it has received, the moving-
load response ahead. The measured support sample of step b - 1 (``/catenary/support``, what
the pantograph met: s(t_b)) corrects it: the preview's error there,

    e_b = s_measured(t_b) - s_model(t_b),

is added to the preview ahead, s(t_b + tau) += e_b w(tau), w = exp(-tau / ``bias_tau``)
(s_dot consistently: -e_b w / bias_tau), w = 1 with bias_tau = inf (the default: the
error held over the horizon); and the error of s_dot there, e'_b, as a rate that decays
with ``rate_tau`` (RATE_TAU = 50 ms):

    s(t_b + tau) += e'_b rate_tau (1 - exp(-tau / rate_tau)),
    s_dot(t_b + tau) += e'_b exp(-tau / rate_tau).

(bias_tau = 0: no correction at all). They are what the reduced model misses: its
receptance is one average over contact positions, while the line's changes with the
contact position (a pulse 0.33 m further on, within one 1 m element, answers up to 40 %
more, docs/mpc.md), and a line that differs from the controller's (a tension error, a hard
point, a leading pantograph's wave) shows there. The samples go into the controller's
:class:`panto_control.mpc.support.SupportPredictor`, so the horizon problem does not see
the line's answer to its own future forces (feeding the previous plan's predicted forces
instead, a fixed-point iteration across intervals, diverged on the reference line: the
wire's static compliance times k3 is ~7).

``fine`` (default FINE_INTERVALS): the controller's horizon problem on this line carries
one u per model step in its first ``fine`` intervals
(:class:`panto_control.mpc.elastic_horizon.ElasticHorizonProblem`). ROS-free.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba
import numpy as np

_jit = numba.njit(cache=True, fastmath=False, nogil=True)
#: Control intervals of the horizon with one u per model step on the elastic line.
FINE_INTERVALS = 2
#: Decay [s] of the measured s_dot error carried ahead (the module docstring).
RATE_TAU = 0.05


@dataclass
class Identification:
    """The reduced contact-point model of a line at plant step dt.

    s_ref, sd_ref : (N, 3) the moving-load response at the stage times of every step;
    h_s, h_v : (memory,) receptance of s, s_dot at t_{k+1}.. to the force at t_{k+1};
    F_ref : the constant force of the reference run [N]; dt [s].
    """

    s_ref: np.ndarray
    sd_ref: np.ndarray
    h_s: np.ndarray
    h_v: np.ndarray
    F_ref: float
    dt: float


def _support_run(line, forces, s3, sd3, saves=(), saved=None):
    """Advance ``line`` from its state with forces[j] for step j -> j+1 into the stage
    samples s3, sd3 (n, 3) of s and s_dot as the coupled step sees them; the line's state
    is saved (before the step) at the steps in ``saves`` into ``saved``."""
    from panto_sim.catenary.coupling import hermite_stages, prediction_vector

    for j in range(len(forces)):
        if j in saves:
            saved[j] = line.save()
        p = prediction_vector(line.predict())
        hermite_stages(p, float(forces[j]), line.dt, s3[j], sd3[j])
        line.advance(float(forces[j]))


def identify(description, dt: float, steps: int, F_ref: float, memory: int = 600,
             positions: int = 8) -> Identification:
    """Identify the reduced model of ``description`` at plant step dt (see the module)."""
    from panto_sim.catenary.line import ElasticLine

    line = ElasticLine(description, dt)
    span, pitch = description.span_length, description.dropper_spacing
    x_start = description.spans // 2 * span + description.dropper_first   # a middle span
    starts = [int(round((x_start + (i + 0.5) * 2 * pitch / positions - line.x0)
                        / (line.speed * dt))) for i in range(positions)]
    total = max(steps, max(starts)) + memory + 2
    s_ref, sd_ref = np.empty((total, 3)), np.empty((total, 3))
    saved = {}
    _support_run(line, np.full(total, F_ref), s_ref, sd_ref, set(starts), saved)
    h_s, h_v = np.zeros(memory), np.zeros(memory)
    s3, sd3 = np.empty((memory, 3)), np.empty((memory, 3))
    forces = np.full(memory, F_ref)
    forces[0] += 1.0                                     # 1 N more at t_{j0+1}
    for j0 in starts:
        line.restore(saved[j0])
        _support_run(line, forces, s3, sd3)
        # the response at t_{j0+m}, m = 1..memory: the end stage of step j0+m-1
        h_s += (s3[:, 2] - s_ref[j0:j0 + memory, 2]) / positions
        h_v += (sd3[:, 2] - sd_ref[j0:j0 + memory, 2]) / positions
    return Identification(s_ref, sd_ref, h_s, h_v, float(F_ref), float(dt))


@functools.lru_cache(maxsize=2)
def identified(description, dt: float, steps: int, F_ref: float) -> Identification:
    """:func:`identify` with the defaults, once per process for one line, grid and set
    point (a sweep's MPC cases share it; the model is only read)."""
    return identify(description, dt, steps, F_ref)


@_jit
def _convolve(h_s, h_v, dF, first, count, out_s, out_v):
    """out_s[i] = sum_{m=1..M} h_s[m-1] dF[first + i - m + 1] (dF outside its range: 0),
    out_v likewise with h_v; the terms in increasing m, those of dF's range only."""
    M = h_s.shape[0]
    n = dF.shape[0]
    for i in range(count):
        k = first + i
        acc_s = 0.0
        acc_v = 0.0
        for m in range(max(1, k - n + 2), min(M, k + 1) + 1):     # 0 <= j = k-m+1 < n
            j = k - m + 1
            acc_s += h_s[m - 1] * dF[j]
            acc_v += h_v[m - 1] * dF[j]
        out_s[i] = acc_s
        out_v[i] = acc_v


@_jit
def _preview_stages(s_ref, sd_ref, first, dt, ds, dv, correct, s_meas, sd_meas, bias_tau,
                    rate_tau, s3, sd3):
    """The preview's stage samples (s3, sd3) of the steps first .. first + count - 1 from
    the reference run and its corrections ds, dv at t_first .. t_{first+count}; with
    ``correct``, the measured error at t_first carried ahead (decay bias_tau, the rate's
    rate_tau; the module docstring). ds and dv are updated in place."""
    count = s3.shape[0]
    if correct:
        error = s_meas - (s_ref[first, 0] + ds[0])
        for i in range(count + 1):
            if math.isfinite(bias_tau):
                decay = math.exp(-(dt * i) / bias_tau)
                ds[i] += error * decay
                dv[i] -= error / bias_tau * decay
            else:
                ds[i] += error
        if rate_tau > 0.0:
            rate = sd_meas - (sd_ref[first, 0] + dv[0])
            for i in range(count + 1):
                decay = math.exp(-(dt * i) / rate_tau)
                ds[i] += rate * rate_tau * (1.0 - decay)
                dv[i] += rate * decay
    for i in range(count):
        j = first + i
        s3[i, 0], sd3[i, 0] = s_ref[j, 0] + ds[i], sd_ref[j, 0] + dv[i]
        s3[i, 2], sd3[i, 2] = s_ref[j, 2] + ds[i + 1], sd_ref[j, 2] + dv[i + 1]
        s3[i, 1] = s_ref[j, 1] + 0.5 * (ds[i] + ds[i + 1]) + 0.125 * dt * (dv[i] - dv[i + 1])
        sd3[i, 1] = sd_ref[j, 1] + 1.5 * (ds[i + 1] - ds[i]) / dt - 0.25 * (dv[i] + dv[i + 1])


class CatenaryPreview:
    """Preview samples from the identified model and the measured forces.

    ``observe_force(k, F_k)`` records the force the line received at t_k;
    ``observe_support(j, s3, sd3)`` the support sample of step j the pantograph met;
    ``refresh(support, first, count)`` puts the samples of the plant steps
    first .. first + count - 1 into ``support`` (a SupportPredictor); forces not yet
    measured are F_ref; with the sample of step first - 1 measured, the preview carries
    its error ahead (the module docstring; ``bias_tau`` [s], 0 = no correction).
    """

    def __init__(self, model: Identification, bias_tau: float = math.inf,
                 fine: int = FINE_INTERVALS, rate_tau: float = RATE_TAU):
        self.model = model
        self.rate_tau = float(rate_tau)
        self.fine = int(fine)            # control intervals with one u per model step
        self.bias_tau = float(bias_tau)  # decay of the measured preview error ahead [s]
        n = model.s_ref.shape[0]
        self.dF = np.zeros(n + 1)
        self.known = 0                   # forces F_0 .. F_{known-1} measured
        self.measured = (-1, 0.0, 0.0)   # (step j, s, s_dot at t_{j+1}) of the newest sample

    def clear(self):
        self.dF[:] = 0.0
        self.known = 0
        self.measured = (-1, 0.0, 0.0)

    def observe_support(self, step: int, s3, sd3) -> None:
        """The support sample of plant step ``step`` as the pantograph met it."""
        if step >= self.measured[0]:
            self.measured = (int(step), float(s3[2]), float(sd3[2]))

    def observe_force(self, k: int, force: float) -> None:
        if 0 < k < self.dF.shape[0]:            # F_0 never reaches the line
            self.dF[k] = force - self.model.F_ref
            self.known = max(self.known, k + 1)

    def refresh(self, support, first: int, count: int) -> None:
        m = self.model
        last = min(first + count, m.s_ref.shape[0] - 1)
        count = last - first
        if count <= 0:
            return
        dF = self.dF[:self.known]
        ds = np.empty(count + 1)
        dv = np.empty(count + 1)
        _convolve(m.h_s, m.h_v, dF, first, count + 1, ds, dv)     # at t_first .. t_last
        correct = self.bias_tau > 0.0 and self.measured[0] == first - 1 and first >= 1
        s3, sd3 = np.empty((count, 3)), np.empty((count, 3))
        _preview_stages(m.s_ref, m.sd_ref, first, m.dt, ds, dv, correct, self.measured[1],
                        self.measured[2], self.bias_tau, self.rate_tau, s3, sd3)
        support.put_many(first, s3, sd3)

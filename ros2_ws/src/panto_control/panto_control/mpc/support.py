"""Prediction of the support s(t) over the horizon: the catenary's preview or a model.

``preview`` (the default): the catenary publishes, for every simulator step k up to
``lookahead`` steps ahead of the clock, s and s_dot at the RK4 stage times t_k, t_k + dt/2,
t_k + dt (``/catenary/support``). That is the known line geometry ahead of a real train;
it is the true support, whatever the line's span, dropper pitch or speed. The controller
keeps those samples and evaluates them at the stage times of its own model grid: exactly
(the same numbers) when the model step equals the plant step, else by cubic Hermite
interpolation between the samples (s and s_dot known at every half step).

``model``: eq. (1) with S1, S2, f1, f2 of the controller's own parameter file (no
preview needed; wrong when the line differs from the file).

Where the preview does not reach (past its last sample) the model fills in and the
number of such model-step stages is counted. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np

from panto_sim.model.integrator import stage_times
from panto_sim.model.reference import support_motion

#: Relative tolerance of "a query time is a sample time of the plant grid".
_GRID_TOL = 1e-9


class SupportPredictor:
    """Support samples received so far and their evaluation on a model grid.

    Parameters
    ----------
    params : PantographParameters
        The controller's model (used by the ``model`` mode and to fill gaps).
    plant_dt : float
        Step of the sample grid (the simulator's dt) [s].
    mode : str
        ``preview`` or ``model``.
    """

    def __init__(self, params, plant_dt: float, mode: str = 'preview'):
        self.params = params
        self.dt = float(plant_dt)
        self.mode = mode
        self.samples = {}              # step -> (s3 (3,), sd3 (3,))
        self.filled = 0                # model-step stages taken from the model (no preview)

    def put(self, step: int, s3, sd3) -> None:
        """Store the stage samples of plant step ``step``."""
        self.samples[int(step)] = (np.asarray(s3, dtype=float), np.asarray(sd3, dtype=float))

    def forget_before(self, step: int) -> None:
        """Drop samples of steps < ``step`` (they are in the past)."""
        for k in [k for k in self.samples if k < step]:
            del self.samples[k]

    def last_step(self) -> int:
        """Largest step with a sample (-1 if none)."""
        return max(self.samples) if self.samples else -1

    def plant_stages(self, step: int):
        """(s3, sd3) of plant step ``step`` (the preview, or the model if absent)."""
        if self.mode == 'preview' and step in self.samples:
            return self.samples[step]
        s, sd, _ = support_motion(self.params, stage_times(step * self.dt, self.dt, 1)[0])
        return s, sd

    def stages(self, t0: float, h: float, n: int):
        """s, s_dot at the stage times t0 + i h + (0, h/2, h), i < n: two (n, 3) arrays."""
        times = stage_times(t0, h, n)
        s_model, sd_model, _ = support_motion(self.params, times)
        if self.mode == 'model':
            return np.ascontiguousarray(s_model), np.ascontiguousarray(sd_model)
        k0 = round(t0 / self.dt)
        if abs(h - self.dt) <= _GRID_TOL * self.dt and \
                abs(k0 * self.dt - t0) <= _GRID_TOL * max(self.dt, abs(t0)) and \
                all(k in self.samples for k in range(k0, k0 + n)):     # the plant's grid
            s = np.array([self.samples[k][0] for k in range(k0, k0 + n)])
            sd = np.array([self.samples[k][1] for k in range(k0, k0 + n)])
            return s, sd
        s, sd = self._from_samples(times.ravel())
        missing = np.isnan(s)
        if missing.any():
            self.filled += int(missing.sum())
            s[missing] = s_model.ravel()[missing]
            sd[missing] = sd_model.ravel()[missing]
        return s.reshape(n, 3), sd.reshape(n, 3)

    def values(self, times):
        """s, s_dot [m, m/s] at arbitrary ``times`` (n,): the samples, else the model."""
        times = np.asarray(times, dtype=float)
        if self.mode == 'preview':
            k = np.round(times / self.dt).astype(np.int64)
            on_grid = np.abs(k * self.dt - times) <= _GRID_TOL * np.maximum(self.dt,
                                                                            np.abs(times))
            if on_grid.all() and all(int(j) in self.samples for j in k):   # node samples
                s = np.array([self.samples[int(j)][0][0] for j in k])
                sd = np.array([self.samples[int(j)][1][0] for j in k])
                return s, sd
            s, sd = self._from_samples(times)
        else:
            s = sd = np.full(times.shape, np.nan)
        missing = np.isnan(s)
        if missing.any():
            s_model, sd_model, _ = support_motion(self.params, times[missing])
            s, sd = s.copy(), sd.copy()
            s[missing], sd[missing] = s_model, sd_model
        return s, sd

    def _from_samples(self, times):
        """Preview values at ``times`` (NaN where no samples bracket the time)."""
        s = np.full(times.shape, np.nan)
        sd = np.full(times.shape, np.nan)
        half = 0.5 * self.dt
        for i, t in enumerate(times):
            pos = t / half                        # in half steps
            j = math.floor(pos + _GRID_TOL * max(1.0, abs(pos)))
            frac = pos - j
            a = self._knot(j)
            if a is None:
                continue
            if abs(frac) <= _GRID_TOL * max(1.0, abs(pos)):
                s[i], sd[i] = a
                continue
            b = self._knot(j + 1)
            if b is None:
                continue
            s[i], sd[i] = _hermite(a, b, frac, half)
        return s, sd

    def _knot(self, j: int):
        """(s, s_dot) at the half-step time j dt/2 from the samples, or None."""
        k, odd = divmod(j, 2)
        if k in self.samples:
            s3, sd3 = self.samples[k]
            return (s3[1], sd3[1]) if odd else (s3[0], sd3[0])
        if not odd and k - 1 in self.samples:       # end of the previous step
            s3, sd3 = self.samples[k - 1]
            return s3[2], sd3[2]
        return None


def _hermite(a, b, frac, span):
    """Cubic Hermite value and derivative at a + frac (b - a) of the span [s]."""
    (s0, v0), (s1, v1) = a, b
    f2, f3 = frac * frac, frac * frac * frac
    h00, h10, h01, h11 = 2 * f3 - 3 * f2 + 1, f3 - 2 * f2 + frac, -2 * f3 + 3 * f2, f3 - f2
    value = h00 * s0 + h10 * span * v0 + h01 * s1 + h11 * span * v1
    d00, d10, d01, d11 = 6 * f2 - 6 * frac, 3 * f2 - 4 * frac + 1, -6 * f2 + 6 * frac, \
        3 * f2 - 2 * frac
    slope = (d00 * s0 + d01 * s1) / span + d10 * v0 + d11 * v1
    return value, slope

"""Prediction of the support s(t) over the horizon: the catenary's preview or a model.

``preview`` (the default): the catenary publishes, for every simulator step k up to
``lookahead`` steps ahead of the clock, s and s_dot at the RK4 stage times t_k, t_k + dt/2,
t_k + dt (``/catenary/support``). That is the known line geometry ahead of a real train;
it is the true support, whatever the line's span, dropper pitch or speed. The controller
keeps those samples (knots every half plant step) and evaluates them at the stage times of
its own model grid: exactly (the same numbers) at a knot, which is every stage time when
the model step is a multiple of the plant step and the horizon starts on the plant grid,
else by cubic Hermite interpolation between the two neighbouring knots (s and s_dot known).

``model``: eq. (1) with S1, S2, f1, f2 of the controller's own parameter file (no
preview needed; wrong when the line differs from the file).

Where the preview does not reach (past its last sample, or older than the kept window),
the model fills in and the number of such values is counted in ``filled``. ROS-free.
"""

from __future__ import annotations

import numba
import numpy as np

from panto_sim.model.integrator import stage_times
from panto_sim.model.reference import support_motion

#: Relative tolerance of "a query time is a knot of the plant grid".
_GRID_TOL = 1e-9
#: Plant steps kept in the ring buffer of samples (past and preview together).
CAPACITY = 8192

_jit = numba.njit(cache=True, fastmath=False, nogil=True)


@_jit
def _knot(store_s, store_sd, store_step, j):
    """(s, s_dot, available) at the half-step time j dt/2: the stage sample of step k = j // 2
    (its t_k or t_k + dt/2 value), or at an even j the end value of step k - 1."""
    k, odd = j // 2, j % 2
    slot = k % CAPACITY
    if store_step[slot] == k:
        return store_s[slot, odd], store_sd[slot, odd], True
    prev = (k - 1) % CAPACITY
    if odd == 0 and store_step[prev] == k - 1:
        return store_s[prev, 2], store_sd[prev, 2], True
    return store_s[slot, odd], store_sd[slot, odd], False


@_jit
def _hermite_values(store_s, store_sd, store_step, times, half, tol, out_s, out_sd, missing):
    """s, s_dot at ``times`` from the knots (cubic Hermite between two; a knot's own numbers
    on it); ``missing`` where a knot is absent. Returns the number missing."""
    count = 0
    for i in range(times.shape[0]):
        pos = times[i] / half
        eps = tol * max(1.0, abs(pos))
        j = np.int64(np.floor(pos + eps))
        frac = pos - j
        on_knot = abs(frac) <= eps
        if on_knot:
            frac = 0.0
        s0, v0, ok0 = _knot(store_s, store_sd, store_step, j)
        s1, v1, ok1 = _knot(store_s, store_sd, store_step, j + 1)
        if on_knot:
            out_s[i], out_sd[i] = s0, v0
        else:
            f2 = frac * frac
            f3 = f2 * frac
            out_s[i] = (2 * f3 - 3 * f2 + 1) * s0 + (f3 - 2 * f2 + frac) * half * v0 \
                + (-2 * f3 + 3 * f2) * s1 + (f3 - f2) * half * v1
            out_sd[i] = ((6 * f2 - 6 * frac) * s0 + (-6 * f2 + 6 * frac) * s1) / half \
                + (3 * f2 - 4 * frac + 1) * v0 + (3 * f2 - 2 * frac) * v1
        missing[i] = not (ok0 and (ok1 or on_knot))
        if missing[i]:
            count += 1
    return count


class SupportPredictor:
    """Support samples received so far and their evaluation at any time.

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
        self._s = np.zeros((CAPACITY, 3))
        self._sd = np.zeros((CAPACITY, 3))
        self._step = np.full(CAPACITY, -1, dtype=np.int64)
        self.filled = 0

    def clear(self) -> None:
        """Forget every sample (a new run)."""
        self._step[:] = -1
        self.filled = 0

    def put(self, step: int, s3, sd3) -> None:
        """Store the stage samples of plant step ``step`` (newer steps overwrite old ones)."""
        slot = int(step) % CAPACITY
        self._s[slot], self._sd[slot], self._step[slot] = s3, sd3, int(step)

    def put_many(self, first: int, s3, sd3) -> None:
        """:meth:`put` of the steps first .. first + len(s3) - 1 ((n, 3) arrays each)."""
        steps = np.arange(int(first), int(first) + len(s3))
        slots = steps % CAPACITY
        self._s[slots], self._sd[slots], self._step[slots] = s3, sd3, steps

    def has(self, step: int) -> bool:
        return self._step[int(step) % CAPACITY] == int(step)

    def plant_stages(self, step: int):
        """(s3, sd3) of plant step ``step`` (the preview, or the model if absent)."""
        if self.mode == 'preview' and self.has(step):
            slot = int(step) % CAPACITY
            return self._s[slot].copy(), self._sd[slot].copy()
        s, sd, _ = support_motion(self.params, stage_times(step * self.dt, self.dt, 1)[0])
        return s, sd

    def stages(self, t0: float, h: float, n: int):
        """s, s_dot at the stage times t0 + i h + (0, h/2, h), i < n: two (n, 3) arrays."""
        s, sd = self.values(stage_times(t0, h, n).ravel())
        return s.reshape(n, 3), sd.reshape(n, 3)

    def value(self, t: float):
        """(s, s_dot) at one time t: a sample's own numbers when t is a knot, else values()."""
        if self.mode == 'preview':
            half = 0.5 * self.dt
            j = round(t / half)
            if abs(j * half - t) <= _GRID_TOL * max(half, abs(t)):
                k, odd = divmod(j, 2)
                slot = k % CAPACITY
                if self._step[slot] == k:
                    return self._s[slot, odd], self._sd[slot, odd]
        s, sd = self.values(np.array([t]))
        return s[0], sd[0]

    def values(self, times):
        """s, s_dot [m, m/s] at ``times`` (m,): the samples where they reach, else eq. (1)."""
        times = np.asarray(times, dtype=float)
        if self.mode == 'model':
            s, sd, _ = support_motion(self.params, times)
            return np.array(s, dtype=float), np.array(sd, dtype=float)
        s, sd = np.empty(times.shape[0]), np.empty(times.shape[0])
        missing = np.empty(times.shape[0], dtype=np.bool_)
        if _hermite_values(self._s, self._sd, self._step, times, 0.5 * self.dt, _GRID_TOL, s,
                           sd, missing):
            self.filled += int(missing.sum())
            s_model, sd_model, _ = support_motion(self.params, times[missing])
            s[missing], sd[missing] = s_model, sd_model
        return s, sd

"""Offset-free operation: disturbance estimates for the model, the slow uplift loop.

The plant's static equilibrium differs from the model's when its masses, springs or
actuator differ (a 20 % heavier pan-head moves the uncontrolled mean force from -29.7 N to
-44.3 N). u acts between the frame and the pan-head and moves the static force only
weakly (dF/du ~ 0.015 N/N at equilibrium); the pneumatic uplift p1 sets it (dF/dp1 ~
0.047 N/N). Two parts, both in the controller:

1. **Disturbance estimates** (the model made consistent with the measurements, so the
   horizon problem does not fight a static error it cannot see): the plant has two degrees
   of freedom, so any static generalized-force mismatch is matched by two input
   disturbances of the model, one in the uplift channel (d_p, added to p1) and one in the
   actuator channel (d_u, added to u). From every new measured state z_k the model's
   one-step prediction z^_k (from z_{k-1}, the applied command and the current estimates)
   gives the error e = z_k - z^_k; the increment solving S [dd_p, dd_u] = e on the two
   independent velocities (S = dz_k/d(p1, u) of the step, exact Jacobians) is applied with
   the gain dt / ``observer_tau`` (a first-order filter of the estimate). A force offset
   F_d, the filtered difference between the reported and the model's contact force at the
   measured state (a contact-stiffness error shows there), shifts the force target.
2. **Uplift loop**: the commanded uplift p_c = p1_model - d_p - d_u g_u / g_p + trim, i.e.
   the estimate of the uplift that gives the model's equilibrium, plus an integral trim on
   the measured force error, trim' = ``gain`` (F~ - F) / g_p (g_p = dF/dp1, g_u = dF/du,
   the static gains of the model, computed once), clamped to [p_min, p_max] with
   conditional integration. u handles the dynamics; the horizon problem knows the uplift
   over its horizon from the controller's model of the lag (``tau``) and d_p.

With ``uplift.enabled: false`` no uplift is commanded and u alone holds the mean (through
the estimates). With the exact model every prediction error is zero: the estimates stay 0.
ROS-free.
"""

from __future__ import annotations

import math

import numpy as np

from panto_sim.model.integrator import Integrator, choose_partition
from panto_sim.model.uplift import UpliftActuator, UpliftParameters

from panto_control.mpc import sensitivity

#: Duration [s] of the settling runs that give the model's static gains, and of the
#: averaging window at their end.
SETTLE_TIME = 8.0
SETTLE_AVERAGE = 2.0
#: Perturbations of the static-gain runs: uplift [N] and actuator force [N].
GAIN_DP1 = 50.0
GAIN_DU = 50.0


def static_gains(params, dt: float = 0.004) -> tuple:
    """(dF/dp1, dF/du) of the model's static equilibrium at s = 0 [N/N].

    From settled runs of the model (mean of the last SETTLE_AVERAGE s of SETTLE_TIME s).
    """
    steps = int(round(SETTLE_TIME / dt))
    tail = int(round(SETTLE_AVERAGE / dt))
    zero = np.zeros((steps, 3))

    def settled(p, u):
        traj = Integrator(p, dt=dt).run(u=np.full(steps, u), s_stage=zero, sd_stage=zero)
        return float(traj.contact_force[-tail:].mean())

    base = settled(params, 0.0)
    g_p = (settled(params.replace(p1=params.p1 + GAIN_DP1), 0.0) - base) / GAIN_DP1
    g_u = (settled(params, GAIN_DU) - base) / GAIN_DU
    return g_p, g_u


class OffsetFree:
    """Disturbance estimates and the uplift command of one controller.

    Parameters
    ----------
    params : PantographParameters
        The controller's model.
    config : MpcConfig
    predictor : Integrator
        The model at the plant step (for the one-step predictions).
    """

    def __init__(self, params, config, predictor: Integrator):
        self.params = params
        self.config = config
        self.predictor = predictor
        self.dt = predictor.dt
        self.enabled = config.uplift_enabled
        self.lag = UpliftParameters(tau=config.uplift_tau, p_min=config.uplift_p_min,
                                    p_max=config.uplift_p_max)
        self.g_p, self.g_u = static_gains(params)
        self.gain = self.dt / config.observer_tau
        self.reset()

    def reset(self):
        self.d_p = 0.0                    # uplift-channel disturbance [N]
        self.u_offset = 0.0               # actuator-channel disturbance d_u [N]
        self.F_offset = 0.0               # reported minus model contact force [N]
        self.trim = 0.0                   # integral trim of the uplift [N]
        self.actuator = UpliftActuator(self.params.p1, self.dt, self.lag)
        self.target = None                # uplift command of the current step
        self._step_p1 = None

    # ------------------------------------------------------------------ estimates
    def observe_state(self, j, states, commands, support, force=math.nan) -> None:
        """Update the estimates with the measured state z_j (and its reported F_j)."""
        z = states[j]
        if math.isfinite(force):
            s3, sd3 = support.plant_stages(j)
            model_force = self.predictor.contact_force(z, s3[0], sd3[0])
            self.F_offset += self.gain * (force - model_force - self.F_offset)
        if j - 1 not in states or j - 1 not in commands:
            return
        u, p1 = commands[j - 1]
        s3, sd3 = support.plant_stages(j - 1)
        p1 = self.model_p1(p1)
        z_prev = states[j - 1]
        out = np.empty(8)
        Jz = np.empty((8, 8))
        Ju = np.empty(8)
        dep, ind = choose_partition(z_prev[:4])
        P = self.predictor.P.copy()
        P[sensitivity.P1_INDEX] = p1
        status = sensitivity.step_and_jacobian(
            P, np.ascontiguousarray(z_prev), u + self.u_offset, s3, sd3, self.dt, dep, ind,
            True, out, Jz, Ju, sensitivity.step_workspace())
        if status != 0:
            return
        z_p1 = self.predictor.step(z_prev, u + self.u_offset, s3, sd3, j - 1, p1=p1 + 1.0)
        velocities = 4 + ind
        S = np.column_stack([(z_p1 - out)[velocities], Ju[velocities]])
        error = (z - out)[velocities]
        try:
            increment = np.linalg.solve(S, error)
        except np.linalg.LinAlgError:
            return
        self.d_p += self.gain * increment[0]
        self.u_offset += self.gain * increment[1]

    def observe_force(self, k, force) -> None:
        """Integral trim of the uplift from the measured F_k [N] (conditional)."""
        if not self.enabled or not math.isfinite(force):
            return
        step = self.config.uplift_gain * self.dt * (self.config.F_ref - force) / self.g_p
        candidate = self._feedforward() + self.trim + step
        if self.lag.p_min < candidate < self.lag.p_max:
            self.trim += step

    def model_p1(self, p1_step) -> float:
        """The model's p1 for a step whose uplift-model value is ``p1_step`` (None: p1)."""
        return (self.params.p1 if p1_step is None else p1_step) + self.d_p

    # ------------------------------------------------------------------ uplift
    def _feedforward(self) -> float:
        return self.params.p1 - self.d_p - self.u_offset * self.g_u / self.g_p

    def decide(self, k) -> float | None:
        """The uplift command of plant step k [N] (None when the loop is disabled)."""
        if not self.enabled:
            self.target = None
            return None
        self.target = self.lag.clamp(self._feedforward() + self.trim)
        return self.target

    def advance(self):
        """Advance the uplift model over the current step; its p1 there (None: parameter)."""
        self._step_p1 = self.actuator.step(self.target)
        return self._step_p1

    def p1_horizon(self, n: int, h: float) -> np.ndarray:
        """The model's p1 over n model steps of h [s] from now, the command held [N]."""
        p_now = self.actuator.p1 if self.actuator.target is not None or \
            self.target is not None else self.params.p1
        if self.target is None:
            values = np.full(n, p_now)
        else:
            tau = self.lag.tau
            decay = math.exp(-h / tau)
            start = (p_now - self.target) * decay ** np.arange(n)
            values = self.target + start * tau / h * (1.0 - decay)
        return values + self.d_p

"""Offline closed loop: the plant stepped by the integrator, a controller object per step.

ROS-free, and the same data flow as the node set in lockstep: at plant step k the
controller gets the support preview up to step k + ``lookahead`` (``/catenary/support``),
F_k (``/contact_force``) and the newest published state z_{k-1} with its F_{k-1}
(``/pantograph/state``), and returns the command of step k: u_k [N] (held over the step)
and optionally an uplift command (applied by :class:`panto_sim.model.uplift.
UpliftActuator`, as the simulator does). Options emulate imperfections: Gaussian noise on
the F the controller receives, and an actuator delay of whole steps (the plant applies
u_{k-d}).

Controller objects: ``reset()``, ``support_sample(step, s3, sd3)``, ``command(meas) ->
Command`` (:class:`panto_control.mpc.controller.Measurement` / ``Command``). This module
also holds the trivial ones the robustness study compares (none, feedforward file, PID).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from panto_sim.model.integrator import Integrator, support_stages
from panto_sim.model.uplift import UpliftActuator

from panto_control.controllers.pid import ContactForcePid
from panto_control.mpc.controller import Command, Measurement


@dataclass
class ClosedLoopRun:
    """The continuous record of a closed-loop run (every plant step, k = 0..N).

    Attributes: t (N+1,) [s], z (N+1, 8), F (N+1,) [N] (true contact force), u (N,) [N]
    (applied), p1 (N,) [N] (uplift applied per step), dt [s].
    """

    t: np.ndarray
    z: np.ndarray
    F: np.ndarray
    u: np.ndarray
    p1: np.ndarray
    dt: float


class NoControl:
    """u = 0, no uplift command."""

    name = 'none'

    def reset(self):
        pass

    def support_sample(self, step, s3, sd3):
        pass

    def command(self, meas: Measurement) -> Command:
        return Command(u=0.0)


class FeedforwardPlayback:
    """Plays an offline feedforward file (zero-order hold on its own grid)."""

    name = 'feedforward'

    def __init__(self, feedforward, plant_dt: float):
        self.feedforward = feedforward
        self.plant_dt = float(plant_dt)

    def reset(self):
        pass

    def support_sample(self, step, s3, sd3):
        pass

    def command(self, meas: Measurement) -> Command:
        return Command(u=self.feedforward.value_at(meas.step * self.plant_dt))


class PidOnForce:
    """The example PID on the measured contact force F_k (:mod:`panto_control.controllers.
    pid`), as the contact_force_pid node runs it."""

    name = 'pid'

    def __init__(self, plant_dt: float, **gains):
        self.plant_dt = float(plant_dt)
        self.gains = gains
        self.reset()

    def reset(self):
        self.law = ContactForcePid(dt=self.plant_dt, **self.gains)

    def support_sample(self, step, s3, sd3):
        pass

    def command(self, meas: Measurement) -> Command:
        return Command(u=self.law.update(meas.force))


def run_closed_loop(plant_params, controller, *, dt: float, duration: float,
                    lookahead: int = 200, uplift=None, force_noise: float = 0.0,
                    delay_steps: int = 0, seed: int = 0, u_max: float = 1000.0,
                    progress=None) -> ClosedLoopRun:
    """Run ``controller`` on the plant ``plant_params`` (RK4 + projection at ``dt``).

    Parameters
    ----------
    plant_params : PantographParameters
        The plant (simulator and catenary) parameters.
    controller : controller object (see the module docstring)
    dt, duration : float
        Plant step and run length [s].
    lookahead : int
        Support preview in plant steps (the catenary's ``lookahead``).
    uplift : UpliftParameters or None
        The plant's uplift actuator (None: its defaults).
    force_noise : float
        Standard deviation of the noise on the F the controller receives [N].
    delay_steps : int
        Actuator delay: the plant applies u_{k - delay_steps} (0 before).
    u_max : float
        Saturation of the applied u [N] (the simulator's command gate).
    progress : bool or None
        tqdm progress bar.
    """
    integ = Integrator(plant_params, dt=dt)
    steps = int(round(duration / dt))
    s_stage, sd_stage = support_stages(plant_params, dt, steps)
    actuator = UpliftActuator(plant_params.p1, dt, uplift)
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, force_noise, steps) if force_noise > 0 else np.zeros(steps)
    Z = np.empty((steps + 1, 8))
    F = np.empty(steps + 1)
    U = np.zeros(steps)
    P1 = np.full(steps, plant_params.p1)
    commanded = np.zeros(steps)
    Z[0] = integ.z0
    controller.reset()
    sent = -1
    iterator = range(steps)
    if progress:
        from tqdm import tqdm
        iterator = tqdm(iterator, desc=getattr(controller, 'name', 'closed loop'),
                        unit='step', leave=False)
    for k in iterator:
        for j in range(sent + 1, min(k + lookahead, steps - 1) + 1):
            controller.support_sample(j, s_stage[j], sd_stage[j])
        sent = max(sent, min(k + lookahead, steps - 1))
        F[k] = integ.contact_force(Z[k], s_stage[k, 0], sd_stage[k, 0])
        meas = Measurement(step=k, force=F[k] + noise[k],
                           state=Z[k - 1] if k > 0 else None,
                           state_force=F[k - 1] if k > 0 else np.nan)
        cmd = controller.command(meas)
        commanded[k] = float(np.clip(cmd.u, -u_max, u_max))
        U[k] = commanded[k - delay_steps] if k >= delay_steps else 0.0
        p1 = actuator.step(cmd.uplift)
        if p1 is not None:
            P1[k] = p1
        Z[k + 1] = integ.step(Z[k], U[k], s_stage[k], sd_stage[k], k, p1=p1)
    F[steps] = integ.contact_force(Z[steps], s_stage[-1, 2], sd_stage[-1, 2])
    return ClosedLoopRun(t=dt * np.arange(steps + 1), z=Z, F=F, u=U, p1=P1, dt=dt)


def force_statistics(F, F_ref: float = -30.0, uncontrolled_std: float | None = None):
    """Contact-force figures of a continuous record F (N+1,) [N].

    Returns a dict: std, mean, max_abs_dev (max |F - F_ref|), contact_loss_pct (share of
    nodes with F >= 0, in %), and reduction_pct (1 - std / uncontrolled_std, in %) when the
    uncontrolled std of the same plant is given.
    """
    F = np.asarray(F, dtype=float)
    out = {'std': float(F.std()), 'mean': float(F.mean()),
           'max_abs_dev': float(np.abs(F - F_ref).max()),
           'contact_loss_pct': 100.0 * float(np.mean(F >= 0.0))}
    if uncontrolled_std is not None:
        out['reduction_pct'] = 100.0 * (1.0 - out['std'] / uncontrolled_std)
    return out

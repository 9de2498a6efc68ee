"""Offline closed loop on the elastic line (ROS-free): the coupled plant with a controller.

The sequence of :func:`panto_control.controllers.closed_loop.run_closed_loop` with the
support of eq. (1) replaced by the coupled step of :mod:`panto_sim.catenary.coupling` and
the line driven through :class:`panto_sim.catenary.loop.LineFeed`, as the simulator and the
catenary node run it: at step k the controller gets F_k (the coupled force) and z_k, its
command is gated and held over the step, F_{k+1} is solved within the step and the line
advances with it.

The MPC on the elastic line (:func:`elastic_mpc`) has no geometry preview to read: its
preview is :class:`panto_control.mpc.catenary_preview.CatenaryPreview`, identified from the
controller's own catenary description; the past support samples it gets are those the
pantograph saw (what ``/catenary/support`` carries).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from panto_control.controllers.closed_loop import DEFAULT_U_MAX, control_every
from panto_sim.hil.commands import CommandGate
from panto_sim.model.integrator import Integrator
from panto_sim.model.uplift import UpliftActuator


@dataclass
class ElasticLoopRun:
    """A closed-loop run on the elastic line, grid t_k = k dt (SI units).

    t, z, force (F_k of the contact law), u (N,), x_contact (N+1,), contact (N+1,) False in
    free flight, steady_arm_uplift (N+1, arms) [m], commands_saturated.
    """

    t: np.ndarray
    z: np.ndarray
    force: np.ndarray
    u: np.ndarray
    x_contact: np.ndarray
    contact: np.ndarray
    steady_arm_uplift: np.ndarray
    commands_saturated: int


def run_elastic_closed_loop(plant, controller, line, *, duration: float,
                            control_dt: float | None = None, u_max: float = DEFAULT_U_MAX,
                            contact_law: str = 'bilateral', uplift=None,
                            support_sink=None) -> ElasticLoopRun:
    """Integrate ``plant`` on ``line`` (an ElasticLine at its static state, its dt the plant
    step) for ``duration`` [s] with ``controller`` (``command(k, t, force, state)``) in it.

    ``support_sink(step, s3, sd3)`` (optional) receives the support sample of every step
    once it is taken (the MPC's past samples).
    """
    from panto_sim.catenary.coupling import CoupledStep
    from panto_sim.catenary.loop import LineFeed

    dt = line.dt
    control_dt = dt if control_dt is None else control_dt
    every = control_every(dt, control_dt)
    integ = Integrator(plant.replace(dt=dt), dt=dt)
    step, feed = CoupledStep(integ, contact_law), LineFeed(line)
    steps = int(round(duration / dt))
    gate = CommandGate(u_max=u_max)
    actuator = UpliftActuator(plant.p1, dt, uplift)
    Z, F, x_c = np.empty((steps + 1, 8)), np.empty(steps + 1), np.empty(steps + 1)
    contact = np.ones(steps + 1, dtype=bool)
    arms = []
    held = np.zeros(steps)
    z, p = integ.z0.copy(), feed.current
    force = step.initial_force(z, p.vector)
    command = 0.0
    for k in range(steps + 1):
        Z[k], F[k], x_c[k] = z, force, p.x_contact
        arms.append(p.steady_arm_uplift)
        if k == steps:
            break
        uplift_command = None
        if k % every == 0:
            out = controller.command(k, k * dt, force, z.copy())
            uplift_command = getattr(out, 'uplift', None)
            value, _ = gate.filter(float(getattr(out, 'u', out)))
            if value is not None:
                command = value
        held[k] = command
        result = step(z, command, p.vector, force, k, p1=actuator.step(uplift_command))
        sample, p = feed.advance(result.force)
        if support_sink is not None:
            support_sink(sample.step, sample.s3, sample.sd3)
        z, force, contact[k + 1] = result.z, result.force, result.contact
    return ElasticLoopRun(dt * np.arange(steps + 1), Z, F, held, x_c, contact,
                          np.array(arms), gate.saturated)


class ElasticMpcLoop:
    """The MPC in the elastic closed loop: F_k and z_{k-1} as the node gets them, the past
    support samples from the plant, the preview from its catenary model."""

    def __init__(self, mpc):
        self.mpc = mpc
        self._state, self._force = None, math.nan

    def support_sample(self, step, s3, sd3):
        self.mpc.support_sample(step, s3, sd3)

    def command(self, k, t, force, state):
        from panto_control.mpc.controller import Measurement

        out = self.mpc.command(Measurement(step=k, force=force, state=self._state,
                                           state_force=self._force))
        self._state, self._force = state, force
        return out


def elastic_mpc(model_params, config, description, dt: float, steps: int,
                identification=None):
    """An MPC with the catenary preview of ``description`` (identified at the set point)."""
    from panto_control.mpc.catenary_preview import CatenaryPreview, identify
    from panto_control.mpc.controller import MpcController

    model = identification or identify(description, dt, steps, config.F_ref)
    mpc = MpcController(model_params, config, dt, steps=steps,
                        catenary=CatenaryPreview(model))
    return ElasticMpcLoop(mpc)

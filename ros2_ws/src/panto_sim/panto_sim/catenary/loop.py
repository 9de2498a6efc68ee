"""The coupled sequence on the elastic line (ROS-free): the catenary node's feed (F_k in, the
line's outputs out) and the offline coupled run.

Sequence (the simulator's, :mod:`panto_sim.hil.plant`): the prediction of step 0 goes out
first; then, on each F_k (k >= 1, from ``/contact_force``), the line advances k-1 -> k with
+F_k and the feed gives

* the support sample of step k-1 as the pantograph saw it (the stage values of the coupled
  step: committed s, s_dot at t_{k-1}, the Hermite mid-step values, the end values), for
  ``/catenary/support``;
* the prediction of step k (``/catenary/contact``);
* every ``shape_every`` steps the wires around the contact point (``/catenary/shape``),
  formed on request (:meth:`LineFeed.shape`, after the prediction is out);
* with ``pipelined`` (realtime runs), the prediction of step k+1 as an affine map of
  F_{k+1}: p_{k+1} = offset + F_{k+1} slope (the six values of the prediction; exact while
  the dropper set does not change within the step k -> k+1). The simulator forms p_{k+1}
  from it at once, so the catenary has one whole step to answer F_{k+1}.

The offline run :func:`run_coupled` drives the line through the same feed, so the node set
and the offline run hold the same line state bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from panto_sim.catenary.coupling import CoupledStep, hermite_stages, prediction_vector
from panto_sim.catenary.runs import BILATERAL
from panto_sim.model.integrator import Integrator, Trajectory


@dataclass
class Prediction:
    """The prediction of step k (the fields of panto_msgs/CatenaryContact)."""

    step: int
    x_contact: float
    x_contact_next: float
    vector: np.ndarray            # coupling.PREDICTION_FIELDS order
    contact_force: float          # F_k the line was advanced with (0 at step 0)
    steady_arm_uplift: np.ndarray
    next_offset: np.ndarray | None = None   # p_{k+1} = next_offset + F_{k+1} next_slope
    next_slope: np.ndarray | None = None


#: The two trial forces of the next prediction's affine map [N] (about the last force).
TRIAL_SPREAD = 100.0


def next_prediction_map(line, scratch, force: float = 0.0):
    """(offset, slope) (6,) each: the prediction of step k+1 as p = offset + F_{k+1} slope.

    The line's state at t_{k+1} is affine in F_{k+1} while the dropper set of the step
    k -> k+1 stays fixed, and so is its prediction: ElasticLine.next_prediction_map (no
    slack dropper), else the predictions of two trial states
    (ElasticLine.trial_state, F = ``force`` and ``force`` + TRIAL_SPREAD) on ``scratch``, an
    ElasticLine of the same description and dt (the line itself is unchanged).
    """
    exact = line.next_prediction_map()
    if exact is not None:
        return exact
    trials = []
    for trial in (float(force), float(force) + TRIAL_SPREAD):
        scratch.restore(line.trial_state(trial))
        trials.append(prediction_vector(scratch.predict()))
    slope = (trials[1] - trials[0]) / TRIAL_SPREAD
    return trials[0] - float(force) * slope, slope


@dataclass
class SupportSample:
    """The support of step k as the pantograph's RK4 stages saw it (CatenaryState)."""

    step: int
    s3: np.ndarray                # s at t_k, t_k + dt/2, t_k + dt [m]
    sd3: np.ndarray               # s_dot at the same times [m/s]
    s_ddot: float                 # the Hermite interpolant's acceleration at t_k [m/s^2]


@dataclass
class Shape:
    step: int
    x_contact: float
    x: np.ndarray
    contact_wire: np.ndarray
    messenger_wire: np.ndarray


class LineFeed:
    """One run's elastic line and what the node publishes of it.

    Parameters
    ----------
    line : panto_sim.catenary.line.ElasticLine
        At its static state (step 0).
    shape_every : int
        Steps between two shapes (0: none).
    window_spans : int
        Spans drawn on each side of the contact point's span.
    pipelined : bool
        Give every prediction the affine map of the next one (:func:`next_prediction_map`).
    """

    def __init__(self, line, shape_every: int = 0, window_spans: int = 1,
                 pipelined: bool = False):
        self.line, self.shape_every, self.window_spans = line, int(shape_every), window_spans
        self.pipelined, self._scratch = bool(pipelined), None
        self.force = 0.0
        self.current = self._predict()

    @property
    def step(self) -> int:
        return self.line.k

    def _predict(self) -> Prediction:
        line, k = self.line, self.line.k
        arms = getattr(line, 'steady_arm_uplift', None)
        prediction = Prediction(k, line.contact_x(k), line.contact_x(k + 1),
                                prediction_vector(line.predict()), self.force,
                                np.asarray(arms(), dtype=np.float64) if arms else np.zeros(0))
        if self.pipelined:
            self._add_next_map(prediction)
        return prediction

    def _add_next_map(self, prediction: Prediction) -> None:
        if self._scratch is None:
            line = self.line
            self._scratch = type(line)(line.description, line.dt, x0=line.x0,
                                       speed=line.speed)
        try:
            prediction.next_offset, prediction.next_slope = next_prediction_map(
                self.line, self._scratch, self.force)
        except ValueError:             # x_c(t_{k+2}) beyond the line's end: no next step
            pass

    def warm_up(self) -> None:
        """Load the compiled kernels of a step, its support sample, its prediction and the
        next one's map (their first calls cost 3-15 ms each): a step with F = 0 from the
        current state with every dropper as it is, and one with a dropper slack (the
        slack-set path), both undone (the line's state and this feed's outputs are as
        before, bit for bit)."""
        line = self.line
        state = line.save()
        self._support_sample(self.current, 0.0)
        for slack_one in (False, True):
            if slack_one and line.slack.size:
                line.slack[0] = not line.slack[0]
            line.advance(0.0)
            line.predict()
            if self.pipelined:                 # both ways of forming the map
                self._add_next_map(Prediction(line.k, 0.0, 0.0, np.zeros(6), 0.0,
                                              np.zeros(0)))
                self._scratch.restore(line.trial_state(0.0))
                self._scratch.predict()
            line.restore(state)

    def pipeline(self) -> None:
        """Give this and every further prediction the map of the next one."""
        self.pipelined = True
        if self.current.next_offset is None:
            self._add_next_map(self.current)

    def advance(self, force: float):
        """F_{k+1}: (support sample of step k, prediction of step k+1); the wires' shape of
        step k+1 is :meth:`shape` when :meth:`shape_due`."""
        support = self._support_sample(self.current, force)
        self.line.advance(float(force))
        self.force = float(force)
        self.current = self._predict()
        return support, self.current

    def _support_sample(self, previous, force) -> SupportSample:
        """The stage values of the step from ``previous`` with ``force`` (Hermite)."""
        dt = self.line.dt
        s3, sd3 = np.empty(3), np.empty(3)
        hermite_stages(previous.vector, float(force), dt, s3, sd3)
        s_ddot = 6.0 * (s3[2] - s3[0]) / dt ** 2 - (4.0 * sd3[0] + 2.0 * sd3[2]) / dt
        return SupportSample(previous.step, s3, sd3, float(s_ddot))

    def shape_due(self) -> bool:
        return self.shape_every > 0 and self.line.k % self.shape_every == 0

    def shape(self) -> Shape:
        """The wires over the contact point's span and ``window_spans`` on each side."""
        line = self.line
        description, x_c = line.description, line.contact_x(line.k)
        length = description.span_length
        span = description.span_of(x_c)
        x, contact, messenger = line.shape((span - self.window_spans) * length,
                                           (span + 1 + self.window_spans) * length)
        return Shape(line.k, x_c, x, contact, messenger)


@dataclass
class CoupledRun:
    """An offline coupled run on the grid t_k = k dt, k = 0..N.

    ``trajectory``: the pantograph's (s, s_dot the contact wire at x_c; contact_force F of
    the contact law); ``x_contact`` (N+1,) [m]; ``contact`` (N+1,) False in free flight;
    ``steady_arm_uplift`` (N+1, arms) [m] or None if the line has no steady arms;
    ``iterations`` (N,) of the contact solve; ``contact_law``.
    """

    trajectory: Trajectory
    x_contact: np.ndarray
    contact: np.ndarray
    steady_arm_uplift: np.ndarray | None
    iterations: np.ndarray
    contact_law: str

    CSV_HEADER = Trajectory.CSV_HEADER + ',x_c,contact'

    def write_csv(self, path: str) -> None:
        """The trajectory's columns, then x_c [m] and contact (1; 0 in free flight)."""
        table = np.column_stack([self.trajectory.table(), self.x_contact,
                                 self.contact.astype(float)])
        np.savetxt(path, table, delimiter=',', header=self.CSV_HEADER, comments='',
                   fmt='%.17g')


def run_coupled(params, line, u=None, steps: int | None = None,
                contact_law: str = BILATERAL, progress=None) -> CoupledRun:
    """The pantograph on an elastic line from their initial states (the simulator's sequence).

    ``line``: the ElasticLine API (predict, advance, contact_x; steady_arm_uplift optional)
    on the grid of ``params.dt``, driven through :class:`LineFeed`
    as the catenary node drives it; u (N,) [N] held over each step (default 0);
    ``progress``: called with the number of steps done.  Raises SimulationError.
    """
    integ = Integrator(params)
    if abs(line.dt - integ.dt) > 1e-12 * integ.dt:
        raise ValueError(f'the line runs dt = {line.dt:g} s, the pantograph {integ.dt:g} s')
    steps = params.steps if steps is None else int(steps)
    u = np.zeros(steps) if u is None else np.asarray(u, dtype=np.float64)
    step, feed = CoupledStep(integ, contact_law), LineFeed(line)
    Z, F = np.empty((steps + 1, 8)), np.empty(steps + 1)
    S, SD, viol = np.empty(steps + 1), np.empty(steps + 1), np.empty((steps + 1, 2))
    contact, iterations = np.ones(steps + 1, dtype=bool), np.zeros(steps, dtype=np.int64)
    x_c, uplift = np.empty(steps + 1), []
    z, p = integ.z0.copy(), feed.current
    force = step.initial_force(z, p.vector)
    contact[0] = force != 0.0 or contact_law == BILATERAL
    for k in range(steps + 1):
        Z[k], F[k], S[k], SD[k], x_c[k] = z, force, p.vector[0], p.vector[1], p.x_contact
        viol[k] = integ.constraint_violation(z)
        uplift.append(p.steady_arm_uplift)
        if k == steps:
            break
        result = step(z, u[k], p.vector, force, k)
        _, p = feed.advance(result.force)
        z, force, contact[k + 1], iterations[k] = (result.z, result.force, result.contact,
                                                   result.iterations)
        if progress is not None:
            progress(k + 1)
    trajectory = Trajectory(t=integ.dt * np.arange(steps + 1), z=Z, u=np.append(u, u[-1:]),
                            s=S, s_dot=SD, contact_force=F, constraint_pos=viol[:, 0],
                            constraint_vel=viol[:, 1])
    arms = np.array(uplift) if uplift[0].size else None
    return CoupledRun(trajectory, x_c, contact, arms, iterations, contact_law)

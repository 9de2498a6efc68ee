"""The hardware-in-the-loop plant loop: the simulator's step sequence and its input policies.

ROS-free.  At every step k (t_k = k dt, simulation time) the loop

1. publishes the clock t_k (the peers follow it);
2. takes the support sample of step k (RK4 stage values at t_k, t_k + dt/2, t_k + dt);
3. publishes the contact force F_k (eq. 88);
4. takes the command u_k stamped t_k (held over [t_k, t_k + dt)), publishes the state with
   that u and integrates to t_{k+1} (RK4 + coordinate partitioning).

On the elastic line (setting ``catenary`` = ``elastic[:FILE]``) step 2 takes the line's
prediction of step k (``/catenary/contact``, the line advanced with F_k), F_0 is eq. (88) of
its committed state, and step 4 is the coupled step (:mod:`panto_sim.catenary.coupling`):
F_{k+1} solved within the step and published at once (the catenary advances with it).
Realtime runs are pipelined by one step: unless the line's own prediction of step k (k >= 1)
is already there, it is formed here from F_k and the affine map of it the catenary sent with
its prediction of step k-1 (``/catenary/contact_map``), so the catenary has a whole step to
answer F_k. With neither there at the step's deadline, unless ``timeout_policy`` is
``stop`` (which waits), the prediction is rolled forward from the newest exact one the
catenary sent and the forces this loop sent since (:func:`roll_forward`, counted as
extrapolated; at most ROLL_FORWARD_LIMIT ahead of the line, beyond which the step waits):
a realtime run keeps its pace through a short stall of the catenary, as it holds a late
support sample of eq. (1).

``lockstep`` waits for the inputs of every step (deterministic); ``realtime`` paces the steps
to the wall clock and uses the newest inputs (zero-order hold).  A missing input is handled
by the timeout policy (hold, zero, stop); commands pass the :class:`CommandGate` (one
saturation rule for every path).  The transport is a :class:`PlantIO` (the simulator node, or
a test double), so the policies are unit-tested without ROS.
"""

from __future__ import annotations

import gc
import time
from typing import Protocol

import numpy as np

from panto_sim.catenary.coupling import CoupledStep
from panto_sim.catenary.runs import parse_catenary
from panto_sim.hil.commands import CommandGate
from panto_sim.hil.inputs import StepBuffer, same_input, taylor_stages
from panto_sim.hil.realtime import pace, realtime_setup
from panto_sim.hil.settings import POLICY_HOLD, POLICY_STOP, PlantSettings
from panto_sim.hil.stats import RunStats
from panto_sim.hil.status import input_report, status_values
from panto_sim.model.integrator import Integrator, SimulationError
from panto_sim.model.uplift import UpliftInput, UpliftParameters

#: Wall time after the discovery conditions hold before the first step [s] (endpoint match).
DISCOVERY_SETTLE = 0.5
#: Lockstep: re-publish the tick of a step whose support has not come after this long [s].
RETRIGGER = 0.1
#: Realtime: sleep through the executor until this long before a deadline, then spin [s].
SPIN_MARGIN = 0.0003
DIAGNOSTICS_PERIOD = 1.0  # [s] wall clock
#: Realtime, elastic line: a late prediction is rolled forward at most this far [s]
#: (simulation time); beyond, the step waits for the line. The error grows with the horizon:
#: |s - the line's s| <= 0.05 mm at 4 steps, ~10 mm at 34 steps (bench_hil, dt = 1 ms).
ROLL_FORWARD_LIMIT = 0.005
#: A prediction formed from a map is exact when it differs from the line's own by no more
#: than this much of its terms |offset| + |F slope| (rounding; a dropper set change is more).
MAP_TOLERANCE = 1e-9
#: Marks an input of a step that was received but refused (the policy applies at once).
REJECTED = object()
#: Diagnostic levels (the values of diagnostic_msgs/DiagnosticStatus).
OK, WARN, ERROR = 0, 1, 2


class PlantIO(Protocol):
    """What the plant loop needs from its transport (the simulator node implements it)."""

    stop_requested: str | None

    def spin_once(self, timeout: float) -> None: ...           # deliver pending inputs
    def publish_clock(self, k: int) -> None: ...
    def publish_force(self, k: int, force: float) -> None: ...
    def publish_state(self, k, z, force, s, s_dot, u, violation) -> None: ...
    def publish_diagnostics(self, k: int, level: int, message: str, values: dict) -> None: ...
    def publish_run_info(self, info: dict) -> None: ...
    def input_publishers(self, what: str) -> list: ...  # node names; 'support', 'command',
    #                                                     'uplift'
    def interface_problems(self, refresh: bool) -> list: ...   # one line per incompatible
    #                    type seen on a topic; refresh: ask the whole graph now (1-2 ms)
    def state_subscribers(self) -> int: ...
    def recorders_ready(self) -> bool: ...       # every recorder's readers have matched
    def hold(self, k: int) -> None: ...          # lockstep: wait while a recorder is behind
    def log(self, level: str, text: str) -> None: ...         # 'info', 'warn', 'error'


def roll_forward(p, force: float, dt: float) -> np.ndarray:
    """The prediction of step i+1 from that of step i, p (6,) (coupling.PREDICTION_FIELDS),
    and F_{i+1}: s, s_dot at t_{i+1} as the line predicted them (s_free + c_s F, s_dot_free +
    c_s_dot F); beyond, the contact point at constant velocity with the force held and the
    compliances held. (A constant acceleration from the change of s_dot over the step does
    worse: s_dot has kinks where x_c crosses an element's node.)"""
    s = p[2] + p[4] * force
    sd = p[3] + p[5] * force
    return np.array([s, sd, s + dt * sd - p[4] * force, sd - p[5] * force, p[4], p[5]])


class RunStopped(RuntimeError):
    """The run cannot go on (timeout policy ``stop``, a refused input, cross-talk)."""


class RunInterrupted(Exception):
    """SIGINT/SIGTERM arrived: the run ends cleanly after the current step."""


class Plant:
    """The plant of a HIL run: inputs by step, the policies, the paced or lockstep loop.

    Parameters
    ----------
    params : PantographParameters
        Model, time grid (dt, duration) and initial state.
    settings : PlantSettings
        The node settings (mode, timeouts, policies, limits).
    io : PlantIO
        Transport of inputs and outputs.
    discovery_settle : float
        Wall time [s] to go on delivering inputs once the peers are discovered, before the
        first step (DDS endpoint matching); an in-process transport needs none.
    """

    def __init__(self, params, settings: PlantSettings, io: PlantIO,
                 discovery_settle: float = DISCOVERY_SETTLE):
        self.params, self.settings, self.io = params, settings, io
        self.discovery_settle = discovery_settle
        self.integrator = Integrator(params)
        self.dt, self.steps = params.dt, params.steps
        self.gate = CommandGate(u_max=settings.u_max, limit_policy=settings.command_limit_policy)
        # the uplift p1 as a plant input: the parameter value until a first command
        self.uplift = UpliftInput(params.p1, self.dt, UpliftParameters(
            settings.uplift_tau, settings.uplift_min, settings.uplift_max))
        self.commands = StepBuffer()
        self.support = StepBuffer()
        self.catenary = parse_catenary(settings.catenary)
        self.coupled = CoupledStep(self.integrator, settings.contact_law) \
            if self.catenary.elastic else None
        self.predictions = StepBuffer()   # the elastic line's, by step
        self.next_maps = StepBuffer()     # realtime: (offset, slope) of p_{k+1} by step k
        self._formed = {}                 # realtime: predictions formed from maps, by step
        self._newest = (-1, None)         # realtime: newest exact prediction (step, (6,))
        self._newest_map = (-1, None)     # realtime: newest map (step k, (offset, slope))
        self._extrapolated = {}           # realtime: s_k of the extrapolated predictions
        self._sent_forces = np.zeros(self.steps + 2)   # F_k as published, by step
        self._support = self._prediction = None   # the inputs of the step in progress
        self._force = 0.0                 # F_k of the step in progress
        self.stats = RunStats(dt=self.dt)
        self.commanded = settings.expect_command
        self.uplift_commanded = False     # lockstep: wait for the uplift of every step
        self.uplift_missed = 0
        self.interface_problems = []      # incompatible types seen on the run's topics
        self.level, self.message = OK, 'running'
        self._window = {}                 # what went wrong since the last diagnostics
        self._rejections = {}
        self._silent = False              # a command timed out; none has come since
        self._last_warning = -1.0
        self.reanchor = False
        self.k = 0                        # the step in progress
        self.primed_force = False         # realtime: F_0 went out before step 0
        self.crosstalk = None             # why inputs of another run were seen

    # ------------------------------------------------------------------ inputs
    def warn(self, text):
        """A warning at most once per second (rclpy's throttling inspects the stack: slow)."""
        now = time.monotonic()
        if now - self._last_warning >= 1.0:
            self._last_warning = now
            self.io.log('warn', text)

    def on_support(self, step: int, step_dt: float, s, s_dot, s_ddot, s_half=0.0,
                   s_dot_half=0.0, s_end=0.0, s_dot_end=0.0) -> None:
        """A support sample for ``step``: stage values of this grid, or one sample (Taylor)."""
        if step_dt > 0 and abs(step_dt - self.dt) <= 1e-9 * self.dt:
            s3, sd3 = np.array([s, s_half, s_end]), np.array([s_dot, s_dot_half, s_dot_end])
        elif step_dt > 0:                              # stage samples of another grid
            self.support.put(step, REJECTED)
            self._rejections[step] = (f'support stage samples for step_dt = {step_dt:g} s, '
                                      f'the simulator runs dt = {self.dt:g} s')
            return
        else:                                          # a plain sample: Taylor, reported
            s3, sd3 = taylor_stages(s, s_dot, s_ddot, self.dt)
            self.stats.support_taylor += 1
        if np.all(np.isfinite(s3)) and np.all(np.isfinite(sd3)):
            if not self._crosstalk('support', step, self.support, (s3, sd3)):
                self.support.put(step, (s3, sd3))
        else:
            self.support.put(step, REJECTED)
            self._rejections[step] = 'non-finite support sample'

    def on_prediction(self, step: int, step_dt: float, prediction) -> None:
        """The elastic line's prediction (6,) of step k -> k+1 (coupling.PREDICTION_FIELDS)."""
        value = np.asarray(prediction, dtype=np.float64)
        if abs(step_dt - self.dt) > 1e-9 * self.dt or not np.all(np.isfinite(value)):
            self.predictions.put(step, REJECTED)
            self._rejections[step] = (f'catenary prediction for step_dt = {step_dt:g} s, the '
                                      f'simulator runs dt = {self.dt:g} s' if
                                      np.all(np.isfinite(value)) else
                                      'non-finite catenary prediction')
            return
        if step > self._newest[0]:
            self._newest = (step, value)
        s_used = self._extrapolated.pop(step, None)
        if s_used is not None:            # how far the rolled-forward s_k was from the line's
            self.stats.max_extrapolation_error = max(self.stats.max_extrapolation_error,
                                                     abs(s_used - float(value[0])))
        formed = self._formed.pop(step, None)
        if formed is not None and np.any(np.abs(formed[0] - value) > formed[1]):
            self.stats.predictions_inexact += 1     # the dropper set changed in the step
        if not self._crosstalk('catenary prediction', step, self.predictions, (value,)):
            self.predictions.put(step, (value,))

    def on_prediction_map(self, step: int, step_dt: float, offset, slope) -> None:
        """The map of the elastic line's prediction of step k+1 sent with that of step k:
        p_{k+1} = offset + F_{k+1} slope ((6,) each, coupling.PREDICTION_FIELDS order);
        a map for another dt or with non-finite values is ignored (the step waits)."""
        if abs(step_dt - self.dt) > 1e-9 * self.dt:
            return
        offset = np.asarray(offset, dtype=np.float64)
        slope = np.asarray(slope, dtype=np.float64)
        if np.all(np.isfinite(offset)) and np.all(np.isfinite(slope)):
            self.next_maps.put(step, (offset, slope))
            if step > self._newest_map[0]:
                self._newest_map = (step, (offset, slope))

    def on_command(self, step: int, force: float) -> None:
        """A command u [N] for ``step``; late ones are counted as stale and ignored."""
        if step <= self.commands.consumed_upto:
            self.commands.put(step, None)
            return
        self.commanded = True
        self._silent = False
        value, reason = self.gate.filter(force)
        if self._crosstalk('command', step, self.commands, REJECTED if value is None
                           else value):
            return
        if value is None:                 # the policy applies at once for this step
            self.warn(reason)
            self.commands.put(step, REJECTED)
            return
        self.commands.put(step, value)

    def on_uplift(self, step: int, uplift: float) -> None:
        """An uplift command p1 [N] for ``step`` (0 or NaN: not commanded)."""
        self.uplift.command(step, uplift)

    # ------------------------------------------------------------------ waiting
    def spin_until(self, predicate, timeout, retrigger=None) -> bool:
        """Spin until ``predicate()`` or the timeout [s]; ``retrigger()`` every RETRIGGER s.

        Re-publishing the tick of a step is harmless (the peers publish each step once)
        and recovers a tick lost while a peer's subscription was still being matched.
        """
        start = time.monotonic()
        deadline, next_retrigger = start + timeout, start + RETRIGGER
        while not predicate():
            if self.io.stop_requested:
                raise RunInterrupted(self.io.stop_requested)
            now = time.monotonic()
            remaining = deadline - now
            if remaining <= 0:
                return False
            if retrigger is not None and now >= next_retrigger:
                next_retrigger = now + RETRIGGER
                self.stats.retriggers += 1
                retrigger()
            self.io.spin_once(min(remaining, 0.05))
        return True

    def _lockstep_support(self, k):
        gone = self.stats.support_missed > 0 and not self.io.input_publishers('support')
        timeout = 0.0 if gone else self.settings.support_timeout
        if not self.spin_until(lambda: self.support.has(k), timeout,
                               retrigger=lambda: self.io.publish_clock(k)):
            return None
        value = self.support.take(k)
        if value is REJECTED:
            raise RunStopped(self._rejections.pop(k, 'support sample refused'))
        return value

    def support_for(self, k, last):
        """(s3, sd3) for step k, applying the mode's rules; ``last`` the previous one."""
        if self.settings.mode == 'lockstep':
            value = self._lockstep_support(k)
        else:
            found = self.support.latest_at_or_before(k)
            value = self.support.take(k) if found is not None and found[0] == k else None
        if value is not None and value is not REJECTED:
            return value
        self.stats.support_missed += 1
        if last is None and self.settings.mode == 'lockstep':
            raise RunStopped(f'no support sample for step {k} (t = {k * self.dt:.6f} s) and '
                             f'none before it to hold')
        return self.apply_policy('support', k, last)

    def prediction_for(self, k):
        """The elastic line's prediction of step k, waited for in lockstep (the coupled step
        cannot go on without it); realtime: :meth:`pipelined_prediction`."""
        if self.settings.mode == 'realtime' and k > 0:
            value = self.pipelined_prediction(k)
            if value is None and self.settings.timeout_policy != POLICY_STOP:
                value = self._late_prediction(k)
            if value is not None:
                return value
        def retrigger():
            self.io.publish_clock(k)
            if k > 0:
                self.io.publish_force(k, self._force)   # F_k again: lost while matching
        ready = (lambda: self.predictions.has(k) or self.next_maps.has(k - 1)) \
            if self.settings.mode == 'realtime' and k > 0 else \
            (lambda: self.predictions.has(k))
        if not self.spin_until(ready, self.settings.support_timeout, retrigger=retrigger):
            self.stats.support_missed += 1
            raise RunStopped(f'no prediction of the elastic catenary for step {k} (t = '
                             f'{k * self.dt:.6f} s) within support_timeout = '
                             f'{self.settings.support_timeout:g} s')
        if self.settings.mode == 'realtime' and k > 0:   # late: counted, then as above
            self.stats.predictions_waited += 1
            value = self.pipelined_prediction(k)
            if value is not None:
                return value
        value = self.predictions.take(k)
        if value is REJECTED:
            raise RunStopped(self._rejections.pop(k, 'catenary prediction refused'))
        return value[0]

    def _late_prediction(self, k):
        """Realtime, neither the line's p_k nor the map for it by the step's deadline (the
        pacing delivered every input until then): what has come since (one spin without
        waiting), else :meth:`extrapolated_prediction` (None: nothing to roll forward from
        yet). A wait would not pay: the map is a step ahead, so a late one is a stalled
        catenary, and waiting spends the slack a late step needs to catch up."""
        self.io.spin_once(0.0)
        if self.predictions.has(k) or self.next_maps.has(k - 1):
            self.stats.predictions_waited += 1
            return self.pipelined_prediction(k)
        return self.extrapolated_prediction(k)

    def extrapolated_prediction(self, k):
        """p_k rolled forward (:func:`roll_forward`) from the newest exact prediction the
        catenary sent (its own p_j, or p_{j+1} formed from the map sent with p_j) with the
        forces F_{j+1} .. F_k this loop published; counted. None before any prediction, or
        when the newest is more than ROLL_FORWARD_LIMIT (or ``support_timeout``) of
        simulation time older: the step waits."""
        step, p = self._newest
        map_step, found = self._newest_map
        if found is not None and map_step + 1 > step and map_step + 1 <= k:
            step, p = map_step + 1, found[0] + self._sent_forces[map_step + 1] * found[1]
        limit = round(min(ROLL_FORWARD_LIMIT, self.settings.support_timeout) / self.dt)
        if p is None or step > k or k - step > limit:
            return None                # nothing yet, or too far ahead of the line: wait
        for i in range(step + 1, k + 1):
            p = roll_forward(p, self._sent_forces[i], self.dt)
        self.stats.predictions_extrapolated += 1
        self.stats.max_extrapolation = max(self.stats.max_extrapolation, k - step)
        if len(self._extrapolated) > 1000:        # the line's own never came for these
            self._extrapolated.clear()
        self._extrapolated[k] = float(p[0])
        return p

    def pipelined_prediction(self, k):
        """Realtime: the line's own prediction of step k if it is there, else p_k = offset +
        F_k slope from the map sent with the prediction of step k-1 (counted; compared
        with the line's own p_k when that comes); None with neither."""
        own = self.predictions.items.get(k)
        if own is not None and own is not REJECTED:
            self.next_maps.take(k - 1)
            return self.predictions.take(k)[0]
        found = self.next_maps.take(k - 1)
        if found is None:
            return None
        self.predictions.take(k - 1)            # consumed: p_k is formed without it
        offset, slope = found
        value = offset + self._force * slope
        self.stats.predictions_pipelined += 1
        if len(self._formed) > 100:               # the line's own never came for these
            self._formed.clear()
        self._formed[k] = value, MAP_TOLERANCE * (np.abs(offset) + np.abs(self._force * slope))
        return value

    def _lockstep_command(self, k):
        """The command of step k, waiting for it unless its publisher is gone or silent."""
        gone = self.stats.commands_missed > 0 and not self.io.input_publishers('command')
        timeout = 0.0 if gone or self._silent else self.settings.command_timeout
        if self.spin_until(lambda: self.commands.has(k), timeout):
            return self.commands.take(k)
        # a controller that let a timeout pass is silent until its next command: the
        # following steps apply the policy at once instead of waiting a timeout each
        self._silent = True
        return None

    def uplift_for(self, k):
        """p1 over step k (None: the parameter's); lockstep waits for the uplift of step k
        when the run has an uplift publisher (decided at the start, like the command)."""
        if self.uplift_commanded and self.settings.mode == 'lockstep' and \
                self.uplift.latest_step < k:
            gone = self.uplift_missed > 0 and not self.io.input_publishers('uplift')
            timeout = 0.0 if gone else self.settings.command_timeout
            if not self.spin_until(lambda: self.uplift.latest_step >= k, timeout):
                self.uplift_missed += 1          # the target is held (not commanded)
                self._window.setdefault('uplift', 'uplift command missing (target held)')
        return self.uplift.p1_for(k)

    def command_for(self, k, last):
        """u_k [N] for step k, applying the mode's rules; ``last`` the previous one."""
        settings = self.settings
        if settings.mode == 'lockstep':
            if not self.commanded:
                return 0.0
            value = self._lockstep_command(k)
            if value is not None and value is not REJECTED:
                self.stats.commands_used += 1
                return value
        else:
            found = self.commands.latest_at_or_before(k)
            fresh = found is not None and found[1] is not REJECTED and \
                (k - found[0]) * self.dt <= settings.command_timeout + 1e-12
            if fresh:
                self.stats.commands_used += 1
                return found[1]
            if not self.commanded:
                return 0.0
            if found is not None and found[1] is not REJECTED:   # stale: held, reported
                last = found[1]
        self.stats.commands_missed += 1
        return self.apply_policy('command', k, last)

    def apply_policy(self, what, k, last):
        """The value of a missing input: the held one, zero, or stop (``timeout_policy``)."""
        policy = self.settings.timeout_policy if self.settings.mode == 'lockstep' \
            else POLICY_HOLD
        self.warn(f'step {k}: no {what} for t = {k * self.dt:.6f} s; policy {policy}')
        self._window.setdefault(what, f'{what} missing (policy {policy})')
        if policy == POLICY_STOP:
            raise RunStopped(f'no {what} for step {k} (t = {k * self.dt:.6f} s) within the '
                             f'timeout; timeout_policy = stop')
        if what == 'command':
            return last if policy == POLICY_HOLD else 0.0
        if policy == POLICY_HOLD and last is not None:
            return np.full(3, last[0][-1]), np.zeros(3)   # support frozen where it was
        return np.zeros(3), np.zeros(3)

    # ------------------------------------------------------------------ run integrity
    def _crosstalk(self, what: str, step: int, buffer: StepBuffer, value) -> bool:
        """Note inputs that only another run's nodes can have sent; True if so.

        Two different values for one step mean two publishers (a second run or tool on
        this ROS domain); so does any command when the run has no controller.  The loop
        stops the run at its next step (a callback cannot raise into it).
        """
        if what == 'command' and self.settings.command_publishers == 0:
            reason = 'a command arrived, but the run has no controller'
        else:
            pending = buffer.items.get(step)
            if pending is None or pending is REJECTED or value is REJECTED or \
                    same_input(pending, value):
                return False
            reason = f'two different {what} values for step {step}'
        self.crosstalk = self.crosstalk or (f'cross-talk: {reason}: another run or tool '
                                            f'publishes on this ROS domain')
        return True

    def check_interfaces(self, refresh: bool = False) -> None:
        """Note incompatible types on the run's topics (each line once): as the transport
        has seen them (its graph watch, one topic at a time), or the whole graph asked now."""
        for line in self.io.interface_problems(refresh):
            if line not in self.interface_problems:
                self.interface_problems.append(line)
        if self.interface_problems:
            self._window.setdefault('interface', '; '.join(self.interface_problems))

    def diagnostics(self, k: int) -> None:
        """Publish the status of the recent window (level) and the run's totals (values)."""
        self.check_interfaces()
        if self.level != ERROR:
            self.level = WARN if self._window else OK
            self.message = '; '.join(self._window.values()) if self._window else 'running'
        self._window = {}
        self.io.publish_diagnostics(k, self.level, self.message, self.stats_values(k))

    def stats_values(self, k: int) -> dict:
        """The counters and timing of the run (totals), for diagnostics and the report."""
        return status_values(self, k)

    def input_report(self) -> str:
        """One line: what became of the inputs (printed at the end of every run)."""
        return input_report(self)

    def run_info(self) -> dict:
        """The run description published (latched) before the first step."""
        s = self.settings
        return {'parameters': self.params.to_dict(), 'params_digest': self.params.digest(),
                'mode': s.mode, 'dt': self.dt, 'duration': self.params.duration,
                'steps': self.steps, 'timeout_policy': s.timeout_policy, 'u_max': s.u_max,
                'command_limit_policy': s.command_limit_policy,
                **({'catenary': s.catenary, 'contact_law': s.contact_law}
                   if self.catenary.elastic else {})}

    # ------------------------------------------------------------------ the run
    def wait_for_peers(self) -> None:
        """Wait (startup_timeout) for the catenary, an expected controller, subscribers."""
        s = self.settings
        source = 'contact' if self.catenary.elastic else 'support'
        needs = [(f'{source} publisher (panto_sim catenary)',
                  lambda: bool(self.io.input_publishers(source)))]
        if s.expect_command:
            needs.append(('command publisher (controller)',
                          lambda: bool(self.io.input_publishers('command'))))
        if s.wait_for_subscribers:
            needs.append((f'{s.wait_for_subscribers} state subscriber(s)',
                          lambda: self.io.state_subscribers() >= s.wait_for_subscribers))
            # a recorder reports once its readers matched this node's writers (a volatile
            # reader matched after the first steps would miss them)
            needs.append(('report from every recorder (its subscriptions matched)',
                          self.io.recorders_ready))
        for what, check in needs:
            if not self.spin_until(check, s.startup_timeout):
                if s.mode == 'lockstep' or 'subscriber' in what:
                    raise RunStopped(f'no {what} after {s.startup_timeout:g} s')
                self.io.log('warn', f'no {what}; running without it')
        end = time.monotonic() + self.discovery_settle
        while time.monotonic() < end:
            self.io.spin_once(0.05)
        self.check_interfaces(refresh=True)

    def prime(self) -> bool:
        """Realtime, before the clock starts: t_0 out, support_0 in, F_0 out, u_0 in.

        F_0 depends only on the initial state and support_0, so it goes out before step 0:
        a feedback controller (u_k from F_k) answers it in time like a clock-driven one.
        Returns True if F_0 was published (step 0 then does not publish it again).
        """
        timeout = self.settings.startup_timeout
        self.io.publish_clock(0)
        inputs = self.predictions if self.catenary.elastic else self.support
        self.spin_until(lambda: inputs.has(0), timeout)
        first = inputs.items.get(0)
        if first is None or first is REJECTED:
            return False                 # step 0 applies the missing-support rule
        z0 = self.integrator.z0
        self.io.publish_force(0, self.coupled.initial_force(z0, first[0]) if self.coupled
                              else self.integrator.contact_force(z0, first[0][0],
                                                                 first[1][0]))
        if self.settings.expect_command:
            self.spin_until(lambda: self.commands.has(0), timeout)
        return True

    def set_realtime_priority(self) -> None:
        self.io.log(*realtime_setup(self.settings.realtime_priority))

    def pace(self, deadline: float) -> None:
        """Realtime: process input callbacks until the wall-clock deadline."""
        pace(self.io, deadline, SPIN_MARGIN)

    def run(self) -> int:
        """Execute the whole run; returns the exit code (0 done or interrupted, 1 failed)."""
        try:
            self.wait_for_peers()
        except RunInterrupted as exc:
            self.io.log('info', f'{exc} before the first step: nothing run')
            return 0
        self.io.publish_run_info(self.run_info())
        realtime = self.settings.mode == 'realtime'
        if realtime and self.settings.realtime_priority > 0:
            self.set_realtime_priority()
        # a controller is part of the run if expected or discovered by now (decided once)
        self.commanded = self.settings.expect_command or \
            bool(self.io.input_publishers('command'))
        self.uplift_commanded = bool(self.io.input_publishers('uplift'))
        self.integrator.warm_up()    # kernels loaded before the clock starts (step 0 on time)
        if self.coupled is not None:
            self.coupled.warm_up()
        self.primed_force = realtime and self.prime()
        self.stats = RunStats(dt=self.dt, steps=self.steps if realtime else -1)
        if realtime:                 # no collector pauses inside the paced loop
            gc.collect()
            gc.freeze()
            gc.disable()
        self.io.log('info', 'running: first step')
        self.k, wall0 = 0, time.perf_counter()
        try:
            self._loop(realtime)
        except RunInterrupted as exc:
            k = self.k
            return self._finish(k, 0, f'stopped by {exc} at step {k}', WARN, 'info',
                                f'{exc}: run interrupted at step {k} (t = {k * self.dt:.6f} s)')
        except (SimulationError, RunStopped) as exc:
            k = self.k
            return self._finish(k, 1, str(exc), ERROR, 'error',
                                f'run stopped at step {k} (t = {k * self.dt:.6f} s): {exc}')
        finally:
            gc.enable()
        elapsed = time.perf_counter() - wall0
        st = self.stats
        timing = (f'; deadline misses {st.deadline_misses} (max lateness '
                  f'{st.max_lateness * 1e3:.3f} ms, final {st.last_lateness * 1e3:.3f} ms; '
                  f'{st.lateness_percentiles()})' if realtime else '')
        return self._finish(self.steps, 0, None, None, 'info', (
            f'run complete: {self.steps} steps in {elapsed:.3f} s wall (real-time factor '
            f'{self.steps * self.dt / elapsed:.3f}){timing}; max constraint violation '
            f'{st.max_constraint_pos:.1e} m'))

    def _finish(self, k, code, message, level, log_level, text) -> int:
        """Log the end of the run and publish its last status: the run's summary."""
        st = self.stats
        self.check_interfaces(refresh=True)
        if level is None:        # complete; degraded if it lost inputs, however late
            missed = st.commands_missed or st.support_missed or self.uplift_missed
            level = WARN if missed or self.interface_problems else OK
            message = (f'run complete with missing inputs: commands missed '
                       f'{st.commands_missed}, support missed {st.support_missed}'
                       + (f', uplift missed {self.uplift_missed}' if self.uplift_missed
                          else '') if missed else 'run complete')
        if self.interface_problems:
            message += '; ' + '; '.join(self.interface_problems)
        self.level, self.message, self._window = level, message, {}
        self.io.log(log_level, text)
        self.io.log('info', self.input_report())
        self.io.publish_diagnostics(k, level, message, self.stats_values(k))
        return code

    def _loop(self, realtime: bool) -> None:
        """The steps 0..N (the last one only publishes); ``self.k`` is the current step."""
        integ, io, settings = self.integrator, self.io, self.settings
        z, u = integ.z0.copy(), 0.0
        inputs, advance = (self._elastic_inputs, self._elastic_step) if self.coupled else \
            (self._prescribed_inputs, self._prescribed_step)
        early = self.coupled is not None     # elastic: F_{k+1} out before the state of k
        anchor_wall, anchor_step, pace_factor = time.perf_counter(), 0, settings.real_time_factor
        next_diag = time.monotonic() + DIAGNOSTICS_PERIOD
        for k in range(self.steps + 1):
            self.k = k
            if io.stop_requested:
                raise RunInterrupted(io.stop_requested)
            if self.crosstalk:
                raise RunStopped(self.crosstalk)
            if self.reanchor:        # a new real-time factor applies from this step on
                self.reanchor = False
                anchor_wall = max(time.perf_counter(), anchor_wall + (k - anchor_step)
                                  * self.dt / pace_factor)
                anchor_step = k
            pace_factor = settings.real_time_factor
            deadline = anchor_wall + (k - anchor_step) * self.dt / pace_factor
            if realtime:
                self.pace(deadline)
            else:
                io.hold(k)
            if not (realtime and k == 0):            # t_0 was published when priming
                io.publish_clock(k)
            s_k, sd_k, force = inputs(k, z)
            violation = integ.constraint_violation(z)
            if k < self.steps:
                u = self.command_for(k, u)
                z_next = advance(z, u, k) if early else None
            io.publish_state(k, z, force, s_k, sd_k, u, violation)
            if realtime:
                self.stats.record_lateness(time.perf_counter() - deadline,
                                           settings.deadline_tolerance)
            self.stats.record_step(*violation)
            if time.monotonic() >= next_diag:
                next_diag += DIAGNOSTICS_PERIOD
                self.diagnostics(k)
                if realtime:
                    gc.collect(0)        # young objects only: well below a millisecond
            if k < self.steps:
                z = z_next if early else advance(z, u, k)

    # ------------------------------------------------------------------ the step's contact
    def _prescribed_inputs(self, k, z):
        """(s_k, s_dot_k, F_k) of the prescribed support of eq. (1); F_k published."""
        if k < self.steps:
            self._support = self.support_for(k, self._support)
            s_k, sd_k = self._support[0][0], self._support[1][0]
        else:                                        # final node: end values of last step
            s_k, sd_k = self._support[0][2], self._support[1][2]
        force = self.integrator.contact_force(z, s_k, sd_k)
        if not (k == 0 and self.primed_force):       # F_0 was published when priming
            self.io.publish_force(k, force)
        return s_k, sd_k, force

    def _prescribed_step(self, z, u, k):
        support = self._support
        return self.integrator.step(z, u, support[0], support[1], k,
                                    p1=self.uplift_for(k))

    def _elastic_inputs(self, k, z):
        """(s_k, s_dot_k, F_k) of the elastic line; F_0 here, F_k (k > 0) at step k - 1."""
        self._prediction = self.prediction_for(k)
        if k == 0:
            self._force = self.coupled.initial_force(z, self._prediction)
            if not self.primed_force:
                self.io.publish_force(0, self._force)
        return self._prediction[0], self._prediction[1], self._force

    def _elastic_step(self, z, u, k):
        """The coupled step; F_{k+1} goes out at once (the catenary advances with it)."""
        result = self.coupled(z, u, self._prediction, self._force, k,
                              p1=self.uplift_for(k))
        self._force = result.force
        self._sent_forces[k + 1] = result.force
        self.io.publish_force(k + 1, result.force)
        return result.z

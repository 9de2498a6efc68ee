"""``panto_sim simulator``: the pantograph plant as a ROS 2 node (hardware-in-the-loop style).

Integrates the model (RK4 + coordinate partitioning, :mod:`panto_sim.integrator`) at ``dt``
and, at every step k (t_k = k dt, simulation time):

1. publishes ``/clock`` = t_k (this node is the time source; peers use ``use_sim_time``);
2. takes the support sample of step k from ``/catenary/support``: s, s_dot at the RK4 stage
   times t_k, t_k + dt/2, t_k + dt (a sample without stage values is expanded by Taylor
   series from s, s_dot, s_ddot);
3. publishes ``/contact_force`` (eq. 88) for t_k;
4. takes the command u_k of ``/pantograph/command`` stamped t_k, held over [t_k, t_k + dt)
   (in all four RK4 stages), then publishes ``/pantograph/state`` (with that u) and
   integrates to t_{k+1}.

``mode = lockstep`` waits for the inputs of every step (deterministic); ``realtime`` paces
the steps to the wall clock and uses the newest inputs (zero-order hold). See README,
"Hardware-in-the-loop operation" and "Failure behaviour".
"""

from __future__ import annotations

import gc
import json
import os
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from panto_msgs.msg import ActuatorCommand, CatenaryState, ContactForce, PantographState
from rcl_interfaces.msg import SetParametersResult
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from panto_sim.hil import core as hil_core
from panto_sim.hil.core import (CommandGate, RunStats, StepBuffer, stamp_of_step, step_of_stamp)
from panto_sim.model.integrator import Integrator, SimulationError
from panto_sim.ros.node_main import flush_publishers, run_node
from panto_sim.ros.recorder_gate import RecorderBackpressure
from panto_sim.ros.qos import (CLOCK_QOS, CLOCK_TOPIC, COMMAND_TOPIC, CONTACT_FORCE_TOPIC,
                  DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC, LATCHED_QOS, RUN_INFO_TOPIC,
                  STATE_TOPIC, STREAM_QOS, SUPPORT_TOPIC)
from panto_sim.ros.parameters import check_unknown, declare, model_parameters

#: Wall time after the discovery conditions hold before the first step [s] (endpoint match).
DISCOVERY_SETTLE = 0.5
#: Lockstep: re-publish the tick of a step whose support has not come after this long [s].
RETRIGGER = 0.1
#: Marks an input of a step that was received but refused (the policy applies at once).
REJECTED = object()
#: Realtime: sleep through the executor until this long before a deadline, then spin [s].
SPIN_MARGIN = 0.0003
DIAGNOSTICS_PERIOD = 1.0

NODE_PARAMETERS = ('mode', 'real_time_factor', 'command_timeout', 'support_timeout',
                   'timeout_policy', 'expect_command', 'startup_timeout',
                   'wait_for_subscribers', 'u_max', 'command_limit_policy',
                   'deadline_tolerance', 'realtime_priority')
#: Node settings that may change while running (all others are read-only).
RUNTIME_PARAMETERS = ('real_time_factor', 'command_timeout', 'support_timeout',
                      'timeout_policy', 'deadline_tolerance')


class RunStopped(RuntimeError):
    """The run ended early by the timeout policy ``stop``."""


class RunInterrupted(Exception):
    """SIGINT/SIGTERM arrived: the run ends cleanly after the current step."""


def taylor_stages(s, s_dot, s_ddot, dt):
    """Stage samples (s3, sd3) from one sample by second-order Taylor expansion."""
    h = np.array([0.0, 0.5 * dt, dt])
    return s + s_dot * h + 0.5 * s_ddot * h ** 2, s_dot + s_ddot * h


class SimulatorNode(Node):
    """The pantograph plant: publishes state, contact force and clock at every step."""

    def __init__(self):
        super().__init__('simulator')
        # -- parameters ---------------------------------------------------------------
        self.params = model_parameters(self)
        self.mode = declare(self, 'mode', 'lockstep',
                            'lockstep: wait for every input (deterministic); realtime: pace '
                            'to the wall clock with the newest inputs', read_only=True,
                            choices=hil_core.MODES)
        self.real_time_factor = declare(
            self, 'real_time_factor', 1.0, 'realtime mode: simulated seconds per wall-clock '
            'second [-]', float_range=(1e-3, 1e3))
        self.command_timeout = declare(
            self, 'command_timeout', 1.0, 'lockstep: wall time to wait for the command of a '
            'step before timeout_policy applies; realtime: age in simulation time after '
            'which the held command counts as missed [s]', float_range=(0.0, 3600.0))
        self.support_timeout = declare(
            self, 'support_timeout', 1.0, 'lockstep: wall time to wait for the support '
            'sample of a step before timeout_policy applies [s]', float_range=(0.0, 3600.0))
        self.timeout_policy = declare(
            self, 'timeout_policy', hil_core.POLICY_HOLD, 'lockstep input timeout: hold the '
            'last value, use zero, or stop the run with an error',
            choices=hil_core.TIMEOUT_POLICIES)
        self.expect_command = declare(
            self, 'expect_command', False, 'lockstep: wait for a command every step from '
            'the start (a controller is part of the run)', read_only=True)
        self.startup_timeout = declare(
            self, 'startup_timeout', 30.0, 'wall time to wait at start for the catenary, '
            'the expected controller and subscribers [s]', read_only=True,
            float_range=(0.0, 3600.0))
        self.wait_for_subscribers = declare(
            self, 'wait_for_subscribers', 0, 'number of /pantograph/state subscribers '
            '(e.g. a recorder) to wait for before the first step [-]', read_only=True,
            int_range=(0, 1000))
        self.u_max = declare(self, 'u_max', 1000.0, 'actuator force limit |u| <= u_max [N]',
                             read_only=True, float_range=(0.0, 1e9))
        self.command_limit_policy = declare(
            self, 'command_limit_policy', hil_core.LIMIT_SATURATE, 'commands beyond u_max: '
            'saturate to +-u_max or reject (treated as missing)', read_only=True,
            choices=hil_core.LIMIT_POLICIES)
        self.deadline_tolerance = declare(
            self, 'deadline_tolerance', 0.001, 'realtime: a step published later than this '
            'after its deadline is a deadline miss [s]', float_range=(0.0, 10.0))
        self.realtime_priority = declare(
            self, 'realtime_priority', 0, 'realtime mode: SCHED_FIFO priority of this process '
            '(1-99; needs CAP_SYS_NICE; 0 = normal scheduling) [-]', read_only=True,
            int_range=(0, 99))
        check_unknown(self, NODE_PARAMETERS)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.integrator = Integrator(self.params)
        self.dt = self.params.dt
        self.steps = self.params.steps
        self.gate = CommandGate(u_max=self.u_max, limit_policy=self.command_limit_policy)
        self.commands = StepBuffer()
        self.support = StepBuffer()
        self.stats = RunStats(dt=self.dt)
        self.commanded = self.expect_command
        self.status_message = 'running'
        self.status_level = DiagnosticStatus.OK
        self._last_warning = -1.0
        self._rejections = {}
        self._reanchor = False
        self.stop_requested = None          # set to the signal name by SIGINT/SIGTERM
        self._pace_factor = self.real_time_factor

        # -- publishers and subscriptions (messages reused: publish serializes a copy) --
        self._clock_msg, self._force_msg = Clock(), ContactForce()
        self._state_msg = PantographState()
        self.pub_clock = self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self.pub_state = self.create_publisher(PantographState, STATE_TOPIC, STREAM_QOS)
        self.pub_force = self.create_publisher(ContactForce, CONTACT_FORCE_TOPIC, STREAM_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                              DIAGNOSTICS_QOS)
        self.pub_info = self.create_publisher(String, RUN_INFO_TOPIC, LATCHED_QOS)
        self.create_subscription(CatenaryState, SUPPORT_TOPIC, self._on_support, STREAM_QOS)
        self.create_subscription(ActuatorCommand, COMMAND_TOPIC, self._on_command,
                                 STREAM_QOS)
        self.recorders = RecorderBackpressure(self, self.dt)   # lockstep: never outrun them
        self.executor_ = EventsExecutor()
        self.executor_.add_node(self)
        self.get_logger().info(
            f'{self.mode} run: dt = {self.dt:g} s, {self.steps} steps, parameter set '
            f'{self.params.digest()}')

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters):
        for parameter in parameters:
            if parameter.name == 'timeout_policy' and \
                    parameter.value not in hil_core.TIMEOUT_POLICIES:
                return SetParametersResult(successful=False, reason=(
                    f'timeout_policy must be one of {", ".join(hil_core.TIMEOUT_POLICIES)}'))
        for parameter in parameters:
            if parameter.name in RUNTIME_PARAMETERS:
                setattr(self, parameter.name, parameter.value)
                if parameter.name == 'real_time_factor':
                    self._reanchor = True          # new pace from the current step on
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ inputs
    def _warn(self, text):
        """A warning at most once per second (rclpy's throttling inspects the stack: slow)."""
        now = time.monotonic()
        if now - self._last_warning >= 1.0:
            self._last_warning = now
            self.get_logger().warn(text)

    def _on_support(self, msg: CatenaryState):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        step = step_of_stamp(stamp, self.dt)
        if msg.step_dt > 0 and abs(msg.step_dt - self.dt) <= 1e-9 * self.dt:
            s3 = np.array([msg.s, msg.s_half, msg.s_end])
            sd3 = np.array([msg.s_dot, msg.s_dot_half, msg.s_dot_end])
        elif msg.step_dt > 0:                          # stage samples of another grid
            self.support.put(step, REJECTED)
            self._rejections[step] = (f'support stage samples for step_dt = {msg.step_dt:g} '
                                      f's, the simulator runs dt = {self.dt:g} s')
            return
        else:                                          # a plain sample: Taylor, reported
            s3, sd3 = taylor_stages(msg.s, msg.s_dot, msg.s_ddot, self.dt)
            self.stats.support_taylor += 1
        if np.all(np.isfinite(s3)) and np.all(np.isfinite(sd3)):
            self.support.put(step, (s3, sd3))
        else:
            self.support.put(step, REJECTED)
            self._rejections[step] = 'non-finite support sample'

    def _on_command(self, msg: ActuatorCommand):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        step = step_of_stamp(stamp, self.dt)
        if step <= self.commands.consumed_upto:       # late/out of order: counted, ignored
            self.commands.put(step, None)
            return
        value, reason = self.gate.filter(msg.force)
        self.commanded = True
        if value is None:                 # the policy applies at once for this step
            self._warn(reason)
            self.commands.put(step, REJECTED)
            return
        self.commands.put(step, value)

    def _spin_until(self, predicate, timeout, retrigger=None):
        """Spin until ``predicate()`` or the timeout [s]; ``retrigger()`` every RETRIGGER s.

        Re-publishing the tick of a step is harmless (the peers publish each step once)
        and recovers a tick lost while a peer's subscription was still being matched.
        """
        start = time.monotonic()
        deadline = start + timeout
        next_retrigger = start + RETRIGGER
        while not predicate():
            if self.stop_requested:
                raise RunInterrupted(self.stop_requested)
            now = time.monotonic()
            remaining = deadline - now
            if remaining <= 0:
                return False
            if retrigger is not None and now >= next_retrigger:
                next_retrigger = now + RETRIGGER
                self.stats.retriggers += 1
                retrigger()
            self.executor_.spin_once(timeout_sec=min(remaining, 0.05))
        return True

    def _support_for(self, k, last):
        """(s3, sd3) for step k, applying the mode's rules; ``last`` the previous one."""
        value = None
        if self.mode == 'lockstep':
            gone = self.stats.support_missed > 0 and self.count_publishers(SUPPORT_TOPIC) == 0
            timeout = 0.0 if gone else self.support_timeout
            if self._spin_until(lambda: self.support.has(k), timeout,
                                retrigger=lambda: self._publish_clock(k)):
                value = self.support.take(k)
                if value is REJECTED:
                    raise RunStopped(self._rejections.pop(k, 'support sample refused'))
        else:
            found = self.support.latest_at_or_before(k)
            if found is not None and found[0] == k:
                value = self.support.take(k)
        if value is not None and value is not REJECTED:
            return value
        self.stats.support_missed += 1
        if last is None and self.mode == 'lockstep':
            raise RunStopped(f'no support sample for step {k} (t = {k * self.dt:.6f} s) and '
                             f'none before it to hold')
        return self._apply_policy('support', k, last)

    def _command_for(self, k, last):
        if self.mode == 'lockstep':
            if not self.commanded:
                return 0.0
            gone = self.stats.commands_missed > 0 and self.count_publishers(COMMAND_TOPIC) == 0
            timeout = 0.0 if gone else self.command_timeout
            if self._spin_until(lambda: self.commands.has(k), timeout):
                value = self.commands.take(k)
                if value is not REJECTED:
                    self.stats.commands_used += 1
                    return value
        else:
            found = self.commands.latest_at_or_before(k)
            fresh = found is not None and found[1] is not REJECTED and \
                (k - found[0]) * self.dt <= self.command_timeout + 1e-12
            if fresh:
                self.stats.commands_used += 1
                return found[1]
            if not self.commanded:
                return 0.0
            if found is not None and found[1] is not REJECTED:   # stale: held, reported
                last = found[1]
        self.stats.commands_missed += 1
        return self._apply_policy('command', k, last)

    def _apply_policy(self, what, k, last):
        policy = self.timeout_policy if self.mode == 'lockstep' else hil_core.POLICY_HOLD
        self._warn(f'step {k}: no {what} for t = {k * self.dt:.6f} s; policy {policy}')
        if self.status_level == DiagnosticStatus.OK:
            self.status_level = DiagnosticStatus.WARN
            self.status_message = f'{what} missing (policy {policy})'
        if policy == hil_core.POLICY_STOP:
            raise RunStopped(f'no {what} for step {k} (t = {k * self.dt:.6f} s) within the '
                             f'timeout; timeout_policy = stop')
        if what == 'command':
            return last if policy == hil_core.POLICY_HOLD else 0.0
        if policy == hil_core.POLICY_HOLD and last is not None:
            return np.full(3, last[0][-1]), np.zeros(3)   # support frozen where it was
        return np.zeros(3), np.zeros(3)

    # ------------------------------------------------------------------ outputs
    def _publish_clock(self, k):
        msg = self._clock_msg
        msg.clock.sec, msg.clock.nanosec = stamp_of_step(k, self.dt)
        self.pub_clock.publish(msg)

    def _publish_force(self, k, force):
        msg = self._force_msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_step(k, self.dt)
        msg.step = k
        msg.force = force
        self.pub_force.publish(msg)

    def _publish_state(self, k, z, force, s, s_dot, u, violation):
        msg = self._state_msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_step(k, self.dt)
        msg.step = k
        (msg.theta1, msg.theta2, msg.theta3, msg.x, msg.theta1_dot, msg.theta2_dot,
         msg.theta3_dot, msg.x_dot) = z.tolist()
        msg.contact_force = force
        msg.s, msg.s_dot, msg.u = float(s), float(s_dot), float(u)
        msg.constraint_pos, msg.constraint_vel = violation
        self.pub_state.publish(msg)

    def publish_diagnostics(self, k):
        rate, rtf = self.stats.rates()
        st = self.stats
        values = {
            'mode': self.mode, 'step': k, 'sim_time_s': f'{k * self.dt:.6f}',
            'steps_total': self.steps, 'step_rate_hz': f'{rate:.1f}',
            'real_time_factor': f'{rtf:.3f}', 'deadline_misses': st.deadline_misses,
            'max_lateness_ms': f'{st.max_lateness * 1e3:.3f}',
            'last_lateness_ms': f'{st.last_lateness * 1e3:.3f}',
            'max_constraint_pos_m': f'{st.max_constraint_pos:.3e}',
            'max_constraint_vel_mps': f'{st.max_constraint_vel:.3e}',
            'commands_received': self.commands.received, 'commands_used': st.commands_used,
            'commands_missed': st.commands_missed,
            'commands_stale': self.commands.stale,
            'commands_rejected_nonfinite': self.gate.rejected_nonfinite,
            'commands_rejected_limit': self.gate.rejected_limit,
            'commands_saturated': self.gate.saturated,
            'support_received': self.support.received, 'support_missed': st.support_missed,
            'support_taylor': st.support_taylor, 'clock_retriggers': st.retriggers,
            'timeout_policy': self.timeout_policy,
        }
        status = DiagnosticStatus(level=self.status_level, name='panto_sim: simulator',
                                  message=self.status_message, hardware_id='pantograph_model')
        status.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_step(k, self.dt)
        self.pub_diag.publish(msg)

    def _publish_run_info(self):
        info = {'parameters': self.params.to_dict(), 'params_digest': self.params.digest(),
                'mode': self.mode, 'dt': self.dt, 'duration': self.params.duration,
                'steps': self.steps, 'timeout_policy': self.timeout_policy,
                'u_max': self.u_max, 'command_limit_policy': self.command_limit_policy}
        self.pub_info.publish(String(data=json.dumps(info, sort_keys=True)))

    # ------------------------------------------------------------------ the run
    def wait_for_peers(self):
        """Wait (startup_timeout) for the catenary, an expected controller, subscribers."""
        needs = [('a support publisher on ' + SUPPORT_TOPIC + ' (panto_sim catenary)',
                  lambda: self.count_publishers(SUPPORT_TOPIC) > 0)]
        if self.expect_command:
            needs.append(('a command publisher on ' + COMMAND_TOPIC + ' (controller)',
                          lambda: self.count_publishers(COMMAND_TOPIC) > 0))
        if self.wait_for_subscribers:
            needs.append((f'{self.wait_for_subscribers} subscriber(s) of {STATE_TOPIC}',
                          lambda: self.count_subscribers(STATE_TOPIC)
                          >= self.wait_for_subscribers))
        for what, check in needs:
            if not self._spin_until(check, self.startup_timeout):
                if self.mode == 'lockstep' or 'subscriber' in what:
                    raise RunStopped(f'no {what} after {self.startup_timeout:g} s')
                self.get_logger().warn(f'no {what}; running without it')
        end = time.monotonic() + DISCOVERY_SETTLE
        while time.monotonic() < end:
            self.executor_.spin_once(timeout_sec=0.05)

    def _set_realtime_priority(self):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.realtime_priority))
            self.get_logger().info(f'SCHED_FIFO priority {self.realtime_priority}')
        except (OSError, AttributeError) as exc:
            self.get_logger().warn(f'cannot set SCHED_FIFO priority: {exc}; normal scheduling')

    def _prime(self):
        """Realtime: publish t_0 and wait for the first inputs before the clock starts."""
        self._publish_clock(0)
        self._spin_until(lambda: self.support.has(0) and (
            not self.expect_command or self.commands.has(0)), self.startup_timeout)
        return True

    def _pace(self, deadline):
        """Realtime: process input callbacks until the wall-clock deadline."""
        while True:
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                return
            if remaining > SPIN_MARGIN:          # capped: signals are handled between calls
                self.executor_.spin_once(timeout_sec=min(remaining - SPIN_MARGIN, 0.05))
            else:
                self.executor_.spin_once(timeout_sec=0.0)

    def run(self) -> int:
        """Execute the whole run; returns the exit code."""
        try:
            self.wait_for_peers()
        except RunInterrupted as exc:
            self.get_logger().info(f'{exc} before the first step: nothing run')
            return 0
        self._publish_run_info()
        if self.mode == 'realtime' and self.realtime_priority > 0:
            self._set_realtime_priority()
        # a controller is part of the run if expected or discovered by now (decided once)
        self.commanded = self.expect_command or self.count_publishers(COMMAND_TOPIC) > 0
        primed = self.mode == 'realtime' and self._prime()
        integ = self.integrator
        z = integ.z0.copy()
        u = 0.0
        support = None
        realtime = self.mode == 'realtime'
        self.stats = RunStats(dt=self.dt)
        if realtime:                 # no collector pauses inside the paced loop (see _diagnose)
            gc.collect()
            gc.freeze()
            gc.disable()
        self.get_logger().info('running: first step')
        wall0 = anchor_wall = time.perf_counter()
        anchor_step = 0
        next_diag = time.monotonic() + DIAGNOSTICS_PERIOD
        k = 0
        try:
            for k in range(self.steps + 1):
                if self.stop_requested:
                    raise RunInterrupted(self.stop_requested)
                if self._reanchor:
                    self._reanchor = False
                    anchor_wall = max(time.perf_counter(), anchor_wall + (k - anchor_step)
                                      * self.dt / self._pace_factor)
                    anchor_step = k
                self._pace_factor = self.real_time_factor
                deadline = anchor_wall + (k - anchor_step) * self.dt / self._pace_factor
                if realtime:
                    self._pace(deadline)
                else:
                    self.recorders.wait(k, self._spin_until)
                if not (primed and k == 0):
                    self._publish_clock(k)
                if k < self.steps:
                    support = self._support_for(k, support)
                    s3, sd3 = support
                    s_k, sd_k = s3[0], sd3[0]
                else:                               # final node: end values of last step
                    s_k, sd_k = support[0][2], support[1][2]
                force = integ.contact_force(z, s_k, sd_k)
                violation = integ.constraint_violation(z)
                self._publish_force(k, force)
                if k < self.steps:
                    u = self._command_for(k, u)
                self._publish_state(k, z, force, s_k, sd_k, u, violation)
                if realtime:
                    self.stats.record_lateness(time.perf_counter() - deadline,
                                               self.deadline_tolerance)
                self.stats.record_step(*violation)
                if time.monotonic() >= next_diag:
                    next_diag += DIAGNOSTICS_PERIOD
                    self.publish_diagnostics(k)
                    if realtime:
                        gc.collect(0)        # young objects only: well below a millisecond
                if k < self.steps:
                    z = integ.step(z, u, s3, sd3, k)
        except RunInterrupted as exc:
            gc.enable()
            self.status_level, self.status_message = DiagnosticStatus.WARN, \
                f'stopped by {exc} at step {k}'
            self.get_logger().info(f'{exc}: run stopped at step {k} (t = {k * self.dt:.6f} s)')
            self.publish_diagnostics(k)
            self._flush()
            return 0
        except (SimulationError, RunStopped) as exc:
            gc.enable()
            self.status_level, self.status_message = DiagnosticStatus.ERROR, str(exc)
            self.get_logger().error(f'run stopped at step {k} (t = {k * self.dt:.6f} s): '
                                    f'{exc}')
            self.publish_diagnostics(k)
            self._flush()
            return 1
        elapsed = time.perf_counter() - wall0
        gc.enable()
        self.publish_diagnostics(self.steps)
        st = self.stats
        self.get_logger().info(
            f'run complete: {self.steps} steps in {elapsed:.3f} s wall (real-time factor '
            f'{self.steps * self.dt / elapsed:.3f}); deadline misses {st.deadline_misses} '
            f'(max lateness {st.max_lateness * 1e3:.3f} ms, final {st.last_lateness * 1e3:.3f} '
            f'ms), '
            f'commands used {st.commands_used} missed {st.commands_missed}, support missed '
            f'{st.support_missed}; max constraint violation {st.max_constraint_pos:.1e} m')
        self._flush()
        return 0

    def _flush(self):
        """Before the node exits: wait until every subscriber has acknowledged every message.

        Samples a subscriber has not taken yet vanish with this process (Fast DDS may deliver
        them from the writer's shared memory), so a recorder that is a little behind would
        lose the tail of the run. Bounded by node_main.FLUSH_TIMEOUT.
        """
        flush_publishers(self)               # warns, naming topics and subscribers, if not
        end = time.monotonic() + 0.1
        while time.monotonic() < end:
            self.executor_.spin_once(timeout_sec=0.05)


def main(args=None):
    run_node(SimulatorNode, 'simulator', run=SimulatorNode.run,
             startup_errors=(ValueError, RunStopped), args=args)


if __name__ == '__main__':
    main()

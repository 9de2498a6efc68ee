"""``panto_sim catenary``: the catenary of a run, driven by simulation time.

``catenary`` = ``eq1`` (default): the moving support s(t) of eq. (1).  On every ``/clock``
tick t_k of the simulator it publishes ``/catenary/support`` for the steps up to
k + ``lookahead`` not yet published: s, s_dot, s_ddot at t_j and the RK4 stage samples at
t_j + dt/2 and t_j + dt. With ``lookahead`` >= 1 the sample of a step is there before the
simulator needs it, so lockstep runs do not wait a round trip for it.

``catenary`` = ``elastic[:FILE]``: the FE line (:mod:`panto_sim.catenary`), coupled both ways.
It publishes the prediction of step 0 on ``/catenary/contact`` at the first tick; on each
``/contact_force`` F_k it advances the line with +F_k and publishes the prediction of step k,
the support sample of step k-1 (the stage values the pantograph used) on
``/catenary/support`` and, at ``shape_rate``, the wires around the contact point on
``/catenary/shape`` (:class:`panto_sim.catenary.loop.LineFeed`). In a realtime run (the
run description's ``mode``) it sends with every prediction of step k the affine map of the
prediction of step k+1 in F_{k+1} on ``/catenary/contact_map``, first: the simulator forms
that prediction itself and need not wait for the answer to its force. After step 0 the
elastic line follows ``/contact_force`` alone: the node drops its ``/clock`` subscription
(a tick per step would wake it for nothing), and the run starts it without ``use_sim_time``
(its messages carry their steps' stamps; rclpy's clock subscription would wake it too).

The time grid (dt, duration) follows the simulator's run description
(``/pantograph/run_info``).
"""

from __future__ import annotations

import gc
import json
import sys

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from panto_msgs.msg import (
    CatenaryContact,
    CatenaryContactMap,
    CatenaryShape,
    CatenaryState,
    ContactForce,
)
from panto_sim.catenary.runs import load_description, parse_catenary
from panto_sim.hil.settings import CATENARY_SETTING, PEER_PRIORITY, NodeParameters, Setting
from panto_sim.hil.steps import TickFollower, stamp_ns, stamp_of_step, step_of_stamp
from panto_sim.model.params import PantographParameters
from panto_sim.model.reference import support_motion
from panto_sim.ros.fields import float64_sequence
from panto_sim.ros.node_main import apply_realtime_priority, run_node
from panto_sim.ros.parameters import declare_node_parameters
from panto_sim.ros.qos import CLOCK_TICK_QOS, LATCHED_QOS, STREAM_QOS, TOPIC_QOS
from panto_sim.topics import (
    CATENARY_CONTACT_MAP_TOPIC,
    CATENARY_CONTACT_TOPIC,
    CATENARY_SHAPE_TOPIC,
    CLOCK_TOPIC,
    CONTACT_FORCE_TOPIC,
    RUN_INFO_TOPIC,
    SUPPORT_TOPIC,
)

PARAMETERS = NodeParameters(
    'catenary', (Setting('lookahead', 10, 'eq1: steps published ahead of the simulation clock',
                         '-', int_range=(0, 1000)), PEER_PRIORITY, CATENARY_SETTING,
                 Setting('shape_rate', 20.0, 'elastic: rate of the wire shapes on '
                         '/catenary/shape (simulation time; 0 = none)', 'Hz',
                         float_range=(0.0, 1000.0))),
    model=('S1', 'S2', 'f1', 'f2', 'dt', 'duration'),
    summary='the support s(t) of eq. (1) for every step, driven by /clock; or the elastic '
            'line, advanced by /contact_force')


def stamp(msg, k: int, dt: float):
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_step(k, dt)
    msg.step = k
    return msg


class CatenaryNode(Node):
    """Publishes the support motion (eq. 1) or the elastic line's outputs for every step."""

    def __init__(self):
        super().__init__('catenary')
        values = declare_node_parameters(self, PARAMETERS)
        self.lookahead, priority = values.pop('lookahead'), values.pop('realtime_priority')
        self.spec = parse_catenary(values.pop('catenary'))
        self.shape_rate, self.feed = values.pop('shape_rate'), None
        self.params = PantographParameters().replace(**values)
        self._grid(self.params.dt, self.params.steps)
        self.pub = self.create_publisher(CatenaryState, SUPPORT_TOPIC, STREAM_QOS)
        if self.spec.elastic:
            self._elastic_topics()
        self._tick_subscription = self.create_subscription(Clock, CLOCK_TOPIC,
                                                           self._on_clock, CLOCK_TICK_QOS)
        self.create_subscription(String, RUN_INFO_TOPIC, self._on_run_info, LATCHED_QOS)
        self.get_logger().info(self._describe())
        apply_realtime_priority(self, priority)

    def _elastic_topics(self):
        # messages reused: publish serializes a copy (a message built per step costs ~20 us)
        self._contact_msg, self._map_msg = CatenaryContact(), CatenaryContactMap()
        self._state_msg = CatenaryState()
        self.pub_contact = self.create_publisher(CatenaryContact, CATENARY_CONTACT_TOPIC,
                                                 STREAM_QOS)
        self.pub_map = self.create_publisher(CatenaryContactMap, CATENARY_CONTACT_MAP_TOPIC,
                                             TOPIC_QOS[CATENARY_CONTACT_MAP_TOPIC])
        self.pub_shape = self.create_publisher(CatenaryShape, CATENARY_SHAPE_TOPIC,
                                               TOPIC_QOS[CATENARY_SHAPE_TOPIC])
        self.create_subscription(ContactForce, CONTACT_FORCE_TOPIC, self._on_force,
                                 STREAM_QOS)

    def _describe(self) -> str:
        if self.spec.elastic:
            line = self.feed.line
            return (f'elastic line {self.spec.text()}: {line.n_dof} DOF, x_c from '
                    f'{line.x0:g} m at {line.speed:g} m/s, dt = {self.dt:g} s')
        p = self.params
        return (f'support s(t) = {p.S1:g} sin(2 pi {p.f1:g} t) + {p.S2:g} sin(2 pi {p.f2:g} '
                f't) m, dt = {self.dt:g} s')

    def _grid(self, dt, steps):
        self.dt, self.steps = dt, steps
        self.follower = TickFollower(dt, steps, self.lookahead)
        if self.spec.elastic:
            from panto_sim.catenary.line import ElasticLine
            from panto_sim.catenary.loop import LineFeed

            every = round(1.0 / (self.shape_rate * dt)) if self.shape_rate > 0 else 0
            self.feed = LineFeed(ElasticLine(load_description(self.spec), dt), every)
            self._sent, self._ticks = -1, 0      # last prediction sent; ticks of its step
            self._settle()

    def _settle(self):
        """Before the clock starts: the line's kernels loaded, and what start-up made frozen
        (never scanned again: the collections during the run stay short)."""
        self.feed.warm_up()
        gc.collect()
        gc.freeze()

    def _on_run_info(self, msg: String):
        """Follow the simulator's time grid (its dt and duration are the run's)."""
        try:
            info = json.loads(msg.data)
            dt, steps = float(info['dt']), int(info['steps'])
        except (ValueError, KeyError, TypeError):
            self.get_logger().warn(f'{RUN_INFO_TOPIC}: not a panto run description; ignored')
            return
        if (dt, steps) != (self.dt, self.steps):
            if self.feed is not None and self.feed.step > 0:
                self.get_logger().error(f'{RUN_INFO_TOPIC}: dt = {dt:g} s after the elastic '
                                        f'line started at dt = {self.dt:g} s; ignored')
                return
            self.get_logger().info(f'following the simulator\'s grid: dt = {dt:g} s, {steps} '
                                   f'steps (was dt = {self.dt:g} s, {self.steps} steps)')
            published = self.follower.published
            self._grid(dt, steps)
            self.follower.published = published
        if self.feed is not None and info.get('mode') == 'realtime' and \
                not self.feed.pipelined:        # the next prediction's map from now on
            self.feed.pipeline()
            self._settle()
            if self._sent == self.feed.step:
                self._publish_map()

    def sample(self, k: int) -> CatenaryState:
        """The support message of step k (stage times as in integrator.stage_times)."""
        t_k = self.dt * float(k)
        s, s_dot, s_ddot = support_motion(self.params,
                                          np.array([t_k, t_k + 0.5 * self.dt, t_k + self.dt]))
        return self._support_message(k, s, s_dot, float(s_ddot[0]))

    def _support_message(self, k, s3, sd3, s_ddot, msg=None) -> CatenaryState:
        msg = stamp(CatenaryState() if msg is None else msg, k, self.dt)
        msg.s, msg.s_dot, msg.s_ddot = float(s3[0]), float(sd3[0]), float(s_ddot)
        msg.step_dt = self.dt
        msg.s_half, msg.s_dot_half = float(s3[1]), float(sd3[1])
        msg.s_end, msg.s_dot_end = float(s3[2]), float(sd3[2])
        return msg

    def _on_clock(self, msg: Clock):
        ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if self.spec.elastic:          # the first prediction; again on a re-sent tick
            k = step_of_stamp(ns, self.dt)
            if k == self.feed.step:
                self._ticks += 1
                if self._sent != k or self._ticks > 1:
                    self._publish_prediction()
            return
        for k in self.follower.steps_for_tick(ns):
            self.pub.publish(self.sample(k))

    def _on_force(self, msg: ContactForce):
        """F_k: advance the line k-1 -> k and publish what follows from it."""
        k = step_of_stamp(stamp_ns(msg.header), self.dt)
        feed = self.feed
        if k <= feed.step:             # F_0, or F_k sent again: the prediction again
            if k == feed.step and k > 0:
                self._publish_prediction()
            return
        if k > feed.step + 1:
            self.get_logger().error(f'contact force of step {k} while the line is at step '
                                    f'{feed.step}: forces of steps {feed.step + 1}-{k - 1} '
                                    f'were lost; the line waits for them')
            return
        support, _ = feed.advance(msg.force)
        self._ticks = 0
        self._publish_prediction()                # first: the simulator waits for it
        self.pub.publish(self._support_message(support.step, support.s3, support.sd3,
                                               support.s_ddot, self._state_msg))
        self.follower.published += 1
        if feed.shape_due():                      # formed after the prediction is out
            self._publish_shape(feed.shape())
        if self._tick_subscription is not None:   # the line follows the forces from now on
            self.destroy_subscription(self._tick_subscription)
            self._tick_subscription = None

    def _publish_prediction(self):
        p = self.feed.current
        self._publish_map()
        msg = stamp(self._contact_msg, p.step, self.dt)
        msg.x_contact, msg.x_contact_next = p.x_contact, p.x_contact_next
        (msg.s, msg.s_dot, msg.s_free, msg.s_dot_free, msg.compliance,
         msg.compliance_rate) = p.vector.tolist()
        msg.step_dt, msg.contact_force = self.dt, p.contact_force
        msg.steady_arm_uplift = float64_sequence(p.steady_arm_uplift)
        self.pub_contact.publish(msg)
        self._sent = p.step

    def _publish_map(self):
        """The map of the next prediction (realtime runs; none near the end of the line)."""
        p = self.feed.current
        if p.next_offset is None:
            return
        msg = self._map_msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_step(p.step, self.dt)
        msg.step_dt = self.dt
        msg.offset, msg.slope = p.next_offset, p.next_slope
        self.pub_map.publish(msg)

    def _publish_shape(self, shape):
        msg = stamp(CatenaryShape(), shape.step, self.dt)
        msg.x_contact = shape.x_contact
        msg.x, msg.contact_wire = float64_sequence(shape.x), float64_sequence(shape.contact_wire)
        msg.messenger_wire = float64_sequence(shape.messenger_wire)
        self.pub_shape.publish(msg)


def main(args=None):
    run_node(CatenaryNode, 'catenary', args=args,
             on_exit=lambda node: print(f'[catenary] published {node.follower.published} '
                                        'support samples', file=sys.stderr))


if __name__ == '__main__':
    main()

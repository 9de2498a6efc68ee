"""``panto_control feedforward``: plays the offline optimal feedforward u*(t) into the plant.

Loads the feedforward file (parameter ``feedforward_file``; default the shipped
``config/feedforward_reference.csv`` made by ``scripts/panto optimize``) and, on every
``/clock`` tick t_k of the simulator, publishes ``/pantograph/command`` for the simulator
steps up to k + ``lookahead`` not yet published, one per simulator step, each stamped with
its step time. Hold semantics: the file's control value u_i is held over the n = control_dt
/ dt simulator steps of its interval (zero-order hold; the same u as ``panto simulate
--feedforward``, :meth:`panto_sim.formats.feedforward.Feedforward.held`). Refuses to start
if the file is missing or malformed, its control grid is not a whole number of simulator
steps or it does not cover the simulator's ``duration``.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from panto_control.ocp.files import reference_feedforward_file
from panto_msgs.msg import ActuatorCommand
from panto_sim.formats.feedforward import read_feedforward
from panto_sim.hil.settings import (
    PEER_MIDDLEWARE,
    PEER_NICE,
    PEER_PRIORITY,
    NodeParameters,
    Setting,
)
from panto_sim.hil.steps import TickFollower, stamp_of_step
from panto_sim.model.params import PantographParameters
from panto_sim.ros.node_main import apply_realtime_priority, run_node
from panto_sim.ros.parameters import declare_node_parameters
from panto_sim.ros.qos import CLOCK_TICK_QOS, STREAM_QOS
from panto_sim.topics import CLOCK_TOPIC, COMMAND_TOPIC

PARAMETERS = NodeParameters('feedforward', (
    Setting('feedforward_file', '', 'offline feedforward t,u CSV (default: the shipped '
            'feedforward_reference.csv)', 'path'),
    Setting('lookahead', 10, 'steps published ahead of the simulation clock', '-',
            int_range=(0, 1000)),
    PEER_PRIORITY, PEER_NICE, PEER_MIDDLEWARE), model=('dt', 'duration'),
    summary='plays a feedforward file u(t) into the plant, driven by /clock')


class FeedforwardNode(Node):
    """Publishes the command of every simulator step from an offline feedforward file."""

    def __init__(self):
        super().__init__('feedforward')
        values = declare_node_parameters(self, PARAMETERS)
        grid = PantographParameters().replace(dt=values['dt'], duration=values['duration'])
        self.lookahead = values['lookahead']
        self.path = values['feedforward_file'] or reference_feedforward_file()
        self.feedforward = read_feedforward(self.path)          # FeedforwardFileError
        self.feedforward.check_fits(grid.dt, grid.duration)
        self.dt = grid.dt
        self.steps = grid.steps
        self.u = self.feedforward.held(self.dt, self.steps)     # u per simulator step
        self.follower = TickFollower(self.dt, self.steps, self.lookahead)
        self.pub = self.create_publisher(ActuatorCommand, COMMAND_TOPIC, STREAM_QOS)
        self._command = ActuatorCommand()
        self.create_subscription(Clock, CLOCK_TOPIC, self._on_clock, CLOCK_TICK_QOS)
        self.get_logger().info(f'feedforward {self.path}: {self.feedforward.steps} steps of '
                               f'{self.feedforward.dt:g} s, each held over '
                               f'{self.feedforward.substeps(self.dt)} simulator steps')
        apply_realtime_priority(self, values[PEER_PRIORITY.name], values[PEER_NICE.name],
                                values[PEER_MIDDLEWARE.name])

    def _on_clock(self, msg: Clock):
        command = self._command       # reused: publish serializes a copy
        for k in self.follower.steps_for_tick(msg.clock.sec * 1_000_000_000
                                              + msg.clock.nanosec):
            command.header.stamp.sec, command.header.stamp.nanosec = stamp_of_step(k, self.dt)
            command.step = k
            command.force = float(self.u[k])
            self.pub.publish(command)


def main(args=None):
    run_node(FeedforwardNode, 'feedforward', args=args,
             on_exit=lambda node: print(f'[feedforward] published {node.follower.published} '
                                        'commands', file=sys.stderr))


if __name__ == '__main__':
    main()

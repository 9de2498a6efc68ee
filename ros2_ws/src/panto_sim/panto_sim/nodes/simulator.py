"""``panto_sim simulator``: the pantograph plant as a ROS 2 node (hardware-in-the-loop style).

Glue around the ROS-free plant loop :class:`panto_sim.hil.plant.Plant` (step sequence,
lockstep/realtime, input policies): parameters in, messages out.  Per step k it publishes
``/clock`` = t_k, takes ``/catenary/support`` of step k, publishes ``/contact_force``, takes
``/pantograph/command`` stamped t_k (and ``/pantograph/uplift`` if a controller publishes
it), publishes ``/pantograph/state`` and integrates to t_{k+1}.  See docs/hil.md.
"""

from __future__ import annotations

import json

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from panto_msgs.msg import (
    ActuatorCommand,
    CatenaryContact,
    CatenaryContactMap,
    CatenaryState,
    ContactForce,
    PantographState,
    UpliftCommand,
)
from panto_sim.hil.plant import Plant, RunStopped
from panto_sim.hil.settings import RUNTIME_SETTINGS, SETTINGS_BY_NAME, SIMULATOR, PlantSettings
from panto_sim.hil.steps import stamp_ns, stamp_of_step, step_of_stamp
from panto_sim.model.params import PantographParameters
from panto_sim.model.state import STATE_NAMES
from panto_sim.ros.node_main import flush_publishers, run_node
from panto_sim.ros.parameters import declare_node_parameters
from panto_sim.ros.qos import CLOCK_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, STREAM_QOS
from panto_sim.ros.recorder_gate import RecorderBackpressure
from panto_sim.topics import (
    CATENARY_CONTACT_MAP_TOPIC,
    CATENARY_CONTACT_TOPIC,
    CLOCK_TOPIC,
    COMMAND_TOPIC,
    CONTACT_FORCE_TOPIC,
    DIAGNOSTICS_TOPIC,
    PROGRESS_TOPIC,
    RUN_INFO_TOPIC,
    STATE_TOPIC,
    SUPPORT_TOPIC,
    UPLIFT_TOPIC,
)

INPUT_TOPICS = {'support': SUPPORT_TOPIC, 'command': COMMAND_TOPIC, 'uplift': UPLIFT_TOPIC,
                'contact': CATENARY_CONTACT_TOPIC}


class SimulatorNode(Node):
    """The pantograph plant: publishes clock, contact force and state at every step."""

    def __init__(self):
        super().__init__('simulator')
        # -- parameters
        values = declare_node_parameters(self, SIMULATOR)
        self.params = PantographParameters.from_dict(
            {name: values.pop(name) for name in SIMULATOR.model_names()},
            source=f'node {self.get_name()!r}')
        self.settings = PlantSettings(**values)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.plant = Plant(self.params, self.settings, self)
        self.stop_requested = None          # set to the signal name by SIGINT/SIGTERM
        self._create_publishers()
        self._create_subscriptions()
        self.interface_watch = None          # set by run_node (panto_sim.ros.interfaces)
        self.recorders = RecorderBackpressure(self, self.params.dt)  # never outrun them
        self.executor_ = EventsExecutor()
        self.executor_.add_node(self)
        self.get_logger().info(
            f'{self.settings.mode} run: dt = {self.params.dt:g} s, {self.params.steps} steps, '
            f'parameter set {self.params.digest()}')

    def _create_publishers(self):
        """The plant's outputs (messages reused: publish serializes a copy)."""
        self._clock_msg, self._force_msg = Clock(), ContactForce()
        self._state_msg = PantographState()
        self.pub_clock = self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self.pub_state = self.create_publisher(PantographState, STATE_TOPIC, STREAM_QOS)
        self.pub_force = self.create_publisher(ContactForce, CONTACT_FORCE_TOPIC, STREAM_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                              DIAGNOSTICS_QOS)
        self.pub_info = self.create_publisher(String, RUN_INFO_TOPIC, LATCHED_QOS)

    def _create_subscriptions(self):
        """The plant's inputs: the support (or the elastic line's prediction), commands."""
        if self.plant.catenary.elastic:
            self.create_subscription(CatenaryContact, CATENARY_CONTACT_TOPIC, self._on_contact,
                                     STREAM_QOS)
            if self.settings.mode == 'realtime':
                self.create_subscription(CatenaryContactMap, CATENARY_CONTACT_MAP_TOPIC,
                                         self._on_contact_map, STREAM_QOS)
        else:
            self.create_subscription(CatenaryState, SUPPORT_TOPIC, self._on_support,
                                     STREAM_QOS)
        self.create_subscription(ActuatorCommand, COMMAND_TOPIC, self._on_command,
                                 STREAM_QOS)
        self.create_subscription(UpliftCommand, UPLIFT_TOPIC, self._on_uplift, STREAM_QOS)

    def _on_set_parameters(self, parameters):
        for parameter in parameters:
            setting = SETTINGS_BY_NAME.get(parameter.name)
            if setting is not None and setting.choices and \
                    parameter.value not in setting.choices:
                return SetParametersResult(successful=False, reason=(
                    f'{parameter.name} must be one of {", ".join(setting.choices)}'))
        for parameter in parameters:
            if parameter.name in RUNTIME_SETTINGS:
                setattr(self.settings, parameter.name, parameter.value)
                if parameter.name == 'real_time_factor':
                    self.plant.reanchor = True       # new pace from the current step on
        return SetParametersResult(successful=True)

    # -- inputs: messages to the plant's step buffers
    def _on_support(self, msg: CatenaryState):
        step = step_of_stamp(stamp_ns(msg.header), self.params.dt)
        self.plant.on_support(step, msg.step_dt, msg.s, msg.s_dot, msg.s_ddot, msg.s_half,
                              msg.s_dot_half, msg.s_end, msg.s_dot_end)

    def _on_contact(self, msg: CatenaryContact):
        self.plant.on_prediction(step_of_stamp(stamp_ns(msg.header), self.params.dt),
                                 msg.step_dt, (msg.s, msg.s_dot, msg.s_free, msg.s_dot_free,
                                               msg.compliance, msg.compliance_rate))

    def _on_contact_map(self, msg: CatenaryContactMap):
        self.plant.on_prediction_map(step_of_stamp(stamp_ns(msg.header), self.params.dt),
                                     msg.step_dt, msg.offset, msg.slope)

    def _on_command(self, msg: ActuatorCommand):
        self.plant.on_command(step_of_stamp(stamp_ns(msg.header), self.params.dt), msg.force)

    def _on_uplift(self, msg: UpliftCommand):
        self.plant.on_uplift(step_of_stamp(stamp_ns(msg.header), self.params.dt), msg.uplift)

    # -- PlantIO
    def spin_once(self, timeout):
        self.executor_.spin_once(timeout_sec=timeout)

    def input_publishers(self, what):
        return [f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                for i in self.get_publishers_info_by_topic(INPUT_TOPICS[what])]

    def interface_problems(self, refresh):
        if self.interface_watch is None:
            return []
        if refresh:
            self.interface_watch.check()
        return self.interface_watch.lines

    def hold(self, k):
        self.recorders.wait(k, self.plant.spin_until)

    def state_subscribers(self):
        return self.count_subscribers(STATE_TOPIC)

    def recorders_ready(self):
        return self.recorders.reported() >= self.count_publishers(PROGRESS_TOPIC)

    def log(self, level, text):
        logger = self.get_logger()        # one call site per severity (rclpy requires it)
        if level == 'error':
            logger.error(text)
        elif level == 'warn':
            logger.warning(text)
        else:
            logger.info(text)

    def publish_clock(self, k):
        msg = self._clock_msg
        msg.clock.sec, msg.clock.nanosec = stamp_of_step(k, self.params.dt)
        self.pub_clock.publish(msg)

    def publish_force(self, k, force):
        msg = self._force_msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_step(k, self.params.dt)
        msg.step, msg.force = k, force
        self.pub_force.publish(msg)

    def publish_state(self, k, z, force, s, s_dot, u, violation):
        msg = self._state_msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_step(k, self.params.dt)
        msg.step = k
        for name, value in zip(STATE_NAMES, z.tolist()):
            setattr(msg, name, value)
        msg.contact_force = force
        msg.s, msg.s_dot, msg.u = float(s), float(s_dot), float(u)
        msg.constraint_pos, msg.constraint_vel = violation
        self.pub_state.publish(msg)

    def publish_diagnostics(self, k, level, message, values):
        status = DiagnosticStatus(level=bytes([level]), name='panto_sim: simulator',
                                  message=message, hardware_id='pantograph_model')
        status.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_step(k, self.params.dt)
        self.pub_diag.publish(msg)

    def publish_run_info(self, info):
        self.pub_info.publish(String(data=json.dumps(info, sort_keys=True)))

    # -- the run
    def run(self) -> int:
        code = self.plant.run()
        self._flush()
        return code

    def _flush(self):
        """Before exit: every live subscriber acknowledged every message (no lost tail)."""
        flush_publishers(self)               # warns, naming topics and subscribers, if not
        self.spin_once(0.05)


def main(args=None):
    run_node(SimulatorNode, 'simulator', run=SimulatorNode.run,
             startup_errors=(ValueError, RunStopped), args=args)


if __name__ == '__main__':
    main()

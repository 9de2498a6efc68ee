"""``panto_sim recorder``: records the panto topics to one rosbag2-compatible MCAP file per run.

Usage::

    ros2 run panto_sim recorder --ros-args -p output:=runs/ -p controller:=feedforward \\
        -p feedforward_file:=path/to/u.csv

Messages are taken serialized (``raw=True``: no deserialization) and written as they arrive
through the streaming writer of :mod:`panto_sim.mcap_record` (one compressed chunk in memory,
flushed to disk every ``flush_period`` seconds), with log time = publish time = the message's
simulation stamp, read from the first 8 bytes after the CDR header.  SIGINT or SIGTERM stops
the recording: the subscriptions are drained (every message already received is written),
then the file gets its summary.  After a SIGKILL the file lacks its summary; everything up to
the last flush is recovered with ``scripts/panto recover BROKEN.mcap -o FIXED.mcap``.
"""

from __future__ import annotations

import datetime
import importlib
import json
import os
import resource
import signal
import sys
import threading
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType

from panto_sim.recording.writer import (PANTO_TOPICS, RUN_INFO_TOPIC, RUN_METADATA, WALL_CLOCK_STAMP_NS,
                          RecordingError, Rosbag2McapWriter, cdr_stamp_ns, leading_stamp,
                          message_definition, qos_dict, sha256_file)

#: Topics recorded by default (``/clock`` is optional: add it to ``topics``).
DEFAULT_TOPICS = [t for t in PANTO_TOPICS if t != '/clock']
#: QoS the node set offers (used when a publisher's offer cannot be queried).
DEFAULT_OFFERED = {
    '/pantograph/state': qos_dict(depth=1000),
    '/contact_force': qos_dict(depth=1000),
    '/catenary/support': qos_dict(depth=1000),
    '/pantograph/command': qos_dict(depth=1000),
    '/clock': qos_dict(depth=100),
    '/diagnostics': qos_dict(depth=10),
    RUN_INFO_TOPIC: qos_dict(depth=1, durability='transient_local'),
}
#: The recorder's parameters (names; see the ParameterDescriptors below).
SETTING_NAMES = ('output', 'topics', 'controller', 'feedforward_file', 'queue_depth',
                 'flush_period', 'chunk_size')
DRAIN_IDLE = 0.3  # [s] without a message that ends the drain after a stop signal
DRAIN_MAX = 10.0  # [s] upper bound of the drain
BATCH_TAKE = 256  # messages taken per callback beyond the executor's one


def import_message_type(type_name: str):
    """The Python class of ``pkg/msg/Type``."""
    package, namespace, name = type_name.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{namespace}'), name)
    except (ImportError, AttributeError):
        raise RecordingError(f'message type {type_name!r} is not available (is its package '
                             f'built and sourced?)') from None


def qos_to_dict(profile) -> dict:
    """An rclpy QoSProfile as the plain dict :mod:`panto_sim.mcap_record` stores."""
    return qos_dict(history=profile.history.name, depth=profile.depth,
                    reliability=profile.reliability.name, durability=profile.durability.name,
                    deadline_ns=profile.deadline.nanoseconds,
                    lifespan_ns=profile.lifespan.nanoseconds,
                    liveliness=profile.liveliness.name,
                    liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
                    avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def peak_rss_mib() -> float:
    """Peak resident memory of this process image [MiB] (VmHWM).

    Not getrusage's ru_maxrss: Linux carries that over fork and exec, so a recorder started
    from a large parent (a test runner) would report the parent's peak.
    """
    try:
        with open('/proc/self/status', encoding='ascii') as stream:
            for line in stream:
                if line.startswith('VmHWM:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def default_output_path(output: str) -> str:
    """File name of the recording: ``output`` itself, or ``<dir>/<timestamp>.mcap``."""
    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    if not output:
        output = 'runs'
    if output.endswith(os.sep) or os.path.isdir(output) or not output.endswith('.mcap'):
        path = os.path.join(output, f'{stamp}.mcap')
        number = 1
        while os.path.exists(path):
            path = os.path.join(output, f'{stamp}_{number}.mcap')
            number += 1
        return path
    return output


class _TopicState:
    """Per-topic recording state (the writer's Topic is created on the first message)."""

    __slots__ = ('name', 'type_name', 'stamped', 'topic', 'subscription', 'definition')

    def __init__(self, name, type_name, definition):
        self.name = name
        self.type_name = type_name
        self.definition = definition
        self.stamped = leading_stamp(definition)
        self.topic = None
        self.subscription = None


class RecorderNode(Node):
    """Records serialized messages of the panto topics to an MCAP file (see module doc)."""

    def __init__(self):
        super().__init__('panto_recorder')
        # -- parameters
        self.declare_parameter('output', 'runs/', ParameterDescriptor(
            description='output MCAP file, or directory for <timestamp>.mcap (path)',
            read_only=True))
        self.declare_parameter('topics', DEFAULT_TOPICS, ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
            description='topics to record (names; "name:pkg/msg/Type" for non-panto topics; '
                        'add /clock to record the clock)'))
        self.declare_parameter('controller', '', ParameterDescriptor(
            description='controller of the run, stored in the panto_run metadata (name)',
            read_only=True))
        self.declare_parameter('feedforward_file', '', ParameterDescriptor(
            description='feedforward file of the run, attached to the recording (path)',
            read_only=True))
        self.declare_parameter('queue_depth', 1000, ParameterDescriptor(
            description='subscription queue depth per topic (messages)', read_only=True))
        self.declare_parameter('flush_period', 1.0, ParameterDescriptor(
            description='period of writing the chunk in progress to disk (s, wall clock); '
                        'bounds what a SIGKILL loses', read_only=True))
        self.declare_parameter('chunk_size', 1024 * 1024, ParameterDescriptor(
            description='uncompressed MCAP chunk size (bytes)', read_only=True))
        output = self.get_parameter('output').value
        topics = list(self.get_parameter('topics').value)
        self.controller = self.get_parameter('controller').value
        self.feedforward_file = self.get_parameter('feedforward_file').value
        depth = int(self.get_parameter('queue_depth').value)
        flush_period = float(self.get_parameter('flush_period').value)
        chunk_size = int(self.get_parameter('chunk_size').value)
        if depth < 1 or not flush_period > 0 or chunk_size < 1024:
            raise RecordingError('queue_depth must be >= 1, flush_period > 0 s and chunk_size '
                                 '>= 1024 bytes')
        feedforward = None
        if self.feedforward_file:
            try:
                with open(self.feedforward_file, 'rb') as stream:
                    feedforward = stream.read()
            except OSError as exc:
                raise RecordingError(f'feedforward_file {self.feedforward_file!r} cannot be '
                                     f'read: {exc.strerror}') from None
        states = []
        for spec in topics:
            name, _, type_name = spec.partition(':')
            type_name = type_name or PANTO_TOPICS.get(name)
            if not type_name:
                raise RecordingError(f'topic {name!r} is not a panto topic: give its type as '
                                     f'"{name}:pkg/msg/Type"')
            states.append(_TopicState(name, type_name, message_definition(type_name)))

        self.path = default_output_path(output)
        self.writer = Rosbag2McapWriter(self.path, chunk_size=chunk_size,
                                        library='panto_sim recorder')
        self._run_info = {}
        self._last_sim_ns = 0
        self._received = 0
        self._t_first = None
        self._t_last = None
        self._lock = threading.Lock()
        self._closed = False
        self._batch = BATCH_TAKE
        self._write_run_metadata(feedforward)

        # -- QoS
        self._qos = {}
        for state in states:
            if state.name == RUN_INFO_TOPIC:
                qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            else:
                qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.VOLATILE)
            self._qos[state.name] = qos

        # -- subscriptions
        self._states = {}
        for state in states:
            msg_type = import_message_type(state.type_name)
            state.subscription = self.create_subscription(
                msg_type, state.name, self._callback(state), self._qos[state.name], raw=True)
            self._states[state.name] = state

        # -- timers (steady clock: independent of simulation time)
        self.create_timer(flush_period, self._flush,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'recording {len(states)} topics to {self.path} '
            f'({self.writer.compression or "uncompressed"} chunks): '
            f'{", ".join(s.name for s in states)}')

    # -- metadata -------------------------------------------------------------------------
    def _write_run_metadata(self, feedforward: bytes | None) -> None:
        """``panto_run`` metadata (written again, complete, when run_info arrives)."""
        values = {'controller': self.controller, 'feedforward_file': self.feedforward_file,
                  'recorder_started': datetime.datetime.now().isoformat(timespec='seconds')}
        if feedforward is not None:
            values['feedforward_sha256'] = sha256_file(self.feedforward_file)
            values['feedforward_attachment'] = os.path.basename(self.feedforward_file)
            self.writer.add_attachment(os.path.basename(self.feedforward_file), feedforward,
                                       media_type='text/csv')
        values.update(self._run_info)
        self.writer.add_run_metadata(values, name=RUN_METADATA)
        self.writer.custom_data.update({f'panto.{k}': v for k, v in values.items()
                                        if k in ('controller', 'mode', 'params_digest')})

    def _on_run_info(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import String

        try:
            info = json.loads(deserialize_message(data, String).data)
        except (ValueError, TypeError) as exc:
            self.get_logger().warning(f'{RUN_INFO_TOPIC}: not JSON ({exc}); stored as is')
            return
        if not isinstance(info, dict):
            return
        self._run_info = {'run_info': json.dumps(info, sort_keys=True)}
        for key in ('parameters', 'params_digest', 'mode', 'dt', 'duration', 'steps'):
            if key in info:
                self._run_info[key] = info[key]
        self._write_run_metadata(None)
        self.writer.flush()

    # -- hot path -------------------------------------------------------------------------
    def _callback(self, state: _TopicState):
        """The subscription callback of one topic.

        After the message handed over by the executor, the callback takes every further
        message already queued on the same subscription (one executor wake-up per burst
        instead of per message: the executor's per-callback cost dominates at kHz rates).
        """
        writer = self.writer
        run_info = state.name == RUN_INFO_TOPIC

        def record(data):
            stamp = cdr_stamp_ns(data) if state.stamped else None
            if stamp is None or stamp >= WALL_CLOCK_STAMP_NS or stamp < 0:
                stamp = self._last_sim_ns
            elif stamp > self._last_sim_ns:
                self._last_sim_ns = stamp
            topic = state.topic
            if topic is None:
                topic = state.topic = writer.add_topic(
                    state.name, state.type_name, self._offered_qos(state.name),
                    definition=state.definition)
            writer.write(topic, data, stamp, topic.count + 1)
            self._received += 1
            if run_info:
                self._on_run_info(data)

        def on_message(data):
            with self._lock:
                if self._closed:
                    return
                now = time.monotonic()
                if self._t_first is None:
                    self._t_first = now
                record(data)
                handle = state.subscription.handle
                msg_type = state.subscription.msg_type
                for _ in range(self._batch):
                    with handle:
                        taken = handle.take_message(msg_type, True)
                    if taken is None:
                        break
                    record(taken[0])
                self._t_last = time.monotonic()

        return on_message

    def _offered_qos(self, name: str) -> list:
        try:
            infos = self.get_publishers_info_by_topic(name)
        except Exception:  # noqa: BLE001 - graph query failed: documented default
            infos = []
        profiles = [qos_to_dict(info.qos_profile) for info in infos]
        return profiles or [DEFAULT_OFFERED.get(name, qos_dict())]

    def _flush(self) -> None:
        with self._lock:
            if not self._closed:
                self.writer.flush()

    # -- shutdown -------------------------------------------------------------------------
    @property
    def received(self) -> int:
        return self._received

    def drain(self, executor, idle: float = DRAIN_IDLE, limit: float = DRAIN_MAX) -> int:
        """Spin until no message arrived for ``idle`` s (at most ``limit`` s)."""
        start = time.monotonic()
        before = self._received
        last_count, last_change = self._received, time.monotonic()
        while time.monotonic() - start < limit:
            executor.spin_once(timeout_sec=0.02)
            if self._received != last_count:
                last_count, last_change = self._received, time.monotonic()
            elif time.monotonic() - last_change >= idle:
                break
        return self._received - before

    def finish(self) -> dict:
        """Finalize the file (summary, rosbag2 metadata); log and return counts per topic."""
        with self._lock:
            if self._closed:
                return self.writer.counts()
            self._closed = True
            for state in self._states.values():
                if state.topic is None:  # keep subscribed topics visible, with 0 messages
                    state.topic = self.writer.add_topic(
                        state.name, state.type_name, self._offered_qos(state.name),
                        definition=state.definition)
            self.writer.close()
        counts = self.writer.counts()
        size = os.path.getsize(self.path)
        span = (self._t_last - self._t_first) if self._t_first is not None else 0.0
        rate = self._received / span if span > 0 else 0.0
        rss = peak_rss_mib()
        detail = ', '.join(f'{name}: {n}' for name, n in counts.items())
        self.get_logger().info(
            f'closed {self.path}: {sum(counts.values())} messages ({detail}); '
            f'{size} bytes; {rate:.0f} msg/s over {span:.2f} s; peak RSS {rss:.1f} MiB')
        return counts


def main(args=None):
    """Entry point ``ros2 run panto_sim recorder``."""
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    executor = None
    code = 0
    try:
        node = RecorderNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        node.drain(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RecordingError as exc:
        print(f'recorder: error: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.finish()
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())

"""``panto_sim recorder``: records the panto topics to one rosbag2-compatible MCAP file per run.

Usage::

    ros2 run panto_sim recorder --ros-args -p output:=runs/ -p controller:=feedforward \\
        -p feedforward_file:=path/to/u.csv

Messages are taken serialized (``raw=True``: no deserialization) and written as they arrive
(:class:`panto_sim.recording.session.RecordingSession`: one compressed chunk in memory,
flushed to disk every ``flush_period`` seconds), with log time = publish time = the
message's simulation stamp. The subscriptions keep all samples (nothing is overwritten when
the recorder falls behind) and the recorder publishes its progress on ``/recorder/progress``,
so that a lockstep simulator never runs more than a window of steps ahead of it
(:mod:`panto_sim.recording.backpressure`). It checks the step sequence of every stream topic
and, at the end, logs and stores (``panto_integrity``) the missing steps, if any.

SIGINT or SIGTERM stops the recording: the subscriptions are drained (every message already
received is written), then the file gets its summary. A file that cannot be written (disk
full) stops the recorder with one line naming the file and the disk, exit code 1. After a
SIGKILL the file lacks its summary; everything up to the last flush is recovered with
``scripts/panto recover BROKEN.mcap -o FIXED.mcap``.
"""

from __future__ import annotations

import datetime
import importlib
import os
import resource
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from panto_sim import topics as panto_topics
from panto_sim.hil.settings import NodeParameters, Setting
from panto_sim.recording.definitions import (
    ATTACHMENT_LIMIT,
    RecordingError,
    message_definition,
    split_type_name,
)
from panto_sim.recording.integrity import describe
from panto_sim.recording.qos import offered_profile, qos_dict
from panto_sim.recording.session import RecordingSession
from panto_sim.recording.writer import StorageError
from panto_sim.ros.node_main import run_node
from panto_sim.ros.parameters import declare_node_parameters
from panto_sim.ros.qos import profile
from panto_sim.ros.recorder_gate import ProgressPublisher

DRAIN_IDLE = 0.3  # [s] without a message that ends the drain after a stop signal
DRAIN_MAX = 3.0  # [s] upper bound of the drain (a live publisher never lets it go idle)
BATCH_TAKE = 256  # messages taken per callback beyond the executor's one
PROGRESS_PERIOD = 0.02  # [s] shortest interval between two progress messages
#: Topics of every run (the simulator's and the catenary's): the first progress report
#: waits for a matched publisher on each.
REQUIRED_PUBLISHERS = (panto_topics.STATE_TOPIC, panto_topics.CONTACT_FORCE_TOPIC,
                       panto_topics.SUPPORT_TOPIC)
MATCH_GRACE = 5.0  # [s] the first report waits at most this long for the other publishers


def import_message_type(type_name: str):
    """The Python class of ``pkg/msg/Type`` (RecordingError if it is not available)."""
    package, namespace, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f'{package}.{namespace}'), name)
    except (ImportError, AttributeError, ValueError):
        raise RecordingError(f'message type {type_name!r} is not available (is its package '
                             f'built and sourced?)') from None


def qos_to_dict(qos) -> dict:
    """An rclpy QoSProfile as the plain dict a recording stores."""
    return qos_dict(history=qos.history.name, depth=qos.depth,
                    reliability=qos.reliability.name, durability=qos.durability.name,
                    deadline_ns=qos.deadline.nanoseconds, lifespan_ns=qos.lifespan.nanoseconds,
                    liveliness=qos.liveliness.name,
                    liveliness_lease_duration_ns=qos.liveliness_lease_duration.nanoseconds,
                    avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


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


def default_output_path(output: str, overwrite: bool = False) -> str:
    """File name of the recording: ``output`` itself, or ``<dir>/<timestamp>.mcap``; an
    existing ``output`` file is refused (RecordingError) unless ``overwrite``."""
    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    output = output or 'runs'
    if output.endswith(os.sep) or os.path.isdir(output) or not output.endswith('.mcap'):
        path = os.path.join(output, f'{stamp}.mcap')
        number = 1
        while os.path.exists(path):
            path = os.path.join(output, f'{stamp}_{number}.mcap')
            number += 1
        return path
    if os.path.exists(output) and not overwrite:
        raise RecordingError(f'output {output} exists: set overwrite:=true to replace it, or '
                             f'give another file name')
    return output


PARAMETERS = NodeParameters('recorder', (
    Setting('output', 'runs/', 'output MCAP file, or directory for <timestamp>.mcap', 'path'),
    Setting('topics', panto_topics.RECORDED_BY_DEFAULT, 'topics to record ("name:pkg/msg/Type" '
            'for non-panto topics; add /clock to record the clock)', 'names'),
    Setting('controller', '', 'controller of the run, stored in the panto_run metadata',
            'name'),
    Setting('overwrite', False, 'replace an existing output file (else it is refused)', ''),
    Setting('feedforward_file', '', 'feedforward file of the run, attached to the recording '
            'up to attachment_limit', 'path'),
    Setting('queue_depth', 0, 'subscription queue per topic: 0 = keep all (nothing '
            'overwritten), N = keep the last N; >= 0', 'messages'),
    Setting('flush_period', 1.0, 'period of writing the chunk in progress to disk (wall '
            'clock); bounds what a SIGKILL loses; > 0', 's'),
    Setting('chunk_size', 1024 * 1024, 'uncompressed MCAP chunk size; >= 1024', 'bytes'),
    Setting('attachment_limit', ATTACHMENT_LIMIT, 'largest feedforward file attached; a larger '
            'one is referenced by path and SHA-256; >= 0', 'bytes'),
    Setting('pace_plant', True, 'publish /recorder/progress so that a lockstep simulator never '
            'runs ahead of this recorder')),
    strict=False, summary='records the panto topics to one MCAP file per run (recording.md)')


class RecorderNode(Node):
    """Records serialized messages of the panto topics to an MCAP file (see module doc)."""

    def __init__(self):
        super().__init__('panto_recorder')
        values = declare_node_parameters(self, PARAMETERS)
        self._check(values)
        types = self._topic_types(values['topics'])
        self.queue_depth = values['queue_depth']
        self.stop_requested, self.failure, self._closed = None, None, False
        self._t_first = self._t_last = None
        self._last_progress = 0.0
        self._has_matched, self._required_since = False, None
        self.session = self._open_session(values, types)
        self.progress = None
        if values['pace_plant'] and self.session.plant:
            self.progress = ProgressPublisher(self, f'{self.get_fully_qualified_name()}#'
                                                    f'{os.getpid()}')
        self._type_names = {name: type_name for name, (_, type_name) in types.items()}
        self.subscriptions_by_topic = {
            name: self.create_subscription(
                msg_type, name, self._callback(name),
                profile(panto_topics.recorder_qos(name, self.queue_depth)), raw=True)
            for name, (msg_type, _) in types.items()}
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # independent of simulation time
        self.create_timer(values['flush_period'], self._flush, clock=steady)
        self.create_timer(2.5 * PROGRESS_PERIOD, self._publish_progress, clock=steady)
        self.get_logger().info(
            f'recording {len(types)} topics to {self.path} '
            f'({self.session.writer.compression or "uncompressed"} chunks, queue '
            f'{"keep all" if self.queue_depth == 0 else f"keep last {self.queue_depth}"}): '
            f'{", ".join(types)}')

    @staticmethod
    def _check(values):
        if values['queue_depth'] < 0 or not values['flush_period'] > 0 or \
                values['chunk_size'] < 1024 or values['attachment_limit'] < 0:
            raise RecordingError('queue_depth must be >= 0, flush_period > 0 s, chunk_size '
                                 '>= 1024 bytes and attachment_limit >= 0 bytes')

    @staticmethod
    def _topic_types(topics) -> dict:
        """{topic: (message class, type name)} of the ``topics`` parameter."""
        types = {}
        for spec in topics:
            name, _, type_name = spec.partition(':')
            type_name = type_name or panto_topics.TYPES.get(name)
            if not type_name:
                raise RecordingError(f'topic {name!r} is not a panto topic: give its type as '
                                     f'"{name}:pkg/msg/Type"')
            types[name] = (import_message_type(type_name), type_name)
        return types

    def _open_session(self, values, types) -> RecordingSession:
        session = RecordingSession(
            default_output_path(values['output'], values['overwrite']),
            {name: (type_name, message_definition(type_name))
             for name, (_, type_name) in types.items()},
            self._offered_qos, controller=values['controller'],
            feedforward_file=values['feedforward_file'], chunk_size=values['chunk_size'],
            attachment_limit=values['attachment_limit'])
        for note in session.notes:
            self.get_logger().warning(note)
        return session

    @property
    def path(self) -> str:
        return self.session.path

    # -- hot path -------------------------------------------------------------------------
    def _callback(self, name: str):
        """The subscription callback of one topic (message and its info: the publisher's
        sequence number is checked for jumps).

        After the message handed over by the executor, the callback takes every further
        message already queued on the same subscription (one executor wake-up per burst
        instead of per message: the executor's per-callback cost dominates at kHz rates).
        """
        record = self.session.record
        run_info = name == panto_topics.RUN_INFO_TOPIC

        def on_message(data, info):
            if self._closed:
                return
            if self._t_first is None:
                self._t_first = time.monotonic()
            subscription = self.subscriptions_by_topic[name]
            try:
                record(name, data, info.get('publication_sequence_number'))
                if run_info:
                    self._on_run_info(data)
                for _ in range(BATCH_TAKE):
                    with subscription.handle:
                        taken = subscription.handle.take_message(subscription.msg_type, True)
                    if taken is None:
                        break
                    record(name, taken[0], taken[1].get('publication_sequence_number'))
            except StorageError as exc:
                self._fail(exc)
                return
            self._t_last = time.monotonic()
            if self._t_last - self._last_progress >= PROGRESS_PERIOD:
                self._publish_progress()

        return on_message

    def _on_run_info(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import String

        warning = self.session.on_run_info(deserialize_message(data, String).data)
        if warning:
            self.get_logger().warning(warning)

    def _matched(self) -> bool:
        """Whether the subscriptions have matched the run's publishers (then the first
        progress goes out: the plant starts only after it): a publisher on each of
        REQUIRED_PUBLISHERS and every publisher of the recorded type the graph shows on the
        other topics (one of incompatible QoS never matches: after MATCH_GRACE it is named
        in a warning and not waited for)."""
        if self._has_matched:
            return True
        required, others = [], []
        for name, subscription in self.subscriptions_by_topic.items():
            matched = subscription.get_publisher_count()
            if name in REQUIRED_PUBLISHERS:
                if matched < 1:
                    required.append(name)
            elif matched < self._typed_publishers(name):
                others.append(name)
        now = time.monotonic()
        if required or not others:
            self._required_since = None if required else now
            self._has_matched = not required
            return self._has_matched
        if self._required_since is None:
            self._required_since = now
        if now - self._required_since >= MATCH_GRACE:
            self.get_logger().warning(
                f'{", ".join(others)}: a publisher not matched after {MATCH_GRACE:g} s '
                f'(incompatible QoS?); recording without waiting for it')
            self._has_matched = True
        return self._has_matched

    def _typed_publishers(self, name: str) -> int:
        """The publishers on ``name`` in the graph whose type is the recorded one."""
        type_name = self._type_names[name]
        return sum(info.topic_type == type_name
                   for info in self.get_publishers_info_by_topic(name))

    def _publish_progress(self) -> None:
        if self.progress is not None and not self._closed and self._matched():
            self._last_progress = time.monotonic()
            self.progress.publish(self.session.progress())

    def _offered_qos(self, name: str) -> list:
        try:
            infos = self.get_publishers_info_by_topic(name)
        except Exception:  # noqa: BLE001 - graph query failed: documented default
            infos = []
        return [qos_to_dict(info.qos_profile) for info in infos] or [offered_profile(name)]

    def _flush(self) -> None:
        if not self._closed:
            try:
                self.session.writer.flush()
            except StorageError as exc:
                self._fail(exc)

    def _fail(self, exc: StorageError) -> None:
        """The file cannot be written: stop recording, say so in one line, exit 1."""
        self.failure = exc
        self._closed = True
        self.session.writer.abort()
        if self.progress is not None:
            self.progress.done()
        self.stop_requested = 'storage error'
        print(f'[recorder] error: {exc}; recording stopped at t = '
              f'{self.session.last_sim_ns * 1e-9:.6f} s, the file lacks its summary '
              f'(recover it on a disk with space: panto recover {self.path} -o FIXED.mcap)',
              file=sys.stderr, flush=True)

    # -- the run --------------------------------------------------------------------------
    def record(self) -> int:
        """Record until SIGINT/SIGTERM (or a storage error); drain, close; the exit code."""
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        try:
            while not self.stop_requested:
                executor.spin_once(timeout_sec=0.1)
            if self.failure is None:
                self.drain(executor)
        finally:
            executor.remove_node(self)
        if self.failure is not None:
            return 1
        return 0 if self.finish() is not None else 1

    def drain(self, executor, idle: float = DRAIN_IDLE, limit: float = DRAIN_MAX) -> int:
        """Spin until no message arrived for ``idle`` s (at most ``limit`` s)."""
        start = time.monotonic()
        before = last_count = self.session.received
        last_change = start
        while time.monotonic() - start < limit and self.failure is None:
            executor.spin_once(timeout_sec=0.02)
            if self.session.received != last_count:
                last_count, last_change = self.session.received, time.monotonic()
            elif time.monotonic() - last_change >= idle:
                break
        return self.session.received - before

    def finish(self) -> dict | None:
        """Finalize the file; log counts, size, rate and the step check (None on failure)."""
        if self._closed:
            return None
        self._closed = True
        if self.progress is not None:
            self.progress.done()
        dropped = '' if self.queue_depth == 0 else (
            f'keep-last queue of {self.queue_depth}: overwritten messages show as gaps')
        try:
            summary = self.session.close(dropped if self._incomplete() else '')
        except StorageError as exc:
            self._closed = False
            self._fail(exc)
            return None
        counts = self.session.writer.counts()
        span = (self._t_last - self._t_first) if self._t_first is not None else 0.0
        rate = self.session.received / span if span > 0 else 0.0
        detail = ', '.join(f'{name}: {n}' for name, n in counts.items())
        self.get_logger().info(
            f'closed {self.path}: {sum(counts.values())} messages ({detail}); '
            f'{os.path.getsize(self.path)} bytes; {rate:.0f} msg/s over {span:.2f} s; peak '
            f'RSS {peak_rss_mib():.1f} MiB')
        self._log_integrity(summary)
        return summary

    def _incomplete(self) -> bool:
        return not self.session.integrity().get('complete', True)

    def _log_integrity(self, summary: dict) -> None:
        if summary.get('checked') is False:
            self.get_logger().warning(f'{self.path}: {summary["reason"]}')
        elif summary['complete']:
            self.get_logger().info(f'{self.path}: every step recorded on '
                                   f'{", ".join(summary["topics"]) or "no stream topic"}')
        else:
            for line in describe(summary):
                self.get_logger().warning(f'{self.path}: recording incomplete: {line}')

    def close(self) -> None:
        """On any exit: finish the file if the run loop did not (e.g. an exception)."""
        if not self._closed:
            self.finish()


def main(args=None):
    """Entry point ``ros2 run panto_sim recorder``."""
    run_node(RecorderNode, 'recorder', run=RecorderNode.record,
             startup_errors=(RecordingError, ValueError), on_exit=RecorderNode.close,
             args=args)


if __name__ == '__main__':
    main()

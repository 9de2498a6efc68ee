"""``panto_sim live``: the live view of a run, a subscriber that may fall behind.

Usage::

    ros2 run panto_sim live --ros-args -p rerun_port:=9876 -p foxglove_port:=8765
    scripts/panto run --live [PORT] [--foxglove [PORT]]      (starts it with the run)

Thin ROS side of :mod:`panto_sim.live`: it starts the viewers (:mod:`.rerun_view`,
:mod:`.foxglove_view`) and logs their addresses, then subscribes to the panto topics
**best effort** with a small keep-last queue and serialized messages (``raw``), so no
publisher ever waits for it or repeats a sample for it. Each message passes the display rule
and the drop count of :mod:`.decimate` (stamp and step read from the CDR bytes); a shown one
goes to Foxglove as it is, and ``/pantograph/state`` and ``/diagnostics`` are decoded for
Rerun, sent in batches every :data:`FLUSH_PERIOD`. ``/pantograph/run_info`` (latched) gives
the model parameters the mechanism is drawn with. At SIGINT/SIGTERM it takes what is still
queued, closes the viewers and logs one line: received, shown, dropped per topic.
"""

from __future__ import annotations

import json
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from panto_sim import topics as panto_topics
from panto_sim.live import LiveViewError
from panto_sim.live.decimate import LiveAccount
from panto_sim.live.foxglove_view import FoxgloveServer
from panto_sim.live.rerun_view import RerunStream, RerunViewer
from panto_sim.live.settings import LIVE_TOPICS, OFF, PARAMETERS
from panto_sim.model.params import PantographParameters
from panto_sim.nodes.recorder import import_message_type
from panto_sim.recording.definitions import cdr_header_step, cdr_stamp_ns
from panto_sim.recording.reader import FIELDS
from panto_sim.report.rrd import diagnostic_lines, system_height
from panto_sim.ros.node_main import run_node
from panto_sim.ros.parameters import declare_node_parameters

#: Marker of the lines ``panto run`` echoes from this node's log.
ANNOUNCE = 'live view: '
FLUSH_PERIOD = 0.25  # [s] wall time between two batches to Rerun (a chunk per entity)
DRAIN_IDLE = 0.3  # [s] without a message that ends the drain after a stop signal
DRAIN_MAX = 2.0  # [s] upper bound of the drain
#: What each topic feeds in Rerun (a RerunStream method); the others go to Foxglove only.
RERUN_TOPICS = {panto_topics.STATE_TOPIC: 'state',
                panto_topics.DIAGNOSTICS_TOPIC: 'diagnostics',
                panto_topics.CATENARY_SHAPE_TOPIC: 'shape',
                panto_topics.CATENARY_CONTACT_TOPIC: 'contact'}
#: Shown and counted; run_info is also read for the parameters.
TOPICS = LIVE_TOPICS


def live_qos(topic: str, depth: int) -> QoSProfile:
    """Best effort, keep last ``depth``; the latched run_info: reliable, transient local."""
    offered = panto_topics.OFFERED.get(topic, panto_topics.STREAM_QOS)
    if offered.durability == 'transient_local':
        return QoSProfile(depth=offered.depth, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


class LiveNode(Node):
    """Viewers first, then the subscriptions (see the module doc)."""

    def __init__(self):
        super().__init__('panto_live')
        s = declare_node_parameters(self, PARAMETERS)
        if s['rerun_port'] == OFF and s['foxglove_port'] == OFF:
            raise ValueError('nothing to serve: set rerun_port and/or foxglove_port (>= 0)')
        self.stop_requested = None
        self.account = LiveAccount(s['display_rate'])
        self.viewer = self.rerun = self.foxglove = None
        name = s['recording_id'] or time.strftime('live_%Y%m%d_%H%M%S')
        log = self.get_logger()
        if s['rerun_port'] != OFF:
            self.viewer = RerunViewer(s['viewer'], s['host'], s['rerun_port'], s['web_port'])
            self.rerun = RerunStream(self.viewer.grpc_url, name, window=s['window'])
            what = 'Rerun web viewer' if s['viewer'] == 'web' else 'Rerun native viewer on'
            log.info(f'{ANNOUNCE}{what} {self.viewer.url}')
        if s['foxglove_port'] != OFF:
            self.foxglove = FoxgloveServer(TOPICS, s['host'], s['foxglove_port'])
            log.info(f'{ANNOUNCE}Foxglove WebSocket server {self.foxglove.url}')
            if s['wait_for_client'] > 0:
                log.info(f'waiting up to {s["wait_for_client"]:g} s for a Foxglove client')
                if not self.foxglove.wait_for_client(s['wait_for_client'],
                                                     lambda: self.stop_requested):
                    log.warning(f'no Foxglove client after {s["wait_for_client"]:g} s; '
                                f'starting without')
        self._decoders = self._message_types()
        self._last_message = time.monotonic()
        # Foxglove shows every topic; Rerun alone needs only its own (and the run info)
        self.topics = list(TOPICS) if self.foxglove is not None else [
            t for t in TOPICS if t in RERUN_TOPICS or t == panto_topics.RUN_INFO_TOPIC]
        for topic in self.topics:
            self.create_subscription(
                self._type(topic), topic,
                lambda data, topic=topic: self._on_message(topic, data),
                live_qos(topic, s['queue_depth']), raw=True)
        log.info(f'subscribed (best effort, keep last {s["queue_depth"]}) to '
                 f'{", ".join(self.topics)}; showing <= {s["display_rate"]:g} Hz per series')

    @staticmethod
    def _type(topic):
        return import_message_type(TOPICS[topic])

    def _message_types(self) -> dict:
        return {topic: self._type(topic) for topic in (*RERUN_TOPICS,
                                                       panto_topics.RUN_INFO_TOPIC)}

    def _on_message(self, topic: str, data: bytes) -> None:
        self._last_message = time.monotonic()
        stamp = cdr_stamp_ns(data)
        if topic == panto_topics.RUN_INFO_TOPIC:
            self._on_run_info(data)
            stamp = 0
        elif stamp is None:
            return
        step = cdr_header_step(data) if topic in panto_topics.STREAM_TOPICS else None
        if topic != panto_topics.RUN_INFO_TOPIC and not self.account.offer(topic, step, stamp):
            return
        if self.foxglove is not None:
            self.foxglove.log(topic, data, stamp)
        if self.rerun is not None and topic in RERUN_TOPICS:
            self._to_rerun(topic, data, stamp * 1e-9)

    def _to_rerun(self, topic: str, data: bytes, t: float) -> None:
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, self._decoders[topic])
        kind = RERUN_TOPICS[topic]
        if kind == 'state':
            self.rerun.add_state(t, {name: getattr(msg, name)
                                     for name in FIELDS[panto_topics.STATE_TOPIC]})
        elif kind == 'shape':
            self.rerun.add_shape(t, msg)
        elif kind == 'contact':
            self.rerun.add_contact(t, msg.x_contact, msg.s)
        else:
            self.rerun.add_diagnostics(t, diagnostic_lines(msg))

    def _on_run_info(self, data: bytes) -> None:
        if self.rerun is None:
            return
        from rclpy.serialization import deserialize_message

        info = json.loads(deserialize_message(
            data, self._decoders[panto_topics.RUN_INFO_TOPIC]).data)
        self.rerun.system_height = system_height(str(info.get('catenary') or 'eq1'))
        try:
            self.rerun.set_parameters(PantographParameters.from_dict(
                info['parameters'], source='/pantograph/run_info'))
        except (KeyError, TypeError, ValueError) as exc:
            self.get_logger().warning(f'no mechanism: /pantograph/run_info has no usable '
                                      f'parameters ({exc})')

    def run(self) -> int:
        """Spin, flushing batches to Rerun, until stopped; then drain, close, report."""
        from rclpy.experimental import EventsExecutor

        executor = EventsExecutor()
        executor.add_node(self)
        next_flush = time.monotonic() + FLUSH_PERIOD
        while not self.stop_requested:
            executor.spin_once(timeout_sec=FLUSH_PERIOD)
            if self.rerun is not None and time.monotonic() >= next_flush:
                self._check_viewer()
                if self.rerun is not None:
                    self.rerun.flush()
                next_flush = time.monotonic() + FLUSH_PERIOD
        now = time.monotonic()
        end, self._last_message = now + DRAIN_MAX, max(self._last_message, now)
        while time.monotonic() < min(end, self._last_message + DRAIN_IDLE):
            executor.spin_once(timeout_sec=0.05)
        self.close()
        self.get_logger().info(f'{ANNOUNCE}{self.account.report()}')
        return 0

    def _check_viewer(self) -> None:
        """A viewer process that ended (e.g. a native viewer without a display): one warning,
        and the run goes on without Rerun."""
        code = self.viewer.exit_code()
        if code is not None:
            self.get_logger().warning(f'{ANNOUNCE}the Rerun viewer exited (code {code}; no '
                                      f'display?): the run goes on without it')
            import threading

            # rerun's gRPC client waits a few seconds for the lost viewer: not on this thread
            threading.Thread(target=self.rerun.close, kwargs={'send': False},
                             daemon=True).start()
            self.rerun = None

    def close(self) -> None:
        if self.rerun is not None:
            self.rerun.close()
            self.rerun = None
        if self.viewer is not None:
            self.viewer.stop()
        if self.foxglove is not None:
            self.foxglove.close()
            self.foxglove = None


def main(args=None):
    run_node(LiveNode, 'live', run=LiveNode.run, startup_errors=(ValueError, LiveViewError),
             args=args)


if __name__ == '__main__':
    main()

"""ROS glue of the lockstep backpressure (:mod:`panto_sim.recording.backpressure`).

The simulator creates one :class:`RecorderBackpressure` and, in lockstep, calls
``wait(k, spin_until)`` before publishing step k; the recorder publishes its progress with
:class:`ProgressPublisher`.
"""

from __future__ import annotations

from std_msgs.msg import Header

from panto_sim.recording.backpressure import DONE_SEC, NOTHING_YET_SEC, RecorderGate
from panto_sim.ros.qos import PROGRESS_QOS
from panto_sim.topics import PROGRESS_TOPIC


class RecorderBackpressure:
    """The plant's side: follows ``/recorder/progress`` and holds a step for a late recorder.

    Parameters
    ----------
    node : rclpy.node.Node
        The simulator node (its executor delivers the progress messages).
    dt : float
        Integration step [s].
    """

    def __init__(self, node, dt: float):
        self.node = node
        self.gate = RecorderGate(dt)
        node.create_subscription(Header, PROGRESS_TOPIC, self._on_progress, PROGRESS_QOS)

    def reported(self) -> int:
        """The recorders heard from (each reports once its subscriptions have matched)."""
        return len(self.gate.progress)

    def _on_progress(self, msg: Header) -> None:
        self.gate.on_progress(msg.frame_id, msg.stamp.sec, msg.stamp.nanosec)

    def wait(self, k: int, spin_until) -> None:
        """Before step k: spin (``spin_until(predicate, timeout) -> bool``) while a recorder
        is more than the window behind; after the gate's timeout, warn and go on."""
        gate = self.gate
        if not gate.must_wait(k):
            return
        gate.waits += 1
        count = self.node.count_publishers
        if not spin_until(lambda: not gate.blocked(k, count(PROGRESS_TOPIC)), gate.timeout):
            self.node.get_logger().warn(gate.give_up(k))


class ProgressPublisher:
    """The recorder's side: publishes the newest stamp it has written (see the protocol)."""

    def __init__(self, node, recorder_id: str):
        self.recorder_id = recorder_id
        self.publisher = node.create_publisher(Header, PROGRESS_TOPIC, PROGRESS_QOS)
        self.sent = None

    def publish(self, stamp_ns: int | None) -> None:
        """Publish ``stamp_ns`` (None: nothing written yet) unless it was the last sent."""
        if stamp_ns == self.sent and stamp_ns is not None:
            return
        msg = Header(frame_id=self.recorder_id)
        if stamp_ns is None:
            msg.stamp.sec = NOTHING_YET_SEC
        else:
            msg.stamp.sec, msg.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        self.publisher.publish(msg)
        self.sent = stamp_ns

    def done(self) -> None:
        """The recorder stops: the plant no longer waits for it."""
        msg = Header(frame_id=self.recorder_id)
        msg.stamp.sec = DONE_SEC
        self.publisher.publish(msg)

"""The common ``main()`` of panto's nodes: init, build, spin or run, clean shutdown.

Bad parameters (:class:`panto_sim.params.ParameterError` and other ``ValueError`` raised
while building the node) print one line ``[<node>] error: ...`` and exit with code 2;
SIGINT/SIGTERM end the node cleanly with code 0.
"""

from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor

#: Wall time a node waits at exit for its subscribers' acknowledgments, per publisher [s].
FLUSH_TIMEOUT = 2.0


def flush_publishers(node, timeout: float = FLUSH_TIMEOUT) -> bool:
    """Wait until every subscriber acknowledged every message this node published.

    A reliable sample not yet delivered when the process exits is lost (e.g. the tail of a
    run for a recorder that is a little behind). Returns True if all were acknowledged.
    """
    done = True
    for publisher in list(node.publishers):
        try:
            done &= publisher.wait_for_all_acked(Duration(seconds=timeout))
        except Exception:  # noqa: BLE001 - context already shut down: nothing to wait for
            return False
    return done


def spin(node) -> int:
    """Spin ``node`` on an events executor until shutdown; returns 0.

    (``EventsExecutor.spin()`` of rclpy 7.1 does not dispatch callbacks here; a loop of
    ``spin_once`` does.)
    """
    executor = EventsExecutor()
    executor.add_node(node)
    while rclpy.ok() and not getattr(node, 'stop_requested', None):
        executor.spin_once(timeout_sec=0.1)
    return 0


def run_node(factory, name, run=spin, startup_errors=(ValueError,), on_exit=None, args=None,
             own_signals=True):
    """Create the node with ``factory()`` and execute ``run(node) -> exit code``.

    ``own_signals`` (default): instead of rclpy's handler (which invalidates the context at
    once), SIGINT/SIGTERM set ``node.stop_requested`` so a run loop can end its step, report
    and return, and the node's last messages are flushed to its subscribers before it is
    destroyed; before the node exists they interrupt as usual.
    """
    if own_signals:
        rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    else:
        rclpy.init(args=args)
    node = None
    code = 0

    def request_stop(signum, frame):
        if node is None:
            raise KeyboardInterrupt
        node.stop_requested = signal.Signals(signum).name

    if own_signals:
        signal.signal(signal.SIGINT, request_stop)
        signal.signal(signal.SIGTERM, request_stop)
    try:
        node = factory()
        code = run(node)
    except startup_errors as exc:
        print(f'[{name}] error: {exc}', file=sys.stderr)
        code = 2 if node is None else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        if node is not None:
            flush_publishers(node)
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)

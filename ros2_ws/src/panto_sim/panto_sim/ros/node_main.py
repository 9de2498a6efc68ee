"""The common ``main()`` of panto's nodes: init, build, spin or run, flush, clean shutdown.

Bad parameters (:class:`panto_sim.model.params.ParameterError` and other ``ValueError``
raised while building the node) print one line ``[<node>] error: ...`` and exit with code 2;
SIGINT/SIGTERM end the node cleanly with code 0.

Before the exit every node waits until its reliable subscribers have acknowledged what it
published (:func:`flush_publishers`). With Fast DDS a reliable reader acknowledges only when
the writer's heartbeat asks, and Fast DDS's default heartbeat period is 3 s: that wait, not a
lost subscriber, made most exits take seconds and warn. panto's nodes therefore run with a
heartbeat period of :data:`HEARTBEAT_PERIOD` (a default publisher profile, see
:func:`use_fast_heartbeat`), which also repairs a sample lost by the transport within
milliseconds instead of seconds.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor

from panto_sim.hil.realtime import middleware_setup, nice_setup, realtime_setup
from panto_sim.ros.interfaces import watch

#: Wall time a node waits at exit for its subscribers' acknowledgments, in all [s].
FLUSH_TIMEOUT = 2.0
#: Heartbeat period of panto's reliable publishers (Fast DDS) [s].
HEARTBEAT_PERIOD = 0.05
_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
_PROFILE = '''<?xml version="1.0" encoding="UTF-8"?>
<!-- written by panto_sim.ros.node_main: reliable publishers send a heartbeat every {ns} ns -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <publisher profile_name="panto_publisher" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>{ns}</nanosec></heartbeatPeriod>
      </times>
    </publisher>
  </profiles>
</dds>
'''


def use_fast_heartbeat(period: float = HEARTBEAT_PERIOD, environ=os.environ) -> str | None:
    """Give this process's Fast DDS publishers a ``period`` [s] heartbeat; returns the profile.

    Writes a default publisher profile (XML) once per period into the temp directory and
    points ``FASTRTPS_DEFAULT_PROFILES_FILE`` at it, before rclpy creates a participant. A
    profile file the user has set, or another RMW, is left alone (None).
    """
    if any(environ.get(name) for name in _PROFILE_VARIABLES):
        return None
    if environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') not in (
            'rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp'):
        return None
    nanoseconds = int(round(period * 1e9))
    path = os.path.join(tempfile.gettempdir(), f'panto_fastdds_heartbeat_{nanoseconds}.xml')
    text = _PROFILE.format(ns=nanoseconds)
    try:
        with open(path, encoding='utf-8') as stream:
            current = stream.read()
    except OSError:
        current = None
    if current != text:
        try:
            scratch = f'{path}.{os.getpid()}'
            with open(scratch, 'w', encoding='utf-8') as stream:
                stream.write(text)
            os.replace(scratch, path)                 # atomic: concurrent nodes agree
        except OSError:
            return None                                # read-only temp: Fast DDS defaults
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
    return path


def flush_publishers(node, timeout: float = FLUSH_TIMEOUT, warn: bool = True) -> bool:
    """Wait until every live reliable subscriber acknowledged what this node published.

    A reliable sample not yet received when the process exits is lost (e.g. the tail of a
    run for a recorder that is a little behind). The wait ends as soon as all have
    acknowledged (best-effort subscribers never acknowledge and are not waited for), at the
    latest after ``timeout`` s in all. Only then, with ``warn``, one warning names the
    topics and their subscribers whose acknowledgment is missing (e.g. a subscriber killed
    but not yet noticed by DDS). A publisher reported once is not waited for (nor reported)
    again. Returns True if every sample was acknowledged.
    """
    deadline = time.monotonic() + timeout
    reported = getattr(node, '_panto_unacknowledged', set())
    pending = []
    for publisher in list(node.publishers):
        if publisher.topic_name in reported:
            continue
        remaining = max(deadline - time.monotonic(), 0.001)
        try:
            if not publisher.wait_for_all_acked(Duration(seconds=remaining)):
                pending.append(publisher.topic_name)
        except Exception:  # noqa: BLE001 - context already shut down: nothing to wait for
            return False
    if pending:
        node._panto_unacknowledged = reported | set(pending)
        if warn:
            node.get_logger().warn(
                f'after {timeout:g} s not acknowledged by every subscriber (their last '
                f'messages may be lost): ' + '; '.join(
                    f'{topic} (subscribers: {_subscribers(node, topic)})' for topic in pending))
    return not pending and not reported


def _subscribers(node, topic: str) -> str:
    try:
        infos = node.get_subscriptions_info_by_topic(topic)
    except Exception:  # noqa: BLE001 - graph query failed: no names
        return '?'
    return ', '.join(sorted({i.node_name for i in infos})) or 'none left'


def apply_realtime_priority(node, priority: int, nice: int = 0,
                            middleware_priority: int = 0) -> None:
    """Give every thread of the node's process SCHED_FIFO ``priority`` if above 0; else the
    middleware's threads SCHED_FIFO ``middleware_priority`` and every other thread (the
    node's) the nice value ``nice`` if ``middleware_priority`` is above 0; else every thread
    the nice value ``nice`` if not 0.

    The values of the node's ``realtime_priority``, ``nice`` and ``middleware_priority``
    (:data:`panto_sim.hil.settings.PEER_PRIORITY`, :data:`~panto_sim.hil.settings.PEER_NICE`,
    :data:`~panto_sim.hil.settings.PEER_MIDDLEWARE`); with SCHED_FIFO memory is locked too
    (:mod:`panto_sim.hil.realtime`; threads created later inherit their creator's policy and
    nice value). What could not be done is one warning.
    """
    if priority > 0:
        level, text = realtime_setup(priority)
    elif middleware_priority > 0:
        level, text = middleware_setup(middleware_priority, nice)
    elif nice != 0:
        level, text = nice_setup(nice)
    else:
        return
    getattr(node.get_logger(), level)(text)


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


def print_error(name: str, exc: BaseException) -> None:
    """The default report of a startup error: ``[<name>] error: <message>`` on stderr."""
    print(f'[{name}] error: {exc}', file=sys.stderr)


def run_node(factory, name, run=spin, startup_errors=(ValueError,), on_exit=None, args=None,
             own_signals=True, exit=True, report=print_error):
    """Create the node with ``factory()`` and execute ``run(node) -> exit code``.

    ``own_signals`` (default): instead of rclpy's handler (which invalidates the context at
    once), SIGINT/SIGTERM set ``node.stop_requested`` so a run loop can end its step, report
    and return, and the node's last messages are flushed to its subscribers before it is
    destroyed; before the node exists they interrupt as usual. A ``startup_errors``
    exception is passed to ``report(name, exc)`` (which may raise it on, e.g. as a CLI
    error, after the cleanup). ``exit`` False returns the exit code instead of exiting.
    """
    use_fast_heartbeat()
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
        previous = {sig: signal.signal(sig, request_stop)
                    for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = factory()
        node.interface_watch = watch(node)     # incompatible types: one line each
        code = run(node)
    except startup_errors as exc:
        code = 2 if node is None else 1
        report(name, exc)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        if node is not None:
            flush_publishers(node)
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
        if own_signals:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    if exit:
        sys.exit(code)
    return code

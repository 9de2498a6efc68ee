"""Realtime set-up of a process: every thread SCHED_FIFO, memory locked, or every thread at a
nice value (ROS-free).

``os.sched_setscheduler(0, ...)`` changes only the calling thread; the threads that feed the
step (the DDS receive and event threads, created with the node) would stay at normal
priority and be starved by CPU-bound neighbours: a priority inversion that shows as stalls
of tens of milliseconds.  So every thread of the process gets the priority, and
``mlockall`` keeps page faults out of the paced loop.

SCHED_FIFO is a budget. A core whose SCHED_FIFO threads leave its normal tasks less than
50 ms of a second gives them 50 ms at once (the kernel's fair server; RT throttling at
``sched_rt_runtime_us`` = 950000 likewise): every realtime thread on that core stops for
~50 ms. The kernel places SCHED_FIFO threads by priority, not by load, so the realtime
processes of a run must take well under the machine's cores. A node that publishes ahead
of the clock by more than such a stop (the feedforward's lookahead) therefore runs its own
thread at normal scheduling with a negative nice value (:func:`make_nice`).

Its middleware threads stay SCHED_FIFO (:func:`make_middleware_realtime`): Fast DDS's
shared-memory transport guards each participant's receive port with an interprocess mutex
without priority inheritance, taken by every writer to that participant and by its receive
thread. A receive thread at normal scheduling, preempted by a CPU-bound process while it
holds the mutex, stops every realtime writer to it (measured: the simulator blocked 2-6 ms
in publishing /clock, the feedforward's receive thread runnable but not running). The
middleware's threads take little CPU, so SCHED_FIFO for them costs no budget.
"""

from __future__ import annotations

import ctypes
import os
import time

MCL_CURRENT, MCL_FUTURE = 1, 2
#: Name prefixes of the middleware's threads (Fast DDS, the default RMW, names its dds.*).
MIDDLEWARE_THREADS = ('dds.',)


def thread_ids() -> list:
    """The thread ids of this process."""
    try:
        return sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:
        return [0]


def each_thread(apply, what: str) -> list:
    """``apply(tid)`` for every thread of this process; the failures, one line each."""
    problems = []
    for tid in thread_ids():
        try:
            apply(tid)
        except OSError as exc:
            problems.append(f'thread {tid}: {what}: {exc.strerror}')
    return problems


def make_realtime(priority: int) -> list:
    """SCHED_FIFO ``priority`` for every thread, memory locked; returns what could not be done.

    Needs root or CAP_SYS_NICE (and CAP_IPC_LOCK or a large RLIMIT_MEMLOCK for mlockall).
    """
    param = os.sched_param(priority)
    return each_thread(lambda tid: os.sched_setscheduler(tid, os.SCHED_FIFO, param),
                       f'SCHED_FIFO {priority}') + lock_memory()


def thread_name(tid: int) -> str:
    """The name of thread ``tid`` of this process ('' if it ended)."""
    try:
        with open(f'/proc/self/task/{tid}/comm', encoding='utf-8') as stream:
            return stream.read().strip()
    except OSError:
        return ''


def middleware_thread(tid: int) -> bool:
    """Whether thread ``tid`` is the middleware's (a name of :data:`MIDDLEWARE_THREADS`)."""
    return thread_name(tid).startswith(MIDDLEWARE_THREADS)


def make_middleware_realtime(priority: int, nice: int) -> list:
    """SCHED_FIFO ``priority`` for the middleware's threads (receive, event, watchdog and
    asynchronous-send threads, created with the ROS context); every other thread (the
    node's: its executor and callbacks, and the threads it starts, which inherit their
    creator's) at normal scheduling with nice value ``nice``; memory locked, as with
    :func:`make_realtime` (no page fault in a realtime thread, which may hold a port mutex).
    Returns what could not be done (no middleware thread found is one line)."""
    param, found = os.sched_param(priority), []

    def apply(tid):
        if middleware_thread(tid):
            found.append(tid)
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        else:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
    problems = each_thread(apply, f'SCHED_FIFO {priority} or nice {nice}') + lock_memory()
    if not found:
        problems.append(f'no middleware thread (named {", ".join(MIDDLEWARE_THREADS)}*: Fast '
                        f'DDS) in this process')
    return problems


def lock_memory() -> list:
    """``mlockall`` (current and future pages); what could not be done, one line."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            return [f'mlockall: {os.strerror(ctypes.get_errno())}']
    except (OSError, AttributeError) as exc:
        return [f'mlockall: {exc}']
    return []


def make_nice(nice: int) -> list:
    """Normal scheduling with nice value ``nice`` for every thread (on Linux a nice value is
    a thread's: ``setpriority`` on each thread id); returns what could not be done.

    Negative values need root or CAP_SYS_NICE.
    """
    return each_thread(lambda tid: os.setpriority(os.PRIO_PROCESS, tid, nice), f'nice {nice}')


def _report(problems: list, done: str) -> tuple:
    """('warn', what could not be done) or ('info', ``done``): one line to log."""
    if problems:
        return 'warn', f'realtime set-up incomplete: {"; ".join(problems)}'
    return 'info', done


def realtime_setup(priority: int) -> tuple:
    """:func:`make_realtime` and its report: ('info' or 'warn', one line) to log."""
    return _report(make_realtime(priority),
                   f'SCHED_FIFO priority {priority} for every thread, memory locked')


def middleware_setup(priority: int, nice: int) -> tuple:
    """:func:`make_middleware_realtime` and its report: ('info' or 'warn', one line) to log."""
    return _report(make_middleware_realtime(priority, nice),
                   f'SCHED_FIFO priority {priority} for the middleware\'s threads, normal '
                   f'scheduling at nice {nice} for the node\'s, memory locked')


def nice_setup(nice: int) -> tuple:
    """:func:`make_nice` and its report: ('info' or 'warn', one line) to log."""
    problems = make_nice(nice)
    if problems:
        return 'warn', f'nice {nice} not set: {problems[0]}'
    return 'info', f'normal scheduling at nice {nice} for every thread'


def pace(io, deadline: float, margin: float) -> None:
    """Process input callbacks (``io.spin_once``) until the wall-clock ``deadline``
    (perf_counter [s]); the last ``margin`` [s] spins without sleeping."""
    while True:
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            return
        if remaining > margin:               # capped: signals are handled between calls
            io.spin_once(min(remaining - margin, 0.05))
        else:
            io.spin_once(0.0)

"""Realtime set-up of a process: every thread SCHED_FIFO, memory locked (ROS-free).

``os.sched_setscheduler(0, ...)`` changes only the calling thread; the threads that feed the
step (the DDS receive and event threads, created with the node) would stay at normal
priority and be starved by CPU-bound neighbours: a priority inversion that shows as stalls
of tens of milliseconds.  So every thread of the process gets the priority, and
``mlockall`` keeps page faults out of the paced loop.
"""

from __future__ import annotations

import ctypes
import os
import time

MCL_CURRENT, MCL_FUTURE = 1, 2


def thread_ids() -> list:
    """The thread ids of this process."""
    try:
        return sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:
        return [0]


def make_realtime(priority: int) -> list:
    """SCHED_FIFO ``priority`` for every thread, memory locked; returns what could not be done.

    Needs root or CAP_SYS_NICE (and CAP_IPC_LOCK or a large RLIMIT_MEMLOCK for mlockall).
    """
    problems = []
    param = os.sched_param(priority)
    for tid in thread_ids():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except OSError as exc:
            problems.append(f'thread {tid}: SCHED_FIFO {priority}: {exc.strerror}')
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            problems.append(f'mlockall: {os.strerror(ctypes.get_errno())}')
    except (OSError, AttributeError) as exc:
        problems.append(f'mlockall: {exc}')
    return problems


def realtime_setup(priority: int) -> tuple:
    """:func:`make_realtime` and its report: ('info' or 'warn', one line) to log."""
    problems = make_realtime(priority)
    if problems:
        return 'warn', f'realtime set-up incomplete: {"; ".join(problems)}'
    return 'info', f'SCHED_FIFO priority {priority} for every thread, memory locked'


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

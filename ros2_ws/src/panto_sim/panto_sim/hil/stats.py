"""Counters and timing of a plant run (step lateness, missed inputs, constraint drift),
summarized for /diagnostics."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


@dataclass
class RunStats:
    """Counters and timing of a run, summarized for /diagnostics.

    ``steps`` >= 0 keeps the lateness of every step (realtime runs) for its percentiles.
    """

    dt: float
    steps: int = -1
    steps_done: int = 0
    deadline_misses: int = 0
    max_lateness: float = 0.0
    last_lateness: float = 0.0
    commands_used: int = 0
    commands_missed: int = 0
    support_missed: int = 0
    support_taylor: int = 0
    predictions_pipelined: int = 0    # elastic realtime: formed from the catenary's map
    predictions_waited: int = 0       # elastic realtime: neither map nor prediction in time
    predictions_inexact: int = 0      # formed ones the line's own prediction disagreed with
    predictions_extrapolated: int = 0   # elastic realtime: late, rolled forward
    max_extrapolation: int = 0        # steps rolled forward at most
    max_extrapolation_error: float = 0.0   # |s_k rolled forward - the line's s_k| [m]
    retriggers: int = 0
    max_constraint_pos: float = 0.0
    max_constraint_vel: float = 0.0
    wall_start: float = field(default_factory=time.perf_counter)
    _last_report_wall: float = 0.0
    _last_report_steps: int = 0

    def record_step(self, constraint_pos: float, constraint_vel: float) -> None:
        self.steps_done += 1
        self.max_constraint_pos = max(self.max_constraint_pos, constraint_pos)
        self.max_constraint_vel = max(self.max_constraint_vel, constraint_vel)

    def __post_init__(self):
        self.lateness = np.zeros(self.steps + 1) if self.steps >= 0 else None
        self._late_count = 0

    def lateness_percentiles(self) -> str:
        """'lateness p50 a p99 b p99.9 c ms' over the recorded steps."""
        late = self.lateness[:self._late_count] * 1e3
        if late.size == 0:
            return 'no lateness recorded'
        p50, p99, p999 = np.percentile(late, [50, 99, 99.9])
        return f'lateness p50 {p50:.3f} p99 {p99:.3f} p99.9 {p999:.3f} ms'

    def record_lateness(self, lateness: float, tolerance: float) -> None:
        if self.lateness is not None and self._late_count < self.lateness.size:
            self.lateness[self._late_count] = lateness
            self._late_count += 1
        self.max_lateness = max(self.max_lateness, lateness)
        self.last_lateness = lateness
        if lateness > tolerance:
            self.deadline_misses += 1

    def rates(self, now: float | None = None) -> tuple:
        """(step rate since the last call [1/s], overall real-time factor)."""
        now = time.perf_counter() if now is None else now
        span = now - (self._last_report_wall or self.wall_start)
        rate = (self.steps_done - self._last_report_steps) / span if span > 0 else 0.0
        self._last_report_wall, self._last_report_steps = now, self.steps_done
        elapsed = now - self.wall_start
        rtf = self.steps_done * self.dt / elapsed if elapsed > 0 else 0.0
        return rate, rtf

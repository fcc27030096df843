"""Timing statistics of the control loop: ring buffers of tick and step times, counters.

The loop thread writes (:meth:`TickStatistics.tick`, :meth:`~TickStatistics.overrun`);
any thread reads a :class:`LoopStats` computed from copies (:meth:`~TickStatistics.stats`).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

RING = 4096  # samples kept for the timing statistics


class LoopStats(NamedTuple):
    """Timing of the control loop (window: the last ``RING`` ticks)."""

    target_rate: float  # [Hz]
    achieved_rate: float  # [Hz] over the last second (or fewer ticks)
    step_median_us: float  # planner + simulator time per tick [µs]
    step_p99_us: float  # [µs]
    step_max_us: float  # [µs] in the window
    overruns: int  # times the loop was more than max_lag_periods behind
    skipped: int  # deadlines skipped to catch up
    late_ticks: int  # ticks that started more than one period late
    max_stall_ms: float  # longest gap between consecutive ticks since stats reset [ms]
    ticks: int  # ticks since start (paused ticks included)
    steps: int  # executed simulation steps
    lag_s: float  # wall time running − simulated time [s] (pauses excluded)
    behind: bool  # an overrun happened in the last second
    errors: int  # planner exceptions caught
    measured_at: float = 0.0  # time.perf_counter() when computed [s] (CLOCK_MONOTONIC)


class TickStatistics:
    """Counters and the last :data:`RING` tick start and step times of one loop."""

    def __init__(self, rate: float) -> None:
        self.rate = float(rate)
        self._tick_times = np.zeros(RING)  # tick start [s, perf_counter]
        self._step_times = np.zeros(RING)  # [s]
        self.ticks = 0
        self.overruns = 0
        self.skipped = 0
        self.late = 0
        self.errors = 0
        self.max_gap = 0.0
        self.last_tick: float | None = None
        self.last_overrun = -np.inf
        self.run_wall = 0.0  # wall time spent running (not paused) [s]
        self.run_sim = 0.0  # simulated time stepped while running [s]

    def tick(self, now: float, step_time: float, paused: bool) -> None:
        """Record a tick that started at ``now`` [s] and stepped for ``step_time`` [s]."""
        slot = self.ticks % RING
        self._tick_times[slot] = now
        self._step_times[slot] = step_time
        if self.last_tick is not None:
            gap = now - self.last_tick
            self.max_gap = max(self.max_gap, gap)
            if not paused:
                self.run_wall += gap
        self.last_tick = now
        self.ticks += 1

    def overrun(self, now: float, missed: int) -> None:
        """The loop was too far behind at ``now`` and skips ``missed`` deadlines."""
        self.overruns += 1
        self.skipped += missed
        self.last_overrun = now

    def reset(self) -> None:
        """Forget the stall maximum and the counters (e.g. after start-up)."""
        self.max_gap = 0.0
        self.overruns = self.skipped = self.late = 0

    def stats(self, steps: int) -> LoopStats:
        """The figures now (computed in the caller's thread from copies)."""
        ticks = self.ticks
        count = min(ticks, RING)
        if count == 0:
            times = step_times = np.zeros(0)
        else:
            idx = (np.arange(ticks - count, ticks)) % RING
            times = self._tick_times[idx]
            step_times = self._step_times[idx]
        achieved = 0.0
        if len(times) >= 2:
            recent = times[times >= times[-1] - 1.0]
            if len(recent) >= 2 and recent[-1] > recent[0]:
                achieved = (len(recent) - 1) / (recent[-1] - recent[0])
        if len(step_times):
            median, p99 = np.percentile(step_times, [50.0, 99.0]) * 1e6
            smax = float(step_times.max()) * 1e6
        else:
            median = p99 = smax = 0.0
        now = time.perf_counter()
        return LoopStats(
            target_rate=self.rate,
            achieved_rate=float(achieved),
            step_median_us=float(median),
            step_p99_us=float(p99),
            step_max_us=smax,
            overruns=self.overruns,
            skipped=self.skipped,
            late_ticks=self.late,
            max_stall_ms=self.max_gap * 1e3,
            ticks=ticks,
            steps=steps,
            lag_s=max(0.0, self.run_wall - self.run_sim),
            behind=now - self.last_overrun < 1.0,
            errors=self.errors,
            measured_at=now,
        )


def idle_stats(rate: float) -> LoopStats:
    """The statistics of a loop that has not ticked yet."""
    return TickStatistics(rate).stats(0)

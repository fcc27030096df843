"""The fixed-rate schedule: absolute deadlines, overruns, skipping ahead, real-time priority.

:func:`run_fixed_rate` calls ``tick(now)`` at ``t0 + k·period`` on
``time.perf_counter`` (no drift). If a tick starts more than ``max_lag_periods`` late
it counts an overrun, logs a warning at most once per second and skips the missed
deadlines instead of spinning to catch up. A failing tick is logged once (with its
traceback), its repeats counted in one line every 5 s.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable

from ..ratelog import ThrottledLog
from .statistics import TickStatistics

log = logging.getLogger(__name__)
_tick_failures = ThrottledLog(log, interval=5.0)


def run_fixed_rate(
    tick: Callable[[float], None],
    period: float,
    stop: threading.Event,
    stats: TickStatistics,
    *,
    max_lag_periods: int = 20,
) -> None:
    """Call ``tick(now)`` every ``period`` [s] until ``stop`` is set; never raises."""
    t0 = time.perf_counter()
    k = 0
    last_warning = -float("inf")
    while not stop.is_set():
        deadline = t0 + k * period
        now = time.perf_counter()
        if now < deadline:
            time.sleep(deadline - now)
            now = time.perf_counter()
        late = now - deadline
        if late > period:
            stats.late += 1
        if late > max_lag_periods * period:
            missed = int(late / period)
            stats.overrun(now, missed)
            k += missed
            if now - last_warning > 1.0:
                last_warning = now
                log.warning(
                    "control loop behind by %.1f ms (%d periods); skipping ahead, "
                    "simulated time now lags wall time",
                    late * 1e3,
                    missed,
                )
        try:
            tick(now)
        except Exception as exc:  # never let the loop die silently; repeats are counted
            first = _tick_failures.total.get(type(exc).__name__, 0) == 0
            _tick_failures.error(
                type(exc).__name__, "control loop tick failed: %s", exc, exc_info=first
            )
            stats.errors += 1
        k += 1


def try_realtime_priority(priority: int = 10) -> bool:
    """Give the calling thread ``SCHED_FIFO`` priority if the OS allows it (Linux)."""
    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        log.info("control loop stays a normal-priority thread (%s)", exc)
        return False
    log.info("control loop thread runs with SCHED_FIFO priority %d", priority)
    return True

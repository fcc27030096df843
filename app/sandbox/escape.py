"""Stall escape: when the arm stops short of a fixed target, plan a reconfiguration. [ours]

The local law can end at a fold of the map from reaction-null-space motions to
end-effector positions (README, "Reach"): the error stays while the attitude is held
and nothing else is active. With *Escape stalls* on, :class:`StallEscape` watches the
end-effector error at every publisher frame; once it has stayed above
:data:`~space_teleop.planner.reach.episode.SUCCESS_RADIUS` (5 mm) without progress —
the why line's rule (:mod:`space_teleop.app.why`): closing slower than
``max(PROGRESS_MM_S, error / MAX_ETA_S)`` over its window — for
:data:`STALL_S` with the target unchanged, the loop running and no plan active, it
requests a planned reach (:class:`.planned.PlannedReach`: a search for a posture inside
the reaction null space, the move there with the attitude still the strict primary
task, then the reach). Not for a target beyond the arm's reach. Once per target: a
second stall on the same target is left to the operator (the status says so).
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np

from space_teleop.planner.reach.episode import SUCCESS_RADIUS

from ..why import MAX_ETA_S, PROGRESS_MM_S, WINDOW_S, closing_rate

STALL_S = 1.0  # [s] no progress for this long (after a full window of history) is a stall
TARGET_TOL = 1e-6  # [m] a target that moves less than this is "unchanged"
IDLE = "idle"  # PlannedReach's phase with nothing running


class StallEscape:
    """Requests one planned reach per target when the law stalls short of it."""

    def __init__(self, planned: Any, *, enabled: bool = False) -> None:
        self.planned = planned  # a PlannedReach (its phase, request())
        self.enabled = enabled
        self.status = "off"
        self._history: collections.deque[tuple[float, float]] = collections.deque()
        self._target: np.ndarray | None = None
        self._tried: np.ndarray | None = None  # the target an escape was requested for
        self._since: float | None = None  # [s] simulated time the stall began

    def set_enabled(self, enabled: bool) -> None:
        self.enabled = bool(enabled)
        self._forget()
        self.status = "watching for stalls" if self.enabled else "off"

    def _forget(self) -> None:
        self._history.clear()
        self._since = None

    def tick(
        self,
        t: float,
        p_target: np.ndarray,
        error_m: float | None,
        *,
        paused: bool = False,
        out_of_reach: bool = False,
    ) -> bool:
        """One frame at simulated time ``t`` [s] (``error_m``: the step's end-effector
        error [m], None before the first step); True when it requested a plan."""
        if not self.enabled:
            return False
        if self._target is None or np.max(np.abs(p_target - self._target)) > TARGET_TOL:
            self._target = np.array(p_target, dtype=float)
            self._forget()
            if self._tried is not None and np.max(np.abs(self._target - self._tried)) > TARGET_TOL:
                self._tried = None
        if self._history and t < self._history[-1][0]:  # a reset: time ran backwards
            self._forget()
        if error_m is None or paused or out_of_reach or self.planned.phase != IDLE:
            self._forget()
            return False
        error_mm = 1e3 * error_m
        self._history.append((t, error_mm))
        while self._history and t - self._history[0][0] > 2.0 * WINDOW_S:
            self._history.popleft()
        rate = closing_rate(*zip(*self._history, strict=True))
        stalled = (
            error_m > SUCCESS_RADIUS
            and rate is not None
            and rate < max(PROGRESS_MM_S, error_mm / MAX_ETA_S)
        )
        if not stalled:
            self._since = None
            if rate is not None:  # else too little history to tell: keep the last status
                self.status = "watching for stalls"
            return False
        if self._tried is not None:
            self.status = f"stalled at {error_mm:.1f} mm again: already tried for this target"
            return False
        if self._since is None:
            self._since = t
        if t - self._since < STALL_S:
            self.status = f"no progress at {error_mm:.1f} mm…"
            return False
        self._tried = self._target.copy()
        self._forget()
        self.status = f"stalled at {error_mm:.1f} mm: planning a reconfiguration"
        self.planned.request()
        return True

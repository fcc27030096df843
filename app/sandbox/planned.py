"""Planned reach in the sandbox: search in a background thread, then run the plan. [ours]

:class:`PlannedReach` is a small state machine between the panel and the loop. A
request snapshots the robot state and the end-effector target and runs
:func:`planner.reach.search.search_reach` on a fresh planner and simulator (same
settings and joint ranges as the live loop) in a thread of its own; one search at a
time. A search requested while the loop is paused plans from the frozen state (exact:
the robot does not move meanwhile) and resumes the loop to run its outcome. A found
plan is executed through the loop's validated commands, driven by :meth:`tick` (the
publisher's thread, simulated time of the snapshots):

- *reconfiguring*: the end-effector task off, ``theta_ref`` = the plan's posture (the
  posture task of the secondary stage; the attitude stays the strict primary task),
  for the plan's ``release`` seconds;
- *reaching*: the end-effector task back on, ``theta_ref`` cleared, the target moved
  along the search's cosine line to the goal, then held.

:meth:`cancel` (the operator dragged or typed a target, pressed Pause or Reset)
restores the end-effector task and clears ``theta_ref`` at once.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from space_teleop.planner.reach.episode import SUCCESS_RADIUS, cosine_line
from space_teleop.planner.reach.search import SearchResult

from ..errors import AppError
from ..loop.messages import Snapshot

IDLE, SEARCHING, RECONFIGURING, REACHING = "idle", "searching", "reconfiguring", "reaching"
CANDIDATES = 8
MOVE = 5.0  # [s] of the search's move (reconfiguration + line)
HOLD = 3.0  # [s] the goal is held after the line
SEED = 0

# (q0, p_target, settings, lower, upper, progress) -> SearchResult
SearchFn = Callable[..., SearchResult]


def real_search(
    robot: Any,
    rate: float,
    h0: np.ndarray | None = None,
) -> SearchFn:
    """A search on a fresh :class:`Planner` and :class:`Simulator` of ``robot`` at ``rate``."""

    def search(q0, p_target, settings, lower, upper, progress) -> SearchResult:
        from space_teleop.planner.planner import Planner
        from space_teleop.planner.reach.search import search_reach
        from space_teleop.planner.simulator import Simulator

        planner = Planner(robot, dataclasses.replace(settings, ee_enabled=True), h0)
        for i, joint in enumerate(robot.joints):
            if joint.bounded:
                planner.set_joint_range(i, float(lower[i]), float(upper[i]))
        return search_reach(
            planner, Simulator(robot), q0, p_target, move=MOVE, hold=HOLD, rate=rate,
            candidates=CANDIDATES, seed=SEED, first_success=True, progress=progress,
        )  # fmt: skip

    return search


class PlannedReach:
    """Search, execute and cancel planned reaches for one loop (thread-safe)."""

    def __init__(self, loop: Any, search: SearchFn, *, background: bool = True) -> None:
        self.loop = loop
        self.search = search
        self.background = background  # False (tests): the search runs in request()
        self.phase = IDLE
        self.message = ""  # the latest search progress or outcome
        self._lock = threading.Lock()
        self._generation = 0  # a cancel or a reset makes a running search stale
        self._plan: SearchResult | None = None
        self._goal = np.zeros(3)
        self._t0 = 0.0  # [s] simulated time the plan started
        self._line_start = 0.0  # [s] simulated time the reach's line started
        self._p0 = np.zeros(3)
        self._last_t = -np.inf
        self._goal_sent = False
        self._resume = False  # the search started paused: resume to run its outcome
        self.thread: threading.Thread | None = None

    # ------------------------------------------------------------------ requests

    def request(self) -> None:
        """Start a search from the latest snapshot; :class:`AppError` while one runs."""
        with self._lock:
            if self.phase == SEARCHING:
                raise AppError("a plan search is already running: wait for its result")
            snap = self.loop.snapshot
            self._stop_plan_locked()
            self._resume = bool(snap.paused)  # planned from a frozen state: run it after
            self.phase = SEARCHING
            self._generation += 1
            generation = self._generation
            self.message = "planning: starting…"
        args = (
            snap.q.copy(),
            snap.targets.p_world_ee.copy(),
            dataclasses.replace(snap.settings),
            snap.lower.copy(),
            snap.upper.copy(),
        )
        if self.background:
            self.thread = threading.Thread(
                target=self._search, args=(generation, *args), name="plan-search", daemon=True
            )
            self.thread.start()
        else:
            self._search(generation, *args)

    def _search(self, generation: int, q0, p_target, settings, lower, upper) -> None:
        def progress(i: int, total: int) -> None:
            with self._lock:
                if generation == self._generation:
                    what = "law alone" if i == 0 else f"candidate {i}/{total}"
                    self.message = f"planning: {what}…"

        try:
            found = self.search(q0, p_target, settings, lower, upper, progress)
        except Exception as exc:  # a failed search is shown, never raised in the thread
            with self._lock:
                if generation == self._generation:
                    self.phase, self.message = IDLE, f"planning failed: {type(exc).__name__}: {exc}"
            return
        with self._lock:
            if generation != self._generation:
                return  # cancelled meanwhile
            self.phase = IDLE
            if found.result.end_error >= SUCCESS_RADIUS or not _clean(found):
                self.message = (
                    f"no plan within {SUCCESS_RADIUS * 1e3:.0f} mm: best "
                    f"{found.result.end_error * 1e3:.0f} mm, law alone "
                    f"{found.law_alone.end_error * 1e3:.0f} mm"
                )
            elif found.bias is None:
                self.message = "law alone reaches: tracking directly"
                if self._resume:
                    self.loop.resume()
            else:
                self.message = (
                    f"plan found: reconfigure {found.bias.release:.1f} s, then reach "
                    f"({found.result.end_error * 1e3:.1f} mm predicted; law alone "
                    f"{found.law_alone.end_error * 1e3:.1f} mm)"
                )
                self._plan, self._goal = found, np.array(p_target, dtype=float)
                self._start_locked()
                if self._resume:
                    self.loop.resume()

    # ------------------------------------------------------------------ execution

    def _start_locked(self) -> None:
        assert self._plan is not None and self._plan.bias is not None
        self._t0 = self.loop.snapshot.t
        self._goal_sent = False
        self.phase = RECONFIGURING
        self.loop.update_settings(ee_enabled=False)
        self.loop.update_targets(
            theta_ref=self._plan.bias.theta.copy(), dtheta_ref=np.zeros_like(self._plan.bias.theta)
        )

    def tick(self, snap: Snapshot) -> None:
        """Advance the running plan to the snapshot's simulated time (publisher thread)."""
        with self._lock:
            reset = snap.t < self._last_t - 1e-9
            self._last_t = snap.t
            if reset and self.phase in (RECONFIGURING, REACHING):
                self._cancel_locked("the loop was reset")
                return
            plan = self._plan
            if plan is None or plan.bias is None:
                return
            elapsed = snap.t - self._t0
            if self.phase == RECONFIGURING and elapsed >= plan.bias.release:
                self.phase = REACHING
                self._line_start = snap.t
                self._p0 = (
                    snap.result.p_world_ee.copy()
                    if snap.result is not None
                    else snap.targets.p_world_ee.copy()
                )
                self.loop.update_settings(ee_enabled=True)
                self.loop.update_targets(theta_ref=np.zeros(0), dtheta_ref=np.zeros(0))
            if self.phase == REACHING:
                line = max(MOVE - plan.bias.release, 1e-3)
                s = snap.t - self._line_start
                if s < line:
                    p, v = cosine_line(self._p0, self._goal, line, np.array([s]))
                    self.loop.update_targets(p_world_ee=p[0], v_ref_world_ee=v[0])
                elif not self._goal_sent:
                    self.loop.update_targets(p_world_ee=self._goal, v_ref_world_ee=np.zeros(3))
                    self._goal_sent = True
                if elapsed >= MOVE + HOLD:
                    error = (
                        float(np.linalg.norm(snap.result.ee_position_error))
                        if snap.result is not None
                        else float("nan")
                    )
                    self.message = f"plan done: ee error {error * 1e3:.1f} mm"
                    self._plan = None
                    self.phase = IDLE

    def cancel(self, reason: str) -> bool:
        """Stop a search or a running plan (EE task back on, θ_ref cleared); True if any."""
        with self._lock:
            return self._cancel_locked(reason)

    def _cancel_locked(self, reason: str) -> bool:
        if self.phase == IDLE:
            return False
        self._generation += 1
        self._stop_plan_locked()
        self.phase = IDLE
        self.message = f"plan cancelled: {reason}"
        return True

    def _stop_plan_locked(self) -> None:
        if self.phase in (RECONFIGURING, REACHING):  # the target holds where it is
            self.loop.update_settings(ee_enabled=True)
            self.loop.update_targets(
                theta_ref=np.zeros(0), dtheta_ref=np.zeros(0), v_ref_world_ee=np.zeros(3)
            )
        self._plan = None
        self._goal_sent = False

    # ------------------------------------------------------------------ text

    def phase_text(self, t: float) -> str:
        """What acts now, for the status line and the Constraints tab."""
        with self._lock:
            plan, phase = self._plan, self.phase
            if phase == RECONFIGURING and plan is not None and plan.bias is not None:
                left = max(0.0, plan.bias.release - (t - self._t0))
                return (
                    "planned path: reconfiguring inside the reaction null space, "
                    f"{left:.1f} s left · posture task active (EE task off)"
                )
            if phase == REACHING:
                return "planned path: reaching"
            return "planned path: idle"

    @property
    def posture_active(self) -> bool:
        """The posture task (θ_ref of the plan) acts now."""
        return self.phase == RECONFIGURING


def _clean(found: SearchResult) -> bool:
    r = found.result
    return r.position_violations == 0 and r.speed_violations == 0 and r.acceleration_violations == 0

"""The stall escape: one planned reach when the law stalls short of a fixed target."""

from __future__ import annotations

import numpy as np
import pytest

from space_teleop.app.loop.control import ControlLoop
from space_teleop.app.sandbox.escape import STALL_S, StallEscape
from space_teleop.app.sandbox.planned import PlannedReach, real_search
from space_teleop.planner.reach.targets import sample_targets

FRAME = 1.0 / 30.0  # [s] the publisher's period
TARGET = np.array([2.9, 0.3, 0.7])


class FakePlanned:
    def __init__(self) -> None:
        self.phase = "idle"
        self.requests = 0

    def request(self) -> None:
        self.requests += 1
        self.phase = "searching"


def run(escape: StallEscape, errors_mm, target=TARGET, t0: float = 0.0, **flags) -> float:
    """Frames at 30 Hz with the given end-effector errors; returns the next frame's time."""
    t = t0
    for e in errors_mm:
        escape.tick(t, target, None if e is None else 1e-3 * e, **flags)
        t += FRAME
    return t


def stalled_frames(seconds: float, error_mm: float = 6.7) -> list[float]:
    return [error_mm] * int(round(seconds / FRAME))


def test_a_stall_requests_one_plan_per_target():
    planned = FakePlanned()
    escape = StallEscape(planned)
    escape.set_enabled(True)
    t = run(escape, stalled_frames(0.5 + STALL_S - 0.2))  # half a window, then not long enough
    assert planned.requests == 0 and "no progress" in escape.status
    t = run(escape, stalled_frames(0.5), t0=t)
    assert planned.requests == 1 and "planning a reconfiguration" in escape.status
    planned.phase = "idle"  # the plan ran and left the arm short again
    t = run(escape, stalled_frames(4.0), t0=t)
    assert planned.requests == 1 and "already tried" in escape.status
    run(escape, stalled_frames(4.0), target=TARGET + 0.01, t0=t)  # a new target
    assert planned.requests == 2


@pytest.mark.parametrize(
    ("errors", "flags"),
    [
        (list(np.linspace(40.0, 10.0, 90)), {}),  # closing in at 10 mm/s
        (stalled_frames(4.0, error_mm=4.0), {}),  # within 5 mm: reached
        (stalled_frames(4.0), {"paused": True}),
        (stalled_frames(4.0), {"out_of_reach": True}),  # no plan can help
        ([None] * 120, {}),  # no step yet
    ],
    ids=["closing", "reached", "paused", "out-of-reach", "no-step"],
)
def test_no_plan_without_a_stall(errors, flags):
    planned = FakePlanned()
    escape = StallEscape(planned)
    escape.set_enabled(True)
    run(escape, errors, **flags)
    assert planned.requests == 0


def test_off_or_busy_requests_nothing():
    planned = FakePlanned()
    escape = StallEscape(planned)
    run(escape, stalled_frames(4.0))  # off by default
    assert planned.requests == 0 and escape.status == "off"
    escape.set_enabled(True)
    planned.phase = "reaching"  # a plan runs: its own error history is not a stall
    run(escape, stalled_frames(4.0))
    assert planned.requests == 0


def test_the_escape_reaches_a_target_the_law_stalls_short_of():
    """Target 47 of seed 0 (the Plan-reach browser test's), set while the loop runs at
    250 Hz: the law stops 6.7 mm short; the escape plans from the stalled state and the
    plan ends within 5 mm. Headless, the search in the caller's thread."""
    robot_loop = ControlLoop(_robot(), rate=250.0)
    goal = np.round(sample_targets(robot_loop.robot, 100, seed=0)[47].p_world_ee, 4)
    planned = PlannedReach(robot_loop, real_search(robot_loop.robot, 250.0), background=False)
    escape = StallEscape(planned)
    escape.set_enabled(True)
    robot_loop.update_targets(p_world_ee=goal)
    requested_at, errors = None, []
    for _ in range(int(20.0 / FRAME)):  # 20 s at 30 frames a second
        snap = robot_loop.run_steps(round(250.0 * FRAME))
        planned.tick(snap)
        error = float(np.linalg.norm(snap.result.ee_position_error))
        errors.append(error)
        if escape.tick(snap.t, snap.targets.p_world_ee, error, paused=False):
            requested_at = snap.t
            stalled_at = error
    assert requested_at is not None, f"no stall detected; last error {errors[-1] * 1e3:.2f} mm"
    assert stalled_at > 5e-3  # it was a stall short of the target
    assert planned.phase == "idle" and planned.message.startswith("plan done"), planned.message
    assert errors[-1] < 5e-3, f"{errors[-1] * 1e3:.2f} mm after the escape"


def _robot():
    from space_teleop.planner import default_robot

    return default_robot()

"""The "why not at the target" line: each reason from the inputs that imply it."""

from __future__ import annotations

import numpy as np
import pytest

from space_teleop.app.headless.trace import TraceRecorder
from space_teleop.app.why import ActiveConstraint, closing_rate, explain
from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import Targets

JOINT4 = ActiveConstraint("joint4 upper", 0.14, False)


def test_small_error_needs_no_reason() -> None:
    assert explain(9.0, out_of_reach=True, active=[JOINT4]) is None


def test_out_of_reach_comes_first() -> None:
    why = explain(996416.5, out_of_reach=True, active=[JOINT4], rate_mm_s=0.0)
    assert why is not None and why.kind == "out_of_reach"


def test_closing_in_and_speed_limited() -> None:
    why = explain(629.0, out_of_reach=False, active=[], rate_mm_s=50.0, ee_max_speed=0.2)
    assert why is not None and why.kind == "closing" and "13 s" in why.text
    why = explain(629.0, out_of_reach=False, active=[], rate_mm_s=99.0, ee_max_speed=0.1)
    assert why is not None and why.kind == "speed_limited" and "100 mm/s" in why.text


def test_a_slow_creep_is_not_progress() -> None:
    """250 mm away, closing at 3 mm/s (83 s to go) with joint4 in its buffer: limited."""
    why = explain(250.0, out_of_reach=False, active=[JOINT4], rate_mm_s=3.0)
    assert why is not None and why.kind == "limited"


def test_a_constraint_holding_the_arm_is_named_with_its_narrowed_range() -> None:
    others = [ActiveConstraint("joint6 lower", 0.02, False)]
    why = explain(629.0, out_of_reach=False, active=[*others, JOINT4], narrowed={"joint4"})
    assert why is not None and why.kind == "limited"
    assert "joint4 upper" in why.text and "h = 0.14" in why.text
    assert "narrowed" in why.text and "+1 more" in why.text
    at_limit = ActiveConstraint("link5–obstacle clearance", 1.0, True)
    why = explain(31.0, out_of_reach=False, active=[JOINT4, at_limit], rate_mm_s=0.1)
    assert why is not None and "link5–obstacle clearance" in why.text and "at its limit" in why.text


def test_singularity_then_stalled_then_paused() -> None:
    why = explain(75.0, out_of_reach=False, active=[], as_distance=0.03, rate_mm_s=0.0)
    assert why is not None and why.kind == "singularity" and "0.030" in why.text
    why = explain(75.0, out_of_reach=False, active=[], as_distance=0.5, rate_mm_s=0.5)
    assert why is not None and why.kind == "stalled"
    why = explain(75.0, out_of_reach=False, active=[], rate_mm_s=80.0, paused=True)
    assert why is not None and why.kind == "paused"


def test_closing_rate_over_the_last_second() -> None:
    t = np.arange(0.0, 3.0, 0.1)
    e = 500.0 - 40.0 * t
    assert closing_rate(t, e) == pytest.approx(40.0)
    assert closing_rate(t[:3], e[:3]) is None  # less than half a window


def test_trace_summary_says_why(space_robot: RobotModel) -> None:
    """A trace whose error stays at 200 mm with joint4 narrowed and in its buffer."""
    names = ("joint4 upper", "joint6 lower")
    trace = TraceRecorder(space_robot, names, 40)
    q = space_robot.q_home()
    lower, upper = space_robot.lower.copy(), space_robot.upper.copy()
    upper[3] = space_robot.theta(q)[3] + 0.01
    targets = Targets(np.array([2.0, 0.0, 0.5]), np.eye(3), np.eye(3))
    for k in range(40):
        result = _result(np.array([0.2, 0.0, 0.0]), names, np.array([0.3, 0.0]))
        trace.append(0.05 * k, q, np.zeros(space_robot.n), result, targets, 0.0, lower, upper)
    why = trace.summary()["why"]
    assert why is not None and why["kind"] == "limited"
    assert "joint4 upper" in why["text"] and "narrowed" in why["text"]


def _result(ee_error: np.ndarray, names: tuple[str, ...], activation: np.ndarray):
    from types import SimpleNamespace

    constraints = SimpleNamespace(names=names, activation=activation)
    return SimpleNamespace(
        attitude_error=np.zeros(3),
        ee_position_error=ee_error,
        constraints=constraints,
        hard_stage_engaged=False,
        ee_out_of_reach=False,
    )

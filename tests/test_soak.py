"""The soak run, short: random wander, range changes and solver switches, checked per step.

The full run is ``space-teleop bench soak --hours 1`` (figures in the README).
"""

from __future__ import annotations

import pytest

from space_teleop.app.bench import soak
from space_teleop.app.bench.soak import SoakReport, run_soak


@pytest.fixture(scope="module")
def report(space_robot) -> SoakReport:
    return run_soak(8.0, seed=3, robot=space_robot)


def test_short_soak_has_no_nan_no_violation_and_flat_memory(report):
    assert report.steps == 8000 and report.nonfinite == 0
    assert report.planner_errors == 0 and report.notices == 0
    assert report.limit_violations == 0 and report.speed_violations == 0
    assert report.worst_speed_ratio <= 1.0 + 1e-9
    assert report.momentum_scale > 1.0  # the arm really moved
    assert report.momentum_relative < 1e-9
    assert report.rss_growth_mb < soak.RSS_LIMIT_MB
    assert report.ok


def test_short_soak_exercised_the_events(report):
    assert report.solver_switches >= 3
    assert report.range_changes >= 5
    assert report.ranges_excluding_angle >= 1


def test_the_checks_can_fail(space_robot, monkeypatch):
    """With the hard stage off, a narrowed range is crossed: the soak must see it."""
    real_loop = soak.ControlLoop

    def no_hard_stage(*args, **kwargs):
        loop = real_loop(*args, **kwargs)
        loop.planner.settings.hard_stage = False
        loop.planner.settings.joint_limits_enabled = False
        return loop

    monkeypatch.setattr(soak, "ControlLoop", no_hard_stage)
    bad = run_soak(4.0, seed=3, robot=space_robot)
    assert bad.limit_violations > 0 and not bad.ok

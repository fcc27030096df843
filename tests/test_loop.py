"""The control loop: step accounting, commands at the next tick, failures, timing stats."""

from __future__ import annotations

import time

import numpy as np
import pytest
from fake_planner import FakePlanner, fake_factory

from space_teleop.app.errors import AppError, LoopError
from space_teleop.app.loop import ControlLoop, LoopStats
from space_teleop.app.loop.presets import PRESET_NAMES, make_preset
from space_teleop.planner.errors import (
    InvalidJointRange,
    InvalidSetting,
    InvalidTarget,
    UnknownSolver,
)
from space_teleop.planner.model import RobotModel


@pytest.fixture
def loop(space_robot: RobotModel) -> ControlLoop:
    return ControlLoop(space_robot, rate=1000.0, planner_factory=fake_factory)


def test_sim_time_is_steps_times_dt(loop: ControlLoop) -> None:
    snap = loop.run_steps(25)
    assert snap.seq == 25
    assert snap.t == pytest.approx(25 * loop.dt)
    assert loop.planner.steps == 25
    assert snap.result is not None and snap.error is None


def test_targets_are_applied_at_the_next_tick_and_move_the_arm(loop: ControlLoop) -> None:
    start = loop.snapshot.targets.p_world_ee.copy()
    goal = start + np.array([0.0, 0.05, 0.0])
    loop.update_targets(p_world_ee=goal)
    assert np.allclose(loop.snapshot.targets.p_world_ee, start)  # not before the tick
    snap = loop.run_steps(1)
    assert np.allclose(snap.targets.p_world_ee, goal)
    snap = loop.run_steps(1500)
    assert np.linalg.norm(snap.result.ee_position_error) < 0.01


def test_invalid_commands_raise_clear_errors(loop: ControlLoop) -> None:
    with pytest.raises(InvalidTarget, match="p_world_ee"):
        loop.update_targets(p_world_ee=[np.nan, 0.0, 0.0])
    with pytest.raises(InvalidJointRange, match="joint2"):
        loop.set_joint_range(1, 0.5, 0.1)
    with pytest.raises(InvalidJointRange, match="outside the URDF"):
        loop.set_joint_range(0, -10.0, 0.0)
    with pytest.raises(InvalidSetting, match="unknown planner setting"):
        loop.update_settings(no_such_gain=1.0)
    with pytest.raises(InvalidSetting, match="number"):
        loop.update_settings(ee_gain="fast")
    with pytest.raises(UnknownSolver):
        loop.set_solver("no-such-solver")
    with pytest.raises(AppError, match="rate"):
        ControlLoop(loop.robot, rate=0.0, planner_factory=fake_factory)


def test_bounds_settings_and_solver_reach_the_planner(loop: ControlLoop) -> None:
    loop.set_joint_range(3, 0.2, 1.0)
    loop.update_settings(ee_gain=0.7, clearance_enabled=False)
    loop.set_solver("rns-strict")
    assert loop.planner.lower[3] != 0.2  # pending until the next tick
    snap = loop.run_steps(1)
    assert (loop.planner.lower[3], loop.planner.upper[3]) == (0.2, 1.0)
    assert (snap.lower[3], snap.upper[3]) == (0.2, 1.0)
    assert loop.planner.settings.ee_gain == 0.7
    assert loop.planner.settings.clearance_enabled is False
    assert snap.result.solver == "rns-strict"


def test_narrowed_range_shows_an_active_constraint(loop: ControlLoop) -> None:
    theta = loop.robot.theta(loop.q)
    loop.set_joint_range(3, theta[3] - 0.05, loop.robot.upper[3])
    snap = loop.run_steps(1)
    assert "joint4 lower" in snap.result.active_constraints


def test_pause_single_step_resume(loop: ControlLoop) -> None:
    loop.run_steps(3)
    loop.pause()
    assert loop.run_steps(10).seq == 3
    loop.single_step(2)
    assert loop.run_steps(1).seq == 5
    assert loop.run_steps(5).seq == 5
    loop.resume()
    assert loop.run_steps(4).seq == 9


def test_reset_restores_state_and_keeps_bounds(loop: ControlLoop) -> None:
    loop.set_joint_range(0, -1.0, 1.0)
    loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + [0.0, 0.0, 0.1])
    loop.run_steps(200)
    assert not np.allclose(loop.q, loop.q0)
    loop.reset()
    snap = loop.run_steps(1)
    assert np.linalg.norm(snap.result.ee_position_error) < 1e-6
    assert (snap.lower[0], snap.upper[0]) == (-1.0, 1.0)


def test_planner_exception_is_caught_and_the_arm_held(loop: ControlLoop) -> None:
    loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + [0.0, 0.1, 0.0])
    loop.run_steps(5)
    assert isinstance(loop.planner, FakePlanner)
    loop.planner.fail = True
    snap = loop.run_steps(3)
    assert snap.seq == 8  # the loop keeps running
    assert "fake planner failure" in snap.error
    assert np.all(snap.dtheta == 0.0)  # step held
    assert loop.stats().errors == 3
    loop.planner.fail = False
    snap = loop.run_steps(1)
    assert snap.error is None and np.any(snap.dtheta != 0.0)


def test_ghost_runs_a_second_solver_on_the_same_targets(loop: ControlLoop) -> None:
    loop.set_ghost_solver("chiaverini")
    loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + [0.0, 0.05, 0.0])
    snap = loop.run_steps(40)
    assert snap.ghost is not None and snap.ghost.solver == "chiaverini"
    assert snap.ghost.result is not None and snap.ghost.result.solver == "chiaverini"
    assert not np.allclose(snap.ghost.q, loop.q0)
    loop.set_ghost_solver(None)
    assert loop.run_steps(1).ghost is None


def test_presets_move_targets_every_tick(loop: ControlLoop) -> None:
    for name in PRESET_NAMES:
        loop.reset()
        loop.run_steps(1)
        start = loop.snapshot.targets.copy()
        loop.set_motion(make_preset(name, np.array([0.8, 0.0, 0.55])))
        snap = loop.run_steps(2000)
        moved = np.linalg.norm(snap.targets.p_world_ee - start.p_world_ee) + np.linalg.norm(
            snap.targets.R_world_base - start.R_world_base
        )
        assert moved > 1e-3, name
    with pytest.raises(AppError, match="unknown preset"):
        make_preset("dance", np.zeros(3))


def test_a_gui_edit_stops_a_preset(loop: ControlLoop) -> None:
    loop.set_motion(make_preset("circle", np.zeros(3)))
    loop.run_steps(500)
    held = loop.snapshot.targets.p_world_ee.copy()
    loop.update_targets(p_world_ee=held)
    loop.run_steps(500)
    assert np.allclose(loop.snapshot.targets.p_world_ee, held)


def test_run_steps_refuses_while_the_thread_runs(loop: ControlLoop) -> None:
    loop.start()
    try:
        with pytest.raises(LoopError):
            loop.run_steps(1)
    finally:
        loop.stop()


def test_real_time_thread_steps_at_the_rate(loop: ControlLoop) -> None:
    loop.start()
    time.sleep(0.6)
    loop.update_settings(ee_gain=1.0)
    time.sleep(0.6)
    loop.stop()
    stats = loop.stats()
    assert isinstance(stats, LoopStats)
    assert 900 < stats.steps < 1400  # ~1.2 s at 1 kHz (generous: shared CI machines)
    assert stats.achieved_rate > 0.0
    assert stats.step_median_us > 0.0 and stats.step_p99_us >= stats.step_median_us
    assert stats.max_stall_ms > 0.0
    assert loop.planner.settings.ee_gain == 1.0  # applied by the thread
    assert loop.snapshot.t == pytest.approx(loop.snapshot.seq * loop.dt)


def test_behind_schedule_skips_ahead_and_keeps_sim_time(space_robot: RobotModel) -> None:
    class SlowPlanner(FakePlanner):
        def step(self, q, targets, dt):
            time.sleep(0.03)  # 30 ms per step at a 1 kHz loop: far behind
            return super().step(q, targets, dt)

    loop = ControlLoop(
        space_robot, planner_factory=lambda r, s, h: SlowPlanner(r, s, h), max_lag_periods=5
    )
    loop.start()
    time.sleep(0.5)
    loop.stop()
    stats = loop.stats()
    assert stats.overruns > 0 and stats.skipped > 0
    assert stats.steps < 40  # it did not try to catch up
    assert loop.snapshot.t == pytest.approx(stats.steps * loop.dt)
    assert stats.lag_s > 0.2


def test_real_planner_in_the_loop(space_robot: RobotModel) -> None:
    loop = ControlLoop(space_robot)
    loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + [0.0, 0.05, 0.0])
    snap = loop.run_steps(300)
    assert snap.error is None, snap.error
    assert snap.result.solver == "hybrid"
    assert np.linalg.norm(snap.result.ee_position_error) < 0.05
    assert snap.momentum_residual < 1e-8
    assert snap.teaching is not None and snap.teaching.n == space_robot.n


def test_loop_process_runs_the_same_loop_in_a_child(space_robot: RobotModel) -> None:
    from space_teleop.app.loop.process import LoopProcess

    loop = LoopProcess(space_robot, planner_factory=fake_factory)
    with pytest.raises(LoopError, match="not running"):
        loop.pause()
    loop.start()
    try:
        assert loop.running
        goal = loop.snapshot.targets.p_world_ee + np.array([0.0, 0.03, 0.0])
        loop.update_targets(p_world_ee=goal)
        loop.set_joint_range(0, -1.0, 1.0)
        loop.set_solver("chiaverini")
        with pytest.raises(InvalidJointRange):  # validated here, before the pipe
            loop.set_joint_range(1, 1.0, 0.0)
        time.sleep(0.5)
        snap = loop.snapshot
        assert snap.seq > 100 and snap.t == pytest.approx(snap.seq * loop.dt)
        assert np.allclose(snap.targets.p_world_ee, goal)
        assert (snap.lower[0], snap.upper[0]) == (-1.0, 1.0)
        assert snap.settings.solver == "chiaverini"
        loop.start_preset("circle", np.zeros(3))
        time.sleep(0.3)
        assert not np.allclose(loop.snapshot.targets.p_world_ee, goal)
        assert loop.stats().steps > 100
    finally:
        loop.stop()
    assert not loop.running


def test_joint_ranges_are_checked_once_before_they_are_queued() -> None:
    """check_joint_range is the loop's one range check (the loop process's parent runs
    it before sending); a continuous joint has no range to set."""
    from conftest import load_six_dof

    from space_teleop.app.loop import check_joint_range

    robot = load_six_dof()
    continuous = next(i for i, j in enumerate(robot.joints) if not j.bounded)
    with pytest.raises(InvalidJointRange, match="continuous"):
        check_joint_range(robot, continuous, -1.0, 1.0)
    bounded = next(i for i, j in enumerate(robot.joints) if j.bounded)
    lo, hi = float(robot.lower[bounded]), float(robot.upper[bounded])
    assert check_joint_range(robot, bounded, lo - 1e-12, hi + 1e-12) == (lo, hi)  # rounding
    loop = ControlLoop(robot, planner_factory=fake_factory)
    with pytest.raises(InvalidJointRange, match="continuous"):
        loop.set_joint_range(continuous, -1.0, 1.0)
    assert not loop._pending  # nothing was queued

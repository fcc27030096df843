"""Planner robustness: singular and near-singular states, extreme targets."""

from __future__ import annotations

import numpy as np
import pytest

from space_teleop.planner.planner import SOLVER_NAMES, Planner
from space_teleop.planner.simulator import Simulator
from space_teleop.planner.singularity import load
from space_teleop.urdf import DEFAULT_URDF_DIR

DT = 1e-3


def _singular_states(robot):
    """Stretched arm (θ = 0), aligned wrist axes (joint6 = 0), the algorithmic singularity."""
    stretched = np.clip(np.zeros(robot.n), robot.lower, robot.upper)
    wrist = robot.q_home_theta.copy()
    wrist[5] = 0.0
    algorithmic = np.radians(load(DEFAULT_URDF_DIR / "algorithmic_singularity.json")["theta_deg"])
    return {"stretched": stretched, "aligned-wrist": wrist, "algorithmic": algorithmic}


@pytest.mark.parametrize("solver", SOLVER_NAMES)
@pytest.mark.parametrize("state", ["stretched", "aligned-wrist", "algorithmic"])
@pytest.mark.parametrize("hard_stage", [True, False], ids=["hard-on", "hard-off"])
def test_singular_states_give_finite_bounded_speeds(space_robot, solver, state, hard_stage):
    """Targets pulling in every direction from a singular state: never NaN; with the
    hard stage on, never above the speed limits; off, the damped laws stay bounded."""
    robot = space_robot
    theta = _singular_states(robot)[state]
    q = robot.configuration(theta)
    rng = np.random.default_rng(0)
    for _ in range(12):
        planner = Planner(robot)
        planner.set_solver(solver)
        planner.settings.hard_stage = hard_stage
        targets = planner.default_targets(q)
        targets.p_world_ee = targets.p_world_ee + rng.normal(scale=0.5, size=3)
        result = planner.step(q, targets, DT)
        assert np.all(np.isfinite(result.dtheta))
        if hard_stage:
            assert np.all(np.abs(result.dtheta) <= robot.velocity_limit + 1e-12)
        elif solver != "rns-strict":  # the undamped baseline may blow up (by design)
            assert np.linalg.norm(result.dtheta) < 100.0


@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_target_far_away_stays_finite(space_robot, solver):
    """A target 1 km away: speeds clipped, state finite, out-of-reach reported."""
    robot = space_robot
    planner = Planner(robot)
    planner.set_solver(solver)
    sim = Simulator(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    targets.p_world_ee = np.array([1000.0, 0.0, 0.0])
    for _ in range(300):
        result = planner.step(q, targets, DT)
        q = sim.step(q, result.dtheta, DT)
    assert result.ee_out_of_reach
    assert np.all(np.isfinite(q))
    assert np.all(np.abs(result.dtheta) <= robot.velocity_limit + 1e-12)


def test_switching_solver_every_step(space_robot):
    robot = space_robot
    planner = Planner(robot)
    sim = Simulator(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + np.array([0.1, 0.1, 0.0])
    for k in range(600):
        planner.set_solver(SOLVER_NAMES[k % len(SOLVER_NAMES)])
        result = planner.step(q, targets, DT)
        assert np.all(np.abs(result.dtheta) <= robot.velocity_limit + 1e-12)
        q = sim.step(q, result.dtheta, DT)
    theta = robot.theta(q)
    assert np.all(theta >= planner.lower - 1e-9) and np.all(theta <= planner.upper + 1e-9)


def test_zero_width_range_locks_the_joint(space_robot):
    robot = space_robot
    planner = Planner(robot)
    sim = Simulator(robot)
    q = robot.q_home()
    theta0 = robot.theta(q)
    planner.set_joint_range(2, theta0[2], theta0[2])
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + np.array([0.0, 0.1, 0.05])
    for _ in range(500):
        q = sim.step(q, planner.step(q, targets, DT).dtheta, DT)
    assert abs(robot.theta(q)[2] - theta0[2]) < 1e-9

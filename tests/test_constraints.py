"""Constraints: margins, finite-difference Jacobians, activations by name."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from space_teleop.planner.constraints.constraint import ConstraintContext
from space_teleop.planner.kinematics import compute_kinematics
from space_teleop.planner.planner import Planner
from space_teleop.planner.simulator import Simulator


def _context(planner: Planner, q: np.ndarray, targets, dtheta_ref=None) -> ConstraintContext:
    robot = planner.robot
    kin = compute_kinematics(robot, q)
    return ConstraintContext(
        robot,
        kin,
        robot.theta(q),
        np.zeros(robot.n) if dtheta_ref is None else dtheta_ref,
        planner.lower,
        planner.upper,
        targets,
        planner.settings,
    )


@pytest.mark.parametrize("seed", range(4))
def test_clearance_jacobian_matches_finite_differences(robot, seed):
    """Every pair's ∂ḋ/∂θ̇ against central differences of distances along simulated motion.

    Each joint moves at unit speed for ±δ = 1e-4 s (the base reacting through the
    simulator). Truncation is O(δ²) ≈ 1e-8 per unit curvature; the clearance sets coal's
    GJK tolerance to 1e-10 m, i.e. ~1e-6 after dividing by 2δ: tolerance 1e-5 m/s per
    rad/s (1e-5 relative on O(1) entries). The distance is only piecewise smooth (parallel
    faces, feature switches): pairs whose two one-sided differences disagree by more
    than 1e-7 m (a kink) are excluded.
    """
    rng = np.random.default_rng(seed)
    planner = Planner(robot)
    q = random_q(robot, rng)
    targets = planner.default_targets(q)
    targets.obstacle_center = compute_kinematics(robot, q).T_world_ee.translation + [0.3, 0, 0]
    clearance = planner.clearance
    ctx = _context(planner, q, targets)
    d0 = clearance.distances(ctx)
    J = clearance.compute_jacobian(ctx, np.arange(d0.size))
    sim = Simulator(robot)
    delta = 1e-4
    checked = 0
    for i in range(robot.n):
        e_i = np.zeros(robot.n)
        e_i[i] = 1.0
        d_plus = clearance.distances(_context(planner, sim.step(q, e_i, delta), targets))
        d_minus = clearance.distances(_context(planner, sim.step(q, e_i, -delta), targets))
        fd = (d_plus - d_minus) / (2 * delta)
        smooth = np.abs((d_plus - d0) - (d0 - d_minus)) < 1e-7
        smooth &= d0 > 1e-3  # penetrating pairs have no unique witness points
        np.testing.assert_allclose(J[smooth, i], fd[smooth], atol=1e-5)
        checked += int(smooth.sum())
    assert checked > robot.n  # most pairs are smooth at random configurations


def test_joint_position_margins_and_jacobian(space_robot):
    planner = Planner(space_robot)
    q = space_robot.q_home()
    ctx = _context(planner, q, planner.default_targets(q))
    rows = planner.joint_position
    margin = rows.compute_error(ctx)
    theta = space_robot.theta(q)
    np.testing.assert_allclose(margin[0::2], theta - planner.lower)
    np.testing.assert_allclose(margin[1::2], planner.upper - theta)
    # d(margin)/dθ̇ by finite differences of θ
    step = 1e-6
    J = rows.compute_jacobian(ctx, np.arange(margin.size))
    for i in range(space_robot.n):
        theta2 = theta.copy()
        theta2[i] += step
        ctx2 = ctx._replace(theta=theta2)
        np.testing.assert_allclose((rows.compute_error(ctx2) - margin) / step, J[:, i], atol=1e-8)


def test_joint_velocity_jacobian(space_robot):
    planner = Planner(space_robot)
    q = space_robot.q_home()
    dtheta = np.linspace(-0.35, 0.35, space_robot.n) + 0.01
    ctx = _context(planner, q, planner.default_targets(q), dtheta)
    rows = planner.joint_velocity
    margin = rows.compute_error(ctx)
    J = rows.compute_jacobian(ctx, np.arange(space_robot.n))
    step = 1e-7
    for i in range(space_robot.n):
        d2 = dtheta.copy()
        d2[i] += step
        fd = (rows.compute_error(ctx._replace(dtheta_ref=d2)) - margin) / step
        np.testing.assert_allclose(fd, J[:, i], atol=1e-6)


def test_constraint_names_and_activation_report(space_robot):
    planner = Planner(space_robot)
    q = space_robot.q_home()
    theta = space_robot.theta(q)
    # narrow joint4 so that its current angle sits inside the lower buffer
    planner.set_joint_range(3, theta[3] - 0.05, space_robot.upper[3])
    result = planner.step(q, planner.default_targets(q), 1e-3)
    assert "joint4 lower" in result.active_constraints
    i = result.constraints.names.index("joint4 lower")
    assert 0.0 < result.constraints.activation[i] < 1.0
    assert np.isclose(result.constraints.margin[i], 0.05)
    assert any("obstacle" in n for n in result.constraints.names)
    assert any("–base clearance" in n for n in result.constraints.names)


def test_obstacle_activates_clearance(space_robot):
    planner = Planner(space_robot)
    q = space_robot.q_home()
    targets = planner.default_targets(q)
    pin.framesForwardKinematics(space_robot.model, space_robot.data, q)
    targets.obstacle_center = targets.p_world_ee + np.array([0.0, 0.0, 0.32])
    targets.obstacle_radius = 0.2
    result = planner.step(q, targets, 1e-3)
    assert any("obstacle" in n for n in result.active_constraints)

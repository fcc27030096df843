"""Constraints: margins, finite-difference Jacobians, activations by name.

The kernels checked are the ones the step runs (planner.constraints.*), on the state
that :meth:`Planner.measure` writes into the planner's workspace.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_q

from space_teleop.planner.constraints import clearance, joint_position, joint_velocity
from space_teleop.planner.kinematics import compute_kinematics
from space_teleop.planner.planner import Planner
from space_teleop.planner.simulator import Simulator


def _distances(planner: Planner, q: np.ndarray, targets) -> np.ndarray:
    planner.measure(q, targets)
    return planner.arrays["distance"].copy()


@pytest.mark.parametrize("seed", range(4))
def test_clearance_jacobian_matches_finite_differences(robot, seed):
    """Every pair's ∂ḋ/∂θ̇ against central differences of distances along simulated motion.

    Each joint moves at unit speed for ±δ = 1e-4 s (the base reacting through the
    simulator). Truncation is O(δ²) ≈ 1e-8 per unit curvature; distances are exact to
    the GJK/closed-form tolerance 1e-10 m, i.e. ~1e-6 after dividing by 2δ: tolerance
    1e-5 m/s per rad/s (1e-5 relative on O(1) entries). The distance is only piecewise
    smooth (parallel faces, feature switches): pairs whose two one-sided differences
    disagree by more than 1e-7 m (a kink) are excluded. Pairs beyond the broad phase's
    threshold carry only a lower bound, so the check is on pairs within it.
    """
    rng = np.random.default_rng(seed)
    planner = Planner(robot)
    planner.settings.clearance_buffer = 1.0  # every pair within reach gets its exact distance
    q = random_q(robot, rng)
    targets = planner.default_targets(q)
    targets.obstacle_center = compute_kinematics(robot, q).T_world_ee.translation + [0.3, 0, 0]
    d0 = _distances(planner, q, targets)
    a = planner.arrays
    K = compute_kinematics(robot, q).K
    J = np.array(
        [
            clearance.compute_jacobian(planner.tables, a["S"], K, a["witness"], k)
            for k in range(d0.size)
        ]
    )
    exact = d0 < planner.settings.clearance_min + planner.settings.clearance_buffer
    sim = Simulator(robot)
    delta = 1e-4
    checked = 0
    for i in range(robot.n):
        e_i = np.zeros(robot.n)
        e_i[i] = 1.0
        d_plus = _distances(planner, sim.step(q, e_i, delta), targets)
        d_minus = _distances(planner, sim.step(q, e_i, -delta), targets)
        fd = (d_plus - d_minus) / (2 * delta)
        smooth = np.abs((d_plus - d0) - (d0 - d_minus)) < 1e-7
        smooth &= (d0 > 1e-3) & exact  # penetrating pairs have no unique witness points
        np.testing.assert_allclose(J[smooth, i], fd[smooth], atol=1e-5)
        checked += int(smooth.sum())
    assert checked > robot.n  # most pairs are smooth at random configurations


def test_joint_position_margins_and_jacobian(space_robot):
    planner = Planner(space_robot)
    theta = space_robot.theta(space_robot.q_home())
    bounded = planner.tables_bounded
    margin = joint_position.compute_margin(theta, planner.lower, planner.upper, bounded)
    np.testing.assert_allclose(margin[0::2], theta - planner.lower)
    np.testing.assert_allclose(margin[1::2], planner.upper - theta)
    J = np.array(
        [joint_position.compute_jacobian(bounded, space_robot.n, k) for k in range(margin.size)]
    )
    step = 1e-6  # d(margin)/dθ by finite differences (exact for a linear function)
    for i in range(space_robot.n):
        theta2 = theta.copy()
        theta2[i] += step
        fd = joint_position.compute_margin(theta2, planner.lower, planner.upper, bounded) - margin
        np.testing.assert_allclose(fd / step, J[:, i], atol=1e-8)


def test_joint_velocity_jacobian(space_robot):
    v_max = np.ascontiguousarray(space_robot.velocity_limit)
    dtheta = np.linspace(-0.35, 0.35, space_robot.n) + 0.01
    margin = joint_velocity.compute_margin(dtheta, v_max)
    J = np.array([joint_velocity.compute_jacobian(dtheta, i) for i in range(space_robot.n)])
    step = 1e-7
    for i in range(space_robot.n):
        d2 = dtheta.copy()
        d2[i] += step
        fd = (joint_velocity.compute_margin(d2, v_max) - margin) / step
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
    targets.obstacle_center = targets.p_world_ee + np.array([0.0, 0.0, 0.32])
    targets.obstacle_radius = 0.2
    result = planner.step(q, targets, 1e-3)
    assert any("obstacle" in n for n in result.active_constraints)


def test_compiled_distances_match_coal(robot):
    """The step's own distances (closed forms, GJK) equal coal's on every pair within
    the broad phase's threshold, to 1e-9 m (both stop at a 1e-10 m duality gap; the
    largest difference seen is 1.4e-10 m)."""
    rng = np.random.default_rng(11)
    planner = Planner(robot)
    planner.settings.clearance_buffer = 1.0
    for _ in range(5):
        q = random_q(robot, rng)
        targets = planner.default_targets(q)
        targets.obstacle_center = targets.p_world_ee + rng.normal(scale=0.3, size=3)
        targets.obstacle_radius = 0.15
        d = _distances(planner, q, targets)
        coal_d, witness = d.copy(), np.zeros((d.size, 9))
        import pinocchio as pin

        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, q)
        planner.pairs.exact(data, targets.obstacle_center, 0.15, coal_d, witness)
        near = d < 1.05
        np.testing.assert_allclose(d[near], coal_d[near], rtol=0, atol=1e-9)
        # elsewhere a lower bound (or exact: closed forms hold at any distance, and coal's
        # own result there is good to its 1e-10 gap, not to 1e-12)
        assert np.all(d[~near] <= coal_d[~near] + 1e-9)

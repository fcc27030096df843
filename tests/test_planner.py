"""The planner: primary-task invariance, solver behaviour, zero violations, convergence."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from space_teleop.planner.errors import InvalidJointRange, InvalidTarget, UnknownSolver
from space_teleop.planner.kinematics import compute_kinematics
from space_teleop.planner.planner import SOLVER_NAMES, Planner, validate_targets
from space_teleop.planner.simulator import Simulator

DT = 1e-3


def _well_conditioned_states(robot, count: int, seed: int):
    """Random states whose J_b is full rank: condition number below 50 (bounded search)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(200 * count):
        q = random_q(robot, rng)
        sigma = compute_kinematics(robot, q).J_b_sigma
        if sigma[-1] > sigma[0] / 50:
            out.append((q, float(sigma[-1])))
        if len(out) == count:
            return out
    raise AssertionError("no well-conditioned state found")


def _undamped_planner(robot, sigma_min: float) -> Planner:
    """A planner whose variable damping of J_b is not engaged at this state (ε < σ_min),
    and whose final stage does not clip (one step from rest would be acceleration-limited:
    the invariance is the law's, the hard stage's own is tested separately)."""
    planner = Planner(robot)
    planner.settings.damping_epsilon = 0.5 * sigma_min
    planner.settings.hard_stage = False
    planner.settings.acceleration_limits_enabled = False
    return planner


def _moving_targets(planner: Planner, q: np.ndarray, rng: np.random.Generator):
    """Targets that ask for a base rotation and an end-effector move at once."""
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + rng.normal(scale=0.2, size=3)
    targets.R_world_base = pin.exp3(rng.normal(scale=0.01, size=3)) @ targets.R_world_base
    return targets


@pytest.mark.parametrize("solver", ["hybrid", "hybrid-uncompensated"])
def test_primary_invariance_under_any_activation(robot, solver):
    """Attitude residual < 1e-9 and J_b θ̇ unchanged (< 1e-9) whatever the activations.

    ``J_b P = 0`` to round-off (≈1e-16 · ‖θ̇_2‖), so 1e-9 rad/s is generous.
    """
    rng = np.random.default_rng(1)
    for q, sigma_min in _well_conditioned_states(robot, 8, seed=2):
        planner = _undamped_planner(robot, sigma_min)
        planner.set_solver(solver)
        targets = _moving_targets(planner, q, rng)
        names = planner.step(q, targets, DT).constraints.names
        omegas = []
        for trial in range(6):
            if trial == 0:
                override = {}
            elif trial == 1:
                override = dict.fromkeys(names, 0.0)
            elif trial == 2:
                override = dict.fromkeys(names, 1.0)
            else:
                override = {n: float(rng.uniform()) for n in names if rng.uniform() < 0.5}
            planner.reset()
            result = planner.step(q, targets, DT, activation_override=override)
            assert result.attitude_residual < 1e-9
            omegas.append(result.omega_base_world)
        spread = np.max(np.abs(np.array(omegas) - omegas[0]))
        assert spread < 1e-9


def test_extended_ls_violates_primary_invariance(space_robot):
    """The same check fails for extended-ls (Eq. 8): the test can fail."""
    rng = np.random.default_rng(1)
    spreads, residuals = [], []
    for q, sigma_min in _well_conditioned_states(space_robot, 8, seed=2):
        planner = _undamped_planner(space_robot, sigma_min)
        planner.set_solver("extended-ls")
        targets = _moving_targets(planner, q, rng)
        names = planner.step(q, targets, DT).constraints.names
        off = planner.step(q, targets, DT, dict.fromkeys(names, 0.0))
        on = planner.step(q, targets, DT, dict.fromkeys(names, 1.0))
        spreads.append(np.max(np.abs(on.omega_base_world - off.omega_base_world)))
        residuals.append(off.attitude_residual)
    assert min(spreads) > 1e-6 and min(residuals) > 1e-6


@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_no_motion_requested_gives_zero(space_robot, solver):
    """Targets equal to the current state: θ̇ = 0 (no constraint is active at home)."""
    planner = Planner(space_robot)
    planner.set_solver(solver)
    q = space_robot.q_home()
    result = planner.step(q, planner.default_targets(q), DT)
    assert result.active_constraints == ()
    assert np.linalg.norm(result.dtheta) < 1e-10


@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_tasks_disabled_gives_zero(space_robot, solver):
    planner = Planner(space_robot)
    planner.set_solver(solver)
    planner.settings.ee_enabled = False
    planner.settings.attitude_enabled = False
    q = space_robot.q_home()
    targets = _moving_targets(planner, q, np.random.default_rng(0))
    assert np.all(planner.step(q, targets, DT).dtheta == 0.0)


def test_convergence_with_attitude_held(space_robot):
    """hybrid reaches a reachable target (< 1 mm) with attitude error < 0.01° throughout."""
    robot = space_robot
    planner = Planner(robot)
    sim = Simulator(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + np.array([-0.1, 0.05, 0.05])
    worst_attitude, error = 0.0, np.inf
    for _ in range(10_000):
        result = planner.step(q, targets, DT)
        q = sim.step(q, result.dtheta, DT)
        worst_attitude = max(worst_attitude, float(np.linalg.norm(result.attitude_error)))
        error = float(np.linalg.norm(result.ee_position_error))
        if error < 1e-3:
            break
    assert error < 1e-3
    assert np.degrees(worst_attitude) < 0.01


@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_zero_violations_on_random_targets(space_robot, solver):
    """No joint leaves its bounds by > 1e-9 rad, no speed exceeds its limit, no command
    changes faster than its acceleration limit, every solver.

    Targets jump every 0.3 s, some far out of reach; at 1 s the range of the fastest
    joint is narrowed past its current angle. Braking at a_max, that joint may first go
    on outward by at most its braking distance v²/(2·0.98 a) + v·dt (the hard stage
    plans with 98 % of a_max); once it turns back it never moves further out again,
    and it ends inside.
    """
    robot = space_robot
    rng = np.random.default_rng(hash(solver) % 2**32)
    planner = Planner(robot)
    planner.set_solver(solver)
    sim = Simulator(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    v_max, a_max = robot.velocity_limit, planner.acceleration_limits
    outside_prev = np.zeros(robot.n)
    allowed = np.zeros(robot.n)  # overshoot allowed beyond a bound that jumped past a joint
    prev = np.zeros(robot.n)
    for k in range(2500):
        if k % 300 == 0:
            scale = 3.0 if rng.uniform() < 0.3 else 0.3  # sometimes far out of reach
            targets.p_world_ee = targets.p_world_ee + rng.normal(scale=scale, size=3)
        if k == 1000:
            theta = robot.theta(q)
            j = int(np.argmax(np.abs(planner.dtheta_prev)))
            planner.set_joint_range(j, theta[j] + 0.05, robot.upper[j])  # excludes θ_j
            outside_prev = np.maximum(planner.lower - theta, 0)  # measured on the new range
            v = abs(planner.dtheta_prev[j])
            allowed[j] = outside_prev[j] + v * v / (2 * 0.98 * a_max[j]) + v * DT
        result = planner.step(q, targets, DT)
        assert np.all(np.abs(result.dtheta) <= v_max + 1e-12)
        assert np.all(np.abs(result.dtheta - prev) <= a_max * DT + 1e-9)
        prev = result.dtheta
        q = sim.step(q, result.dtheta, DT)
        theta = robot.theta(q)
        outside = np.maximum(planner.lower - theta, 0) + np.maximum(theta - planner.upper, 0)
        grew = (outside > np.maximum(outside_prev, 0.0) + 1e-9) & (outside > allowed + 1e-9)
        assert not grew.any(), f"step {k}: joints {np.flatnonzero(grew)} moved out of range"
        allowed = np.where(outside < outside_prev, 0.0, allowed)  # turned back: no more
        outside_prev = outside
    assert np.all(outside < 1e-9)  # the narrowed joint is back inside


def test_return_inside_at_bounded_speed(space_robot):
    robot = space_robot
    planner = Planner(robot)
    sim = Simulator(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    theta0 = robot.theta(q)
    planner.set_joint_range(1, theta0[1] + 0.2, robot.upper[1])
    speeds = []
    for _ in range(2000):
        result = planner.step(q, targets, DT)
        speeds.append(result.dtheta[1])
        q = sim.step(q, result.dtheta, DT)
    assert robot.theta(q)[1] >= planner.lower[1] - 1e-9
    bound = planner.settings.return_speed_fraction * robot.velocity_limit[1]
    assert max(speeds) <= bound + 1e-12
    assert np.max(np.abs(np.diff(speeds))) <= bound + 1e-12  # no jump beyond the bound


@pytest.mark.parametrize("accel", [True, False], ids=["accel-limited", "law-only"])
def test_continuity_through_activation(space_robot, accel):
    """hybrid: θ̇ changes smoothly per step while a joint limit activates.

    The law alone (``dtheta_law``, acceleration limit off): the activation moves by at
    most (π/2b)·v_max·dt ≈ 4e-3 per step (b = 0.15 rad, v_max = 0.4 rad/s), the damper
    gate is a smoothstep of a continuous approach rate, and θ̇ responds linearly to both,
    so per-step changes are of that order: < 2e-3 rad/s, far below the 0.4 rad/s a hard
    switch could cause. (Without the acceleration limit the hard stage's clamp at the
    bound itself is a step; that is what the limit is for.) With the acceleration limit
    (the default) every joint's command changes by at most a_max,i·dt (1.6e-3 rad/s
    shoulder and elbow, 3.2e-3 wrist).
    """
    robot = space_robot
    planner = Planner(robot)
    planner.settings.acceleration_limits_enabled = accel
    bound = planner.acceleration_limits * DT + 1e-12 if accel else np.full(robot.n, 2e-3)
    sim = Simulator(robot)
    q = robot.q_home()
    theta = robot.theta(q)
    planner.set_joint_range(3, theta[3] - 0.25, robot.upper[3])  # joint4 lower 0.25 away
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + np.array([0.25, 0.0, 0.0])  # stretch: joint4 ↓
    prev, worst, seen = None, np.zeros(robot.n), False
    for _ in range(6000):
        result = planner.step(q, targets, DT)
        measured = result.dtheta if accel else result.dtheta_law
        if prev is not None:
            worst = np.maximum(worst, np.abs(measured - prev))
        prev = measured
        seen |= "joint4 lower" in result.active_constraints
        q = sim.step(q, result.dtheta, DT)
    assert seen
    assert np.all(worst < bound), worst


def test_bad_settings_are_refused(space_robot):
    planner = Planner(space_robot)
    with pytest.raises(UnknownSolver, match="unknown solver 'fast'"):
        planner.set_solver("fast")
    with pytest.raises(InvalidJointRange, match="lower 0.5000 > upper -0.5000"):
        planner.set_joint_range(0, 0.5, -0.5)
    with pytest.raises(InvalidJointRange, match="range must be finite"):
        planner.set_joint_range(0, float("nan"), 0.5)
    with pytest.raises(InvalidJointRange, match="outside the URDF limits"):
        planner.set_joint_range(0, -10.0, 0.5)
    lower_before = planner.lower.copy()
    with pytest.raises(InvalidJointRange):
        planner.set_joint_range(2, 1.0, 0.0)
    np.testing.assert_array_equal(planner.lower, lower_before)  # nothing changed
    q = space_robot.q_home()
    targets = planner.default_targets(q)
    targets.p_world_ee = np.array([np.nan, 0.0, 0.0])
    with pytest.raises(InvalidTarget, match="p_world_ee"):
        validate_targets(targets)


def test_teaching_info(space_robot):
    planner = Planner(space_robot)
    info = planner.teaching(space_robot.q_home())
    assert (info.n, info.primary_dim, info.ee_dim, info.redundancy) == (7, 3, 3, 1)
    assert info.sigma_J_gP.shape == (3,) and 0 < info.as_distance <= 1.0
    assert "J_b" in info.equation

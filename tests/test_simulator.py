"""The simulator: momentum conservation and reactionless motion over long runs."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import SmoothMotion

from space_teleop.planner.kinematics import (
    centroidal_momentum,
    compute_kinematics,
    momentum_scale,
)
from space_teleop.planner.lie import rotation_angle
from space_teleop.planner.simulator import Simulator

DT = 1e-3  # [s] 1 kHz
STEPS = 10_000  # 10 s


def _h0(robot, q, nonzero: bool) -> np.ndarray:
    if not nonzero:
        return np.zeros(6)
    v0 = np.zeros(robot.nv)
    v0[:6] = [0.02, -0.01, 0.015, 0.01, -0.02, 0.015]  # slow drift and tumble
    return pin.computeCentroidalMap(robot.model, robot.data, q) @ v0


@pytest.mark.parametrize("nonzero_h0", [False, True], ids=["h0=0", "h0!=0"])
def test_momentum_conserved_for_10s_at_1khz(robot, nonzero_h0):
    """‖A_G v − h0‖ < 1e-9 relative to the motion's momentum scale, every step for 10 s.

    The momentum is recomputed from the body velocities by a different pinocchio
    routine than the centroidal map the simulator inverts. Independently, the centre
    of mass must move as ``c0 + (p0 / m) t`` (linear momentum conserved): that checks
    the integrator itself, since an error in the RKMK4 step shows up there.
    """
    rng = np.random.default_rng(11)
    q = robot.q_home()
    h0 = _h0(robot, q, nonzero_h0)
    sim = Simulator(robot, h0)
    motion = SmoothMotion(robot, rng)
    c0 = pin.centerOfMass(robot.model, robot.data, q).copy()
    worst_residual, scale, worst_com = 0.0, 0.0, 0.0
    for k in range(STEPS):
        t = k * DT
        dtheta = motion(t)
        v = sim.velocity(q, dtheta)
        worst_residual = max(worst_residual, np.linalg.norm(centroidal_momentum(robot, q, v) - h0))
        scale = max(scale, momentum_scale(robot, q, dtheta))
        if k % 100 == 0:
            c = pin.centerOfMass(robot.model, robot.data, q)
            worst_com = max(worst_com, np.linalg.norm(c - c0 - h0[:3] / robot.total_mass * t))
        q = sim.step(q, dtheta, DT, t)
    assert scale > 1.0  # the motion is not trivial: [kg m/s] or [kg m²/s]
    assert worst_residual / scale < 1e-9
    # 10 000 RK4 steps accumulate ~1e-13 m of round-off; 1e-9 m leaves margin.
    assert worst_com < 1e-9


def test_reactionless_motion_keeps_attitude(robot):
    """10 s of θ̇ = P ζ (random smooth ζ) changes the base attitude by < 1e-6 rad."""
    rng = np.random.default_rng(5)
    q = robot.q_home()
    R0 = q_rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    sim = Simulator(robot)
    motion = SmoothMotion(robot, rng, fraction=1.0)

    def reactionless(t: float, qq: np.ndarray) -> np.ndarray:
        return compute_kinematics(robot, qq).P @ motion(t)

    theta0 = robot.theta(q)
    for k in range(STEPS):
        q = sim.step(q, reactionless, DT, k * DT)
    q_rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    assert np.linalg.norm(robot.theta(q) - theta0) > 0.1  # the arm really moved
    assert rotation_angle(R0, q_rot) < 1e-6


def test_rk4_is_fourth_order(space_robot):
    """Halving dt divides the 0.5 s end-point error by ~16 (RKMK4 is 4th order)."""
    robot = space_robot
    rng = np.random.default_rng(2)
    motion = SmoothMotion(robot, rng, fraction=1.0)
    sim = Simulator(robot)

    def run(dt: float) -> np.ndarray:
        q = robot.q_home()
        for k in range(round(0.5 / dt)):
            q = sim.step(q, lambda t, _q: motion(t), dt, k * dt)
        return q

    ref = run(1e-3 / 8)
    errors = [np.linalg.norm(pin.difference(robot.model, ref, run(dt))) for dt in (4e-3, 2e-3)]
    assert 10.0 < errors[0] / errors[1] < 24.0


def test_reactionless_command_held_per_step_drifts_only_at_order_dt(space_robot):
    """θ̇ = P(q_k) ζ held over each 1 ms step (what a 1 kHz controller sends).

    Within a step q moves, so P(q_k)ζ leaves the RNS by O(dt): the attitude drifts by
    O(dt) over a fixed time (2.3e-6 rad in 10 s here). The closed-loop primary task
    corrects this; the exact field test above shows P itself is exact.
    """
    robot = space_robot
    rng = np.random.default_rng(5)
    q = robot.q_home()
    R0 = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    sim = Simulator(robot)
    motion = SmoothMotion(robot, rng, fraction=1.0)
    for k in range(STEPS):
        q = sim.step(q, compute_kinematics(robot, q).P @ motion(k * DT), DT)
    drift = rotation_angle(R0, pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix())
    assert 1e-9 < drift < 1e-5  # first-order in dt, not zero, not large

"""Inverse dynamics of a trace (planner/torques.py) against an independent closed form."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from conftest import random_q

from space_teleop.planner.torques import joint_columns, joint_torques, torque_report


def test_start_from_rest_matches_the_reduced_inertia(robot):
    """At rest, a joint acceleration θ̈ needs τ = (H_θθ − H_θb H_bb⁻¹ H_bθ) θ̈ and no base
    wrench: the free-floating arm's reduced inertia, from the mass matrix (CRBA) rather
    than from RNEA and the centroidal map the module uses. Tolerance 1e-9 relative:
    both are exact at v = 0 (one step from rest), so only rounding separates them."""
    rng = np.random.default_rng(7)
    q = random_q(robot, rng)
    ddtheta = rng.normal(size=robot.n)  # [rad/s²]
    dt = 1e-3
    tau = joint_torques(robot, np.stack([q, q]), np.stack([np.zeros(robot.n), ddtheta * dt]), dt)
    model = pin.Model(robot.model)
    M = pin.crba(model, model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    iv = joint_columns(robot)
    H_bb, H_bt, H_tt = M[:6, :6], M[:6][:, iv], M[np.ix_(iv, iv)]
    expected = (H_tt - H_bt.T @ np.linalg.solve(H_bb, H_bt)) @ ddtheta
    assert np.linalg.norm(tau[0, :6]) <= 1e-9 * np.linalg.norm(expected)
    np.testing.assert_allclose(tau[0, iv], expected, rtol=1e-9, atol=1e-9 * abs(expected).max())


def test_report_compares_with_the_urdf_effort(space_robot):
    """Peaks and ratios are read per joint from the URDF's effort (200/150/50 N m here)."""
    robot = space_robot
    q = np.stack([robot.q_home()] * 3)
    dtheta = np.zeros((3, robot.n))
    dtheta[1, 3] = dtheta[2, 3] = 1e-3  # joint4 starts at 1 rad/s², then coasts
    report = torque_report(robot, q, dtheta, 1e-3)
    assert report.worst_joint == 3
    assert report.peak[3] > 0.0
    assert report.worst_ratio == report.peak[3] / report.effort[3]
    np.testing.assert_array_equal(report.effort, [200, 200, 150, 150, 50, 50, 50])

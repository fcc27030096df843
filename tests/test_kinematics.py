"""Free-floating kinematics: the paper's identities and finite-difference Jacobians."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from space_teleop.planner.kinematics import compute_kinematics, reaction_inertias
from space_teleop.planner.simulator import Simulator

SEEDS = range(5)


def _h0_nonzero(robot, q) -> np.ndarray:
    """Momentum of the system drifting and tumbling slowly with the joints at rest."""
    v0 = np.zeros(robot.nv)
    v0[:6] = [0.02, -0.01, 0.015, 0.01, -0.02, 0.015]  # [m/s], [rad/s]
    return pin.computeCentroidalMap(robot.model, robot.data, q) @ v0


@pytest.mark.parametrize("seed", SEEDS)
def test_paper_identities(robot, seed):
    """null(J_b) = null(I_M), J_b P = 0, J_b = −I_S⁻¹ I_M, J_E = [J_b; J_g] (Eqs. 1–7)."""
    rng = np.random.default_rng(seed)
    q = random_q(robot, rng)
    kin = compute_kinematics(robot, q)
    I_S, I_M, _ = reaction_inertias(kin)
    scale = np.linalg.norm(kin.J_b)
    # Round-off of a handful of 6×6 solves on O(1) entries: 1e-12 relative is ample.
    np.testing.assert_allclose(kin.J_b, -np.linalg.solve(I_S, I_M), atol=1e-12 * scale)
    P_from_I_M = np.eye(robot.n) - np.linalg.pinv(I_M) @ I_M  # Eq. (3)
    np.testing.assert_allclose(kin.P, P_from_I_M, atol=1e-10)
    assert np.abs(kin.J_b @ kin.P).max() < 1e-12 * scale
    np.testing.assert_allclose(kin.P @ kin.P, kin.P, atol=1e-12)  # idempotent
    np.testing.assert_allclose(kin.P, kin.P.T, atol=1e-12)  # symmetric
    np.testing.assert_array_equal(kin.J_E, np.vstack((kin.J_b, kin.J_g)))
    rank_b = np.linalg.matrix_rank(kin.J_b, tol=1e-9)
    # P's eigenvalues are 0 or 1 up to round-off, so any threshold in (1e-12, 0.5) works.
    assert np.linalg.matrix_rank(kin.P, tol=1e-6) == robot.n - rank_b


@pytest.mark.parametrize("seed", SEEDS)
def test_I_S_is_system_inertia_about_com(robot, seed):
    """``I_S`` equals the whole system's rotational inertia about its CoM (world axes)."""
    rng = np.random.default_rng(seed)
    q = random_q(robot, rng)
    kin = compute_kinematics(robot, q)
    I_S = reaction_inertias(kin).I_S
    pin.ccrba(robot.model, robot.data, q, np.zeros(robot.nv))
    np.testing.assert_allclose(I_S, robot.data.Ig.inertia, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("drift", [False, True], ids=["h0=0", "h0!=0"])
def test_jacobians_match_finite_differences_of_simulation(robot, seed, drift):
    """J_b, J_g agree with central differences of the simulated base attitude and ee pose.

    Each joint is moved at unit speed for ±δ seconds by the simulator (no Jacobian
    involved) and ω, ẋ are read from the resulting poses. With δ = 1e-4 s the central
    difference error is O(δ²)·‖d²x/dt²‖ ≈ 1e-8 and round-off ≈ ε/δ ≈ 1e-12, so 1e-6
    (absolute, on O(1) columns) leaves two orders of margin.
    """
    rng = np.random.default_rng(seed)
    q = random_q(robot, rng)
    h0 = _h0_nonzero(robot, q) if drift else np.zeros(6)
    kin = compute_kinematics(robot, q, h0)
    sim = Simulator(robot, h0)
    delta = 1e-4
    fid = robot.ee_frame_id

    def poses(qq):
        pin.framesForwardKinematics(robot.model, robot.data, qq)
        return robot.data.oMi[1].copy(), robot.data.oMf[fid].copy()

    for i in range(robot.n):
        e_i = np.zeros(robot.n)
        e_i[i] = 1.0
        base_p, ee_p = poses(sim.step(q, e_i, delta))
        base_m, ee_m = poses(sim.step(q, e_i, -delta))
        omega_fd = pin.log3(base_p.rotation @ base_m.rotation.T) / (2 * delta)
        xdot_fd = np.concatenate(
            (
                (ee_p.translation - ee_m.translation) / (2 * delta),
                pin.log3(ee_p.rotation @ ee_m.rotation.T) / (2 * delta),
            )
        )
        np.testing.assert_allclose(omega_fd, kin.J_b[:, i] + kin.omega_base0_world, atol=1e-6)
        np.testing.assert_allclose(xdot_fd, kin.J_g[:, i] + kin.xdot_ee0, atol=1e-6)


def test_ee_pose_is_the_frame_placement(robot):
    rng = np.random.default_rng(7)
    q = random_q(robot, rng)
    kin = compute_kinematics(robot, q)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    np.testing.assert_allclose(
        kin.T_world_ee.homogeneous, robot.data.oMf[robot.ee_frame_id].homogeneous, atol=1e-14
    )
    np.testing.assert_allclose(kin.T_world_base.translation, q[:3], atol=1e-14)


def test_rns_rank_bound(space_robot):
    """For n = 7 and a 3-D attitude task, rank(J_g P) ≤ 4: P spans n − 3 = 4 directions."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        kin = compute_kinematics(space_robot, random_q(space_robot, rng))
        assert np.linalg.matrix_rank(kin.J_g @ kin.P, tol=1e-9) == 4

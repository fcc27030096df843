"""Reach episodes and the reconfiguration search (planner/reach/)."""

from __future__ import annotations

import numpy as np
import pytest

from space_teleop.planner import Planner, Simulator
from space_teleop.planner.reach.episode import run_reach
from space_teleop.planner.reach.search import draw_biases, search_reach
from space_teleop.planner.reach.targets import FixedAttitudeMap, sample_targets

ATTITUDE_DEG = 1e-3  # the bar for "attitude held": 1e-3° (the law keeps ~1e-4°)


@pytest.fixture(scope="module")
def near_target(space_robot):
    return sample_targets(space_robot, 1, seed=11, radius=(0.08, 0.12))[0]


def test_targets_are_witnessed_and_seeded(space_robot):
    """Each filtered target is x(θ*) of its witness, inside the shrunk limits; a seed
    gives the same targets twice."""
    robot = space_robot
    targets = sample_targets(robot, 4, seed=3)
    again = sample_targets(robot, 4, seed=3)
    x_map = FixedAttitudeMap(robot, robot.q_home())
    for t, u in zip(targets, again, strict=True):
        np.testing.assert_array_equal(t.p_world_ee, u.p_world_ee)
        np.testing.assert_allclose(x_map(t.theta), t.p_world_ee, atol=1e-12)
        assert np.all(t.theta >= robot.lower + 0.15 - 1e-12)
        assert np.all(t.theta <= robot.upper - 0.15 + 1e-12)
        assert 0.05 <= t.distance <= 0.4


def test_a_near_reach_succeeds_within_every_bound(space_robot, near_target):
    planner, sim = Planner(space_robot), Simulator(space_robot)
    q0 = space_robot.q_home()
    r = run_reach(planner, sim, q0, near_target.p_world_ee, move=2.0, hold=1.0)
    assert r.end_error < 5e-3
    assert r.max_attitude_error_deg <= ATTITUDE_DEG
    assert r.position_violations == r.speed_violations == r.acceleration_violations == 0
    assert r.max_command_change_ratio <= 1.0 + 1e-6


def test_reconfiguration_moves_inside_the_reaction_null_space(space_robot, near_target):
    """A candidate first drives the joints toward its posture with the end-effector task
    off: the arm really moves (the end states differ from the law alone's), the
    attitude stays held, every bound holds, and the same candidate gives the same
    reach twice (the search's winner can be replayed)."""
    robot = space_robot
    planner, sim = Planner(robot), Simulator(robot)
    q0 = robot.q_home()
    bias = draw_biases(planner, q0, 1, move=2.0, seed=5)[0]
    alone_hist: list[np.ndarray] = []
    biased_hist: list[np.ndarray] = []
    kw = {"move": 2.0, "hold": 1.0}
    run_reach(planner, sim, q0, near_target.p_world_ee, **kw, history=alone_hist)
    r1 = run_reach(planner, sim, q0, near_target.p_world_ee, **kw, posture=bias,
                   history=biased_hist)  # fmt: skip
    r2 = run_reach(planner, sim, q0, near_target.p_world_ee, **kw, posture=bias)
    assert planner.settings.ee_enabled  # restored after the reconfiguration
    assert r1.max_attitude_error_deg <= ATTITUDE_DEG
    assert r1.position_violations == r1.speed_violations == r1.acceleration_violations == 0
    assert r1.end_error == r2.end_error
    moved = np.abs(np.vstack(biased_hist) - np.vstack(alone_hist)).max()
    assert moved > 0.05  # [rad/s]: a different motion, not the law alone again


def test_biases_stay_inside_the_ranges_on_every_robot(robot):
    """Drawn postures are finite, inside each bounded joint's central 80 % and within
    1.5 rad of home (continuous joints: only the latter)."""
    planner = Planner(robot)
    theta0 = robot.theta(robot.q_home())
    for bias in draw_biases(planner, robot.q_home(), 20, move=5.0, seed=2):
        assert np.all(np.isfinite(bias.theta)) and 1.0 <= bias.release <= 3.0
        assert np.all(np.abs(bias.theta - theta0) <= 1.5 + 1e-12)
        b = np.isfinite(robot.lower)
        mid, half = 0.5 * (robot.lower[b] + robot.upper[b]), 0.4 * (robot.upper[b] - robot.lower[b])
        assert np.all(np.abs(bias.theta[b] - mid) <= half + 1e-12)


def test_search_stops_at_the_law_when_it_succeeds(space_robot, near_target):
    planner, sim = Planner(space_robot), Simulator(space_robot)
    found = search_reach(planner, sim, space_robot.q_home(), near_target.p_world_ee,
                         move=2.0, hold=1.0, candidates=3)  # fmt: skip
    assert found.candidate == 0 and found.tried == 1 and found.bias is None
    assert found.result == found.law_alone


def _P(robot, x_map, theta):
    """Reaction-null-space projector at ``θ`` with the base attitude and the CoM held."""
    from space_teleop.planner.kinematics import compute_kinematics

    return compute_kinematics(robot, x_map.configuration(theta)).free_floating.P


def _flow(robot, x_map, theta, v0, s, steps=20):
    """``θ`` moved by ``s`` along the field ``P(θ) v0`` (RK4): the attitude stays held."""
    h = s / steps
    for _ in range(steps):
        k1 = _P(robot, x_map, theta) @ v0
        k2 = _P(robot, x_map, theta + h / 2 * k1) @ v0
        k3 = _P(robot, x_map, theta + h / 2 * k2) @ v0
        k4 = _P(robot, x_map, theta + h * k3) @ v0
        theta = theta + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return theta


def test_the_law_stalls_at_a_fold_no_local_motion_gets_past(space_robot):
    """The README's 'why the law stops': seed 0's fifth target, missed by > 5 cm. Where
    `hybrid` ends, J_x restricted to the reaction null space D has lost a direction u
    (σ₃ < 1e-3 of σ₁ ~ 1) and the error lies along it; moving along the flow of any
    direction that J_x barely sees (the kernel inside D) never brings the end effector
    toward the target along u (a local maximum of the reach, to within 0.05 mm at 0.3 rad),
    and the Lie brackets of D's fields move it along u by < 0.02 m/rad²."""
    robot = space_robot
    q0 = robot.q_home()
    target = sample_targets(robot, 5, seed=0)[4]
    planner, sim = Planner(robot), Simulator(robot)
    history: list[np.ndarray] = []
    result = run_reach(planner, sim, q0, target.p_world_ee, history=history)
    assert result.end_error > 0.05  # the stall (60.8 mm when measured)
    q = q0.copy()
    for dtheta in np.vstack(history):
        q = sim.step(q, dtheta, 1e-3)
    x_map = FixedAttitudeMap(robot, q0)
    theta = robot.theta(q)
    x = x_map(theta)
    assert np.linalg.norm(x - target.p_world_ee) == pytest.approx(result.end_error, rel=1e-3)
    n, h = robot.n, 1e-6
    J_x = np.array([(x_map(theta + h * e) - x_map(theta - h * e)) / (2 * h) for e in np.eye(n)]).T
    B = np.linalg.svd(_P(robot, x_map, theta))[0][:, : n - 3]  # orthonormal basis of D
    U, sigma, Vt = np.linalg.svd(J_x @ B)
    error = target.p_world_ee - x
    u = U[:, 2] * np.sign(U[:, 2] @ error)
    assert sigma[2] < 1e-3 * sigma[0]
    assert u @ error > 0.99 * np.linalg.norm(error)
    kernel = B @ Vt[2:].T  # (n, 2): what J_x barely sees inside D
    for angle in np.linspace(0.0, np.pi, 6, endpoint=False):
        v0 = kernel @ np.array([np.cos(angle), np.sin(angle)])
        for s in (0.3, -0.3):
            gain = u @ (x_map(_flow(robot, x_map, theta, v0, s)) - x)
            assert gain < 5e-5, (angle, s, gain)
    dP = [(_P(robot, x_map, theta + 1e-5 * e) - _P(robot, x_map, theta - 1e-5 * e)) / 2e-5
          for e in np.eye(n)]  # fmt: skip
    P = _P(robot, x_map, theta)
    DX = [np.array([dP[k][:, b] for k in range(n)]).T for b in range(n)]  # ∂X_b/∂θ
    brackets = [DX[b] @ P[:, a] - DX[a] @ P[:, b] for a in range(n) for b in range(a + 1, n)]
    assert max(abs(u @ J_x @ br) for br in brackets) < 0.02  # [m/rad²]

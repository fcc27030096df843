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

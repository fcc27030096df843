"""The committed algorithmic singularity, and how each law behaves on a path into it."""

from __future__ import annotations

import numpy as np
import pytest

from space_teleop.planner.planner import Planner
from space_teleop.planner.simulator import Simulator
from space_teleop.planner.singularity import load, measures, singular_path
from space_teleop.urdf import DEFAULT_URDF_DIR

DT = 1e-3
DATA = load(DEFAULT_URDF_DIR / "algorithmic_singularity.json")


def test_committed_configuration_is_an_algorithmic_singularity(space_robot):
    """σ₃(J_g P) is zero to round-off while J_b and J_g stay well conditioned."""
    m = measures(space_robot, np.radians(DATA["theta_deg"]))
    assert m.sigma_J_gP[2] < 1e-10 * m.sigma_J_gP[0]
    assert m.sigma_J_b[-1] > 0.03 and m.sigma_J_b[0] / m.sigma_J_b[-1] < 10  # κ(J_b) < 10
    assert m.sigma_J_g[-1] > 0.4 and m.sigma_J_g[0] / m.sigma_J_g[-1] < 5  # κ(J_g) < 5


def _run(robot, solver: str, accel: bool = False):
    """Follow the committed target line with the hard stage off; return the law's
    speeds (before the acceleration limit, when that is on), ratios and σ₃."""
    path = singular_path(robot, DATA)
    planner = Planner(robot)
    planner.set_solver(solver)
    planner.settings.hard_stage = False  # show each law as it is
    planner.settings.acceleration_limits_enabled = accel
    sim = Simulator(robot)
    q = robot.configuration(path.theta_start)
    targets = planner.default_targets(q)
    speeds, ratios, sigma3 = [], [], []
    for k in range(int(path.duration / DT)):
        targets.p_world_ee = path.p_start + path.velocity * (k * DT)
        targets.v_ref_world_ee = path.velocity
        result = planner.step(q, targets, DT)
        speeds.append(float(np.linalg.norm(result.dtheta_law)))
        ratios.append(float(np.max(np.abs(result.dtheta_law) / robot.velocity_limit)))
        if k % 250 == 0:
            sigma3.append(measures(robot, robot.theta(q)).sigma_J_gP[2])
        if speeds[-1] > 1e3:  # blown up: no need to integrate further
            break
        q = sim.step(q, result.dtheta, DT)
    return np.array(speeds), np.array(ratios), np.array(sigma3)


@pytest.mark.parametrize("accel", [False, True], ids=["law-only", "accel-limited"])
@pytest.mark.parametrize("solver", ["rns-strict", "hybrid"])
def test_behaviour_along_the_singular_path(space_robot, solver, accel):
    """rns-strict's demanded speeds grow > 100×; hybrid's stay within the joint speed
    limits — with the commands sent as the law gives them, and acceleration-limited."""
    speeds, ratios, sigma3 = _run(space_robot, solver, accel)
    start = speeds[10]
    if solver == "rns-strict":
        assert speeds.max() > 100 * start
    else:
        assert ratios.max() <= 1.0  # every joint within its limit, hard stage off
        assert sigma3.min() < 0.01 * DATA["sigma_J_gP_position"][1]  # it did get close
        assert np.all(np.isfinite(speeds))

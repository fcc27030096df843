"""The Plots tab's joint-torque plot: inverse dynamics of the published state
(app/sandbox/torque.py) and the plot's unit (app/sandbox/plots.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_theta
from fake_planner import in_process_sandbox
from test_plots import _history
from ws_client import wait_until

from space_teleop.app.sandbox.plots import (
    LINK_LOAD_COLUMN,
    TORQUE_COLUMN,
    plot_specs,
    publish_plots,
)
from space_teleop.app.sandbox.scene import Shown
from space_teleop.app.sandbox.torque import TorqueMeter
from space_teleop.planner.model import RobotModel
from space_teleop.planner.torques import joint_columns

TOL = 1e-9  # [N·m] two evaluations of the same algebra (one solve, one RNEA) agree to it


def _state(robot: RobotModel, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A configuration with a turned, displaced base and a joint command, from ``seed``."""
    rng = np.random.default_rng(seed)
    q = pin.neutral(robot.model)
    q[:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)  # pinocchio: x, y, z, w
    q[[j.idx_q for j in robot.joints]] = random_theta(robot, rng)  # revolute joints
    return q, rng.normal(scale=0.3, size=robot.n)


def _direct_rnea(robot: RobotModel, q0, dq0, q1, dq1, dt: float):
    """RNEA called directly: gravity-free model, base velocity from zero momentum;
    (joint torques, pinocchio data after the call: ``data.f`` the joints' forces)."""
    model = pin.Model(robot.model)
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    iv = joint_columns(robot)

    def velocity(q, dq):
        A = pin.computeCentroidalMap(model, data, q)
        v = np.zeros(model.nv)
        v[iv] = dq
        v[:6] = np.linalg.solve(A[:, :6], -A[:, iv] @ dq)
        return v

    v0, v1 = velocity(q0, dq0), velocity(q1, dq1)
    return pin.rnea(model, data, q1, v1, (v1 - v0) / dt)[iv], data


def _direct(robot: RobotModel, q0, dq0, q1, dq1, dt: float) -> np.ndarray:
    """The joint torques of :func:`_direct_rnea`."""
    return _direct_rnea(robot, q0, dq0, q1, dq1, dt)[0]


def test_torque_matches_a_direct_rnea_call(space_robot: RobotModel) -> None:
    q0, dq0 = _state(space_robot, 1)
    q1, dq1 = q0.copy(), dq0 + np.random.default_rng(2).normal(scale=0.2, size=space_robot.n)
    q1[[j.idx_q for j in space_robot.joints]] += 0.1 * dq0  # a step of the joints
    meter = TorqueMeter(space_robot)
    meter.torques(3.0, q0, dq0)
    tau = meter.torques(3.1, q1, dq1)
    expected = _direct(space_robot, q0, dq0, q1, dq1, 0.1)
    assert np.abs(expected).max() > 1.0  # a motion that needs torque, not a zero test
    np.testing.assert_allclose(tau, expected, rtol=0.0, atol=TOL)
    effort = np.asarray(space_robot.model.effortLimit)[joint_columns(space_robot)]
    assert meter.ratio
    assert meter.value(tau) == pytest.approx(np.max(np.abs(expected) / effort), abs=TOL / 50)


def test_link_load_is_the_largest_joint_force_of_a_direct_rnea_call(
    space_robot: RobotModel,
) -> None:
    """The link-load plot's value: max over the arm's joints of ‖f_j‖ (linear part of
    pinocchio's data.f after RNEA), as a direct call gives it (1e-9 N: same algebra)."""
    q0, dq0 = _state(space_robot, 3)
    q1, dq1 = q0.copy(), dq0 + np.random.default_rng(4).normal(scale=0.2, size=space_robot.n)
    q1[[j.idx_q for j in space_robot.joints]] += 0.1 * dq0
    meter = TorqueMeter(space_robot)
    meter.torques(1.0, q0, dq0)
    meter.torques(1.1, q1, dq1)
    _, data = _direct_rnea(space_robot, q0, dq0, q1, dq1, 0.1)
    forces = [np.linalg.norm(data.f[j].linear) for j in range(2, space_robot.model.njoints)]
    assert max(forces) > 1.0  # a motion that loads the arm, not a zero test
    assert meter.link_force == pytest.approx(max(forces), abs=TOL)


def test_a_still_robot_needs_no_torque_in_free_fall(space_robot: RobotModel) -> None:
    """No gravity load: a robot at rest, anywhere, needs τ = 0 (with gravity the
    shoulder would need tens of N·m)."""
    q, _ = _state(space_robot, 3)
    meter = TorqueMeter(space_robot)
    zero = np.zeros(space_robot.n)
    meter.torques(0.0, q, zero)
    assert np.abs(meter.torques(0.1, q, zero)).max() < 1e-12


def test_first_sample_and_standing_time_have_no_acceleration(space_robot: RobotModel) -> None:
    q, dq = _state(space_robot, 4)
    meter = TorqueMeter(space_robot)
    first = meter.torques(1.0, q, dq)
    again = meter.torques(1.0, q, 2.0 * dq)  # paused: the time did not advance
    model = pin.Model(space_robot.model)
    model.gravity = pin.Motion.Zero()
    iv = joint_columns(space_robot)
    for tau, command in ((first, dq), (again, 2.0 * dq)):
        v = meter.velocity(q, command)
        direct = pin.rnea(model, model.createData(), q, v, np.zeros(model.nv))[iv]
        np.testing.assert_allclose(tau, direct, rtol=0.0, atol=TOL)


def test_without_efforts_the_plot_is_in_newton_metres(space_robot: RobotModel) -> None:
    meter = TorqueMeter(space_robot, effort=np.zeros(space_robot.n))
    assert not meter.ratio
    assert meter.value(np.array([0.5, -2.0, 1.0, 0, 0, 0, 0])) == 2.0
    specs = plot_specs(meter.ratio)
    plots = {key: SimpleNamespace(series=(), title="", scales={}, data=()) for key in specs}
    history = np.vstack((_history(), np.full(5, 0.004), np.full(5, 2.5)))  # 4 mN·m, 2.5 N
    publish_plots(plots, history, False, Shown(), specs)
    assert plots["torque"].title == "Joint torque (inverse dynamics) max |τᵢ| [mN·m]"
    assert np.allclose(plots["torque"].data[1], 4.0)
    assert plots["link_load"].title == "Link load (inverse dynamics) max ‖fⱼ‖ [N]"
    assert np.allclose(plots["link_load"].data[1], 2.5)


def test_ratio_plot_keeps_a_0_to_1_axis_unless_a_joint_is_over(space_robot) -> None:
    specs = plot_specs(True)
    plots = {key: SimpleNamespace(series=(), title="", scales={}, data=()) for key in specs}
    shown = Shown()
    history = np.vstack((_history(), np.full(5, 0.3), np.zeros(5)))
    publish_plots(plots, history, False, shown, specs)
    assert plots["torque"].title.endswith("[peak τ / effort]")
    assert plots["torque"].scales["y"] == {"range": (0.0, 1.0)}
    assert np.allclose(plots["torque"].data[1], 0.3)  # not rescaled
    history[TORQUE_COLUMN, -1] = 1.7  # a joint beyond its effort limit: the axis grows
    publish_plots(plots, history, False, shown, specs)
    assert plots["torque"].scales["y"] == {}


def test_the_plots_tab_shows_the_torque_of_the_moving_arm(space_robot: RobotModel) -> None:
    """In a sandbox: the torque plot exists with its unit in the title, and its values
    are the meter's of the published states (non-zero once the arm moves)."""
    sandbox = in_process_sandbox(space_robot)
    try:
        gui = sandbox.gui
        handle = gui.plots["torque"]
        assert handle.title == "Joint torque (inverse dynamics) max |τᵢ|/effortᵢ [peak τ / effort]"
        sandbox.loop.resume()
        target = sandbox.loop.snapshot.targets.p_world_ee + np.array([0.0, 0.0, -0.2])
        sandbox.loop.update_targets(p_world_ee=target)
        wait_until(
            lambda: len(handle.data) == 2 and np.max(handle.data[1]) > 0.0,
            timeout=20.0,
            what="a non-zero torque plotted",
        )
        history = np.array(gui.publisher._history).T
        assert np.all(np.isfinite(history[TORQUE_COLUMN]))
        assert np.all(history[TORQUE_COLUMN] >= 0.0)
        assert np.all(np.isfinite(history[LINK_LOAD_COLUMN]))
        assert np.max(history[LINK_LOAD_COLUMN]) > 0.0  # the moving arm loads its joints
        assert gui.plots["link_load"].title.startswith("Link load (inverse dynamics)")
    finally:
        sandbox.stop()

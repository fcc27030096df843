"""A small stand-in planner with the real Planner's methods, for loop and server tests.

It resolves the end-effector position task with a damped pseudo-inverse of ``J_g`` and
reports one lower/upper joint-position constraint per joint, so the app's plumbing
(commands, bounds, highlights) can be tested independently of the real solvers.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from space_teleop.planner.constraints.activation import activation as raised_cosine
from space_teleop.planner.errors import InvalidJointRange, UnknownSolver
from space_teleop.planner.kinematics import compute_kinematics
from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import ConstraintReport, PlannerSettings, StepResult, Targets

FAKE_SOLVERS = ("hybrid", "hybrid-uncompensated", "rns-strict", "chiaverini", "extended-ls")


class FakeTeaching(NamedTuple):
    n: int
    primary_dim: int
    ee_dim: int
    redundancy: int
    sigma_J_b: np.ndarray
    sigma_J_g: np.ndarray
    sigma_J_gP: np.ndarray
    as_distance: float
    equation: str


class FakePlanner:
    """Damped least squares on the end-effector position; no attitude control."""

    def __init__(
        self,
        robot: RobotModel,
        settings: PlannerSettings | None = None,
        h0: np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.settings = dataclasses.replace(settings) if settings else PlannerSettings()
        self.lower = robot.lower.copy()
        self.upper = robot.upper.copy()
        self.steps = 0
        self.fail = False  # tests set this to make step() raise

    def set_joint_range(self, i: int, lower: float, upper: float) -> None:
        if not (lower <= upper) or lower < self.robot.lower[i] or upper > self.robot.upper[i]:
            raise InvalidJointRange(f"bad range for joint {i}: [{lower}, {upper}]")
        self.lower[i], self.upper[i] = lower, upper

    def set_solver(self, name: str) -> None:
        if name not in FAKE_SOLVERS:
            raise UnknownSolver(f"unknown solver '{name}'")
        self.settings.solver = name

    def default_targets(self, q: np.ndarray) -> Targets:
        kin = compute_kinematics(self.robot, q)
        return Targets(
            p_world_ee=kin.T_world_ee.translation.copy(),
            R_world_ee=kin.T_world_ee.rotation.copy(),
            R_world_base=kin.T_world_base.rotation.copy(),
        )

    def step(self, q: np.ndarray, targets: Targets, dt: float) -> StepResult:
        if self.fail:
            raise RuntimeError("fake planner failure")
        self.steps += 1
        s = self.settings
        kin = compute_kinematics(self.robot, q)
        err = targets.p_world_ee - kin.T_world_ee.translation
        J = kin.J_g[:3]
        v = s.ee_gain * err
        speed = np.linalg.norm(v)
        if speed > s.ee_max_speed:
            v *= s.ee_max_speed / speed
        dtheta = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), v)
        dtheta = np.clip(dtheta, -self.robot.velocity_limit, self.robot.velocity_limit)
        theta = self.robot.theta(q)
        names, kinds, margins = [], [], []
        for i, name in enumerate(self.robot.joint_names):
            names += [f"{name} lower", f"{name} upper"]
            kinds += ["joint_position", "joint_position"]
            margins += [theta[i] - self.lower[i], self.upper[i] - theta[i]]
        margin = np.array(margins)
        report = ConstraintReport(
            tuple(names), tuple(kinds), margin, raised_cosine(margin, s.joint_limit_buffer)
        )
        omega = kin.J_b @ dtheta
        return StepResult(
            dtheta=dtheta,
            omega_base_world=omega,
            omega_cmd_world=np.zeros(3),
            attitude_error=np.zeros(3),
            attitude_residual=float(np.linalg.norm(omega)),
            ee_position_error=err,
            ee_orientation_error=np.zeros(3),
            ee_out_of_reach=bool(np.linalg.norm(err) > 2.0),
            constraints=report,
            hard_stage_engaged=False,
            hard_stage_attitude_exact=True,
            solver=s.solver,
            p_world_ee=kin.T_world_ee.translation.copy(),
            R_world_ee=kin.T_world_ee.rotation.copy(),
            p_world_joints=np.array(  # compute_kinematics left the joint placements here
                [self.robot.data.oMi[j].translation for j in range(2, self.robot.n + 2)]
            ),
        )

    def teaching(self, q: np.ndarray) -> FakeTeaching:
        kin = compute_kinematics(self.robot, q)
        sb = np.linalg.svd(kin.J_b, compute_uv=False)
        sg = np.linalg.svd(kin.J_g[:3], compute_uv=False)
        sgp = np.linalg.svd(kin.J_g[:3] @ kin.P, compute_uv=False)
        n = self.robot.n
        return FakeTeaching(
            n, 3, 3, n - 6, sb, sg, sgp, float(sgp.min() / sg.min()), "θ̇ = J_g⁺ ẋ* (fake)"
        )


def fake_factory(robot, settings, h0):
    return FakePlanner(robot, settings, h0)


def in_process_sandbox(robot, factory=fake_factory, **options):
    """A started Sandbox on a free 127.0.0.1 port, its loop a thread in this process.

    Defaults: the fake planner, 200 Hz, no real-time priority; ``options`` override.
    The caller stops it.
    """
    from space_teleop.app.sandbox import Sandbox
    from space_teleop.app.sandbox.net import free_port

    settings = {"rate": 200.0, "isolate": False, "realtime": False, **options}
    return Sandbox(robot, port=free_port(), planner_factory=factory, **settings).start()

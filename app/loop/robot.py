"""One simulated robot: a planner, a simulator, the state ``q``, ``θ̇`` and the last result.

The loop runs one for the robot the user drives and, when comparing solvers, a second
one (the ghost) on the same targets; both are this class.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np
import pinocchio as pin

from space_teleop.planner.model import RobotModel
from space_teleop.planner.simulator import Simulator
from space_teleop.planner.types import PlannerSettings, StepResult, Targets

from ..errors import AppError, LoopError
from .messages import RobotSnapshot

log = logging.getLogger(__name__)


class PlannerLike(Protocol):
    """What the loop needs from a planner (the real one is ``planner.planner.Planner``)."""

    settings: PlannerSettings
    lower: np.ndarray
    upper: np.ndarray

    def set_joint_range(self, i: int, lower: float, upper: float) -> None: ...
    def set_solver(self, name: str) -> None: ...
    def default_targets(self, q: np.ndarray) -> Targets: ...
    def step(self, q: np.ndarray, targets: Targets, dt: float) -> StepResult: ...


PlannerFactory = Callable[[RobotModel, PlannerSettings, "np.ndarray | None"], PlannerLike]


def real_planner_factory(
    robot: RobotModel, settings: PlannerSettings, h0: np.ndarray | None
) -> PlannerLike:
    """Build the package's planner (imported lazily: the app must load without it)."""
    try:
        from space_teleop.planner.planner import Planner
    except ModuleNotFoundError as exc:  # pragma: no cover - only while planner/ is being built
        raise AppError(f"the planner is not available in this build ({exc})") from None
    return Planner(robot, settings, h0)


class SimulatedRobot:
    """Planner + simulator + state of one robot; :meth:`advance` is one control step."""

    def __init__(
        self,
        robot: RobotModel,
        factory: PlannerFactory,
        settings: PlannerSettings,
        h0: np.ndarray,
        q: np.ndarray,
    ) -> None:
        self.robot = robot
        self.h0 = h0
        settings = dataclasses.replace(settings)
        self.planner = factory(robot, settings, h0)
        self.planner.set_solver(settings.solver)
        self.sim = Simulator(robot, h0)
        self.q = np.asarray(q, dtype=float).copy()
        self.dtheta = np.zeros(robot.n)
        self.result: StepResult | None = None
        self.error: str | None = None
        self._data = robot.model.createData()  # own data for the momentum check
        self._last_error_log = -np.inf

    @property
    def solver(self) -> str:
        return self.planner.settings.solver

    def copy_bounds_from(self, other: PlannerLike, apply: Callable[..., object]) -> None:
        """Give this planner ``other``'s finite bounds, each through ``apply(fn, i, lo, hi)``
        (the loop's guard: a refused range becomes a notice)."""
        for i in range(self.robot.n):
            lo, hi = float(other.lower[i]), float(other.upper[i])
            if np.isfinite(lo) and np.isfinite(hi):
                apply(self.planner.set_joint_range, i, lo, hi)

    def advance(self, targets: Targets, dt: float) -> int:
        """Plan and integrate one step of ``dt`` [s]; returns the number of failures.

        A planner exception holds the arm (θ̇ = 0) for this step and keeps the last
        result; a broken simulator step keeps the state. Either sets :attr:`error`.
        """
        failures = 0
        self.error = None
        try:
            result = self.planner.step(self.q, targets, dt)
            dtheta = np.asarray(result.dtheta, dtype=float)
            if dtheta.shape != (self.robot.n,) or not np.isfinite(dtheta).all():
                raise LoopError(f"planner returned an invalid θ̇ (shape {dtheta.shape})")
            self.result = result
        except Exception as exc:  # the loop must survive any planner failure
            self.error = f"{type(exc).__name__}: {exc}"
            failures += 1
            now = time.monotonic()
            if now - self._last_error_log > 1.0:
                self._last_error_log = now
                log.error("planner step failed, holding the arm: %s", self.error)
            dtheta = np.zeros(self.robot.n)
        try:
            q_next = self.sim.step(self.q, dtheta, dt)
            if not np.isfinite(q_next).all():
                raise LoopError("the simulator produced a non-finite state")
        except Exception as exc:  # never publish or keep a broken state
            self.error = f"{type(exc).__name__}: {exc}"
            failures += 1
            q_next, dtheta = self.q, np.zeros(self.robot.n)
        self.q, self.dtheta = q_next, dtheta
        return failures

    def momentum_residual(self) -> float:
        """‖h − h0‖ of the current state and command [N s, N m s]."""
        v = self.sim.velocity(self.q, self.dtheta)
        h = pin.computeCentroidalMomentum(self.robot.model, self._data, self.q, v)
        return float(np.linalg.norm(np.concatenate((h.linear, h.angular)) - self.h0))

    def snapshot(self) -> RobotSnapshot:
        return RobotSnapshot(self.solver, self.q, self.dtheta, self.result, self.error)

"""Task interface: an error to drive to zero and its Jacobian in joint space."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from ..kinematics import FreeFloatingKinematics
from ..types import PlannerSettings, Targets


class TaskContext(NamedTuple):
    """What a task reads at one step."""

    kin: FreeFloatingKinematics
    targets: Targets
    settings: PlannerSettings


class TaskCommand(NamedTuple):
    """Rows ``J θ̇ ≈ rate`` of a task, with the drift already moved to the right side."""

    jacobian: np.ndarray  # (m, n)
    rate: np.ndarray  # (m,) desired rate minus the part h0 alone produces
    error: np.ndarray  # (m,) task error (for reports)


class Task(ABC):
    """A task ``e(q) → 0`` with closed-loop rate ``ẋ* = ẋ_ref + K e`` (method §5)."""

    @abstractmethod
    def compute_error(self, ctx: TaskContext) -> np.ndarray:
        """Task error (target − current, in the task's world-frame coordinates)."""

    @abstractmethod
    def compute_jacobian(self, ctx: TaskContext) -> np.ndarray:
        """(m, n) Jacobian of the task's rate with respect to θ̇."""

    @abstractmethod
    def command(self, ctx: TaskContext) -> TaskCommand:
        """The rows ``J θ̇ ≈ ẋ* − ẋ_drift`` the solvers use."""


def clip_norm(x: np.ndarray, limit: float) -> np.ndarray:
    """``x`` scaled down, direction kept, so that ``‖x‖ ≤ limit``."""
    norm = float(np.sqrt(x @ x))
    return x * (limit / norm) if norm > limit else x

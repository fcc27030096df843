"""Joint position limits, lower and upper separately, with bounds editable at run time."""

from __future__ import annotations

import numpy as np

from ..model import RobotModel
from .constraint import (
    Constraint,
    ConstraintContext,
    ConstraintRows,
    push_back_rate,
    rows_from_margins,
)


class JointPositionLimit(Constraint):
    """Rows ``θ_i − θ_min,i ≥ 0`` and ``θ_max,i − θ_i ≥ 0`` for every bounded joint.

    The bounds are read from the context each step (the user may narrow or widen them).
    """

    kind = "joint_position"

    def __init__(self, robot: RobotModel) -> None:
        bounded = [i for i, j in enumerate(robot.joints) if j.bounded]
        self.index = np.array(bounded, dtype=int)  # joint index of each lower/upper pair
        self._names = tuple(
            f"{robot.joints[i].name} {side}" for i in bounded for side in ("lower", "upper")
        )
        n, m = robot.n, 2 * len(bounded)
        self._jacobian = np.zeros((m, n))
        self._jacobian[0::2, self.index] = np.eye(len(bounded))
        self._jacobian[1::2, self.index] = -np.eye(len(bounded))

    def names(self) -> tuple[str, ...]:
        return self._names

    def compute_error(self, ctx: ConstraintContext) -> np.ndarray:
        idx = self.index
        margin = np.empty(2 * idx.size)
        margin[0::2] = ctx.theta[idx] - ctx.lower[idx]
        margin[1::2] = ctx.upper[idx] - ctx.theta[idx]
        return margin

    def compute_jacobian(self, ctx: ConstraintContext, rows: np.ndarray) -> np.ndarray:
        return self._jacobian[rows]

    def compute_rate(
        self, ctx: ConstraintContext, margin: np.ndarray, rows: np.ndarray
    ) -> np.ndarray:
        return push_back_rate(ctx, margin[rows], ctx.settings.joint_limit_buffer)

    def evaluate(self, ctx: ConstraintContext) -> ConstraintRows:
        return rows_from_margins(
            self, ctx, self.compute_error(ctx), ctx.settings.joint_limit_buffer
        )

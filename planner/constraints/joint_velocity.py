"""Joint speed limits: ``v_max,i − |θ̇_i| ≥ 0``, from the previous command."""

from __future__ import annotations

import numpy as np

from ..activation import raised_cosine
from ..model import RobotModel
from .constraint import Constraint, ConstraintContext, ConstraintRows, inactive_rows


class JointVelocityLimit(Constraint):
    """Row ``v_max − |θ̇_i|`` per joint, activated as a joint's speed nears its limit.

    Velocity is the unknown of the step, so the planner measures the margin on this
    step's solution without speed rows (``ctx.dtheta_ref``) and re-solves with the
    active rows, which ask ``θ̇_i ≈ ±(v_max − b)``, the edge of the buffer. [ours] (A
    margin measured on the previous command would close a one-step-lag loop that
    chatters.) The hard stage enforces the limit itself.
    """

    kind = "joint_velocity"

    def __init__(self, robot: RobotModel) -> None:
        self.v_max = robot.velocity_limit.copy()
        self._names = tuple(f"{j.name} speed" for j in robot.joints)
        self._eye = np.eye(robot.n)

    def names(self) -> tuple[str, ...]:
        return self._names

    def compute_error(self, ctx: ConstraintContext) -> np.ndarray:
        return self.v_max - np.abs(ctx.dtheta_ref)

    def compute_jacobian(self, ctx: ConstraintContext, rows: np.ndarray) -> np.ndarray:
        sign = np.sign(ctx.dtheta_ref[rows])
        return -sign[:, None] * self._eye[rows]

    def compute_rate(
        self, ctx: ConstraintContext, margin: np.ndarray, rows: np.ndarray
    ) -> np.ndarray:
        """``−sign·θ̇ ≈ −(v_max − b)``: the speed at the buffer's edge."""
        v_max = self.v_max[rows]
        return -(v_max - ctx.settings.velocity_limit_buffer * v_max)

    def evaluate(self, ctx: ConstraintContext) -> ConstraintRows:
        margin = self.compute_error(ctx)
        buffer = ctx.settings.velocity_limit_buffer * self.v_max
        if (margin >= buffer).all():
            return inactive_rows(self, ctx, margin)
        h = raised_cosine(margin, buffer)
        active = np.flatnonzero(h > 0.0)
        J = self.compute_jacobian(ctx, active)
        rate = self.compute_rate(ctx, margin, active)
        return ConstraintRows(self._names, self.kind, margin, h, active, J, rate)

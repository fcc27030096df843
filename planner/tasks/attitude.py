"""Primary task: hold (or reach) the desired base attitude."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .task import Task, TaskCommand, TaskContext, clip_norm


class BaseAttitudeTask(Task):
    """Base attitude: ``ω̃ = ω_ref + K_b e_att``, ``e_att = log(R_des R_baseᵀ)`` (world)."""

    def compute_error(self, ctx: TaskContext) -> np.ndarray:
        R_world_base = ctx.kin.T_world_base.rotation
        return pin.log3(ctx.targets.R_world_base @ R_world_base.T)  # [rad]

    def compute_jacobian(self, ctx: TaskContext) -> np.ndarray:
        return ctx.kin.J_b  # (3, n)

    def command(self, ctx: TaskContext) -> TaskCommand:
        s = ctx.settings
        error = self.compute_error(ctx)
        omega_cmd = ctx.targets.omega_ref_world + s.attitude_gain * error  # [rad/s]
        omega_cmd = clip_norm(omega_cmd, s.attitude_max_rate)
        return TaskCommand(ctx.kin.J_b, omega_cmd - ctx.kin.omega_base0_world, error)

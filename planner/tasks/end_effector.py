"""Secondary task: end-effector position, with optional weighted orientation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .task import Task, TaskCommand, TaskContext, clip_norm


class EndEffectorTask(Task):
    """End effector: ``ẋ* = ẋ_ref + K_e e`` with the speed clipped (method §5).

    Position-only when ``settings.ee_orientation_weight == 0`` (3 rows), otherwise 6 rows
    with the angular rows scaled by ``√w`` (so the least squares weighs them by ``w``).
    """

    def compute_error(self, ctx: TaskContext) -> np.ndarray:
        T = ctx.kin.T_world_ee
        e_pos = ctx.targets.p_world_ee - T.translation  # [m]
        e_rot = pin.log3(ctx.targets.R_world_ee @ T.rotation.T)  # [rad]
        return np.concatenate((e_pos, e_rot))

    def compute_jacobian(self, ctx: TaskContext) -> np.ndarray:
        w = ctx.settings.ee_orientation_weight
        J_g = ctx.kin.J_g
        if w <= 0.0:
            return J_g[:3]
        J = J_g.copy()
        J[3:] *= np.sqrt(w)
        return J

    def command(self, ctx: TaskContext) -> TaskCommand:
        s = ctx.settings
        error = self.compute_error(ctx)
        v_cmd = clip_norm(ctx.targets.v_ref_world_ee + s.ee_gain * error[:3], s.ee_max_speed)
        rate = v_cmd - ctx.kin.xdot_ee0[:3]
        if s.ee_orientation_weight > 0.0:
            w_cmd = clip_norm(s.ee_orientation_gain * error[3:], s.ee_max_angular_speed)
            sw = np.sqrt(s.ee_orientation_weight)
            rate = np.concatenate((rate, sw * (w_cmd - ctx.kin.xdot_ee0[3:])))
        return TaskCommand(self.compute_jacobian(ctx), rate, error)

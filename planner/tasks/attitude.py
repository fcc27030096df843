"""Primary task: hold (or reach) the desired base attitude.

``ω̃ = ω_ref + K_b e_att`` with ``e_att = log(R_des R_baseᵀ)`` (world frame), clipped
to ``attitude_max_rate``; rows ``J_b θ̇ ≈ ω̃ − ω_0`` (paper Eq. 1, closed loop ours).
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from ..kernels.frames import log3
from ..kernels.linalg import matmul
from .task import TaskRows, clip_norm


@kernel
def compute_error(R_world_base: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """(3,) rotation vector from the base attitude to the desired one, world [rad]."""
    return log3(matmul(R_des, np.ascontiguousarray(R_world_base.T)))


@kernel
def compute_jacobian(ff) -> np.ndarray:
    """(3, n) ``J_b``: base angular velocity per joint velocity."""
    return ff.J_b


@kernel
def command(ff, R_world_base, R_des, omega_ref, s) -> TaskRows:
    error = compute_error(R_world_base, R_des)
    omega_cmd = clip_norm(omega_ref + s.attitude_gain * error, s.attitude_max_rate)  # [rad/s]
    return TaskRows(compute_jacobian(ff), omega_cmd - ff.omega_base0_world, error)

"""Secondary task: end-effector position, with optional weighted orientation.

``ẋ* = ẋ_ref + clip(K_e e)``: the feedback's speed is capped at ``ee_max_speed`` (a far
target is approached at that speed), a feed-forward ``ẋ_ref`` (a line's or a planned
path's own speed) is followed as given [ours]; position-only when
``ee_orientation_weight == 0`` (3 rows), otherwise 6 rows with the angular rows scaled
by ``√w`` (so that the least squares weighs them by ``w``). Rows ``J_g θ̇ ≈ ẋ* − ẋ_0``
(paper Eq. 2 and 7).
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel
from ..kernels.frames import log3
from ..kernels.linalg import matmul
from .task import TaskRows, clip_norm


@kernel
def compute_error(p_ee, R_ee, p_target, R_target) -> np.ndarray:
    """(6,) position error [m] then orientation error (rotation vector, world) [rad]."""
    error = np.empty(6)
    error[:3] = p_target - p_ee
    error[3:] = log3(matmul(R_target, np.ascontiguousarray(R_ee.T)))
    return error


@kernel
def rows(s, enabled: bool) -> int:
    """Number of task rows: 0 (disabled), 3 (position) or 6 (with orientation)."""
    if not enabled:
        return 0
    return 6 if s.ee_orientation_weight > 0.0 else 3


@kernel
def compute_jacobian(ff, m: int, s) -> np.ndarray:
    """(m, n) rows of ``J_g`` (orientation rows scaled by ``√w``)."""
    J = ff.J_g[:m].copy()
    if m == 6:
        J[3:] *= math.sqrt(s.ee_orientation_weight)
    return J


@kernel
def command(ff, p_ee, R_ee, p_target, R_target, v_ref, s, enabled: bool) -> TaskRows:
    error = compute_error(p_ee, R_ee, p_target, R_target)
    m = rows(s, enabled)
    rate = np.empty(m)
    if m > 0:
        v_cmd = v_ref + clip_norm(s.ee_gain * error[:3], s.ee_max_speed)  # [m/s]
        rate[:3] = v_cmd - ff.xdot_ee0[:3]
    if m == 6:
        sw = math.sqrt(s.ee_orientation_weight)
        w_cmd = clip_norm(s.ee_orientation_gain * error[3:], s.ee_max_angular_speed)
        rate[3:] = sw * (w_cmd - ff.xdot_ee0[3:])
    return TaskRows(compute_jacobian(ff, m, s), rate, error)

"""Lowest secondary task: follow a joint posture reference (a planned path). [ours]

Rows ``√w_p (θ̇ ≈ θ̇_ref + k_p (θ_ref − θ))``, one per joint, in the secondary least
squares next to the end effector and the constraints, so the primary stays exact:
the posture pins the motions the end-effector rows leave free (the self-motion inside
the reaction null space), which a planned path needs to be followed as planned.
With no reference (empty arrays) the task has no rows.
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel
from .task import TaskRows


@kernel
def compute_error(theta: np.ndarray, theta_ref: np.ndarray) -> np.ndarray:
    """(n,) ``θ_ref − θ`` [rad] (empty without a reference)."""
    if theta_ref.shape[0] == 0:
        return np.zeros(0)
    return theta_ref - theta


@kernel
def command(theta, theta_ref, dtheta_ref, s) -> TaskRows:
    n = theta.shape[0]
    if theta_ref.shape[0] != n or s.posture_weight <= 0.0:
        return TaskRows(np.zeros((0, n)), np.zeros(0), np.zeros(0))
    error = compute_error(theta, theta_ref)
    sw = math.sqrt(s.posture_weight)
    rate = sw * (dtheta_ref + s.posture_gain * error)
    return TaskRows(sw * np.eye(n), rate, error)

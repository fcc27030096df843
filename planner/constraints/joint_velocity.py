"""Joint speed limits: ``v_max,i − |θ̇_i| ≥ 0``, measured on this step's own solution.

Velocity is the unknown of the step, so the planner measures the margins on this
step's solution without speed rows and re-solves with the active rows, which ask
``θ̇_i ≈ ±(v_max − b)``, the edge of the buffer. [ours] (A margin measured on the
previous command would close a one-step-lag loop that chatters.) The hard stage
enforces the limit itself.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel

KIND = "joint_velocity"


@kernel
def compute_margin(dtheta: np.ndarray, v_max: np.ndarray) -> np.ndarray:
    """(n,) margins ``v_max − |θ̇|`` [rad/s or m/s]."""
    return v_max - np.abs(dtheta)


@kernel
def compute_jacobian(dtheta: np.ndarray, i: int) -> np.ndarray:
    """(n,) row ``∂(v_max − |θ̇_i|)/∂θ̇ = −sign(θ̇_i) e_iᵀ``."""
    row = np.zeros(dtheta.shape[0])
    row[i] = -np.sign(dtheta[i])
    return row


@kernel
def compute_rate(v_max: float, s) -> float:
    """``−sign·θ̇ ≈ −(v_max − b)``: the speed at the buffer's edge."""
    return -(v_max - s.velocity_limit_buffer * v_max)


def names(joint_names: list[str]) -> tuple[str, ...]:
    return tuple(f"{name} speed" for name in joint_names)

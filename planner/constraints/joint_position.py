"""Joint position limits, lower and upper separately, with bounds editable at run time.

Rows ``θ_i − θ_min,i ≥ 0`` and ``θ_max,i − θ_i ≥ 0`` for every bounded joint, in the
order (joint, lower), (joint, upper); their Jacobians are ``±e_iᵀ``. The bounds are
read from the planner's state every step (the user may narrow or widen them).
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from .activation import push_back_rate

KIND = "joint_position"


@kernel
def compute_margin(
    theta: np.ndarray, lower: np.ndarray, upper: np.ndarray, bounded: np.ndarray
) -> np.ndarray:
    """(2 nb,) margins [rad or m]: ``θ − θ_min`` and ``θ_max − θ`` per bounded joint."""
    nb = bounded.shape[0]
    margin = np.empty(2 * nb)
    for k in range(nb):
        i = bounded[k]
        margin[2 * k] = theta[i] - lower[i]
        margin[2 * k + 1] = upper[i] - theta[i]
    return margin


@kernel
def compute_jacobian(bounded: np.ndarray, n: int, k: int) -> np.ndarray:
    """(n,) row of margin ``k``: ``+e_i`` for a lower bound, ``−e_i`` for an upper."""
    row = np.zeros(n)
    row[bounded[k // 2]] = 1.0 if k % 2 == 0 else -1.0
    return row


@kernel
def compute_rate(margin: float, s) -> float:
    """Desired ``ċ``: back toward the buffer's edge (:func:`.activation.push_back_rate`)."""
    return push_back_rate(margin, s.joint_limit_buffer, s.constraint_gain)


def names(joint_names: list[str], bounded: np.ndarray) -> tuple[str, ...]:
    """Row names, ``"<joint> lower"`` and ``"<joint> upper"``."""
    return tuple(f"{joint_names[i]} {side}" for i in bounded for side in ("lower", "upper"))

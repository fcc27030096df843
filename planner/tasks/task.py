"""What every task gives the solvers: rows ``J θ̇ ≈ rate`` and its error."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..kernels import kernel


class TaskRows(NamedTuple):
    """Rows of a task, with the drift (motion ``h0`` alone causes) moved to the right."""

    J: np.ndarray  # (m, n)
    rate: np.ndarray  # (m,) desired rate minus the drift
    error: np.ndarray  # task error (for reports)


@kernel
def clip_norm(x: np.ndarray, limit: float) -> np.ndarray:
    """``x`` scaled down, direction kept, so that ``‖x‖ ≤ limit``."""
    norm = math.sqrt(np.sum(x * x))
    return x * (limit / norm) if norm > limit else x

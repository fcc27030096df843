"""B0, end effector only: ``θ̇ = J_g^# ẋ*`` (plus the activated constraints, soft).

The base attitude is not a task: it drifts freely with the arm's reaction.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from .common import Normal, Problem, plain_normal, solve_plain


@kernel
def prepare(problem: Problem, s) -> Normal:
    """The end-effector rows' normal equations."""
    return plain_normal(problem, s, False)


@kernel
def finish(problem: Problem, normal: Normal, s) -> np.ndarray:
    return solve_plain(problem, normal)


@kernel
def solve(problem: Problem, s) -> np.ndarray:
    return finish(problem, prepare(problem, s), s)

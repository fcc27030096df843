"""B3, extended-Jacobian least squares (paper Eq. 8), no priority.

All tasks in one damped least squares: ``[J_b; J_g; √(h w_c) J_c] θ̇ ≈ [ω̃; ẋ*; ẋ_c]``.
The attitude is disturbed whenever the tasks conflict and whenever a constraint's
activation changes.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from .common import Normal, Problem, plain_normal, solve_plain


@kernel
def prepare(problem: Problem, s) -> Normal:
    """The attitude and end-effector rows' normal equations."""
    return plain_normal(problem, s, problem.attitude_enabled)


@kernel
def finish(problem: Problem, normal: Normal, s) -> np.ndarray:
    return solve_plain(problem, normal)


@kernel
def solve(problem: Problem, s) -> np.ndarray:
    return finish(problem, prepare(problem, s), s)

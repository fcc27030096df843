"""B3, extended-Jacobian least squares (paper Eq. 8), no priority.

All tasks in one damped least squares: ``[J_b; J_g; √(h w_c) J_c] θ̇ ≈ [ω̃; ẋ*; ẋ_c]``.
The attitude is disturbed whenever the tasks conflict and whenever a constraint's
activation changes.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from .common import Normal, Problem, accumulate, add_rows, ee_damping, solve_normal


@kernel
def prepare(problem: Problem, s) -> Normal:
    """The attitude and end-effector rows' normal equations."""
    att, ee = problem.attitude, problem.ee
    n = problem.ff.P.shape[0]
    H = np.zeros((n, n))
    g = np.zeros(n)
    if problem.attitude_enabled:
        accumulate(H, g, att.J, att.rate, np.ones(att.J.shape[0]))
    accumulate(H, g, ee.J, ee.rate, np.ones(ee.J.shape[0]))
    return Normal(np.zeros(0), H, g, ee_damping(problem, s))


@kernel
def finish(problem: Problem, normal: Normal, s) -> np.ndarray:
    c = problem.constraints
    H, g = add_rows(normal, c.J, c.rate, c.weight)
    return solve_normal(H, g, normal.lambda2)


@kernel
def solve(problem: Problem, s) -> np.ndarray:
    return finish(problem, prepare(problem, s), s)

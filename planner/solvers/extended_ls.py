"""B3, extended-Jacobian least squares (paper Eq. 8), no priority.

All tasks in one damped least squares: ``[J_b; J_g; √(h w_c) J_c] θ̇ ≈ [ω̃; ẋ*; ẋ_c]``.
The attitude is disturbed whenever the tasks conflict and whenever a constraint's
activation changes.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from .common import Problem, accumulate, ee_damping, solve_normal


@kernel
def solve(problem: Problem, s) -> np.ndarray:
    att, ee, c = problem.attitude, problem.ee, problem.constraints
    n = problem.ff.P.shape[0]
    H = np.zeros((n, n))
    g = np.zeros(n)
    if problem.attitude_enabled:
        accumulate(H, g, att.J, att.rate, np.ones(att.J.shape[0]))
    accumulate(H, g, ee.J, ee.rate, np.ones(ee.J.shape[0]))
    accumulate(H, g, c.J, c.rate, c.weight)
    return solve_normal(H, g, ee_damping(problem, s))

"""B3, extended-Jacobian least squares (paper Eq. 8), no priority.

All tasks in one damped least squares: ``[J_b; J_g; √(h w_c) J_c] θ̇ ≈ [ω̃; ẋ*; ẋ_c]``.
The attitude is disturbed whenever the tasks conflict and whenever a constraint's
activation changes.
"""

from __future__ import annotations

import numpy as np

from .common import Problem, ee_damping, weighted_least_squares


def solve(problem: Problem) -> np.ndarray:
    s = problem.settings
    blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray | float]] = []
    if problem.attitude_enabled:
        blocks.append((problem.J_att, problem.rate_att, 1.0))
    blocks += [
        (problem.J_ee, problem.rate_ee, 1.0),
        (problem.J_c, problem.rate_c, problem.weight_c),
    ]
    n = problem.kin.P.shape[0]
    return weighted_least_squares(blocks, n, s.damping_min**2 + ee_damping(problem))

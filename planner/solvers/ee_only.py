"""B0, end effector only: ``θ̇ = J_g^# ẋ*`` (plus the activated constraints, soft).

The base attitude is not a task: it drifts freely with the arm's reaction.
"""

from __future__ import annotations

import numpy as np

from .common import Problem, ee_damping, secondary_blocks, weighted_least_squares


def solve(problem: Problem) -> np.ndarray:
    s = problem.settings
    n = problem.kin.P.shape[0]
    blocks = secondary_blocks(problem, problem.rate_ee, problem.rate_c)
    return weighted_least_squares(blocks, n, s.damping_min**2 + ee_damping(problem))

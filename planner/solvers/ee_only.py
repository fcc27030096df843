"""B0, end effector only: ``θ̇ = J_g^# ẋ*`` (plus the activated constraints, soft).

The base attitude is not a task: it drifts freely with the arm's reaction.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from .common import Problem, accumulate, ee_damping, solve_normal


@kernel
def solve(problem: Problem, s) -> np.ndarray:
    ee, c = problem.ee, problem.constraints
    n = problem.ff.P.shape[0]
    H = np.zeros((n, n))
    g = np.zeros(n)
    accumulate(H, g, ee.J, ee.rate, np.ones(ee.J.shape[0]))
    accumulate(H, g, c.J, c.rate, c.weight)
    return solve_normal(H, g, ee_damping(problem, s))

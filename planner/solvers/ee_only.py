"""B0, end effector only: ``θ̇ = J_g^# ẋ*`` (plus the activated constraints, soft).

The base attitude is not a task: it drifts freely with the arm's reaction.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from .common import Normal, Problem, accumulate, add_rows, ee_damping, solve_normal


@kernel
def prepare(problem: Problem, s) -> Normal:
    """The end-effector rows' normal equations."""
    ee = problem.ee
    n = problem.ff.P.shape[0]
    H = np.zeros((n, n))
    g = np.zeros(n)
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

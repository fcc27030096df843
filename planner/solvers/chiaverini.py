"""B2, singularity-robust task priority (Chiaverini 1997).

``θ̇ = J_b⁺ ω̃ + P J_g^# ẋ*``: the secondary is solved alone (damped) and projected,
without compensation. Robust to algorithmic singularities; no constraints.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from ..kernels.linalg import matvec, svd_thin
from .common import Problem, damped_apply, ee_damping, primary_damped


@kernel
def solve(problem: Problem, s) -> np.ndarray:
    ee = problem.ee
    dtheta_1 = primary_damped(problem, s)
    if ee.J.shape[0] == 0:
        return dtheta_1
    U, sigma, Vt = svd_thin(ee.J)
    dtheta_2 = damped_apply(U, sigma, Vt, ee.rate, ee_damping(problem, s))
    if not problem.attitude_enabled:
        return dtheta_2
    return dtheta_1 + matvec(problem.ff.P, dtheta_2)

"""B2, singularity-robust task priority (Chiaverini 1997).

``θ̇ = J_b⁺ ω̃ + P J_g^# ẋ*``: the secondary is solved alone (damped) and projected,
without compensation. Robust to algorithmic singularities; no constraints.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import thin_svd
from .common import Problem, damped_apply, primary_damped, variable_damping


def solve(problem: Problem) -> np.ndarray:
    kin, s = problem.kin, problem.settings
    dtheta_1 = primary_damped(problem)
    if problem.J_ee.shape[0] == 0:
        return dtheta_1
    U, sigma, Vt = thin_svd(problem.J_ee)
    lambda2 = s.damping_min**2 + variable_damping(
        float(sigma[-1]), s.damping_epsilon_ee, s.damping_max_ee
    )
    dtheta_2 = damped_apply(U, sigma, Vt, problem.rate_ee, lambda2)
    if not problem.attitude_enabled:
        return dtheta_2
    return dtheta_1 + kin.P @ dtheta_2

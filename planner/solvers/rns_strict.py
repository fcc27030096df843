"""B1, conventional strict reaction-null-space control (paper Eq. 6 form).

``θ̇ = J_b⁺ ω̃ + (J_g P)⁺ (ẋ* − J_g J_b⁺ ω̃)``: the end effector is solved exactly
inside the RNS. Where ``J_g P`` loses rank while ``J_b`` and ``J_g`` do not (an
algorithmic singularity) the undamped ``(J_g P)⁺`` blows up. No constraints.
"""

from __future__ import annotations

import numpy as np

from .common import Problem, pinv_apply


def solve(problem: Problem) -> np.ndarray:
    kin = problem.kin
    n = kin.P.shape[0]
    if problem.attitude_enabled:
        dtheta_1 = pinv_apply(problem.J_att, problem.rate_att)
        P = kin.P
    else:
        dtheta_1, P = np.zeros(n), np.eye(n)
    if problem.J_ee.shape[0] == 0:
        return dtheta_1
    residual = problem.rate_ee - problem.J_ee @ dtheta_1
    return dtheta_1 + pinv_apply(problem.J_ee @ P, residual)

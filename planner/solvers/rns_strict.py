"""B1, conventional strict reaction-null-space control (paper Eq. 6 form).

``θ̇ = J_b⁺ ω̃ + (J_g P)⁺ (ẋ* − J_g J_b⁺ ω̃)``: the end effector is solved exactly
inside the RNS. Where ``J_g P`` loses rank while ``J_b`` and ``J_g`` do not (an
algorithmic singularity) the undamped ``(J_g P)⁺`` blows up. No constraints.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from ..kernels.linalg import matmul, matvec, svd_thin
from .common import Problem, pinv_apply


@kernel
def solve(problem: Problem, s) -> np.ndarray:
    ff, ee = problem.ff, problem.ee
    n = ff.P.shape[0]
    P = ff.P
    dtheta_1 = np.zeros(n)
    if problem.attitude_enabled:
        dtheta_1 = pinv_apply(ff.J_b_U, ff.J_b_sigma, ff.J_b_Vt, problem.attitude.rate)
    else:
        P = np.eye(n)
    if ee.J.shape[0] == 0:
        return dtheta_1
    U, sigma, Vt = svd_thin(matmul(ee.J, P))
    return dtheta_1 + pinv_apply(U, sigma, Vt, ee.rate - matvec(ee.J, dtheta_1))

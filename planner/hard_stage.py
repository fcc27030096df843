"""Final stage: joint bounds never crossed, speed limits never exceeded. [ours]

Each joint gets an admissible speed interval for this step: within ``±v_max`` and, for
bounded joints, such that ``θ + dt θ̇`` stays in ``[θ_min, θ_max]``. A joint already
outside its (narrowed) range must move back in at no more than ``r = f·v_max``.

If the command leaves the box, offending joints are saturated and the remaining free
joints re-solved by the minimum-norm correction that keeps ``J_b θ̇`` unchanged
(saturation in the null space, in the spirit of SNS: Flacco, De Luca, Khatib 2012),
until the command fits. When fewer free joints remain than the attitude task needs,
the command is clipped and the attitude is no longer exact; that is reported.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .kernels import kernel
from .kernels.linalg import matvec, svd_thin, tmatvec

FEASIBILITY_TOL = 1e-12  # [rad/s] slack when comparing with the interval ends
ATTITUDE_TOL = 1e-9  # [rad/s] residual below which the attitude is "exact"
RANK_TOL = 1e-6  # relative σ_min of J_b on the free joints below which it is not re-solved


class SpeedBox(NamedTuple):
    low: np.ndarray  # (n,) [rad/s]
    high: np.ndarray  # (n,)


class HardStageResult(NamedTuple):
    dtheta: np.ndarray
    engaged: bool  # the command was changed
    attitude_exact: bool  # J_b θ̇ equals that of the solver's command


@kernel
def speed_box(theta, lower, upper, v_max, dt, return_fraction) -> SpeedBox:
    """Admissible joint speeds for one step of ``dt`` [s] (continuous joints: ±inf bounds)."""
    n = theta.shape[0]
    low = np.empty(n)
    high = np.empty(n)
    for i in range(n):
        r = return_fraction * v_max[i]
        to_low = (lower[i] - theta[i]) / dt
        to_high = (upper[i] - theta[i]) / dt
        lo = max(-v_max[i], to_low) if theta[i] >= lower[i] else min(to_low, r)
        hi = min(v_max[i], to_high) if theta[i] <= upper[i] else max(to_high, -r)
        if math.isnan(lo):  # inf − inf for continuous joints
            lo = -v_max[i]
        if math.isnan(hi):
            hi = v_max[i]
        low[i] = lo
        high[i] = max(hi, lo)
    return SpeedBox(low, high)


@kernel
def admissible(dtheta, theta, lower, upper, v_max, dt) -> bool:
    """Fast check: every joint inside its range, stays inside, and under its speed limit."""
    for i in range(theta.shape[0]):
        nxt = theta[i] + dt * dtheta[i]
        if min(theta[i], nxt) < lower[i] or max(theta[i], nxt) > upper[i]:
            return False
        if not abs(dtheta[i]) <= v_max[i]:
            return False
    return True


@kernel
def _clip(x, box: SpeedBox):
    return np.minimum(np.maximum(x, box.low), box.high)


@kernel
def enforce(dtheta, box: SpeedBox, J_b, keep: bool) -> HardStageResult:
    """Fit ``dtheta`` into ``box``, keeping ``J_b dtheta`` when ``keep`` and feasible."""
    n = dtheta.shape[0]
    tol = FEASIBILITY_TOL
    fits = True
    for i in range(n):
        if dtheta[i] < box.low[i] - tol or dtheta[i] > box.high[i] + tol:
            fits = False
    if fits:
        return HardStageResult(_clip(dtheta, box), False, True)
    if not keep:
        return HardStageResult(_clip(dtheta, box), True, False)
    omega = matvec(J_b, dtheta)
    x = dtheta.copy()
    free = np.ones(n, dtype=np.bool_)
    m = J_b.shape[0]
    for _ in range(n):
        moved = False
        for i in range(n):
            if x[i] < box.low[i] - tol:
                x[i] = box.low[i]
                free[i] = False
                moved = True
            elif x[i] > box.high[i] + tol:
                x[i] = box.high[i]
                free[i] = False
                moved = True
        if not moved:
            break
        idx = np.flatnonzero(free)
        if idx.shape[0] < m:
            return HardStageResult(_clip(x, box), True, False)
        J_free = np.ascontiguousarray(J_b[:, idx])
        U, sigma, Vt = svd_thin(J_free)
        if sigma[-1] < RANK_TOL * max(sigma[0], 1e-300):
            return HardStageResult(_clip(x, box), True, False)
        dx = tmatvec(Vt, tmatvec(U, omega - matvec(J_b, x)) / sigma)
        for c in range(idx.shape[0]):
            x[idx[c]] += dx[c]
    x_fit = _clip(x, box)
    e = matvec(J_b, x_fit) - omega
    return HardStageResult(x_fit, True, math.sqrt(np.sum(e * e)) < ATTITUDE_TOL)

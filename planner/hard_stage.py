"""Final stage: commands a real arm can follow. [ours]

Each joint gets an admissible speed interval for this step, the intersection of

- the speed limit ``±v_max``;
- the position bounds: ``θ + dt θ̇`` stays in ``[θ_min, θ_max]``, and the joint can
  still stop before the bound decelerating at ``a_max`` (braking distance);
- the acceleration limit: ``|θ̇ − θ̇_prev| ≤ a_max dt`` (when enabled).

A joint outside its (narrowed) range moves back in at no more than ``r = f·v_max``.
Where the acceleration limit and the position box do not meet (a range narrowed just
ahead of a moving joint) the acceleration limit wins: the joint brakes as hard as it
may, overshoots the new bound by at most its braking distance and comes back.

If the command leaves the box, joints are saturated one at a time, the worst first,
and the remaining free joints re-solved (saturation in the null space, SNS: Flacco,
De Luca, Khatib 2012): the correction keeps ``J_b θ̇`` exactly (the primary) and,
within that, restores the end-effector rate as far as the free joints allow. When
fewer free joints remain than the attitude task needs, the command is clipped and the
attitude is no longer exact; that is reported.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .kernels import kernel
from .kernels.linalg import cholesky_solve, matmul, matvec, svd_thin, tmatvec

FEASIBILITY_TOL = 1e-12  # [rad/s] slack when comparing with the interval ends
ATTITUDE_TOL = 1e-9  # [rad/s] residual below which the attitude is "exact"
RANK_TOL = 1e-6  # relative σ_min of J_b on the free joints below which it is not re-solved
BRAKING_MARGIN = 0.98  # the braking distance assumes this fraction of a_max (round-off)
EE_DAMPING = 0.02  # λ of the end-effector restoration inside the hard stage


class SpeedBox(NamedTuple):
    low: np.ndarray  # (n,) [rad/s]
    high: np.ndarray  # (n,)


class HardStageResult(NamedTuple):
    dtheta: np.ndarray
    engaged: bool  # the command was changed
    attitude_exact: bool  # J_b θ̇ equals that of the solver's command


@kernel
def braking_speed(distance: float, a_max: float, dt: float) -> float:
    """Largest speed toward a bound ``distance`` away from which the joint still stops in
    time, slowing by ``a dt`` per step: ``v = √(2 a d) − a dt/2``.

    Braking from ``v`` covers ``dt (v + (v − a dt) + …)``, at most
    ``v²/2a + v dt/2 + a dt²/8``; that equals ``d`` at this ``v``, and the bound is
    recursively feasible (one step at ``v − a dt`` leaves exactly the distance the next
    bound needs). ``a`` is ``BRAKING_MARGIN · a_max``, for round-off.
    """
    if distance <= 0.0:
        return 0.0
    a = BRAKING_MARGIN * a_max
    return max(0.0, math.sqrt(2.0 * a * distance) - 0.5 * a * dt)


@kernel
def speed_box(theta, lower, upper, v_max, a_max, dtheta_prev, dt, s) -> SpeedBox:
    """Admissible joint speeds for one step of ``dt`` [s] (continuous joints: ±inf bounds).

    ``s.hard_stage``: speed and position bounds; ``s.acceleration_limits_enabled``: the
    acceleration limit around ``dtheta_prev``.
    """
    n = theta.shape[0]
    low = np.empty(n)
    high = np.empty(n)
    for i in range(n):
        lo, hi = -math.inf, math.inf
        if s.hard_stage:
            r = s.return_speed_fraction * v_max[i]
            to_low = (lower[i] - theta[i]) / dt
            to_high = (upper[i] - theta[i]) / dt
            if theta[i] >= lower[i]:
                lo = max(-v_max[i], to_low)
                if s.acceleration_limits_enabled and math.isfinite(lower[i]):
                    lo = max(lo, -braking_speed(theta[i] - lower[i], a_max[i], dt))
            else:
                lo = min(to_low, r)
            if theta[i] <= upper[i]:
                hi = min(v_max[i], to_high)
                if s.acceleration_limits_enabled and math.isfinite(upper[i]):
                    hi = min(hi, braking_speed(upper[i] - theta[i], a_max[i], dt))
            else:
                hi = max(to_high, -r)
            if math.isnan(lo):  # inf − inf for continuous joints
                lo = -v_max[i]
            if math.isnan(hi):
                hi = v_max[i]
            hi = max(hi, lo)
        if s.acceleration_limits_enabled:
            step = a_max[i] * dt
            a_lo, a_hi = dtheta_prev[i] - step, dtheta_prev[i] + step
            if a_lo > hi:  # the bounds ask for more than the motor can: brake at a_max
                lo = hi = a_lo
            elif a_hi < lo:
                lo = hi = a_hi
            else:
                lo, hi = max(lo, a_lo), min(hi, a_hi)
        low[i] = lo
        high[i] = hi
    return SpeedBox(low, high)


@kernel
def fits(dtheta, box: SpeedBox) -> bool:
    for i in range(dtheta.shape[0]):
        if not (box.low[i] - FEASIBILITY_TOL <= dtheta[i] <= box.high[i] + FEASIBILITY_TOL):
            return False
    return True


@kernel
def _clip(x, box: SpeedBox):
    return np.minimum(np.maximum(x, box.low), box.high)


@kernel
def _columns(J, idx):
    out = np.empty((J.shape[0], idx.shape[0]))
    for r in range(J.shape[0]):  # element by element: a column view costs two refcounts
        for c in range(idx.shape[0]):
            out[r, c] = J[r, idx[c]]
    return out


@kernel
def _damped_solve(M, r, lambda2):
    """``Mᵀ (M Mᵀ + λ² I)⁻¹ r`` (``λ > 0``: the matrix is positive definite; Cholesky)."""
    G = matmul(M, np.ascontiguousarray(M.T))
    for k in range(G.shape[0]):
        G[k, k] += lambda2
    y, ok = cholesky_solve(G, r)
    if not ok:  # NaN in M: no restoration
        return np.zeros(M.shape[1])
    return tmatvec(M, y)


@kernel
def _restore(J_b, J_ee, x, omega, xdot, free):
    """``Δ`` on the free joints: ``J_b Δ = ω − J_b x`` exactly, and within that the
    damped least squares of ``J_ee Δ ≈ ẋ − J_ee x``. Returns ``(Δ, ok)``."""
    idx = np.flatnonzero(free)
    f = idx.shape[0]
    A = _columns(J_b, idx)
    U, sigma, Vt = svd_thin(A)
    if f < A.shape[0] or sigma[-1] < RANK_TOL * max(sigma[0], 1e-300):
        return np.zeros(f), idx, False
    r_b = omega - matvec(J_b, x)
    delta = tmatvec(Vt, tmatvec(U, r_b) / sigma)  # A⁺ r_b
    if J_ee.shape[0] > 0 and f > A.shape[0]:
        N = np.eye(f) - matmul(np.ascontiguousarray(Vt.T), Vt)
        B = _columns(J_ee, idx)
        BN = matmul(B, N)
        r_e = xdot - matvec(J_ee, x) - matvec(B, delta)
        delta += matvec(N, _damped_solve(BN, r_e, EE_DAMPING * EE_DAMPING))
    return delta, idx, True


@kernel
def enforce(dtheta, box: SpeedBox, J_b, J_ee, keep: bool) -> HardStageResult:
    """Fit ``dtheta`` into ``box``; when ``keep``, keep ``J_b dtheta`` (and restore the
    end-effector rate ``J_ee dtheta`` as far as the free joints allow)."""
    n = dtheta.shape[0]
    if fits(dtheta, box):
        return HardStageResult(_clip(dtheta, box), False, True)
    if not keep:
        return HardStageResult(_clip(dtheta, box), True, False)
    omega = matvec(J_b, dtheta)
    xdot = matvec(J_ee, dtheta)
    x = dtheta.copy()
    free = np.ones(n, dtype=np.bool_)
    for _ in range(n):
        worst, excess = -1, FEASIBILITY_TOL
        for i in range(n):
            e = max(box.low[i] - x[i], x[i] - box.high[i])
            if free[i] and e > excess:
                worst, excess = i, e
        if worst < 0:
            break
        x[worst] = min(max(x[worst], box.low[worst]), box.high[worst])
        free[worst] = False
        delta, idx, ok = _restore(J_b, J_ee, x, omega, xdot, free)
        if not ok:
            return HardStageResult(_clip(x, box), True, False)
        for c in range(idx.shape[0]):
            x[idx[c]] += delta[c]
    x_fit = _clip(x, box)
    e = matvec(J_b, x_fit) - omega
    return HardStageResult(x_fit, True, math.sqrt(np.sum(e * e)) < ATTITUDE_TOL)

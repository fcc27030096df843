"""Final stage: joint bounds never crossed, speed limits never exceeded (method §9).

Each joint gets an admissible speed interval for this step: within ``±v_max`` and, for
bounded joints, such that ``θ + dt θ̇`` stays in ``[θ_min, θ_max]``. A joint already
outside its (narrowed) range must move back in at no more than ``r = f·v_max``.

If the command leaves the box, offending joints are saturated and the remaining free
joints re-solved by the minimum-norm correction that keeps ``J_b θ̇`` unchanged
(saturation in the null space, in the spirit of SNS), until the command fits. When
fewer free joints remain than the attitude task needs, the command is clipped and the
attitude is no longer exact; that is reported. [ours]
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .kinematics import thin_svd

FEASIBILITY_TOL = 1e-12  # [rad/s] slack when comparing with the interval ends
ATTITUDE_TOL = 1e-9  # [rad/s] residual below which the attitude is "exact"


class SpeedBox(NamedTuple):
    low: np.ndarray  # (n,) [rad/s]
    high: np.ndarray  # (n,)


class HardStageResult(NamedTuple):
    dtheta: np.ndarray
    engaged: bool  # the command was changed
    attitude_exact: bool  # J_b θ̇ equals that of the solver's command


def admissible(
    dtheta: np.ndarray,
    theta: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    v_max: np.ndarray,
    dt: float,
) -> bool:
    """Fast check: every joint inside its range, stays inside, and under its speed limit."""
    theta_next = theta + dt * dtheta
    inside = np.minimum(theta, theta_next) >= lower
    inside &= np.maximum(theta, theta_next) <= upper
    inside &= np.abs(dtheta) <= v_max
    return bool(inside.all())


def speed_box(
    theta: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    v_max: np.ndarray,
    dt: float,
    return_fraction: float,
) -> SpeedBox:
    """Admissible joint speeds for one step of ``dt`` [s] (continuous joints: ±inf bounds)."""
    r = return_fraction * v_max
    with np.errstate(invalid="ignore"):  # inf − inf for continuous joints
        to_low = (lower - theta) / dt
        to_high = (upper - theta) / dt
    low = np.where(theta >= lower, np.maximum(-v_max, to_low), np.minimum(to_low, r))
    high = np.where(theta <= upper, np.minimum(v_max, to_high), np.maximum(to_high, -r))
    low = np.where(np.isnan(low), -v_max, low)
    high = np.where(np.isnan(high), v_max, high)
    return SpeedBox(low, np.maximum(high, low))


def enforce(
    dtheta: np.ndarray, box: SpeedBox, J_b: np.ndarray | None, rank_tol: float = 1e-6
) -> HardStageResult:
    """Fit ``dtheta`` into ``box``, keeping ``J_b dtheta`` when ``J_b`` is given and feasible."""
    low, high = box
    tol = FEASIBILITY_TOL
    if np.all(dtheta >= low - tol) and np.all(dtheta <= high + tol):
        return HardStageResult(np.clip(dtheta, low, high), False, True)
    if J_b is None:
        return HardStageResult(np.clip(dtheta, low, high), True, False)
    omega = J_b @ dtheta
    x = dtheta.copy()
    free = np.ones(dtheta.shape[0], dtype=bool)
    for _ in range(dtheta.shape[0]):
        below, above = x < low - tol, x > high + tol
        if not (below.any() or above.any()):
            break
        x = np.where(below, low, np.where(above, high, x))
        free &= ~(below | above)
        if free.sum() < J_b.shape[0]:
            return HardStageResult(np.clip(x, low, high), True, False)
        U, sigma, Vt = thin_svd(J_b[:, free])
        if sigma[-1] < rank_tol * max(float(sigma[0]), 1e-300):
            return HardStageResult(np.clip(x, low, high), True, False)
        residual = omega - J_b @ x
        x[free] += Vt.T @ ((U.T @ residual) / sigma)
    x_fit = np.clip(x, low, high)
    exact = bool(np.linalg.norm(J_b @ x_fit - omega) < ATTITUDE_TOL)
    return HardStageResult(x_fit, True, exact)

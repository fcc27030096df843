"""What every solver gets, and the damped inverses they share (method §8)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

from ..kinematics import FreeFloatingKinematics, singular_values, thin_svd
from ..types import PlannerSettings


class Problem(NamedTuple):
    """One step's tasks as rows ``J θ̇ ≈ rate`` (drift already on the right side)."""

    kin: FreeFloatingKinematics
    settings: PlannerSettings
    J_att: np.ndarray  # (3, n) attitude Jacobian J_b
    rate_att: np.ndarray  # (3,) ω̃ − ω0 [rad/s]
    attitude_enabled: bool
    J_ee: np.ndarray  # (m, n) end-effector rows (m = 3 or 6; 0 when disabled)
    rate_ee: np.ndarray  # (m,)
    J_c: np.ndarray  # (k, n) active constraint rows
    rate_c: np.ndarray  # (k,)
    weight_c: np.ndarray  # (k,) w_c h_i of each active row


def variable_damping(sigma_min: float, epsilon: float, lambda_max: float) -> float:
    """``λ² = (1 − (σ_min/ε)²) λ_max²`` below ``ε``, else 0 (method §8)."""
    if sigma_min >= epsilon:
        return 0.0
    return (1.0 - (sigma_min / epsilon) ** 2) * lambda_max**2


def damped_apply(
    U: np.ndarray, sigma: np.ndarray, Vt: np.ndarray, rhs: np.ndarray, lambda2: float
) -> np.ndarray:
    """``J^# rhs`` with ``J^# = V diag(σ / (σ² + λ²)) Uᵀ`` (pure pseudo-inverse at λ = 0)."""
    if lambda2 > 0.0:
        inv = sigma / (sigma * sigma + lambda2)
    elif float(sigma[-1]) > 0.0:
        inv = 1.0 / sigma
    else:  # exactly singular and undamped: drop the zero directions
        inv = np.divide(1.0, sigma, out=np.zeros_like(sigma), where=sigma > 0.0)
    return Vt.T @ (inv * (U.T @ rhs))


def pinv_apply(J: np.ndarray, rhs: np.ndarray, rcond: float = 1e-12) -> np.ndarray:
    """Moore–Penrose ``J⁺ rhs``, undamped (for the baselines that use it)."""
    if J.shape[0] == 0:
        return np.zeros(J.shape[1])
    U, sigma, Vt = thin_svd(J)
    keep = sigma > rcond * max(float(sigma[0]), 1e-300)
    inv = np.where(keep, 1.0 / np.where(keep, sigma, 1.0), 0.0)
    return Vt.T @ (inv * (U.T @ rhs))


def primary_damped(problem: Problem) -> np.ndarray:
    """``θ̇_1 = J_b^# (ω̃ − ω0)`` using the SVD computed with the kinematics."""
    kin, s = problem.kin, problem.settings
    if not problem.attitude_enabled:
        return np.zeros(problem.J_att.shape[1])
    sigma = kin.J_b_sigma
    lambda2 = variable_damping(float(sigma[-1]), s.damping_epsilon, s.damping_max)
    return damped_apply(kin.J_b_U, sigma, kin.J_b_Vt, problem.rate_att, lambda2)


def ee_damping(problem: Problem) -> float:
    """λ² for the end-effector rows, from their smallest singular value."""
    s = problem.settings
    if problem.J_ee.shape[0] == 0:
        return 0.0
    sigma = singular_values(problem.J_ee)
    return variable_damping(float(sigma[-1]), s.damping_epsilon_ee, s.damping_max_ee)


def solve_spd(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``H⁻¹ g`` for symmetric positive definite ``H`` (LAPACK ``dposv``)."""
    _, x, info = lapack.dposv(H, g)
    if info != 0:
        raise np.linalg.LinAlgError(f"normal equations not positive definite (info={info})")
    return x


def weighted_least_squares(
    blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray | float]],
    n: int,
    lambda2: float,
    H_extra: np.ndarray | None = None,
) -> np.ndarray:
    """``argmin Σ w ‖J θ̇ − r‖² + λ² ‖θ̇‖² + θ̇ᵀ H_extra θ̇`` over blocks ``(J, r, w)``.

    ``w`` is a scalar or one weight per row; ``H_extra`` a PSD (n, n) quadratic penalty.
    """
    H = np.zeros((n, n)) if H_extra is None else H_extra.copy()
    g = np.zeros(n)
    for J, r, w in blocks:
        if J.shape[0] == 0:
            continue
        Jw = J * w if np.isscalar(w) else J * np.asarray(w)[:, None]
        H += Jw.T @ J
        g += Jw.T @ r
    H.flat[:: n + 1] += lambda2
    return solve_spd(H, g)


def secondary_blocks(
    problem: Problem, rate_ee: np.ndarray, rate_c: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray | float]]:
    """End-effector and activated-constraint blocks of the non-strict least squares."""
    return [(problem.J_ee, rate_ee, 1.0), (problem.J_c, rate_c, problem.weight_c)]

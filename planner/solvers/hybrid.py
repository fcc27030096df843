"""The paper's hybrid task-priority law (method §6) — the default solver.

1. Primary, strict: ``θ̇_1 = J_b^# ω̃``.
2. Secondary, non-strict least squares over the end effector and the activated
   constraints, with compensated commands ``ẋ' = ẋ − J θ̇_1``::

       θ̇_2 = argmin ‖J_g θ̇ − ẋ*'‖² + Σ_i h_i w_c ‖J_ci θ̇ − ẋ_ci'‖² + λ² ‖θ̇‖²

3. ``θ̇ = θ̇_1 + P θ̇_2``.

Since ``J_b P = 0`` the attitude rate is ``J_b θ̇_1`` whatever ``θ̇_2`` and the ``h_i``;
no ``J_g P`` is ever inverted, so there is no algorithmic singularity.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import singular_values
from .common import Problem, ee_damping, primary_damped, secondary_blocks, weighted_least_squares


def _hybrid(problem: Problem, compensate: bool) -> np.ndarray:
    kin, s = problem.kin, problem.settings
    dtheta_1 = primary_damped(problem)
    rate_ee, rate_c = problem.rate_ee, problem.rate_c
    if compensate:  # "null-space task compensation in the joint space" [ours: form]
        rate_ee = rate_ee - problem.J_ee @ dtheta_1
        rate_c = rate_c - problem.J_c @ dtheta_1
    lambda2 = s.damping_min**2 + ee_damping(problem)
    n = kin.P.shape[0]
    mu = reaction_penalty(problem)
    # μ ‖(I − P) θ̇‖² = μ θ̇ᵀ (I − P) θ̇, since I − P is a symmetric projector.
    penalty = mu * kin.P_perp if mu > 0.0 else None
    blocks = secondary_blocks(problem, rate_ee, rate_c)
    dtheta_2 = weighted_least_squares(blocks, n, lambda2, penalty)
    if not problem.attitude_enabled:
        return dtheta_2
    return dtheta_1 + kin.P @ dtheta_2


def reaction_penalty(problem: Problem) -> float:
    """``μ_eff = μ · min(1, σ_k(J_g P) / ε_AS)²`` [ours].

    ``μ ‖(I − P) θ̇‖²`` steers the secondary's joint-space solution toward motions that
    survive the projection (much faster tracking), but as ``μ → ∞`` it would become
    ``(J_g P)⁺`` and bring the algorithmic singularity back. Fading ``μ`` with the
    RNS-restricted task's smallest relevant singular value (inspected, never inverted)
    returns to the plain law of method §6 near an algorithmic singularity.
    """
    s = problem.settings
    m = problem.J_ee.shape[0]
    n = problem.J_ee.shape[1]
    k = min(m, n - problem.J_att.shape[0])
    if s.reaction_penalty <= 0.0 or not problem.attitude_enabled or k <= 0:
        return 0.0
    sigma_k = float(singular_values(problem.J_ee @ problem.kin.P)[k - 1])
    return s.reaction_penalty * min(1.0, sigma_k / s.as_epsilon) ** 2


def solve(problem: Problem) -> np.ndarray:
    """Hybrid law with null-space task compensation."""
    return _hybrid(problem, compensate=True)


def solve_uncompensated(problem: Problem) -> np.ndarray:
    """Hybrid law without compensation: the secondary ignores what θ̇_1 already does."""
    return _hybrid(problem, compensate=False)

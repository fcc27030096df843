"""The paper's hybrid task-priority law — the default solver.

1. Primary, strict: ``θ̇_1 = J_b^# ω̃`` [paper].
2. Secondary, non-strict least squares over the end effector and the activated
   constraints [paper], with compensated commands ``ẋ' = ẋ − J θ̇_1`` [ours: the
   paper's compensation formula is not available]::

       θ̇_2 = argmin ‖J_g θ̇ − ẋ*'‖² + Σ_i h_i w_c ‖J_ci θ̇ − ẋ_ci'‖²
                    + μ ‖(I − P) θ̇‖² + λ² ‖θ̇‖²

   ``μ`` (the reaction penalty) and the damping ``λ`` are ours, see
   :func:`secondary_weights`; so is one refinement step that takes the constant floor
   ``λ_min`` back out of the solution, see :func:`refine_floor`.
3. ``θ̇ = θ̇_1 + P θ̇_2`` [paper].

Since ``J_b P = 0`` the attitude rate is ``J_b θ̇_1`` whatever ``θ̇_2`` and the ``h_i``;
no ``J_g P`` is ever inverted, so there is no algorithmic singularity.

In code: :func:`prepare` (θ̇_1 and the end-effector part of the normal equations, once
per step), :func:`finish` (the constraint rows added, solved, projected; the step
calls it again when joint-speed rows join).
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel
from ..kernels.linalg import cholesky_factor, cholesky_substitute, matvec
from .common import (
    Normal,
    Problem,
    accumulate,
    add_rows,
    ee_damping,
    primary_damped,
    variable_damping,
)


@kernel
def secondary_weights(problem: Problem, s) -> tuple[float, float]:
    """``(μ, λ²)`` of the secondary least squares [ours].

    ``μ ‖(I − P) θ̇‖²`` steers the joint-space solution toward motions that survive the
    projection: without it ``P`` removes most of a least-squares solution that leans
    on the shoulder, and tracking crawls. As ``μ`` grows the secondary tends to the
    reaction-null-space-restricted least squares, ``(J_g P)^#`` — which would bring
    the algorithmic singularity back if it were inverted plainly; so the damping
    grows as ``σ_k(J_g P)`` (k = min(m, n − 3), inspected, never inverted) falls below
    ``as_epsilon``: ``λ² = λ_min² + λ²_ee(σ_min(J_g)) + λ²_AS(σ_k(J_g P))``, each variable
    damping of the Nakamura form. The gain of the secondary is then bounded by
    ``1/(2λ)`` near an algorithmic singularity, and is the plain inverse far from it.
    """
    J = problem.ee.J
    m, n = J.shape
    lambda2 = ee_damping(problem, s)
    k = min(m, n - 3)
    if not problem.attitude_enabled or k <= 0:
        return 0.0, lambda2
    lambda2 += variable_damping(problem.sigma_ee_p, s.as_epsilon, s.as_damping_max)
    return s.reaction_penalty, lambda2


@kernel
def refine_floor(L, x, floor):
    """``x + M⁻¹ (λ_min² x)``, ``M = L Lᵗ``: one refinement step of ``M x = g`` toward
    ``M − λ_min² I`` [ours].

    ``M = H + λ² I`` with ``λ² = λ_min² + λ²_var``; the floor ``λ_min`` only keeps ``M``
    positive definite where ``H`` is rank deficient (the self-motion that no row sees),
    yet it biases every direction by ``λ_min²/(e + λ²)`` (``e`` an eigenvalue of ``H``):
    a lag of the tracking behind the undamped laws. The step cuts that bias to its square
    and leaves the variable damping (near a singularity) as it is. ``x`` has no
    component along ``H``'s null space (``g`` has none), nor has the correction; the
    gain along an eigenvector grows at most from ``1/(e + λ²)`` to ``2/(e + λ²)``, so the
    secondary's gain stays bounded by ``1/λ`` (not ``1/(2λ)``). A failed solve (``x``
    not finite) is returned as it is.
    """
    if not floor > 0.0:
        return x
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return x
    return x + cholesky_substitute(L, floor * x)


@kernel
def prepare(problem: Problem, s, compensate: bool) -> Normal:
    """The primary ``θ̇_1`` and the secondary's task part: ``H = μ (I − P) + J_gᵗ J_g``,
    ``g = J_gᵗ ẋ*'`` (compensated: ``ẋ*' = ẋ* − J_g θ̇_1``), ``λ²``."""
    ff, ee = problem.ff, problem.ee
    n = ff.P.shape[0]
    dtheta_1 = primary_damped(problem, s)
    rate_ee = ee.rate
    if compensate:  # "null-space task compensation in the joint space"
        rate_ee = rate_ee - matvec(ee.J, dtheta_1)
    mu, lambda2 = secondary_weights(problem, s)
    # μ ‖(I − P) θ̇‖² = μ θ̇ᵀ (I − P) θ̇, since I − P is a symmetric projector.
    H = mu * ff.P_perp if mu > 0.0 else np.zeros((n, n))
    g = np.zeros(n)
    accumulate(H, g, ee.J, rate_ee, np.ones(ee.J.shape[0]))
    return Normal(dtheta_1, H, g, lambda2)


@kernel
def finish(problem: Problem, normal: Normal, s, compensate: bool) -> np.ndarray:
    """``θ̇ = θ̇_1 + P θ̇_2`` with the constraint rows of ``problem`` added to ``normal``."""
    c = problem.constraints
    rate_c = c.rate
    if compensate:
        rate_c = rate_c - matvec(c.J, normal.dtheta_1)
    M, g = add_rows(normal, c.J, rate_c, c.weight)
    for a in range(M.shape[0]):
        M[a, a] += normal.lambda2
    L, ok = cholesky_factor(M)
    dtheta_2 = cholesky_substitute(L, g) if ok else np.full(g.shape[0], np.nan)
    dtheta_2 = refine_floor(L, dtheta_2, s.damping_min**2)
    if not problem.attitude_enabled:
        return dtheta_2
    return normal.dtheta_1 + matvec(problem.ff.P, dtheta_2)


@kernel
def solve(problem: Problem, s) -> np.ndarray:
    """Hybrid law with null-space task compensation."""
    return finish(problem, prepare(problem, s, True), s, True)


@kernel
def solve_uncompensated(problem: Problem, s) -> np.ndarray:
    """Hybrid law without compensation: the secondary ignores what θ̇_1 already does."""
    return finish(problem, prepare(problem, s, False), s, False)

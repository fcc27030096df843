"""What every solver gets, and the damped inverses they share (README, "The planner").

A :class:`Problem` holds one step's rows; every solver maps it to ``θ̇``. Damping by
the smallest singular value: ``λ² = (1 − (σ_min/ε)²) λ_max²`` when ``σ_min < ε``,
else 0 (Nakamura; Chiaverini 1997).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..constraints.rows import ConstraintRows
from ..kernels import kernel
from ..kernels.linalg import (
    cholesky_solve,
    eigenvalues_exceed,
    matmul,
    scaled_gram,
    singular_values,
    symmetric_eigenvalues,
    tmatvec,
)
from ..kinematics import FreeFloating
from ..tasks.task import TaskRows

PINV_RCOND = 1e-12  # relative singular value below which a pseudo-inverse drops a direction


class Problem(NamedTuple):
    """One step's tasks and constraints as rows ``J θ̇ ≈ rate`` (drift on the right)."""

    ff: FreeFloating
    attitude: TaskRows  # J_b rows, ω̃ − ω0
    ee: TaskRows  # end-effector rows (0, 3 or 6)
    constraints: ConstraintRows  # active constraint rows and their weights w_c h
    attitude_enabled: bool  # the law holds the attitude (ee-only never does)
    # what the variable dampings read of two spectra (:func:`damping_sigma`):
    sigma_ee: float  # min(σ_min(J_g), ε_ee), J_g the ee rows (no rows: ε_ee)
    sigma_ee_p: float  # min(σ_k(J_g P), ε_AS), k = min(m, n − 3) (k ≤ 0: ε_AS)


class Normal(NamedTuple):
    """A least-squares law's normal equations for its task rows, built once per step
    (``prepare``); each solve adds that solve's constraint rows to a copy (``finish``)."""

    dtheta_1: np.ndarray  # (n,) the primary's command the rows are compensated for (or empty)
    H: np.ndarray  # (n, n) Σ Jᵗ W J over the task rows (and a law's own terms)
    g: np.ndarray  # (n,) Σ Jᵗ W rate
    lambda2: float  # the damping λ² the solve adds


@kernel
def no_normal() -> Normal:
    """The :class:`Normal` of a law without constraint rows (it solves in ``finish``)."""
    return Normal(np.zeros(0), np.zeros((0, 0)), np.zeros(0), 0.0)


@kernel
def add_rows(normal: Normal, J, rate, weight) -> tuple[np.ndarray, np.ndarray]:
    """Copies of ``normal``'s ``H`` and ``g`` with the rows ``J θ̇ ≈ rate`` (weights) added
    (:func:`accumulate`: the sums run in the order the rows would have been stacked)."""
    H, g = normal.H.copy(), normal.g.copy()
    accumulate(H, g, J, rate, weight)
    return H, g


@kernel
def plain_normal(problem: Problem, s, attitude_rows: bool) -> Normal:
    """The task rows' normal equations of a law without priority: the end effector's,
    after the attitude's when ``attitude_rows``; damped by :func:`ee_damping`."""
    att, ee = problem.attitude, problem.ee
    n = problem.ff.P.shape[0]
    H = np.zeros((n, n))
    g = np.zeros(n)
    if attitude_rows:
        accumulate(H, g, att.J, att.rate, np.ones(att.J.shape[0]))
    accumulate(H, g, ee.J, ee.rate, np.ones(ee.J.shape[0]))
    return Normal(np.zeros(0), H, g, ee_damping(problem, s))


@kernel
def solve_plain(problem: Problem, normal: Normal) -> np.ndarray:
    """θ̇ of :func:`plain_normal`'s least squares with ``problem``'s constraint rows."""
    c = problem.constraints
    H, g = add_rows(normal, c.J, c.rate, c.weight)
    return solve_normal(H, g, normal.lambda2)


@kernel
def damping_sigma(A, k, epsilon, P_perp) -> float:
    """``min(σ_k(A), ε)`` (σ descending, k from 1): all that a variable damping with
    threshold ``ε`` reads of ``A``'s spectrum.

    The spectrum is computed only when needed: when the Gram matrix ``G`` of ``A / s``
    (``s = max |a_ij|``) less ``(ε/s)² I`` has a Cholesky factor, σ_k ≥ ε
    (:func:`.linalg.eigenvalues_exceed`). That shows every σ at least ε, so for
    ``k < min(m, n)`` — ``A = J_g P``, whose rank is that of ``P`` — the Gram matrix is
    taken in joint space with ``P_perp`` added: ``Bᵗ B + (I − P)`` has the squared
    singular values of ``B = A / s`` on the range of ``P`` and 1 on its complement, so
    the test reads the σ's inside the reaction null space only (all of them, hence
    σ_k's own when ``P`` has rank k, and conservatively otherwise).
    """
    m, n = A.shape
    G, scale = scaled_gram(A)
    if scale == 0.0:
        return 0.0
    floor = (epsilon / scale) ** 2
    if k == min(m, n):
        if eigenvalues_exceed(G, floor):
            return epsilon
    else:
        B = A / scale
        if eigenvalues_exceed(P_perp + matmul(np.ascontiguousarray(B.T), B), floor):
            return epsilon
    sigma_k = math.sqrt(max(symmetric_eigenvalues(G)[k - 1], 0.0)) * scale
    return epsilon if sigma_k >= epsilon else sigma_k  # NaN stays NaN


@kernel
def make_problem(ff, attitude, ee, constraints, attitude_enabled, s) -> Problem:
    """A :class:`Problem`, with what the dampings read of the spectra computed once per
    step (:func:`damping_sigma`)."""
    m, n = ee.J.shape
    sigma_ee, sigma_ee_p = s.damping_epsilon_ee, s.as_epsilon
    if m > 0:
        sigma_ee = damping_sigma(ee.J, min(m, n), s.damping_epsilon_ee, ff.P_perp)
    k = min(m, n - 3)
    if k > 0:
        sigma_ee_p = damping_sigma(matmul(ee.J, ff.P), k, s.as_epsilon, ff.P_perp)
    return Problem(ff, attitude, ee, constraints, attitude_enabled, sigma_ee, sigma_ee_p)


@kernel
def with_rows(problem: Problem, constraints: ConstraintRows) -> Problem:
    """The same step's problem with other constraint rows (the spectra are kept)."""
    return Problem(
        problem.ff, problem.attitude, problem.ee, constraints, problem.attitude_enabled,
        problem.sigma_ee, problem.sigma_ee_p,
    )  # fmt: skip


@kernel
def variable_damping(sigma_min: float, epsilon: float, lambda_max: float) -> float:
    """``λ² = (1 − (σ_min/ε)²) λ_max²`` below ``ε``, else 0."""
    if sigma_min >= epsilon:
        return 0.0
    return (1.0 - (sigma_min / epsilon) ** 2) * lambda_max**2


@kernel
def damped_apply(U, sigma, Vt, rhs, lambda2):
    """``J^# rhs`` with ``J^# = V diag(σ / (σ² + λ²)) Uᵀ`` (pure pseudo-inverse at λ = 0,
    zero directions dropped)."""
    y = tmatvec(U, rhs)
    for i in range(sigma.shape[0]):
        if lambda2 > 0.0:
            y[i] *= sigma[i] / (sigma[i] * sigma[i] + lambda2)
        elif sigma[i] > 0.0:
            y[i] /= sigma[i]
        else:
            y[i] = 0.0
    return tmatvec(Vt, y)


@kernel
def pinv_apply(U, sigma, Vt, rhs):
    """Moore–Penrose ``J⁺ rhs`` from ``J``'s SVD, σ ≤ rcond·σ_max dropped (undamped)."""
    y = tmatvec(U, rhs)
    cut = PINV_RCOND * max(sigma[0], 1e-300)
    for i in range(sigma.shape[0]):
        y[i] = y[i] / sigma[i] if sigma[i] > cut else 0.0
    return tmatvec(Vt, y)


@kernel
def primary_damped(problem: Problem, s) -> np.ndarray:
    """``θ̇_1 = J_b^# (ω̃ − ω0)`` with variable damping (zero when the attitude is off)."""
    ff = problem.ff
    n = ff.P.shape[0]
    if not problem.attitude_enabled:
        return np.zeros(n)
    sigma = ff.J_b_sigma
    lambda2 = variable_damping(sigma[-1], s.damping_epsilon, s.damping_max)
    return damped_apply(ff.J_b_U, sigma, ff.J_b_Vt, problem.attitude.rate, lambda2)


@kernel
def ee_damping(problem: Problem, s) -> float:
    """λ² of the secondary least squares: the floor plus the ee rows' variable damping."""
    return s.damping_min**2 + variable_damping(
        problem.sigma_ee, s.damping_epsilon_ee, s.damping_max_ee
    )


@kernel
def accumulate(H, g, J, r, w) -> None:
    """``H += Jᵗ W J``, ``g += Jᵗ W r`` with row weights ``w``."""
    n = H.shape[0]
    for i in range(J.shape[0]):
        for a in range(n):
            ja = w[i] * J[i, a]
            g[a] += ja * r[i]
            for b in range(n):
                H[a, b] += ja * J[i, b]


@kernel
def solve_normal(H, g, lambda2):
    """``(H + λ² I)⁻¹ g`` by Cholesky (NaN when not positive definite: the step reports it);
    ``H`` is left as ``H + λ² I``."""
    n = H.shape[0]
    for a in range(n):
        H[a, a] += lambda2
    x, ok = cholesky_solve(H, g)
    return x if ok else np.full(n, np.nan)


@kernel
def singular_values_of_product(A, B) -> np.ndarray:
    """Singular values of ``A B``."""
    return singular_values(matmul(A, B))

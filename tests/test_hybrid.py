"""The hybrid law's floor refinement (planner/solvers/hybrid.py): what it removes, what
it keeps."""

from __future__ import annotations

import numpy as np
import pytest

from space_teleop.planner.solvers.common import damping_sigma
from space_teleop.planner.solvers.hybrid import refine_floor

N = 7
FLOOR = 0.002**2  # the default damping_min², PlannerSettings


def _normal_equations(rng: np.random.Generator, rank: int, lambda2_var: float):
    """``H = Jᵀ J`` of a random rank-``rank`` J with well-spread singular values; its
    eigen-decomposition; ``g = Jᵀ r`` (in H's range, as in the law)."""
    J = rng.standard_normal((rank, N)) * np.geomspace(1.0, 0.03, rank)[:, None]
    H = J.T @ J
    g = J.T @ rng.standard_normal(rank)
    e, V = np.linalg.eigh(H)
    return H, g, e, V


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("lambda2_var", [0.0, 1e-4, 2.5e-3])
def test_refinement_squares_the_floor_bias(seed: int, lambda2_var: float) -> None:
    """Along every eigenvector of H with eigenvalue e the plain solve is biased by
    f/(a + f) relative to the floor-free one (a = e + λ²_var, f = λ_min²); after the step
    by (f/(a + f))². The matrix's condition is ≤ ‖H‖/λ_min² ~ 2.5e5, so a relative bias
    computed as a difference of two solutions carries ~1e-16 × 2.5e5 ≈ 3e-11 absolute
    rounding: the biases are checked to 1e-6 relative (plain) and 1e-9 absolute
    (refined, whose true value is ≤ 1.3e-7 here)."""
    rng = np.random.default_rng(seed)
    H, g, e, V = _normal_equations(rng, 6, lambda2_var)
    M = H + (lambda2_var + FLOOR) * np.eye(N)
    x1 = np.linalg.solve(M, g)
    x2 = refine_floor(np.linalg.cholesky(M), x1.copy(), FLOOR)
    g_e, x1_e, x2_e = V.T @ g, V.T @ x1, V.T @ x2
    for i in range(N):
        a = max(e[i], 0.0) + lambda2_var
        if abs(g_e[i]) < 1e-12 * np.linalg.norm(g):
            # H's null direction (the self-motion): no component before or after
            assert abs(x2_e[i]) <= 1e-9 * np.linalg.norm(x2)
            continue
        free = g_e[i] / a  # the floor-free solution
        bias = FLOOR / (a + FLOOR)
        assert (free - x1_e[i]) / free == pytest.approx(bias, rel=1e-6)
        assert (free - x2_e[i]) / free == pytest.approx(bias**2, abs=1e-9)


@pytest.mark.parametrize("seed", range(20))
def test_refined_gain_stays_bounded_near_a_singularity(seed: int) -> None:
    """Near a rank loss (σ of J down to 0), |x| ≤ |r| / λ for g = Jᵀ r: the gain of the
    secondary stays bounded by 1/λ (the plain damped solve: 1/(2λ)); 1e-9 relative."""
    rng = np.random.default_rng(seed)
    sigma = np.array([1.0, 0.3, 10.0 ** rng.uniform(-8, -1)])
    U, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    V, _ = np.linalg.qr(rng.standard_normal((N, N)))
    J = U @ np.diag(sigma) @ V[:, :3].T
    r = U[:, 2] * rng.uniform(0.1, 1.0)  # along the weakest direction
    lambda2 = FLOOR + 0.05**2 * rng.uniform(0.0, 1.0)
    M = J.T @ J + lambda2 * np.eye(N)
    x = refine_floor(np.linalg.cholesky(M), np.linalg.solve(M, J.T @ r), FLOOR)
    assert np.linalg.norm(x) <= np.linalg.norm(r) / np.sqrt(lambda2) * (1 + 1e-9)


def test_no_floor_or_a_failed_solve_leaves_x_alone() -> None:
    L = np.eye(N)  # the factor of M = I
    x = np.arange(N, dtype=float)
    assert np.array_equal(refine_floor(L, x.copy(), 0.0), x)
    nan = np.full(N, np.nan)
    assert np.isnan(refine_floor(L, nan.copy(), FLOOR)).all()


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("rows", [3, 6])
def test_damping_sigma_is_the_clipped_singular_value(seed: int, rows: int) -> None:
    """``damping_sigma`` = min(σ_k, ε) for J_g (k = m) and J_g P (k = min(m, n − 3)) of a
    7-joint arm, for thresholds below, near and above σ_k — whether the Cholesky test
    or the spectrum answers. 1e-9: the Gram route's precision at these σ (≥ 1e-3)."""
    rng = np.random.default_rng(seed)
    J_b, J = rng.normal(size=(3, 7)), rng.normal(size=(rows, 7))
    _, _, Vt = np.linalg.svd(J_b, full_matrices=False)
    P_perp = Vt.T @ Vt
    P = np.eye(7) - P_perp
    for A, k in ((J, rows), (J @ P, min(rows, 4))):
        sigma_k = np.linalg.svd(A, compute_uv=False)[k - 1]
        for epsilon in (0.3 * sigma_k, 0.999 * sigma_k, 1.001 * sigma_k, 3.0 * sigma_k):
            got = damping_sigma(np.ascontiguousarray(A), k, epsilon, P_perp)
            assert got == pytest.approx(min(sigma_k, epsilon), abs=1e-9)


def test_damping_sigma_with_a_rank_deficient_attitude_jacobian() -> None:
    """J_b of rank 2 (P of rank 5): the joint-space test reads five σ's of J_g P, so it
    may only refuse more often; σ_4 still comes out exact."""
    rng = np.random.default_rng(3)
    J_b = np.outer(rng.normal(size=3), rng.normal(size=7))
    J_b += np.outer(rng.normal(size=3), rng.normal(size=7))
    _, _, Vt = np.linalg.svd(J_b, full_matrices=False)
    P_perp = Vt[:2].T @ Vt[:2]
    A = np.ascontiguousarray(rng.normal(size=(6, 7)) @ (np.eye(7) - P_perp))
    sigma = np.linalg.svd(A, compute_uv=False)
    for epsilon in (0.5 * sigma[3], 0.5 * (sigma[3] + sigma[4]), 2.0 * sigma[3]):
        assert damping_sigma(A, 4, epsilon, P_perp) == pytest.approx(
            min(sigma[3], epsilon), abs=1e-9
        )

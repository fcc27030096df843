"""Small dense linear algebra, compiled (numba), for the planner's fixed-size matrices.

The planner's matrices are tiny (3–9 rows, 6–14 columns). Calling LAPACK from Python
costs 2–5 µs per call in overhead alone, more than the arithmetic; these kernels run
inside one compiled step instead. Each is checked against LAPACK/numpy in
``tests/test_kernels.py``.

- :func:`lu_solve`: ``A⁻¹ B`` by LU with partial pivoting;
- :func:`cholesky_solve`: ``H⁻¹ g`` for symmetric positive definite ``H``
  (:func:`cholesky_factor` then :func:`cholesky_substitute`, to reuse the factor);
- :func:`svd_thin`: ``A = U diag(σ) Vᵗ`` for ``m ≤ n`` by one-sided Jacobi (Hestenes) on
  ``Aᵗ``: accurate to round-off in every singular value, σ descending;
- :func:`symmetric_eigenvalues` (cyclic Jacobi) and :func:`gram_singular_values`: the
  singular values of a few-row matrix from its ``m × m`` Gram matrix, cheaper than
  :func:`svd_thin` and accurate to ``~1e-8 σ_max`` absolutely (squaring), which is
  what a damping threshold needs; :func:`eigenvalues_exceed`: whether a symmetric
  matrix's eigenvalues all exceed a floor, by one Cholesky (cheaper still).
"""

from __future__ import annotations

import math

import numpy as np

from . import INTERPRETED, inline_kernel, kernel

JACOBI_SWEEPS = 60  # one-sided Jacobi converges quadratically: < 10 sweeps in practice


@inline_kernel
def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A B`` by plain loops (any layout; the sizes here are below BLAS's break-even)."""
    m, k = A.shape
    n = B.shape[1]
    C = np.zeros((m, n))
    for i in range(m):
        for p in range(k):
            a = A[i, p]
            if a != 0.0:
                for j in range(n):
                    C[i, j] += a * B[p, j]
    return C


@inline_kernel
def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A x``."""
    m, k = A.shape
    y = np.zeros(m)
    for i in range(m):
        s = 0.0
        for p in range(k):
            s += A[i, p] * x[p]
        y[i] = s
    return y


@inline_kernel
def tmatvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``Aᵗ x``."""
    m, k = A.shape
    y = np.zeros(k)
    for i in range(m):
        xi = x[i]
        if xi != 0.0:
            for p in range(k):
                y[p] += A[i, p] * xi
    return y


@kernel
def lu_solve(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(A⁻¹ B, ok)`` by LU with partial pivoting; ``ok`` is False for a singular ``A``."""
    n = A.shape[0]
    k = B.shape[1]
    M = A.copy()
    X = B.copy()
    for c in range(n):
        piv = c
        best = abs(M[c, c])
        for r in range(c + 1, n):
            if abs(M[r, c]) > best:
                best = abs(M[r, c])
                piv = r
        if best == 0.0:
            return X, False
        if piv != c:
            for j in range(n):
                M[c, j], M[piv, j] = M[piv, j], M[c, j]
            for j in range(k):
                X[c, j], X[piv, j] = X[piv, j], X[c, j]
        inv = 1.0 / M[c, c]
        for r in range(c + 1, n):
            f = M[r, c] * inv
            if f != 0.0:
                for j in range(c + 1, n):
                    M[r, j] -= f * M[c, j]
                for j in range(k):
                    X[r, j] -= f * X[c, j]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / M[c, c]
        for j in range(k):
            s = X[c, j]
            for p in range(c + 1, n):
                s -= M[c, p] * X[p, j]
            X[c, j] = s * inv
    return X, True


@kernel
def cholesky_factor(H: np.ndarray, shift: float = 0.0) -> tuple[np.ndarray, bool]:
    """``(L, ok)``: the lower Cholesky factor of symmetric ``H − shift I``, ``= L Lᵗ``;
    ``ok`` is False when that matrix is not positive definite (or holds NaN)."""
    n = H.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = H[j, j] - shift
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > 0.0:  # also catches NaN
            return L, False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = H[i, j]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            L[i, j] = s / d
    return L, True


@kernel
def cholesky_substitute(L: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``(L Lᵗ)⁻¹ g`` from the factor of :func:`cholesky_factor` (two triangular solves)."""
    n = L.shape[0]
    y = np.empty(n)
    for i in range(n):
        s = g[i]
        for p in range(i):
            s -= L[i, p] * y[p]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for p in range(i + 1, n):
            s -= L[p, i] * x[p]
        x[i] = s / L[i, i]
    return x


@kernel
def cholesky_solve(H: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(H⁻¹ g, ok)`` for symmetric positive definite ``H`` (lower Cholesky factor)."""
    L, ok = cholesky_factor(H)
    if not ok:
        return np.zeros(H.shape[0]), False
    return cholesky_substitute(L, g), True


@kernel
def svd_thin(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin SVD ``A = U diag(σ) Vᵗ`` of an ``m × n`` matrix with ``m ≤ n``.

    Returns ``U`` (m, m), ``σ`` (m,) descending, ``Vᵗ`` (m, n). One-sided Jacobi on
    ``B = Aᵗ``: rotations ``W`` orthogonalise B's columns, ``Aᵗ W = B``, so ``A = W Bᵗ``
    with ``σ_i = ‖b_i‖`` and ``v_i = b_i / σ_i``. Rows of ``Vᵗ`` for ``σ_i = 0`` are 0.
    """
    m, n = A.shape
    scale = 0.0  # work on A / max|a_ij|: no under- or overflow in the squared norms
    for i in range(m):
        for j in range(n):
            scale = max(scale, abs(A[i, j]))
    B = np.empty((n, m))
    divisor = scale if scale > 0.0 else 1.0  # divide: 1/scale overflows for subnormals
    for i in range(m):
        for j in range(n):
            B[j, i] = A[i, j] / divisor
    W = np.eye(m)
    eps = 1e-15
    for _ in range(JACOBI_SWEEPS):
        rotated = False
        for p in range(m - 1):
            for q in range(p + 1, m):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(n):
                    bp = B[i, p]
                    bq = B[i, q]
                    alpha += bp * bp
                    beta += bq * bq
                    gamma += bp * bq
                if abs(gamma) <= eps * math.sqrt(alpha * beta) or gamma == 0.0:
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for i in range(n):
                    bp = B[i, p]
                    bq = B[i, q]
                    B[i, p] = c * bp - s * bq
                    B[i, q] = s * bp + c * bq
                for i in range(m):
                    wp = W[i, p]
                    wq = W[i, q]
                    W[i, p] = c * wp - s * wq
                    W[i, q] = s * wp + c * wq
        if not rotated:
            break
    sigma = np.empty(m)
    for j in range(m):
        s2 = 0.0
        for i in range(n):
            s2 += B[i, j] * B[i, j]
        sigma[j] = math.sqrt(s2)  # of the scaled matrix; Vᵗ below needs it unscaled
    order = np.argsort(-sigma)
    U = np.empty((m, m))
    Vt = np.zeros((m, n))
    sig = np.empty(m)
    for k in range(m):
        j = order[k]
        sig[k] = sigma[j] * scale
        for i in range(m):
            U[i, k] = W[i, j]
        if sigma[j] > 0.0:
            inv = 1.0 / sigma[j]
            for i in range(n):
                Vt[k, i] = B[i, j] * inv
    return U, sig, Vt


@kernel
def symmetric_eigenvalues(G: np.ndarray) -> np.ndarray:
    """Eigenvalues of a symmetric matrix, descending (cyclic Jacobi on a copy).

    Each rotation ``A ← Jᵗ A J`` in the ``(p, q)`` plane zeroes ``a_pq``; the sweeps
    stop when the off-diagonal part is below round-off of the diagonal.
    """
    m = G.shape[0]
    A = G.copy()
    for _ in range(JACOBI_SWEEPS):
        off = 0.0
        diag = 0.0
        for p in range(m):
            diag += A[p, p] * A[p, p]
            for q in range(p + 1, m):
                off += A[p, q] * A[p, q]
        if off <= 1e-32 * diag or off == 0.0:
            break
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                zeta = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for k in range(m):  # A J
                    akp = A[k, p]
                    akq = A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(m):  # Jᵗ (A J)
                    apk = A[p, k]
                    aqk = A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
    values = np.empty(m)
    for i in range(m):
        values[i] = A[i, i]
    return np.sort(values)[::-1].copy()


@kernel
def scaled_gram(A: np.ndarray) -> tuple[np.ndarray, float]:
    """``(G, scale)``: the smaller Gram matrix (``B Bᵗ`` or ``Bᵗ B``) of ``B = A / scale``,
    ``scale = max |a_ij|`` (``A = 0``: ``G = 0``, scale 0)."""
    m, n = A.shape
    k = min(m, n)
    scale = 0.0
    for i in range(m):
        for j in range(n):
            scale = max(scale, abs(A[i, j]))
    G = np.zeros((k, k))
    if scale == 0.0:
        return G, 0.0
    B = np.empty((m, n))  # divide (1/scale overflows for subnormals)
    for i in range(m):
        for j in range(n):
            B[i, j] = A[i, j] / scale
    for a in range(k):
        for b in range(a + 1):
            acc = 0.0
            if m <= n:
                for j in range(n):
                    acc += B[a, j] * B[b, j]
            else:
                for i in range(m):
                    acc += B[i, a] * B[i, b]
            G[a, b] = acc
            G[b, a] = acc
    return G, scale


@kernel
def eigenvalues_exceed(G: np.ndarray, floor: float) -> bool:
    """Whether every eigenvalue of the symmetric ``G`` exceeds ``floor``: ``G − floor I``
    has a Cholesky factor (Sylvester's law of inertia).

    Cholesky is backward stable: a success shows the eigenvalues above
    ``floor − O(n u ‖G‖)`` (``u`` the unit round-off), and it costs a fraction of a
    spectrum.
    """
    return cholesky_factor(G, floor)[1]


@kernel
def gram_singular_values(A: np.ndarray) -> np.ndarray:
    """Singular values of ``A`` (``min(m, n)`` of them), descending, from the eigenvalues
    of its :func:`scaled_gram`.

    Squaring costs precision at the bottom of the spectrum only: a σ below about
    ``1e-8 σ_max`` is known to ``~1e-8 σ_max``. Use :func:`singular_values` where that
    matters; the variable damping (thresholds ~1e-2) does not.
    """
    G, scale = scaled_gram(A)
    if scale == 0.0:
        return np.zeros(G.shape[0])
    values = symmetric_eigenvalues(G)
    for i in range(values.shape[0]):
        values[i] = math.sqrt(max(values[i], 0.0)) * scale
    return values


@kernel
def singular_values(A: np.ndarray) -> np.ndarray:
    """Singular values of ``A`` (any shape), descending."""
    if A.shape[0] <= A.shape[1]:
        return svd_thin(A)[1]
    return svd_thin(np.ascontiguousarray(A.T))[1]


# --- interpreted mode: the same functions on numpy/LAPACK (hand loops are slow in Python)
if INTERPRETED:

    def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:  # noqa: F811
        return A @ B

    def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:  # noqa: F811
        return A @ x

    def tmatvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:  # noqa: F811
        return A.T @ x

    def lu_solve(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, bool]:  # noqa: F811
        try:
            return np.linalg.solve(A, B), True
        except np.linalg.LinAlgError:
            return B.copy(), False

    def cholesky_factor(H: np.ndarray, shift: float = 0.0) -> tuple[np.ndarray, bool]:  # noqa: F811
        if not np.isfinite(H).all():
            return np.zeros_like(H), False
        try:
            return np.linalg.cholesky(H - shift * np.eye(H.shape[0])), True
        except np.linalg.LinAlgError:
            return np.zeros_like(H), False

    def cholesky_substitute(L: np.ndarray, g: np.ndarray) -> np.ndarray:  # noqa: F811
        return np.linalg.solve(L.T, np.linalg.solve(L, g))

    def cholesky_solve(H: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, bool]:  # noqa: F811
        try:
            L = np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            return np.zeros(H.shape[0]), False
        return np.linalg.solve(L.T, np.linalg.solve(L, g)), True

    def svd_thin(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: F811
        U, sigma, Vt = np.linalg.svd(A, full_matrices=False)
        return U, sigma, Vt

    def singular_values(A: np.ndarray) -> np.ndarray:  # noqa: F811
        return np.linalg.svd(A, compute_uv=False)

    def symmetric_eigenvalues(G: np.ndarray) -> np.ndarray:  # noqa: F811
        return np.linalg.eigvalsh(G)[::-1].copy()

    def scaled_gram(A: np.ndarray) -> tuple[np.ndarray, float]:  # noqa: F811
        scale = float(np.max(np.abs(A))) if A.size else 0.0
        k = min(A.shape)
        if scale == 0.0:
            return np.zeros((k, k)), 0.0
        B = A / scale
        return (B @ B.T if A.shape[0] <= A.shape[1] else B.T @ B), scale

    def gram_singular_values(A: np.ndarray) -> np.ndarray:  # noqa: F811
        scale = float(np.max(np.abs(A))) if A.size else 0.0
        if scale == 0.0:
            return np.zeros(min(A.shape))
        B = A / scale
        G = B @ B.T if A.shape[0] <= A.shape[1] else B.T @ B
        return np.sqrt(np.maximum(np.linalg.eigvalsh(G)[::-1], 0.0)) * scale

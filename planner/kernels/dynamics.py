"""Compiled free-floating simulator step: centroidal map, SE(3) exp/Jexp and RKMK4.

The same integrator as :class:`planner.simulator.Simulator` (which documents it) for a
joint velocity held over the step, with the centroidal momentum map computed here
instead of by pinocchio so that all four stages run in one call. Checked against
pinocchio's ``computeCentroidalMap``, ``exp6``, ``Jexp6`` and ``integrate`` and against
the Python simulator in ``tests/test_kernels.py``.

The centroidal map sums, over bodies ``i`` (mass ``mᵢ``, world CoM ``cᵢ``, world
rotational inertia ``Iᵢ``) and over the velocity columns ``k`` that move them (world
twists ``(vₖ, ωₖ)`` at the origin)::

    linear  mᵢ (vₖ + ωₖ × cᵢ)
    angular Iᵢ ωₖ + (cᵢ − c) × mᵢ (vₖ + ωₖ × cᵢ)      (about the system CoM c)
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel
from .frames import CONTINUOUS, PRISMATIC, ROOT, forward_kinematics_into, quaternion_matrix
from .linalg import lu_solve, matmul, matvec


@kernel
def _skew(w: np.ndarray) -> np.ndarray:
    S = np.zeros((3, 3))
    S[0, 1], S[0, 2] = -w[2], w[1]
    S[1, 0], S[1, 2] = w[2], -w[0]
    S[2, 0], S[2, 1] = -w[1], w[0]
    return S


@kernel
def _so3_coefficients(theta: float) -> tuple[float, float, float, float]:
    """``(1−cos θ)/θ², (θ−sin θ)/θ³, (1−θ²/2−cos θ)/θ⁴, (θ−sin θ−θ³/6)/θ⁵``.

    Taylor series below θ = 0.1 (truncation < 1e-14 there).
    """
    t2 = theta * theta
    if theta < 0.1:  # the closed forms cancel catastrophically below ~0.1 (c, d)
        t4 = t2 * t2
        a = 0.5 - t2 / 24.0 + t4 / 720.0 - t4 * t2 / 40320.0
        b = 1.0 / 6.0 - t2 / 120.0 + t4 / 5040.0 - t4 * t2 / 362880.0
        c = -(1.0 / 24.0 - t2 / 720.0 + t4 / 40320.0 - t4 * t2 / 3628800.0)
        d = -(1.0 / 120.0 - t2 / 5040.0 + t4 / 362880.0 - t4 * t2 / 39916800.0)
        return a, b, c, d
    s, co = math.sin(theta), math.cos(theta)
    return (
        (1.0 - co) / t2,
        (theta - s) / (t2 * theta),
        (1.0 - t2 / 2.0 - co) / (t2 * t2),
        (theta - s - t2 * theta / 6.0) / (t2 * t2 * theta),
    )


@kernel
def exp6(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(R, p)`` of ``exp(u)`` for the twist ``u = (ρ, φ)`` (linear first, as pinocchio)."""
    phi = u[3:]
    theta = math.sqrt(phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2)
    a, b, _, _ = _so3_coefficients(theta)
    P = _skew(phi)
    P2 = matmul(P, P)
    eye = np.eye(3)
    s_over = 1.0 - t2_over_6(theta) if theta < 1e-2 else math.sin(theta) / theta
    R = eye + s_over * P + a * P2
    V = eye + a * P + b * P2
    return R, matvec(V, u[:3])


@kernel
def t2_over_6(theta: float) -> float:
    """``1 − sin θ / θ`` for small θ (series)."""
    t2 = theta * theta
    return t2 / 6.0 - t2 * t2 / 120.0


@kernel
def _mm3(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """``out = A B`` for 3×3 matrices."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@kernel
def _skew_into(w0: float, w1: float, w2: float, S: np.ndarray) -> None:
    S[0, 0], S[0, 1], S[0, 2] = 0.0, -w2, w1
    S[1, 0], S[1, 1], S[1, 2] = w2, 0.0, -w0
    S[2, 0], S[2, 1], S[2, 2] = -w1, w0, 0.0


@kernel
def jexp6(u: np.ndarray) -> np.ndarray:
    """(6, 6) right Jacobian of SE(3)'s exp at ``u`` (pinocchio's ``Jexp6``).

    ``J_r(ξ) = J_l(−ξ)`` with the left Jacobian ``[[J, Q], [0, J]]`` of Barfoot (2017):
    ``J = I + a φ^ + b φ^²`` and ``Q(ρ, φ)`` his closed form.
    """
    out = np.empty((6, 6))
    jexp6_into(u, out, np.empty((10, 3, 3)))
    return out


@kernel
def jexp6_into(u: np.ndarray, out: np.ndarray, W: np.ndarray) -> None:
    """:func:`jexp6` into ``out`` (6, 6) with scratch ``W`` (10, 3, 3)."""
    r0, r1, r2 = -u[0], -u[1], -u[2]
    f0, f1, f2 = -u[3], -u[4], -u[5]
    theta = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    a, b, c, d = _so3_coefficients(theta)
    P, Rh, P2, PR, RP, PRP, PPR, RPP, PRPP, PPRP = (
        W[0], W[1], W[2], W[3], W[4], W[5], W[6], W[7], W[8], W[9]
    )  # fmt: skip
    _skew_into(f0, f1, f2, P)
    _skew_into(r0, r1, r2, Rh)
    _mm3(P, P, P2)
    _mm3(P, Rh, PR)
    _mm3(Rh, P, RP)
    _mm3(PR, P, PRP)
    _mm3(P, PR, PPR)
    _mm3(RP, P, RPP)
    _mm3(PRP, P, PRPP)
    _mm3(P, PRP, PPRP)
    e = -0.5 * (c - 3.0 * d)
    for i in range(3):
        for j in range(3):
            J = (1.0 if i == j else 0.0) + a * P[i, j] + b * P2[i, j]
            out[i, j] = J
            out[3 + i, 3 + j] = J
            out[3 + i, j] = 0.0
            out[i, 3 + j] = (
                0.5 * Rh[i, j]
                + b * (PR[i, j] + RP[i, j] + PRP[i, j])
                - c * (PPR[i, j] + RPP[i, j] - 3.0 * PRP[i, j])
                + e * (PRPP[i, j] + PPRP[i, j])
            )


@kernel
def integrate(q: np.ndarray, u: np.ndarray, kind, idx_q, idx_v) -> np.ndarray:
    """``q ⊕ u``: base ``M exp(u_b)`` (right composition), joints ``θ + u``."""
    out = np.empty_like(q)
    integrate_into(q, u, kind, idx_q, idx_v, out, np.empty((4, 3, 3)))
    return out


@kernel
def integrate_into(q, u, kind, idx_q, idx_v, out, W) -> None:
    """:func:`integrate` into ``out`` with scratch ``W`` (≥ 3, 3, 3)."""
    out[:] = q
    for j in range(1, kind.shape[0]):
        iq, iv = idx_q[j], idx_v[j]
        if kind[j] == ROOT:
            # q_base ⊕ u_b = M exp(u_b): p + R V ρ and the quaternion product q ⊗ exp(φ)
            R0, P, P2 = W[0], W[1], W[2]
            qx, qy, qz, qw = q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]
            quaternion_matrix(qx, qy, qz, qw, R0)
            f0, f1, f2 = u[iv + 3], u[iv + 4], u[iv + 5]
            theta = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
            a, b, _, _ = _so3_coefficients(theta)
            _skew_into(f0, f1, f2, P)
            _mm3(P, P, P2)
            dp = np.empty(3)  # V ρ,  V = I + a φ^ + b φ^²
            for i in range(3):
                acc = u[iv + i]
                for k in range(3):
                    acc += (a * P[i, k] + b * P2[i, k]) * u[iv + k]
                dp[i] = acc
            for i in range(3):
                out[iq + i] = q[iq + i] + R0[i, 0] * dp[0] + R0[i, 1] * dp[1] + R0[i, 2] * dp[2]
            if theta == 0.0:
                continue  # no rotation: the quaternion stays exactly as it was
            half = 0.5 * theta
            # sin(θ/2)/θ, with its series near 0
            k_s = 0.5 - theta * theta / 48.0 if theta < 1e-4 else math.sin(half) / theta
            dx, dy, dz, dw = k_s * f0, k_s * f1, k_s * f2, math.cos(half)
            x = qw * dx + qx * dw + qy * dz - qz * dy
            y = qw * dy - qx * dz + qy * dw + qz * dx
            z = qw * dz + qx * dy - qy * dx + qz * dw
            w = qw * dw - qx * dx - qy * dy - qz * dz
            scale = 1.5 - 0.5 * (x * x + y * y + z * z + w * w)  # first-order renormalise
            out[iq + 3], out[iq + 4], out[iq + 5], out[iq + 6] = (
                x * scale, y * scale, z * scale, w * scale
            )  # fmt: skip
        elif kind[j] == CONTINUOUS:
            c, s = math.cos(u[iv]), math.sin(u[iv])
            c0, s0 = q[iq], q[iq + 1]
            out[iq] = c * c0 - s * s0
            out[iq + 1] = s * c0 + c * s0
        else:
            out[iq] = q[iq] + u[iv]


@kernel
def joint_twists_into(R_w, p_w, kind, idx_v, axis, S) -> None:
    """(6, nv) world twists at the origin of every velocity column into ``S`` (pinocchio's
    ``data.J`` for the column's own joint)."""
    S[:] = 0.0
    for j in range(1, kind.shape[0]):
        iv = idx_v[j]
        R, p = R_w[j], p_w[j]
        if kind[j] == ROOT:  # local base twist (v, ω): world (R v + p × Rω, Rω)
            for k in range(3):
                for a in range(3):
                    S[a, iv + k] = R[a, k]
                w0, w1, w2 = R[0, k], R[1, k], R[2, k]
                S[0, iv + 3 + k] = p[1] * w2 - p[2] * w1
                S[1, iv + 3 + k] = p[2] * w0 - p[0] * w2
                S[2, iv + 3 + k] = p[0] * w1 - p[1] * w0
                S[3, iv + 3 + k], S[4, iv + 3 + k], S[5, iv + 3 + k] = w0, w1, w2
        else:
            e = axis[j]
            w0 = R[0, 0] * e[0] + R[0, 1] * e[1] + R[0, 2] * e[2]
            w1 = R[1, 0] * e[0] + R[1, 1] * e[1] + R[1, 2] * e[2]
            w2 = R[2, 0] * e[0] + R[2, 1] * e[1] + R[2, 2] * e[2]
            if kind[j] == PRISMATIC:
                S[0, iv], S[1, iv], S[2, iv] = w0, w1, w2
            else:  # revolute or continuous: ω = R axis, v = p × ω
                S[0, iv] = p[1] * w2 - p[2] * w1
                S[1, iv] = p[2] * w0 - p[0] * w2
                S[2, iv] = p[0] * w1 - p[1] * w0
                S[3, iv], S[4, iv], S[5, iv] = w0, w1, w2


@kernel
def centroidal_map(q, t):
    """(6, nv) centroidal momentum map ``A_G(q)`` (linear; angular about the CoM).

    ``t``: the robot's tables (:class:`planner.tables.RobotTables`).
    """
    nj, nv = t.support.shape
    A = np.empty((6, nv))
    centroidal_map_into(q, t, A, workspace(nj, nv))
    return A


@kernel
def workspace(nj: int, nv: int):
    """Scratch arrays for one step: joint poses, twists, CoMs and 3×3 temporaries."""
    return (
        np.empty((nj, 3, 3)),
        np.empty((nj, 3)),
        np.empty(nj),
        np.empty((6, nv)),
        np.empty((nj, 3)),
        np.empty((12, 3, 3)),
    )


@kernel
def centroidal_map_into(q, t, A, W) -> None:
    """:func:`centroidal_map` into ``A`` using the workspace ``W`` (also leaves the joint
    poses and twists of ``q`` in ``W[0]``, ``W[1]``, ``W[2]`` and ``W[3]``)."""
    R_w, p_w, theta, S, c_w, M = W
    kind, idx_v, axis, support = t.kind, t.idx_v, t.axis, t.support
    mass, com, inertia = t.mass, t.com, t.inertia
    forward_kinematics_into(
        q, t.parent, kind, t.idx_q, axis, t.R_parent_joint, t.p_parent_joint, R_w, p_w, theta
    )
    nj = kind.shape[0]
    nv = support.shape[1]
    joint_twists_into(R_w, p_w, kind, idx_v, axis, S)
    total = 0.0
    c0 = c1 = c2 = 0.0
    for i in range(1, nj):
        for a in range(3):
            c_w[i, a] = (
                p_w[i, a]
                + R_w[i, a, 0] * com[i, 0]
                + R_w[i, a, 1] * com[i, 1]
                + R_w[i, a, 2] * com[i, 2]
            )
        total += mass[i]
        c0 += mass[i] * c_w[i, 0]
        c1 += mass[i] * c_w[i, 1]
        c2 += mass[i] * c_w[i, 2]
    c0, c1, c2 = c0 / total, c1 / total, c2 / total
    A[:] = 0.0
    RI, Iw = M[10], M[11]
    for i in range(1, nj):
        m = mass[i]
        if m == 0.0:
            continue
        for a in range(3):  # Iw = R I Rᵗ
            for b in range(3):
                RI[a, b] = (
                    R_w[i, a, 0] * inertia[i, 0, b]
                    + R_w[i, a, 1] * inertia[i, 1, b]
                    + R_w[i, a, 2] * inertia[i, 2, b]
                )
        for a in range(3):
            for b in range(3):
                Iw[a, b] = (
                    RI[a, 0] * R_w[i, b, 0] + RI[a, 1] * R_w[i, b, 1] + RI[a, 2] * R_w[i, b, 2]
                )
        x0, x1, x2 = c_w[i, 0], c_w[i, 1], c_w[i, 2]
        r0, r1, r2 = x0 - c0, x1 - c1, x2 - c2
        for k in range(nv):
            if not support[i, k]:
                continue
            v0, v1, v2 = S[0, k], S[1, k], S[2, k]
            w0, w1, w2 = S[3, k], S[4, k], S[5, k]
            l0 = m * (v0 + w1 * x2 - w2 * x1)
            l1 = m * (v1 + w2 * x0 - w0 * x2)
            l2 = m * (v2 + w0 * x1 - w1 * x0)
            A[0, k] += l0
            A[1, k] += l1
            A[2, k] += l2
            A[3, k] += Iw[0, 0] * w0 + Iw[0, 1] * w1 + Iw[0, 2] * w2 + r1 * l2 - r2 * l1
            A[4, k] += Iw[1, 0] * w0 + Iw[1, 1] * w1 + Iw[1, 2] * w2 + r2 * l0 - r0 * l2
            A[5, k] += Iw[2, 0] * w0 + Iw[2, 1] * w1 + Iw[2, 2] * w2 + r0 * l1 - r1 * l0


@kernel
def rkmk4_step(q, dtheta, dt, h0, t):
    """RKMK4 step of the free-floating state under a held joint velocity (see Simulator)."""
    nj, nv = t.support.shape
    W = workspace(nj, nv)
    A0 = np.empty((6, nv))
    centroidal_map_into(q, t, A0, W)
    return _rkmk4(q, A0, dtheta, dt, h0, t, W)


@kernel
def rkmk4_step_from(q, A0, dtheta, dt, h0, t):
    """:func:`rkmk4_step` given ``A0``, the centroidal map at ``q`` (the planner's step
    has just computed it: the first stage reuses it)."""
    nj, nv = t.support.shape
    return _rkmk4(q, A0, dtheta, dt, h0, t, workspace(nj, nv))


@kernel
def _rkmk4(q, A0, dtheta, dt, h0, t, W):
    kind, idx_q, idx_v = t.kind, t.idx_q, t.idx_v
    nv = t.support.shape[1]
    n = nv - 6
    M = W[5]
    ks = np.zeros((4, nv))
    u = np.zeros(nv)
    qs = np.empty_like(q)
    A = np.empty((6, nv))
    A_b = np.empty((6, 6))
    Jr = np.empty((6, 6))
    rhs = np.empty((6, 1))
    weights = (0.0, 0.5, 0.5, 1.0)
    for stage in range(4):
        if stage == 0:
            A[:] = A0
        else:
            for k in range(nv):
                u[k] = weights[stage] * dt * ks[stage - 1, k]
            integrate_into(q, u, kind, idx_q, idx_v, qs, M)
            centroidal_map_into(qs, t, A, W)
        momentum_rhs(A, dtheta, h0, rhs)
        if stage == 0:
            for a in range(6):
                for b in range(6):
                    A_b[a, b] = A[a, b]
        else:  # A_b Jexp6(u_b): one solve gives u̇_b = Jexp6⁻¹ v_b
            jexp6_into(u[:6], Jr, M)
            for a in range(6):
                for b in range(6):
                    acc = 0.0
                    for k in range(6):
                        acc += A[a, k] * Jr[k, b]
                    A_b[a, b] = acc
        x, _ = lu_solve(A_b, rhs)
        for a in range(6):
            ks[stage, a] = x[a, 0]
        for k in range(n):
            ks[stage, 6 + k] = dtheta[k]
    step = np.empty(nv)
    for k in range(nv):
        step[k] = (dt / 6.0) * (ks[0, k] + 2.0 * ks[1, k] + 2.0 * ks[2, k] + ks[3, k])
    out = np.empty_like(q)
    integrate_into(q, step, kind, idx_q, idx_v, out, M)
    return out


@kernel
def momentum_rhs(A: np.ndarray, dtheta: np.ndarray, h0: np.ndarray, out: np.ndarray) -> None:
    """``out[:, 0] = h0 − A_θ θ̇``: what the base must carry, ``A_b v_b = h0 − A_θ θ̇``."""
    for a in range(6):
        acc = h0[a]
        for k in range(A.shape[1] - 6):
            acc -= A[a, 6 + k] * dtheta[k]
        out[a, 0] = acc


@kernel
def base_twist_from_map(A: np.ndarray, dtheta: np.ndarray, h0: np.ndarray) -> np.ndarray:
    """(6,) base twist (base frame) keeping the momentum at ``h0``, given ``A_G``."""
    rhs = np.empty((6, 1))
    momentum_rhs(A, dtheta, h0, rhs)
    x, _ = lu_solve(np.ascontiguousarray(A[:, :6]), rhs)
    return x[:, 0].copy()


@kernel
def base_twist(q, dtheta, h0, t):
    """(6,) base twist (base frame) keeping the momentum at ``h0``: ``A_b⁻¹ (h0 − A_θ θ̇)``."""
    return base_twist_from_map(centroidal_map(q, t), dtheta, h0)


@kernel
def momentum_residual(A: np.ndarray, dtheta: np.ndarray, h0: np.ndarray) -> float:
    """‖A_G v − h0‖ with ``v = (v_b, θ̇)``, ``v_b`` the base twist the balance gives θ̇."""
    x = base_twist_from_map(A, dtheta, h0)
    nv = A.shape[1]
    r2 = 0.0
    for a in range(6):
        h = -h0[a]
        for k in range(6):
            h += A[a, k] * x[k]
        for k in range(nv - 6):
            h += A[a, 6 + k] * dtheta[k]
        r2 += h * h
    return math.sqrt(r2)

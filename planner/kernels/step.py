"""The planner step, compiled: the same laws as the numpy reference path.

One call does, after pinocchio's centroidal map and joint Jacobians: the free-floating
kinematics (``K``, ``J_b``, ``J_g``, ``P``), the attitude and end-effector commands,
the joint-position and clearance rows with their activations, the solve with the
selected law (all six of planner.solvers), the joint-speed rows and re-solve, and the
hard stage. Every formula is the one in
:mod:`planner.kinematics`, :mod:`planner.tasks`, :mod:`planner.constraints`,
:mod:`planner.solvers.hybrid` and :mod:`planner.hard_stage`, whose docstrings explain
them; ``tests/test_kernels.py`` checks that both paths give the same command.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel
from .geometry import log3
from .linalg import cholesky_solve, lu_solve, matmul, matvec, singular_values, svd_thin, tmatvec

# Settings read by the kernel, in this order (PlannerSettings field names).
SETTING_FIELDS = (
    "attitude_gain",
    "attitude_max_rate",
    "ee_gain",
    "ee_max_speed",
    "ee_orientation_weight",
    "ee_orientation_gain",
    "ee_max_angular_speed",
    "constraint_weight",
    "constraint_gain",
    "joint_limit_buffer",
    "velocity_limit_buffer",
    "clearance_min",
    "clearance_buffer",
    "damping_epsilon",
    "damping_max",
    "damping_epsilon_ee",
    "damping_max_ee",
    "reaction_penalty",
    "as_epsilon",
    "damping_min",
    "return_speed_fraction",
)
FLAG_FIELDS = (
    "attitude_enabled",
    "ee_enabled",
    "joint_limits_enabled",
    "velocity_limits_enabled",
    "clearance_enabled",
    "hard_stage",
)
(
    K_ATT,
    ATT_MAX,
    K_EE,
    EE_MAX,
    W_ORI,
    K_ORI,
    ORI_MAX,
    W_C,
    K_C,
    B_JOINT,
    B_SPEED,
    C_MIN,
    B_CLEAR,
    EPS_B,
    LAM_B,
    EPS_EE,
    LAM_EE,
    MU,
    EPS_AS,
    LAM_MIN,
    RETURN_FRACTION,
) = range(len(SETTING_FIELDS))
F_ATT, F_EE, F_JOINT, F_SPEED, F_CLEAR, F_HARD = range(len(FLAG_FIELDS))

# Control laws, one code each (planner.solvers); the first four are prioritised.
LAWS = ("hybrid", "hybrid-uncompensated", "rns-strict", "chiaverini", "extended-ls", "ee-only")
HYBRID, UNCOMPENSATED, RNS_STRICT, CHIAVERINI, EXTENDED_LS, EE_ONLY = range(len(LAWS))
PINV_RCOND = 1e-12  # as planner.solvers.common.pinv_apply

MAX_DEPTH = 10.0  # as planner.constraints.constraint.MAX_DEPTH
FEASIBILITY_TOL = 1e-12  # as planner.hard_stage
ATTITUDE_TOL = 1e-9
HARD_RANK_TOL = 1e-6
MAX_DISTANCE = 100.0  # as planner.types.MAX_TARGET_DISTANCE


@kernel
def free_floating(
    A_G: np.ndarray, J_ee: np.ndarray, R_world_base: np.ndarray, h0: np.ndarray, rank_tol: float
):
    """``K, v_base0, J_b, ω0, J_g, ẋ0, P, P⊥, U, σ, Vᵗ`` (see planner.kinematics)."""
    nv = A_G.shape[1]
    n = nv - 6
    rhs = np.empty((6, n + 1))
    for i in range(6):
        for j in range(n):
            rhs[i, j] = A_G[i, 6 + j]
        rhs[i, n] = h0[i]
    X, ok = lu_solve(np.ascontiguousarray(A_G[:, :6]), rhs)
    K = -X[:, :n]
    v_base0 = X[:, n].copy()
    omega = matmul(R_world_base, X[3:])
    J_b = np.ascontiguousarray(-omega[:, :n])
    omega0 = omega[:, n].copy()
    xdot = matmul(J_ee[:, :6], X)
    m = J_ee.shape[0]
    J_g = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            J_g[i, j] = J_ee[i, 6 + j] - xdot[i, j]
    xdot0 = xdot[:, n].copy()
    U, sigma, Vt = svd_thin(J_b)
    rank = 0
    if sigma[0] > 0.0:
        for s in sigma:
            if s > rank_tol * sigma[0]:
                rank += 1
    P_perp = np.zeros((n, n))
    for r in range(rank):
        for i in range(n):
            for j in range(n):
                P_perp[i, j] += Vt[r, i] * Vt[r, j]
    P = np.eye(n) - P_perp
    return K, v_base0, J_b, omega0, J_g, xdot0, P, P_perp, U, sigma, Vt, ok


@kernel
def frame_jacobian(J_world: np.ndarray, support: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(6, nv) LOCAL_WORLD_ALIGNED Jacobian at point ``p`` of a body, from world ``data.J``.

    World-frame columns are twists at the origin: ``v_p = v + ω × p``.
    """
    nv = J_world.shape[1]
    J = np.zeros((6, nv))
    for c in range(nv):
        if support[c]:
            wx, wy, wz = J_world[3, c], J_world[4, c], J_world[5, c]
            J[0, c] = J_world[0, c] + wy * p[2] - wz * p[1]
            J[1, c] = J_world[1, c] + wz * p[0] - wx * p[2]
            J[2, c] = J_world[2, c] + wx * p[1] - wy * p[0]
            J[3, c], J[4, c], J[5, c] = wx, wy, wz
    return J


@kernel
def clip_norm(x: np.ndarray, limit: float) -> np.ndarray:
    norm = math.sqrt(np.sum(x * x))
    return x * (limit / norm) if norm > limit else x


@kernel
def raised_cosine(margin: float, buffer: float) -> float:
    x = min(max(margin, 0.0), buffer) / buffer
    return 0.5 * (1.0 + math.cos(math.pi * x))


@kernel
def variable_damping(sigma_min: float, epsilon: float, lambda_max: float) -> float:
    if sigma_min >= epsilon:
        return 0.0
    return (1.0 - (sigma_min / epsilon) ** 2) * lambda_max**2


@kernel
def damped_apply(U, sigma, Vt, rhs, lambda2):
    """``V diag(σ/(σ² + λ²)) Uᵗ rhs`` (zero directions dropped when undamped)."""
    m = sigma.shape[0]
    y = tmatvec(U, rhs)
    for i in range(m):
        if lambda2 > 0.0:
            y[i] *= sigma[i] / (sigma[i] * sigma[i] + lambda2)
        elif sigma[i] > 0.0:
            y[i] /= sigma[i]
        else:
            y[i] = 0.0
    return tmatvec(Vt, y)


@kernel
def secondary_weights(P, J_ee, settings, att, penalty):
    """``(λ², μ)`` of the secondary least squares: damping floor plus the end-effector
    rows' variable damping, and (``penalty``: the hybrid laws) the reaction penalty
    faded with σ_k(J_g P)."""
    n = P.shape[0]
    m = J_ee.shape[0]
    lambda2 = settings[LAM_MIN] ** 2
    if m > 0:
        s_ee = singular_values(J_ee)
        lambda2 += variable_damping(s_ee[-1], settings[EPS_EE], settings[LAM_EE])
    mu = 0.0
    k = min(m, n - 3)
    if penalty and settings[MU] > 0.0 and att and k > 0:
        sigma_k = singular_values(matmul(J_ee, P))[k - 1]
        mu = settings[MU] * min(1.0, sigma_k / settings[EPS_AS]) ** 2
    return lambda2, mu


@kernel
def solve_hybrid(
    dtheta_1, P, P_perp, J_ee, rate_ee, J_c, rate_c, w_c, lambda2, mu, att, compensate
):
    """Hybrid law (planner.solvers.hybrid): ``θ̇ = θ̇_1 + P argmin(...)`` given ``θ̇_1``."""
    n = P.shape[0]
    m = J_ee.shape[0]
    r_ee = rate_ee.copy()
    r_c = rate_c.copy()
    if compensate:
        r_ee -= matvec(J_ee, dtheta_1)
        r_c -= matvec(J_c, dtheta_1)
    H = mu * P_perp if mu > 0.0 else np.zeros((n, n))
    g = np.zeros(n)
    for i in range(m):
        for a in range(n):
            ja = J_ee[i, a]
            g[a] += ja * r_ee[i]
            for b in range(n):
                H[a, b] += ja * J_ee[i, b]
    for i in range(J_c.shape[0]):
        w = w_c[i]
        for a in range(n):
            ja = w * J_c[i, a]
            g[a] += ja * r_c[i]
            for b in range(n):
                H[a, b] += ja * J_c[i, b]
    for a in range(n):
        H[a, a] += lambda2
    dtheta_2, ok = cholesky_solve(H, g)
    if not ok:
        return np.full(n, np.nan)
    if not att:
        return dtheta_2
    return dtheta_1 + matvec(P, dtheta_2)


@kernel
def pinv_apply(U, sigma, Vt, rhs):
    """Moore–Penrose ``J⁺ rhs`` from ``J``'s SVD, σ ≤ rcond·σ_max dropped (undamped)."""
    y = tmatvec(U, rhs)
    cut = PINV_RCOND * max(sigma[0], 1e-300)
    for i in range(sigma.shape[0]):
        y[i] = y[i] / sigma[i] if sigma[i] > cut else 0.0
    return tmatvec(Vt, y)


@kernel
def _accumulate(H, g, J, r, w):
    """``H += Jᵗ W J``, ``g += Jᵗ W r`` with row weights ``w``."""
    n = H.shape[0]
    for i in range(J.shape[0]):
        for a in range(n):
            ja = w[i] * J[i, a]
            g[a] += ja * r[i]
            for b in range(n):
                H[a, b] += ja * J[i, b]


@kernel
def solve_law(
    law, U, sigma, Vt, P, P_perp, J_att, rate_att, J_ee, rate_ee, J_c, rate_c, w_c,
    settings, att, lambda2, mu,
):  # fmt: skip
    """θ̇ of control law ``law`` (planner.solvers), ``λ², μ`` from secondary_weights."""
    n = P.shape[0]
    m = J_ee.shape[0]
    dtheta_1 = np.zeros(n)
    if att and (law <= UNCOMPENSATED or law == CHIAVERINI):
        # primary, strict: θ̇_1 = J_b^# (ω̃ − ω0), variable damping
        lambda2_b = variable_damping(sigma[-1], settings[EPS_B], settings[LAM_B])
        dtheta_1 = damped_apply(U, sigma, Vt, rate_att, lambda2_b)
    if law <= UNCOMPENSATED:
        return solve_hybrid(
            dtheta_1, P, P_perp, J_ee, rate_ee, J_c, rate_c, w_c, lambda2, mu, att,
            law == HYBRID,
        )  # fmt: skip
    if law == RNS_STRICT:  # J_b⁺ ω̃ + (J_g P)⁺ (ẋ* − J_g J_b⁺ ω̃), undamped
        PP = P
        if att:
            dtheta_1 = pinv_apply(U, sigma, Vt, rate_att)
        else:
            PP = np.eye(n)
        if m == 0:
            return dtheta_1
        U2, s2, V2 = svd_thin(matmul(J_ee, PP))
        return dtheta_1 + pinv_apply(U2, s2, V2, rate_ee - matvec(J_ee, dtheta_1))
    if law == CHIAVERINI:  # J_b⁺ ω̃ + P J_g^# ẋ*: the secondary alone, damped
        if m == 0:
            return dtheta_1
        U2, s2, V2 = svd_thin(J_ee)
        dtheta_2 = damped_apply(U2, s2, V2, rate_ee, lambda2)
        return dtheta_1 + matvec(P, dtheta_2) if att else dtheta_2
    # extended-ls (attitude rows too) and ee-only: one damped weighted least squares
    H = np.zeros((n, n))
    g = np.zeros(n)
    if law == EXTENDED_LS and att:
        _accumulate(H, g, J_att, rate_att, np.ones(J_att.shape[0]))
    _accumulate(H, g, J_ee, rate_ee, np.ones(m))
    _accumulate(H, g, J_c, rate_c, w_c)
    for a in range(n):
        H[a, a] += lambda2
    x, ok = cholesky_solve(H, g)
    return x if ok else np.full(n, np.nan)


@kernel
def speed_box(theta, lower, upper, v_max, dt, fraction):
    """Admissible speeds for one step (planner.hard_stage.speed_box)."""
    n = theta.shape[0]
    low = np.empty(n)
    high = np.empty(n)
    for i in range(n):
        r = fraction * v_max[i]
        to_low = (lower[i] - theta[i]) / dt
        to_high = (upper[i] - theta[i]) / dt
        lo = max(-v_max[i], to_low) if theta[i] >= lower[i] else min(to_low, r)
        hi = min(v_max[i], to_high) if theta[i] <= upper[i] else max(to_high, -r)
        if math.isnan(lo):
            lo = -v_max[i]
        if math.isnan(hi):
            hi = v_max[i]
        low[i] = lo
        high[i] = max(hi, lo)
    return low, high


@kernel
def admissible(dtheta, theta, lower, upper, v_max, dt) -> bool:
    for i in range(theta.shape[0]):
        nxt = theta[i] + dt * dtheta[i]
        if min(theta[i], nxt) < lower[i] or max(theta[i], nxt) > upper[i]:
            return False
        if not abs(dtheta[i]) <= v_max[i]:
            return False
    return True


@kernel
def enforce(dtheta, low, high, J_b, keep):
    """Fit into the box keeping ``J_b θ̇`` (planner.hard_stage.enforce): ``(θ̇, engaged, exact)``."""
    n = dtheta.shape[0]
    tol = FEASIBILITY_TOL
    fits = True
    for i in range(n):
        if dtheta[i] < low[i] - tol or dtheta[i] > high[i] + tol:
            fits = False
    if fits:
        return np.minimum(np.maximum(dtheta, low), high), False, True
    if not keep:
        return np.minimum(np.maximum(dtheta, low), high), True, False
    omega = matvec(J_b, dtheta)
    x = dtheta.copy()
    free = np.ones(n, dtype=np.bool_)
    m = J_b.shape[0]
    for _ in range(n):
        moved = False
        for i in range(n):
            if x[i] < low[i] - tol:
                x[i] = low[i]
                free[i] = False
                moved = True
            elif x[i] > high[i] + tol:
                x[i] = high[i]
                free[i] = False
                moved = True
        if not moved:
            break
        idx = np.flatnonzero(free)
        if idx.shape[0] < m:
            return np.minimum(np.maximum(x, low), high), True, False
        J_free = np.empty((m, idx.shape[0]))
        for r in range(m):
            for c in range(idx.shape[0]):
                J_free[r, c] = J_b[r, idx[c]]
        U, sigma, Vt = svd_thin(J_free)
        if sigma[-1] < HARD_RANK_TOL * max(sigma[0], 1e-300):
            return np.minimum(np.maximum(x, low), high), True, False
        residual = omega - matvec(J_b, x)
        y = tmatvec(U, residual) / sigma
        dx = tmatvec(Vt, y)
        for c in range(idx.shape[0]):
            x[idx[c]] += dx[c]
    x_fit = np.minimum(np.maximum(x, low), high)
    e = matvec(J_b, x_fit) - omega
    exact = math.sqrt(np.sum(e * e)) < ATTITUDE_TOL
    return x_fit, True, exact


@kernel
def _stack(J_a, r_a, w_a, J_b, r_b, w_b):
    ka, kb = J_a.shape[0], J_b.shape[0]
    n = J_a.shape[1]
    J = np.empty((ka + kb, n))
    r = np.empty(ka + kb)
    w = np.empty(ka + kb)
    J[:ka] = J_a
    J[ka:] = J_b
    r[:ka] = r_a
    r[ka:] = r_b
    w[:ka] = w_a
    w[ka:] = w_b
    return J, r, w


@kernel
def plan_step(
    A_G,
    J_world,
    R_w,
    p_w,
    theta_joint,
    h0,
    lower,
    upper,
    p_target,
    R_target_ee,
    R_target_base,
    omega_ref,
    v_ref,
    distance,
    witness,
    settings,
    flags,
    law,
    dt,
    support,
    ee_joint,
    R_joint_ee,
    p_joint_ee,
    v_max,
    bounded,
    pair_joints,
    shoulder_joint,
    reach,
    rank_tol,
):
    """One step of control law ``law`` (``LAWS``). Returns ``(θ̇, ω_base, ω_cmd,
    ‖ω_base − ω_cmd‖, e_att, e_pos, e_rot, margins, activations, hard stage engaged,
    attitude exact, out of reach)``; margins and activations of the enabled kinds in
    the planner's report order (joint position, clearance, joint speed).

    ``R_w, p_w, theta_joint`` come from :func:`~.geometry.forward` (per pinocchio joint:
    world, root, arm joints); ``distance`` (m,) pair distances (exact where a row may
    be active, a lower bound elsewhere), ``witness`` (m, 9) nearest points on body 1,
    body 2 and the unit normal 1 → 2. The arguments after ``dt`` are static tables.
    """
    theta = theta_joint[2:]
    R_world_base = R_w[1]
    R_ee = matmul(R_w[ee_joint], R_joint_ee)
    p_ee = p_w[ee_joint] + matvec(R_w[ee_joint], p_joint_ee)
    s = settings
    n = theta.shape[0]
    att = flags[F_ATT] != 0 and law != EE_ONLY
    J_ee6 = frame_jacobian(J_world, support[ee_joint], p_ee)
    K, v_base0, J_b, omega0, J_g, xdot0, P, P_perp, U, sigma, Vt, ok = free_floating(
        A_G, J_ee6, R_world_base, h0, rank_tol
    )
    # Primary: ω̃ = ω_ref + K_b log(R_des R_baseᵗ), clipped; rows J_b θ̇ ≈ ω̃ − ω0.
    e_att = log3(matmul(R_target_base, R_world_base.T))
    omega_cmd = clip_norm(omega_ref + s[K_ATT] * e_att, s[ATT_MAX])
    rate_att = omega_cmd - omega0
    # End effector: position (and weighted orientation) rows.
    e_ee = np.empty(6)
    e_ee[:3] = p_target - p_ee
    e_ee[3:] = log3(matmul(R_target_ee, R_ee.T))
    rows = 0
    if flags[F_EE] != 0:
        rows = 6 if s[W_ORI] > 0.0 else 3
    J_task = np.empty((rows, n))
    rate_ee = np.empty(rows)
    if rows > 0:
        v_cmd = clip_norm(v_ref + s[K_EE] * e_ee[:3], s[EE_MAX])
        J_task[:3] = J_g[:3]
        rate_ee[:3] = v_cmd - xdot0[:3]
        if rows == 6:
            sw = math.sqrt(s[W_ORI])
            w_cmd = clip_norm(s[K_ORI] * e_ee[3:], s[ORI_MAX])
            J_task[3:] = sw * J_g[3:]
            rate_ee[3:] = sw * (w_cmd - xdot0[3:])
    # Joint-position rows: lower and upper per bounded joint.
    nb = bounded.shape[0]
    joint_margin = np.empty(2 * nb)
    joint_h = np.zeros(2 * nb)
    for k in range(nb):
        i = bounded[k]
        joint_margin[2 * k] = theta[i] - lower[i]
        joint_margin[2 * k + 1] = upper[i] - theta[i]
    n_active = 0
    if flags[F_JOINT] != 0:
        for k in range(2 * nb):
            if joint_margin[k] < s[B_JOINT]:
                joint_h[k] = raised_cosine(joint_margin[k], s[B_JOINT])
                if joint_h[k] > 0.0:
                    n_active += 1
    # Clearance rows.
    mc = distance.shape[0]
    clear_margin = distance - s[C_MIN]
    clear_h = np.zeros(mc)
    if flags[F_CLEAR] != 0:
        for k in range(mc):
            if clear_margin[k] < s[B_CLEAR]:
                clear_h[k] = raised_cosine(clear_margin[k], s[B_CLEAR])
                if clear_h[k] > 0.0:
                    n_active += 1
    J_c = np.zeros((n_active, n))
    rate_c = np.empty(n_active)
    w_c = np.empty(n_active)
    r = 0
    for k in range(2 * nb):
        if joint_h[k] > 0.0:
            J_c[r, bounded[k // 2]] = 1.0 if k % 2 == 0 else -1.0
            b = s[B_JOINT]
            rate_c[r] = s[K_C] * (b - max(joint_margin[k], -MAX_DEPTH * b))
            w_c[r] = s[W_C] * joint_h[k]
            r += 1
    if r < n_active:
        nv = n + 6
        for k in range(mc):
            if clear_h[k] <= 0.0:
                continue
            row = np.zeros(nv)
            for side in range(2):
                j = pair_joints[k, side]
                if j == 0:  # the world (the obstacle) does not move
                    continue
                sign = 1.0 if side == 1 else -1.0
                px, py, pz = (
                    witness[k, 3 * side],
                    witness[k, 3 * side + 1],
                    witness[k, 3 * side + 2],
                )
                nx, ny, nz = witness[k, 6], witness[k, 7], witness[k, 8]
                cx, cy, cz = py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx  # p × n
                for c in range(nv):
                    if support[j, c]:
                        row[c] += sign * (
                            nx * J_world[0, c]
                            + ny * J_world[1, c]
                            + nz * J_world[2, c]
                            + cx * J_world[3, c]
                            + cy * J_world[4, c]
                            + cz * J_world[5, c]
                        )
            for c in range(n):
                acc = row[6 + c]
                for i in range(6):
                    acc += row[i] * K[i, c]
                J_c[r, c] = acc
            b = s[B_CLEAR]
            rate_c[r] = s[K_C] * (b - max(clear_margin[k], -MAX_DEPTH * b))
            w_c[r] = s[W_C] * clear_h[k]
            r += 1
    lambda2, mu = secondary_weights(P, J_task, s, att, law <= UNCOMPENSATED)
    dtheta = solve_law(
        law, U, sigma, Vt, P, P_perp, J_b, rate_att, J_task, rate_ee, J_c, rate_c, w_c, s,
        att, lambda2, mu,
    )  # fmt: skip
    # Joint-speed rows on this step's own solution, then re-solve (JointVelocityLimit).
    speed_margin = v_max - np.abs(dtheta)
    speed_h = np.zeros(n)
    if flags[F_SPEED] != 0:
        k_v = 0
        for i in range(n):
            b = s[B_SPEED] * v_max[i]
            if speed_margin[i] < b:
                speed_h[i] = raised_cosine(speed_margin[i], b)
                if speed_h[i] > 0.0:
                    k_v += 1
        if k_v > 0:
            J_v = np.zeros((k_v, n))
            rate_v = np.empty(k_v)
            w_v = np.empty(k_v)
            r = 0
            for i in range(n):
                if speed_h[i] > 0.0:
                    J_v[r, i] = -np.sign(dtheta[i])
                    rate_v[r] = -(v_max[i] - s[B_SPEED] * v_max[i])
                    w_v[r] = s[W_C] * speed_h[i]
                    r += 1
            J_all, r_all, w_all = _stack(J_c, rate_c, w_c, J_v, rate_v, w_v)
            dtheta = solve_law(
                law, U, sigma, Vt, P, P_perp, J_b, rate_att, J_task, rate_ee, J_all, r_all,
                w_all, s, att, lambda2, mu,
            )  # fmt: skip
    finite = ok
    for i in range(n):
        if not math.isfinite(dtheta[i]):
            finite = False
    if not finite:
        dtheta = np.zeros(n)
    engaged, exact = False, True
    if flags[F_HARD] != 0 and not admissible(dtheta, theta, lower, upper, v_max, dt):
        low, high = speed_box(theta, lower, upper, v_max, dt, s[RETURN_FRACTION])
        keep = att and law <= CHIAVERINI  # prioritised laws keep J_b θ̇ exact
        dtheta, engaged, exact = enforce(dtheta, low, high, J_b, keep)
    omega = matvec(J_b, dtheta) + omega0
    omega_cmd_world = rate_att + omega0
    e = omega - omega_cmd_world
    residual = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    # The report: rows of the enabled kinds, joint position, clearance, joint speed.
    sizes = (2 * nb, mc, n)
    enabled = (flags[F_JOINT] != 0, flags[F_CLEAR] != 0, flags[F_SPEED] != 0)
    total = 0
    for k in range(3):
        if enabled[k]:
            total += sizes[k]
    margin = np.empty(total)
    activation = np.empty(total)
    at = 0
    if enabled[0]:
        margin[at : at + 2 * nb] = joint_margin
        activation[at : at + 2 * nb] = joint_h
        at += 2 * nb
    if enabled[1]:
        margin[at : at + mc] = clear_margin
        activation[at : at + mc] = clear_h
        at += mc
    if enabled[2]:
        margin[at : at + n] = speed_margin
        activation[at : at + n] = speed_h
    reach_error = p_target - p_w[shoulder_joint]
    out_of_reach = math.sqrt(np.sum(reach_error * reach_error)) > reach
    return (
        dtheta,
        omega,
        omega_cmd_world,
        residual,
        e_att,
        e_ee[:3].copy(),
        e_ee[3:].copy(),
        margin,
        activation,
        engaged,
        exact,
        out_of_reach,
    )


@kernel
def _rotation_ok(R: np.ndarray, tol: float) -> bool:
    for i in range(3):
        for j in range(3):
            g = R[0, i] * R[0, j] + R[1, i] * R[1, j] + R[2, i] * R[2, j]
            if not abs(g - (1.0 if i == j else 0.0)) <= tol:
                return False
    det = (
        R[0, 0] * (R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1])
        - R[0, 1] * (R[1, 0] * R[2, 2] - R[1, 2] * R[2, 0])
        + R[0, 2] * (R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0])
    )
    return det >= 0.0


@kernel
def _finite(x: np.ndarray) -> bool:
    for v in x.flat:  # noqa: SIM110 (numba compiles no generator expressions)
        if not math.isfinite(v):
            return False
    return True


@kernel
def targets_valid(p, R_ee, R_base, omega, v, center, radius, tol) -> bool:
    """All finite, both matrices rotations (``|RᵗR − I| ≤ tol``, det ≥ 0), positions within
    ``MAX_DISTANCE`` of the origin, radius in [0, 10] (as planner.types.check_target_field)."""
    if not (_finite(p) and _finite(omega) and _finite(v) and _finite(center)):
        return False
    if not (_finite(R_ee) and _finite(R_base)):
        return False
    if not (_rotation_ok(R_ee, tol) and _rotation_ok(R_base, tol)):
        return False
    if np.sum(p * p) > MAX_DISTANCE**2 or np.sum(center * center) > MAX_DISTANCE**2:
        return False
    return math.isfinite(radius) and 0.0 <= radius <= 10.0

"""Free-floating kinematics: the base motion forced by momentum conservation.

With no external force the centroidal momentum ``h = A_G(q) v`` (linear then angular,
about the centre of mass, world axes) stays at ``h0``. Splitting ``v = (v_b, θ̇)`` and
``A_G = [A_b  A_θ]``::

    v_b = A_b⁻¹ (h0 − A_θ θ̇) = K θ̇ + v_b0,        K = −A_b⁻¹ A_θ

which is exact for the base's translation and rotation. From it (paper Eqs. 1–7):

- attitude Jacobian ``J_b = R_world_base K_ω`` (3×n), ``ω_base_world = J_b θ̇ + ω_0``;
  it equals ``−I_S⁻¹ I_M`` (Eq. 1);
- generalised Jacobian ``J_g = J_ee,base K + J_ee,θ`` (6×n), ``ẋ_ee = J_g θ̇ + ẋ_0``;
- extended Jacobian ``J_E = [J_b; J_g]`` (Eq. 7);
- reaction null-space projector ``P = I − J_b⁺ J_b`` (= ``I − I_M⁺ I_M``, Eq. 3).

:func:`compute` is the kernel the step uses; :func:`compute_kinematics` runs it at one
configuration for Python callers (teaching, the singularity search, tests).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .kernels import kernel
from .kernels.linalg import lu_solve, matmul, svd_thin

RANK_TOL = 1e-10  # relative singular-value threshold for the rank of J_b (numerical zero)


class FreeFloating(NamedTuple):
    """Everything the law needs at one configuration (world frame unless named)."""

    K: np.ndarray  # (6, n) base twist (base frame) per unit θ̇
    v_base0: np.ndarray  # (6,) base twist (base frame) forced by h0 alone
    J_b: np.ndarray  # (3, n) ω_base_world per unit θ̇ [rad/s per rad/s]
    omega_base0_world: np.ndarray  # (3,) base angular velocity forced by h0 [rad/s]
    J_g: np.ndarray  # (6, n) generalised Jacobian [m/s; rad/s] per θ̇
    xdot_ee0: np.ndarray  # (6,) end-effector twist forced by h0 alone
    P: np.ndarray  # (n, n) reaction null-space projector
    P_perp: np.ndarray  # (n, n) I − P, projector onto the row space of J_b
    J_b_U: np.ndarray  # (3, 3) left singular vectors of J_b
    J_b_sigma: np.ndarray  # (3,) singular values of J_b (descending)
    J_b_Vt: np.ndarray  # (3, n) right singular vectors of J_b
    ok: bool  # A_b was invertible


@kernel
def frame_jacobian(S: np.ndarray, support: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(6, nv) LOCAL_WORLD_ALIGNED Jacobian at point ``p`` of a body.

    ``S`` holds the world twists at the origin of every velocity column (pinocchio's
    ``data.J``); ``support`` flags the columns that move the body: ``v_p = v + ω × p``.
    """
    nv = S.shape[1]
    J = np.zeros((6, nv))
    for c in range(nv):
        if support[c]:
            wx, wy, wz = S[3, c], S[4, c], S[5, c]
            J[0, c] = S[0, c] + wy * p[2] - wz * p[1]
            J[1, c] = S[1, c] + wz * p[0] - wx * p[2]
            J[2, c] = S[2, c] + wx * p[1] - wy * p[0]
            J[3, c], J[4, c], J[5, c] = wx, wy, wz
    return J


@kernel
def compute(A_G, J_ee, R_world_base, h0, rank_tol) -> FreeFloating:
    """The free-floating kinematics from the centroidal map and the ee Jacobian (6, nv)."""
    nv = A_G.shape[1]
    n = nv - 6
    rhs = np.empty((6, n + 1))  # one LU solve gives K (negated) and v_base0
    rhs[:, :n] = A_G[:, 6:]
    rhs[:, n] = h0
    X, ok = lu_solve(np.ascontiguousarray(A_G[:, :6]), rhs)
    K = -X[:, :n]
    omega = matmul(R_world_base, np.ascontiguousarray(X[3:]))  # world ω per column of X
    J_b = np.ascontiguousarray(-omega[:, :n])
    xdot = matmul(np.ascontiguousarray(J_ee[:, :6]), X)
    J_g = J_ee[:, 6:] - xdot[:, :n]
    U, sigma, Vt = svd_thin(J_b)
    rank = 0
    if sigma[0] > 0.0:
        for value in sigma:
            if value > rank_tol * sigma[0]:
                rank += 1
    V_r = Vt[:rank]
    P_perp = matmul(np.ascontiguousarray(V_r.T), np.ascontiguousarray(V_r))
    P = np.eye(n) - P_perp
    return FreeFloating(
        np.ascontiguousarray(K),
        X[:, n].copy(),
        J_b,
        omega[:, n].copy(),
        np.ascontiguousarray(J_g),
        xdot[:, n].copy(),
        P,
        P_perp,
        U,
        sigma,
        Vt,
        ok,
    )


class Kinematics(NamedTuple):
    """:class:`FreeFloating` at one configuration, with its poses and the centroidal map."""

    free_floating: FreeFloating
    A_G: np.ndarray  # (6, nv) centroidal momentum map
    J_ee: np.ndarray  # (6, nv) end-effector Jacobian, LOCAL_WORLD_ALIGNED
    T_world_base: pin.SE3
    T_world_ee: pin.SE3

    # the free-floating quantities by name (see FreeFloating)
    K = property(lambda self: self.free_floating.K)
    v_base0 = property(lambda self: self.free_floating.v_base0)
    J_b = property(lambda self: self.free_floating.J_b)
    omega_base0_world = property(lambda self: self.free_floating.omega_base0_world)
    J_g = property(lambda self: self.free_floating.J_g)
    xdot_ee0 = property(lambda self: self.free_floating.xdot_ee0)
    P = property(lambda self: self.free_floating.P)
    P_perp = property(lambda self: self.free_floating.P_perp)
    J_b_U = property(lambda self: self.free_floating.J_b_U)
    J_b_sigma = property(lambda self: self.free_floating.J_b_sigma)
    J_b_Vt = property(lambda self: self.free_floating.J_b_Vt)

    @property
    def J_E(self) -> np.ndarray:
        """(9, n) extended Jacobian ``[J_b; J_g]`` (paper Eq. 7)."""
        return np.vstack((self.J_b, self.J_g))


def compute_kinematics(robot, q: np.ndarray, h0: np.ndarray | None = None) -> Kinematics:
    """The step's free-floating kinematics at configuration ``q`` (momentum ``h0``).

    The centroidal map and joint Jacobians come from pinocchio here (tests check the
    compiled ones against it); the algebra is :func:`compute`, the step's own.
    """
    model, data = robot.model, robot.model.createData()
    q = np.ascontiguousarray(q, dtype=float)
    A_G = pin.computeCentroidalMap(model, data, q).copy()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacement(model, data, robot.ee_frame_id)
    J_ee = pin.getFrameJacobian(model, data, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    T_base, T_ee = data.oMi[1].copy(), data.oMf[robot.ee_frame_id].copy()
    h = np.zeros(6) if h0 is None else np.ascontiguousarray(h0, dtype=float)
    R_base = np.ascontiguousarray(T_base.rotation)
    ff = compute(A_G, np.ascontiguousarray(J_ee), R_base, h, RANK_TOL)
    return Kinematics(ff, A_G, J_ee, T_base, T_ee)


class ReactionInertias(NamedTuple):
    """The paper's Eq. (1) terms: ``I_S ω_base_world + I_M θ̇ = L0``."""

    I_S: np.ndarray  # (3, 3) [kg m²]
    I_M: np.ndarray  # (3, n) [kg m²]
    L0: np.ndarray  # (3,) [kg m²/s]


def reaction_inertias(kin: Kinematics, h0: np.ndarray | None = None) -> ReactionInertias:
    """``I_S``, ``I_M``, ``L0`` of Eq. (1): linear momentum eliminated (Schur complement).

    With the base twist ``(v, ω_b)`` in the base frame, the linear rows give ``v``; put
    into the angular rows this leaves ``S ω_b + I_M θ̇ = L0``, and ``I_S = S Rᵀ`` maps
    the world-frame ``ω``. ``I_S`` is the system's inertia about its centre of mass.
    """
    A = kin.A_G
    h = np.zeros(6) if h0 is None else np.asarray(h0, dtype=float)
    A_ll, A_la, A_al, A_aa = A[:3, :3], A[:3, 3:6], A[3:, :3], A[3:, 3:6]
    G = A_al @ np.linalg.inv(A_ll)
    S = A_aa - G @ A_la
    I_M = A[3:, 6:] - G @ A[:3, 6:]
    L0 = h[3:] - G @ h[:3]
    return ReactionInertias(I_S=S @ kin.T_world_base.rotation.T, I_M=I_M, L0=L0)


def centroidal_momentum(robot, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(6,) centroidal momentum ``[linear; angular]`` from body velocities (pinocchio).

    Computed by ``pin.computeCentroidalMomentum`` (a forward pass over the bodies), a
    different route from the centroidal map the planner inverts.
    """
    hg = pin.computeCentroidalMomentum(robot.model, robot.model.createData(), q, v)
    return np.concatenate((hg.linear, hg.angular))


def momentum_scale(robot, q: np.ndarray, dtheta: np.ndarray) -> float:
    """Momentum scale of a joint motion: ``‖A_θ θ̇‖`` [SI], the reference for residuals.

    This is the momentum the arm alone would carry if the base did not react.
    """
    A_G = pin.computeCentroidalMap(robot.model, robot.model.createData(), q)
    return float(np.linalg.norm(A_G[:, 6:] @ dtheta))

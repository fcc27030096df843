"""Test oracle: the free-floating kinematics computed independently of the planner.

An earlier, plain numpy + pinocchio implementation, kept only for tests: the
planner's compiled kinematics (planner.kinematics) are checked against it, and the
finite-difference and invariance tests use it as ground truth.

Free-floating kinematics: the base motion forced by momentum conservation.

With no external force the centroidal momentum ``h = A_G(q) v`` (pinocchio's
centroidal map: linear then angular, about the centre of mass, world axes) stays at
``h0``. Splitting ``v = (v_b, θ̇)`` and ``A_G = [A_b  A_θ]``::

    v_b = A_b⁻¹ (h0 − A_θ θ̇) = K θ̇ + v_b0,        K = −A_b⁻¹ A_θ

which is exact for the base's translation and rotation. From it (paper Eqs. 1–7):

- attitude Jacobian ``J_b = R_world_base K_ω`` (3×n), ``ω_base_world = J_b θ̇ + ω_0``;
- generalised Jacobian ``J_g = J_ee,base K + J_ee,θ`` (6×n), ``ẋ_ee = J_g θ̇ + ẋ_0``;
- extended Jacobian ``J_E = [J_b; J_g]`` (Eq. 7);
- reaction null-space projector ``P = I − J_b⁺ J_b`` (= ``I − I_M⁺ I_M``, Eq. 3, since
  ``J_b = −I_S⁻¹ I_M`` with ``I_S`` invertible).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from space_teleop.planner.model import RobotModel

RANK_TOL = 1e-10  # relative singular-value threshold for the rank of J_b (numerical zero)


class FreeFloatingKinematics(NamedTuple):
    """Everything the planner needs at one configuration (world frame unless named)."""

    A_G: np.ndarray  # (6, nv) centroidal momentum map
    K: np.ndarray  # (6, n) base twist (base frame) per unit θ̇
    v_base0: np.ndarray  # (6,) base twist (base frame) forced by h0 alone
    J_b: np.ndarray  # (3, n) ω_base_world per unit θ̇ [rad/s per rad/s]
    omega_base0_world: np.ndarray  # (3,) base angular velocity forced by h0 [rad/s]
    J_ee: np.ndarray  # (6, nv) end-effector Jacobian, LOCAL_WORLD_ALIGNED
    J_g: np.ndarray  # (6, n) generalised Jacobian [m/s; rad/s] per θ̇
    xdot_ee0: np.ndarray  # (6,) end-effector twist forced by h0 alone
    P: np.ndarray  # (n, n) reaction null-space projector
    P_perp: np.ndarray  # (n, n) I − P, projector onto the row space of J_b
    J_b_U: np.ndarray  # (3, r) left singular vectors of J_b
    J_b_sigma: np.ndarray  # (r,) singular values of J_b (descending), r = min(3, n)
    J_b_Vt: np.ndarray  # (r, n) right singular vectors of J_b
    T_world_base: pin.SE3
    T_world_ee: pin.SE3

    @property
    def J_E(self) -> np.ndarray:
        """(9, n) extended Jacobian ``[J_b; J_g]`` (paper Eq. 7)."""
        return np.vstack((self.J_b, self.J_g))


class ReactionInertias(NamedTuple):
    """The paper's Eq. (1) terms: ``I_S ω_base_world + I_M θ̇ = L0``."""

    I_S: np.ndarray  # (3, 3) [kg m²]
    I_M: np.ndarray  # (3, n) [kg m²]
    L0: np.ndarray  # (3,) [kg m²/s]


def compute_kinematics(
    robot: RobotModel, q: np.ndarray, h0: np.ndarray | None = None
) -> FreeFloatingKinematics:
    """Free-floating kinematics at ``q`` for total centroidal momentum ``h0`` (default 0).

    Also leaves ``robot.data`` with forward kinematics and all joint Jacobians computed
    at ``q`` (``data.oMi``, ``data.J``), which the constraints read.
    """
    model, data, n = robot.model, robot.data, robot.n
    A_G = pin.computeCentroidalMap(model, data, q).copy()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacement(model, data, robot.ee_frame_id)
    J_ee = pin.getFrameJacobian(model, data, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)

    # One LU solve gives K (first n columns, negated) and v_base0 (last column).
    rhs = np.empty((6, n + 1))
    rhs[:, :n] = A_G[:, 6:]
    rhs[:, n] = 0.0 if h0 is None else h0
    X = solve_square(A_G[:, :6], rhs)
    K = -X[:, :n]
    v_base0 = X[:, n]

    T_world_base = data.oMi[1].copy()
    omega = T_world_base.rotation @ X[3:]  # world-frame ω per column of X
    J_b = -omega[:, :n]
    omega0 = omega[:, n]
    xdot = J_ee[:, :6] @ X
    J_g = J_ee[:, 6:] - xdot[:, :n]
    xdot0 = xdot[:, n]

    U, sigma, Vt = thin_svd(J_b)
    values = sigma.tolist()  # Python floats: cheaper than numpy scalars for a few compares
    rank = sum(1 for s in values if s > RANK_TOL * values[0]) if values[0] > 0.0 else 0
    V_r = Vt[:rank]
    P_perp = V_r.T @ V_r  # I − P: projector onto the row space of J_b
    P = robot.eye_n - P_perp
    return FreeFloatingKinematics(
        A_G=A_G,
        K=K,
        v_base0=v_base0,
        J_b=J_b,
        omega_base0_world=omega0,
        J_ee=J_ee,
        J_g=J_g,
        xdot_ee0=xdot0,
        P=P,
        P_perp=P_perp,
        J_b_U=U,
        J_b_sigma=sigma,
        J_b_Vt=Vt,
        T_world_base=T_world_base,
        T_world_ee=data.oMf[robot.ee_frame_id].copy(),
    )


def solve_square(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A⁻¹ B`` by LU (LAPACK ``dgesv`` directly: half numpy's call overhead)."""
    _, _, X, info = lapack.dgesv(A, B)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular matrix in solve (dgesv info={info})")
    return X


def thin_svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin SVD ``A = U diag(σ) Vᵗ`` by LAPACK ``dgesdd`` (σ descending)."""
    U, sigma, Vt, info = lapack.dgesdd(A, full_matrices=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"SVD did not converge (dgesdd info={info})")
    return U, sigma, Vt


def singular_values(A: np.ndarray) -> np.ndarray:
    """Singular values of ``A`` (descending), without the singular vectors."""
    _, sigma, _, info = lapack.dgesdd(A, compute_uv=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"SVD did not converge (dgesdd info={info})")
    return sigma


def reaction_inertias(
    kin: FreeFloatingKinematics, h0: np.ndarray | None = None
) -> ReactionInertias:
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


def centroidal_momentum(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(6,) centroidal momentum ``[linear; angular]`` from body velocities (pinocchio).

    Computed by ``pin.computeCentroidalMomentum`` (a forward pass over the bodies), a
    different route from the centroidal map the planner inverts.
    """
    hg = pin.computeCentroidalMomentum(robot.model, robot.data, q, v)
    return np.concatenate((hg.linear, hg.angular))


def momentum_scale(robot: RobotModel, q: np.ndarray, dtheta: np.ndarray) -> float:
    """Momentum scale of a joint motion: ``‖A_θ θ̇‖`` [SI], the reference for residuals.

    This is the momentum the arm alone would carry if the base did not react.
    """
    A_G = pin.computeCentroidalMap(robot.model, robot.data, q)
    return float(np.linalg.norm(A_G[:, 6:] @ dtheta))

"""Advance the free-floating state on the Lie group, keeping momentum at ``h0``.

The joints follow the commanded velocity; the base follows from momentum
conservation (:mod:`.kinematics`). One step is RKMK4: classical RK4 on the tangent
vector ``u`` with ``q(t) = q_k ⊕ u(t)``, where the base part obeys
``u̇_b = dexp⁻¹_{u_b} v_b`` (pinocchio's ``Jexp6``), so the scheme is 4th order and
stays exactly on SE(3) × joint space.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from .kernels import INTERPRETED
from .kernels.dynamics import base_twist as kernel_base_twist
from .kernels.dynamics import centroidal_map, rkmk4_step
from .kernels.dynamics import momentum_residual as _momentum_residual
from .model import RobotModel

JointVelocity = np.ndarray | Callable[[float, np.ndarray], np.ndarray]
"""Constant θ̇ over the step (zero-order hold), or a field ``θ̇(t, q)``."""


class Simulator:
    """Free-floating rigid multibody with conserved centroidal momentum ``h0``.

    ``compiled``: a held joint velocity is integrated by :func:`.kernels.dynamics.rkmk4_step`
    (the same scheme, one compiled call); a velocity field always runs here in Python.
    """

    def __init__(
        self, robot: RobotModel, h0: np.ndarray | None = None, compiled: bool = True
    ) -> None:
        self.robot = robot
        self.h0 = np.zeros(6) if h0 is None else np.asarray(h0, dtype=float).copy()
        self._data = robot.model.createData()  # own data: the planner uses robot.data
        self.tables = None
        if compiled and not INTERPRETED:
            from .constraints.clearance import ClearancePairs
            from .tables import robot_tables

            self.tables = robot_tables(robot, ClearancePairs(robot))[0]

    def base_twist(self, q: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """(6,) base twist (base frame) that keeps momentum at ``h0`` for joint speeds θ̇."""
        if self.tables is not None:
            held = np.ascontiguousarray(dtheta, dtype=float)
            return kernel_base_twist(
                np.ascontiguousarray(q, dtype=float), held, self.h0, self.tables
            )
        A_G = pin.computeCentroidalMap(self.robot.model, self._data, q)
        return np.linalg.solve(A_G[:, :6], self.h0 - A_G[:, 6:] @ dtheta)

    def velocity(self, q: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """(nv,) generalised velocity ``v = (v_base, θ̇)``."""
        return np.concatenate((self.base_twist(q, dtheta), dtheta))

    def _tangent_rate(
        self, q_k: np.ndarray, u: np.ndarray | None, dtheta: np.ndarray
    ) -> np.ndarray:
        """``u̇`` at ``q_k ⊕ u``: base part ``Jexp6(u_b)⁻¹ v_b``, joint part θ̇ (u=None: 0)."""
        model = self.robot.model
        first_stage = u is None  # u = 0: q = q_k and Jexp6(0) = I
        q = q_k if first_stage else pin.integrate(model, q_k, u)
        A_G = pin.computeCentroidalMap(model, self._data, q)
        rhs = self.h0 - A_G[:, 6:] @ dtheta
        # v_b = A_b⁻¹ rhs and u̇_b = Jexp6⁻¹ v_b, in one solve.
        A_b = A_G[:, :6] if first_stage else A_G[:, :6] @ pin.Jexp6(u[:6])
        out = np.empty(model.nv)
        out[:6] = np.linalg.solve(A_b, rhs)
        out[6:] = dtheta
        return out

    def step(self, q: np.ndarray, dtheta: JointVelocity, dt: float, t: float = 0.0) -> np.ndarray:
        """Configuration after ``dt`` [s] from ``q`` at time ``t`` under joint velocity θ̇."""
        field = dtheta if callable(dtheta) else None
        if field is None and self.tables is not None:
            held = np.ascontiguousarray(dtheta, dtype=float)
            q_in = np.ascontiguousarray(q, dtype=float)
            return rkmk4_step(q_in, held, float(dt), self.h0, self.tables)
        model = self.robot.model

        def rate(c: float, u: np.ndarray | None) -> np.ndarray:
            if field is None:
                w = dtheta
            else:
                qc = q if u is None else pin.integrate(model, q, u)
                w = np.asarray(field(t + c * dt, qc), dtype=float)
            return self._tangent_rate(q, u, w)

        k1 = rate(0.0, None)
        k2 = rate(0.5, 0.5 * dt * k1)
        k3 = rate(0.5, 0.5 * dt * k2)
        k4 = rate(1.0, dt * k3)
        u = (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return pin.integrate(model, q, u)


def momentum_residual(sim: Simulator, q: np.ndarray, dtheta: np.ndarray) -> float:
    """‖A_G(q) v − h0‖ [SI] for the base twist the momentum balance gives θ̇."""
    q = np.ascontiguousarray(q, dtype=float)
    dtheta = np.ascontiguousarray(dtheta, dtype=float)
    if sim.tables is not None:
        return _momentum_residual(centroidal_map(q, sim.tables), dtheta, sim.h0)
    A_G = pin.computeCentroidalMap(sim.robot.model, sim._data, q)
    v = sim.velocity(q, dtheta)
    return float(np.linalg.norm(A_G @ v - sim.h0))

"""The joint torques the robot's current motion needs, for the Plots tab.

At each plot sample (10 Hz, in the publisher; never in the 1 kHz loop) the state is
the snapshot's ``q`` and applied joint command ``θ̇``. The base velocity follows from
momentum conservation, ``A_b(q) v_b = h₀ − A_θ(q) θ̇`` (as in
:mod:`space_teleop.planner.torques`), the generalised acceleration is the backward
difference ``a = (v − v_prev) / Δt`` over the samples' simulated time (the average
over the plot interval; zero at the first sample and while the time stands still),
and the recursive Newton–Euler algorithm on the free-floating model without gravity
(the robot is in free fall) gives ``τ = RNEA(q, v, a)``; its joint rows are the motor
torques.

The plotted value is ``max_i |τ_i| / effort_i`` (unitless, 1 = a joint at its URDF
effort limit) when the URDF gives every joint an effort, else ``max_i |τ_i|`` [N·m;
N for a prismatic joint].

The same RNEA pass gives the link loads of the second plot: ``f_j`` (pinocchio's
``data.f``), the spatial force body ``j``'s parent applies to it through joint ``j``; the
plot shows ``max_j ‖f_j‖`` over the arm's joints, its linear part [N] — the force the
joint's structure carries, of which the motor takes only the axis moment ``τ_j``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from space_teleop.planner.model import RobotModel
from space_teleop.planner.torques import joint_columns


class TorqueMeter:
    """Inverse dynamics of successive states of one robot (one thread: the publisher's)."""

    def __init__(
        self, robot: RobotModel, h0: np.ndarray | None = None, effort: np.ndarray | None = None
    ) -> None:
        self.robot = robot
        self.model = pin.Model(robot.model)
        self.model.gravity = pin.Motion.Zero()  # free fall: no gravity load
        self.data = self.model.createData()
        self.h0 = np.zeros(6) if h0 is None else np.asarray(h0, dtype=float).copy()
        self.iv = joint_columns(robot)
        if effort is None:
            effort = np.asarray(robot.model.effortLimit, dtype=float)[self.iv]
        self.effort = np.asarray(effort, dtype=float).copy()
        # A ratio only if every joint has a limit to compare with.
        self.ratio = bool(self.effort.size and np.all(self.effort > 0.0))
        self._last: tuple[float, np.ndarray] | None = None  # (t, v) of the previous sample
        self.link_force = 0.0  # [N] max ‖f_j‖ (linear) over the arm's joints, last sample

    def reset(self) -> None:
        """Forget the previous sample (after a reset: no acceleration across it)."""
        self._last = None

    def velocity(self, q: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """(nv,) ``v = [v_b; θ̇]`` with ``v_b`` from momentum conservation at ``h₀``."""
        A = pin.computeCentroidalMap(self.model, self.data, q)
        v = np.zeros(self.model.nv)
        v[self.iv] = dtheta
        v[:6] = np.linalg.solve(A[:, :6], self.h0 - A[:, self.iv] @ dtheta)
        return v

    def torques(self, t: float, q: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """(n,) joint torques at the sample ``(t, q, θ̇)``, the acceleration from the
        previous sample (remembered for the next)."""
        q = np.asarray(q, dtype=float)
        v = self.velocity(q, np.asarray(dtheta, dtype=float))
        a = np.zeros(self.model.nv)
        if self._last is not None and t > self._last[0]:
            a = (v - self._last[1]) / (t - self._last[0])
        self._last = (float(t), v)
        tau = pin.rnea(self.model, self.data, q, v, a)
        self.link_force = max(
            (float(np.linalg.norm(self.data.f[j].linear)) for j in range(2, self.model.njoints)),
            default=0.0,
        )  # joints 0 (universe) and 1 (the free-flyer base) carry no arm load
        return np.array(tau[self.iv], dtype=float)

    def value(self, tau: np.ndarray) -> float:
        """The plotted figure of joint torques ``tau``: peak ratio to effort, or peak."""
        magnitude = np.abs(tau)
        if self.ratio:
            return float(np.max(magnitude / self.effort))
        return float(np.max(magnitude, initial=0.0))

    def sample(self, t: float, q: np.ndarray, dtheta: np.ndarray) -> float:
        """:meth:`value` of :meth:`torques` at ``(t, q, θ̇)``."""
        return self.value(self.torques(t, q, dtheta))

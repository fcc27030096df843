"""Joint torques a commanded motion needs: inverse dynamics of the free-floating model.

A kinematic trace (configurations ``q_k`` and joint commands ``θ̇_k``, one per step of
``dt``) is a motion of the whole free-floating robot: with no external force and the
momentum ``h₀`` the motion started with, the base velocity follows from the joints,
``A_b(q) v_b = h₀ − A_θ(q) θ̇`` (``A = [A_b A_θ]``, the centroidal momentum map). The
generalised accelerations are the step differences ``a_k = (v_{k+1} − v_k) / dt`` (a
command held over a step changes at its boundary; this is its average acceleration),
and the recursive Newton–Euler algorithm gives the generalised forces
``τ = RNEA(q, v, a)``, with no gravity (the whole robot is in free fall). Its six base
rows are what the base would need: zero for a consistent free-floating motion up to
the discretisation (reported as a check), and its joint rows are the motor torques,
compared with the URDF's ``effort`` limits.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .model import RobotModel


class TorqueReport(NamedTuple):
    """Peak joint torques of a trace and how they compare with the effort limits."""

    peak: np.ndarray  # (n,) [N m] (N for prismatic joints) max |τ_i| over the trace
    effort: np.ndarray  # (n,) the URDF's effort limits (inf where none is given)
    worst_ratio: float  # max_i peak_i / effort_i
    worst_joint: int  # the joint of that ratio
    base_residual: float  # max ‖τ_base‖ [N, N m]: what the motion would need the base to feel


def generalized_velocities(
    robot: RobotModel, q: np.ndarray, dtheta: np.ndarray, h0: np.ndarray | None = None
) -> np.ndarray:
    """(k, nv) ``v_k = [v_b; θ̇_k]`` with ``v_b`` from momentum conservation at ``h₀``."""
    model, data = robot.model, robot.model.createData()
    h0 = np.zeros(6) if h0 is None else np.asarray(h0, dtype=float)
    iv = joint_columns(robot)
    v = np.zeros((q.shape[0], model.nv))
    for k in range(q.shape[0]):
        A = pin.computeCentroidalMap(model, data, q[k])
        v[k, iv] = dtheta[k]
        v[k, :6] = np.linalg.solve(A[:, :6], h0 - A[:, iv] @ dtheta[k])
    return v


def joint_columns(robot: RobotModel) -> np.ndarray:
    """(n,) each joint's index in ``v`` (the free flyer takes 0 … 5)."""
    return np.array([j.idx_v for j in robot.joints], dtype=int)


def joint_torques(
    robot: RobotModel, q: np.ndarray, dtheta: np.ndarray, dt: float, h0: np.ndarray | None = None
) -> np.ndarray:
    """(k − 1, nv) ``τ_k = RNEA(q_k, v_k, (v_{k+1} − v_k)/dt)`` for steps ``0 … k − 2``."""
    if q.shape[0] < 2:
        return np.zeros((0, robot.model.nv))
    model = pin.Model(robot.model)
    model.gravity = pin.Motion.Zero()  # in orbit: free fall, no gravity load
    data = model.createData()
    v = generalized_velocities(robot, q, dtheta, h0)
    a = np.diff(v, axis=0) / dt
    return np.array([pin.rnea(model, data, q[k], v[k], a[k]).copy() for k in range(len(a))])


def torque_report(
    robot: RobotModel, q: np.ndarray, dtheta: np.ndarray, dt: float, h0: np.ndarray | None = None
) -> TorqueReport:
    """Peak joint torques of a trace sampled every ``dt`` [s], against the effort limits."""
    tau = joint_torques(robot, q, dtheta, dt, h0)
    iv = joint_columns(robot)
    effort = np.asarray(robot.model.effortLimit, dtype=float)[iv].copy()
    effort[~(effort > 0.0)] = np.inf
    peak = np.abs(tau[:, iv]).max(axis=0) if len(tau) else np.zeros(robot.n)
    ratio = peak / effort
    worst = int(np.argmax(ratio))
    base = float(np.linalg.norm(tau[:, :6], axis=1).max()) if len(tau) else 0.0
    return TorqueReport(peak, effort, float(ratio[worst]), worst, base)

"""One reach: from a start state, a cosine line to the target, then a hold; its measures.

The steps are the planner's own (:func:`planner.batch.run_chunk`, compiled, with the
exact-distance steps through :meth:`Planner.step`), exactly as the sandbox's loop would
run them at the same rate. A posture bias (drawn by :mod:`.search`), when given, adds a joint
posture reference for the first part of the move.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from ..batch import Buffers, run_chunk
from ..planner import Planner
from ..simulator import Simulator
from ..types import Targets

CHUNK = 2000  # steps per compiled call
SUCCESS_RADIUS = 5e-3  # [m] a reach "ends within 5 mm"
VIOLATION_TOL = 1e-9  # [rad], [rad/s]: bound crossed by more than this


class PostureBias(NamedTuple):
    """A reconfiguration: follow ``theta`` [rad] until ``release`` [s], then drop it."""

    theta: np.ndarray  # (n,) [rad]
    release: float  # [s] from the start of the move


class ReachResult(NamedTuple):
    """What one reach did (angles in degrees where named so)."""

    end_error: float  # [m] at the end of the hold
    max_attitude_error_deg: float  # over the episode
    position_violations: int  # steps with a joint outside its bounds by > 1e-9 rad
    worst_position_violation: float  # [rad]
    speed_violations: int  # steps with |θ̇_i| > v_max,i + 1e-9
    acceleration_violations: int  # steps with |Δθ̇_i| > a_max,i dt + 1e-9
    max_command_change: float  # [rad/s] largest per-step change of any θ̇_i
    max_command_change_ratio: float  # ... as a fraction of a_max,i dt
    wall_time: float  # [s]
    steps: int


def cosine_line(p0: np.ndarray, p1: np.ndarray, duration: float, times: np.ndarray):
    """Positions (k, 3) and velocities (k, 3) of a cosine-profile line ``p0 → p1``."""
    s = np.clip(times / duration, 0.0, 1.0)[:, None]
    a = 0.5 - 0.5 * np.cos(np.pi * s)
    da = np.where(s < 1.0, 0.5 * np.pi / duration * np.sin(np.pi * s), 0.0)
    return p0 + a * (p1 - p0), da * (p1 - p0)


def run_reach(
    planner: Planner,
    sim: Simulator,
    q0: np.ndarray,
    p_target: np.ndarray,
    *,
    move: float = 5.0,
    hold: float = 3.0,
    rate: float = 1000.0,
    targets: Targets | None = None,
    posture: PostureBias | None = None,
    history: list[np.ndarray] | None = None,
) -> ReachResult:
    """From ``q0`` (at rest), a ``move`` [s] cosine line to ``p_target``, then ``hold`` [s].

    ``posture``: reconfigure first: until ``posture.release`` seconds the end-effector
    task is off and the joints follow ``posture.theta`` inside the reaction null space
    (the attitude stays the primary task); then the line runs from where the end
    effector is, over what is left of ``move``. ``history``: a list that receives the
    commanded θ̇ (steps × n).
    """
    dt = 1.0 / rate
    steps = int(round((move + hold) * rate))
    base = targets if targets is not None else planner.default_targets(q0)
    p0 = base.p_world_ee.copy()
    R_base = np.ascontiguousarray(base.R_world_base)
    names = planner.report_labels()[0]
    size = min(CHUNK, steps)
    buf = Buffers.allocate(size, planner.robot.nq, planner.robot.n, len(names))
    v_max = planner.robot.velocity_limit
    a_max = planner.arrays["a_max"]
    lower, upper = planner.lower.copy(), planner.upper.copy()
    planner.reset()
    prev = np.zeros(planner.robot.n)
    stats = _Stats()
    q = np.ascontiguousarray(q0, dtype=float).copy()
    wall0 = time.perf_counter()
    release = 0 if posture is None else min(steps, int(round(posture.release * rate)))
    t_line, line = 0.0, move  # [s] the line's start and duration
    ee_on = planner.settings.ee_enabled
    planner.settings.ee_enabled = ee_on and release == 0
    k = 0
    while k < steps:
        k1 = min(steps, k + size)
        if k < release < k1:
            k1 = release  # the reconfiguration ends between chunks
        if k == release and release > 0:  # reach from where the reconfiguration left it
            planner.settings.ee_enabled = ee_on
            p0 = planner.default_targets(q).p_world_ee.copy()
            t_line, line = k * dt, max(move - k * dt, dt)
        times = np.arange(k, k1) * dt
        p_line, v_line = cosine_line(p0, p_target, line, times - t_line)
        theta_ref = dtheta_ref = None
        if k < release:
            theta_ref = np.broadcast_to(posture.theta, (k1 - k, planner.robot.n)).copy()
            dtheta_ref = np.zeros_like(theta_ref)
        zeros = np.zeros_like(p_line)
        R_tab = np.broadcast_to(R_base, (k1 - k, 3, 3)).copy()
        done, q_next = run_chunk(
            planner, q, 0, k1 - k, p_line, R_tab, zeros, v_line, base.R_world_ee,
            base.obstacle_center, base.obstacle_radius, dt, buf, theta_ref, dtheta_ref,
        )  # fmt: skip
        rows = done
        if done < k1 - k:  # a step needs coal: through Planner.step
            t = Targets(
                p_world_ee=p_line[done].copy(),
                R_world_ee=base.R_world_ee,
                R_world_base=R_base,
                v_ref_world_ee=v_line[done].copy(),
                obstacle_center=base.obstacle_center,
                obstacle_radius=base.obstacle_radius,
                theta_ref=np.zeros(0) if theta_ref is None else theta_ref[done].copy(),
                dtheta_ref=np.zeros(0) if dtheta_ref is None else dtheta_ref[done].copy(),
            )
            result = planner.step(q_next, t, dt)
            buf.q[done] = q_next
            buf.dtheta[done] = result.dtheta
            buf.attitude_error[done] = result.attitude_error
            buf.ee_error[done] = result.ee_position_error
            q_next = sim.step(q_next, result.dtheta, dt)
            rows = done + 1
        stats.add(planner.robot, buf, rows, prev, lower, upper, v_max, a_max, dt)
        if history is not None:
            history.append(buf.dtheta[:rows].copy())
        prev = buf.dtheta[rows - 1].copy()
        k += rows
        q = q_next
    planner.settings.ee_enabled = ee_on
    final = planner.step(q, _final_targets(base, p_target, R_base), dt)
    end_error = float(np.linalg.norm(final.ee_position_error))
    return stats.result(end_error, time.perf_counter() - wall0, steps)


def _final_targets(base: Targets, p_target: np.ndarray, R_base: np.ndarray) -> Targets:
    return Targets(
        p_world_ee=np.ascontiguousarray(p_target, dtype=float),
        R_world_ee=base.R_world_ee,
        R_world_base=R_base,
        obstacle_center=base.obstacle_center,
        obstacle_radius=base.obstacle_radius,
    )


class _Stats:
    """Running measures over the chunks of one reach."""

    def __init__(self) -> None:
        self.att = 0.0
        self.pos = self.speed = self.acc = 0
        self.worst_pos = 0.0
        self.change = self.change_ratio = 0.0

    def add(self, robot, buf: Buffers, rows, prev, lower, upper, v_max, a_max, dt) -> None:
        theta = np.array([robot.theta(q) for q in buf.q[:rows]])
        dq = buf.dtheta[:rows]
        excess = np.maximum(lower - theta, theta - upper)
        self.pos += int((excess > VIOLATION_TOL).any(axis=1).sum())
        self.worst_pos = max(self.worst_pos, float(excess.max(initial=0.0)))
        self.speed += int((np.abs(dq) > v_max + VIOLATION_TOL).any(axis=1).sum())
        change = np.abs(np.diff(np.vstack((prev, dq)), axis=0))
        self.acc += int((change > a_max * dt + VIOLATION_TOL).any(axis=1).sum())
        self.change = max(self.change, float(change.max(initial=0.0)))
        self.change_ratio = max(self.change_ratio, float((change / (a_max * dt)).max(initial=0.0)))
        self.att = max(self.att, float(np.linalg.norm(buf.attitude_error[:rows], axis=1).max()))

    def result(self, end_error: float, wall: float, steps: int) -> ReachResult:
        return ReachResult(
            end_error=end_error,
            max_attitude_error_deg=math.degrees(self.att),
            position_violations=self.pos,
            worst_position_violation=self.worst_pos,
            speed_violations=self.speed,
            acceleration_violations=self.acc,
            max_command_change=self.change,
            max_command_change_ratio=self.change_ratio,
            wall_time=wall,
            steps=steps,
        )

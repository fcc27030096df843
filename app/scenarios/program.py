"""A scenario's target program: its segments evaluated at any time, vectorised.

:class:`TargetProgram` is the loop's motion for a scenario (``f(t, start) -> Targets``)
and gives whole tables of targets at once (:meth:`TargetProgram.table`, what the batch
runner uses); :class:`TabulatedProgram` samples it once on the control grid.
"""

from __future__ import annotations

import math

import numpy as np

from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import Targets

from .fit import fit_to_robot, singular_path_for
from .format import Scenario, Segment


def _smooth(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cosine ramp s(x) on [0, 1] and its derivative ds/dx (elementwise)."""
    x = np.clip(x, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * x)), 0.5 * np.pi * np.sin(np.pi * x)


class TargetProgram:
    """The scenario's segments as a motion ``f(t, start) -> Targets`` (for ``set_motion``).

    Positions are relative to the end-effector target at ``t = 0`` (``start``); each
    segment begins from the state the previous one ended in, computed once per start.
    """

    def __init__(self, scenario: Scenario, robot: RobotModel) -> None:
        scenario = fit_to_robot(scenario, robot)  # lengths scaled to the robot's reach
        self.scenario = scenario
        self.segments = scenario.segments
        self._velocity = None
        if any(s.kind == "singular_path" for s in self.segments):
            self._velocity = singular_path_for(robot).velocity
        self._cache_key: int | None = None
        self._starts: list[tuple[np.ndarray, np.ndarray]] = []
        self._end: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.eye(3))

    def _prepare(self, start: Targets) -> None:
        key = id(start)
        if key == self._cache_key:
            return
        p, R = np.zeros(3), start.R_world_base.copy()
        self._starts = []
        for seg in self.segments:
            self._starts.append((p.copy(), R.copy()))
            p_end, R_end, _, _ = self._evaluate(seg, np.array([seg.t1 - seg.t0]), p, R)
            p, R = p_end[0], R_end[0]
        self._end = (p, R)
        self._cache_key = key

    def _evaluate(
        self, seg: Segment, tau: np.ndarray, p0: np.ndarray, R0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(offset [m], R_world_base, v_ref [m/s], ω_ref [rad/s]) at the times ``tau`` (K,)
        into ``seg``: arrays (K, 3), (K, 3, 3), (K, 3), (K, 3)."""
        T = seg.t1 - seg.t0
        tau = np.clip(tau, 0.0, T)
        K = tau.shape[0]
        p = np.broadcast_to(p0, (K, 3)).copy()
        R = np.broadcast_to(R0, (K, 3, 3)).copy()
        v = np.zeros((K, 3))
        w = np.zeros((K, 3))
        k, pr = seg.kind, seg.params
        if k == "hold":
            return p, R, v, w
        if k == "line":
            s, ds = _smooth(tau / T)
            delta = pr["to"] - p0
            return p0 + s[:, None] * delta, R, (ds / T)[:, None] * delta, w
        if k == "base_rotation":
            s, ds = _smooth(tau / T)
            axis, angle = pr["axis"], pr["angle"]
            return p, _rotations(axis, s * angle) @ R0, v, (ds / T * angle)[:, None] * axis
        if k == "singular_path":
            assert self._velocity is not None
            return p0 + tau[:, None] * self._velocity, R, v + self._velocity, w
        if k == "circle":
            omega = 2 * np.pi / pr["period"]  # [rad/s] at full speed
            # Phase φ(τ): speed ramps 0 → ω over `ramp`, holds, ramps back to 0 at the end
            # (so the end effector comes to rest where the phase has got to).
            phi, dphi = _ramped_phase(tau, T, pr["ramp"], omega)
            e1, e2, r = pr["e1"], pr["e2"], pr["radius"]  # centre at p0 − r e2
            offset = r * (np.sin(phi)[:, None] * e1 + (np.cos(phi) - 1.0)[:, None] * e2)
            vel = (r * dphi)[:, None] * (np.cos(phi)[:, None] * e1 - np.sin(phi)[:, None] * e2)
            return p0 + offset, R, vel, w
        if k == "wander":
            env, denv = _envelope(tau, T, pr["ramp"])
            arg = pr["omega"][None] * tau[:, None, None] + pr["phase"][None]  # (K, 3, comps)
            base = (pr["amp"] * np.sin(pr["phase"])).sum(axis=1)
            f = (pr["amp"][None] * np.sin(arg)).sum(axis=2) - base
            df = (pr["amp"][None] * pr["omega"][None] * np.cos(arg)).sum(axis=2)
            return p0 + env[:, None] * f, R, denv[:, None] * f + env[:, None] * df, w
        raise AssertionError(k)

    def table(
        self, times: np.ndarray, start: Targets
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The program at every time in ``times`` (K,): ``p_world_ee`` (K, 3),
        ``R_world_base`` (K, 3, 3), ``v_ref_world_ee`` (K, 3), ``omega_ref_world`` (K, 3).

        Before a segment starts the target holds where it will start; after the last
        one it holds where that ended (speeds 0 in both cases).
        """
        self._prepare(start)
        times = np.asarray(times, dtype=float)
        K = times.shape[0]
        p = np.broadcast_to(self._end[0], (K, 3)).copy()
        R = np.broadcast_to(self._end[1], (K, 3, 3)).copy()
        v = np.zeros((K, 3))
        w = np.zeros((K, 3))
        done = np.zeros(K, dtype=bool)
        for seg, (p0, R0) in zip(self.segments, self._starts, strict=True):
            waiting = ~done & (times < seg.t0)
            p[waiting], R[waiting] = p0, R0
            done |= waiting
            inside = ~done & (times < seg.t1)
            if inside.any():
                p[inside], R[inside], v[inside], w[inside] = self._evaluate(
                    seg, times[inside] - seg.t0, p0, R0
                )
            done |= inside
        return start.p_world_ee + p, R, v, w

    def __call__(self, t: float, start: Targets) -> Targets:
        p, R, v, w = self.table(np.array([float(t)]), start)
        # Fields the program does not drive are shared with ``start`` (the loop copies).
        return Targets(
            p_world_ee=p[0],
            R_world_ee=start.R_world_ee,
            R_world_base=R[0],
            omega_ref_world=w[0],
            v_ref_world_ee=v[0],
            obstacle_center=start.obstacle_center,
            obstacle_radius=start.obstacle_radius,
        )


class TabulatedProgram:
    """A program sampled once on the control grid ``t = k·dt`` (one vectorised call, at
    the first call); later calls on the grid are lookups, off-grid calls evaluate."""

    def __init__(self, program: TargetProgram, steps: int, dt: float) -> None:
        self.program, self.steps, self.dt = program, int(steps), float(dt)
        self._start: Targets | None = None
        self._table: tuple[np.ndarray, ...] = ()

    def __call__(self, t: float, start: Targets) -> Targets:
        if start is not self._start:
            times = np.arange(self.steps + 1) * self.dt
            self._table, self._start = self.program.table(times, start), start
        k = int(round(t / self.dt))
        if not (0 <= k <= self.steps and k * self.dt == t):
            return self.program(t, start)
        p, R, v, w = self._table
        return Targets(
            p_world_ee=p[k],
            R_world_ee=start.R_world_ee,
            R_world_base=R[k],
            omega_ref_world=w[k],
            v_ref_world_ee=v[k],
            obstacle_center=start.obstacle_center,
            obstacle_radius=start.obstacle_radius,
        )


def _rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(K, 3, 3) rotations by ``angles`` about the unit ``axis`` (Rodrigues)."""
    Kx = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * Kx + (1.0 - c) * (Kx @ Kx)


def _envelope(tau: np.ndarray, T: float, ramp: float) -> tuple[np.ndarray, np.ndarray]:
    """1 in the middle of the segment, smooth 0 → 1 → 0 over ``ramp`` at both ends."""
    if ramp <= 0:
        return np.ones_like(tau), np.zeros_like(tau)
    s_in, ds_in = _smooth(tau / ramp)
    s_out, ds_out = _smooth((T - tau) / ramp)
    rising, falling = tau < ramp, tau > T - ramp
    env = np.where(rising, s_in, np.where(falling, s_out, 1.0))
    denv = np.where(rising, ds_in / ramp, np.where(falling, -ds_out / ramp, 0.0))
    return env, denv


def _ramped_phase(
    tau: np.ndarray, T: float, ramp: float, w: float
) -> tuple[np.ndarray, np.ndarray]:
    """Phase and rate for a speed profile w·envelope(τ) (integrated in closed form)."""
    if ramp <= 0:
        return w * tau, np.full_like(tau, w)

    # ∫ smooth(x/ramp) dx from 0 to a = a/2 − ramp/(2π) sin(π a / ramp)
    def ramp_integral(a: np.ndarray | float) -> np.ndarray:
        a = np.clip(a, 0.0, ramp)
        return 0.5 * a - ramp / (2 * math.pi) * np.sin(np.pi * a / ramp)

    env, _ = _envelope(tau, T, ramp)
    middle_end = max(T - ramp, ramp)
    full = ramp_integral(ramp)
    phase = np.where(
        tau <= ramp,
        ramp_integral(tau),
        full
        + (np.minimum(tau, middle_end) - ramp)
        # past the middle: the mirror of the ramp-in, ∫ = I(ramp) − I(ramp − (τ − me))
        + np.where(tau > middle_end, full - ramp_integral(ramp - (tau - middle_end)), 0.0),
    )
    return w * phase, w * env

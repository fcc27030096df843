"""Headless scenario runs in compiled batches: the ControlLoop's steps, without Python per step.

``simulate`` runs scenarios here by default (every solver has a compiled path). The
step law is the same code as the loop's (the compiled planner step, then the RKMK4
simulator step, then the momentum residual), only many steps go into one compiled
call (:func:`~space_teleop.planner.batch.run_chunk`). The ordering matches
:class:`~space_teleop.app.loop.ControlLoop` tick for tick: a joint-range change scheduled at step
``k`` applies before step ``k``; the targets of step ``k`` are the scenario program at
``t = k·dt``. Steps run through the Python path (timed for the summary) are: every
``SAMPLE_EVERY``-th step, and any step where a pair needs coal (overlapping shapes or
meshes). ``tests/test_batch.py`` checks that the trace equals the ControlLoop's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from space_teleop.planner.batch import Buffers, run_chunk
from space_teleop.planner.model import RobotModel
from space_teleop.planner.planner import Planner
from space_teleop.planner.simulator import Simulator, momentum_residual
from space_teleop.planner.solvers import SOLVER_NAMES
from space_teleop.planner.types import ROTATION_TOL, Targets, validate_targets

from ..errors import AppError
from ..scenarios import Scenario, TargetProgram, fit_to_robot, initial_theta
from .trace import TraceRecorder

SAMPLE_EVERY = 50  # every this many steps one goes through Planner.step, timed
CHUNK = 2000  # steps per compiled call at most (bounds the per-chunk buffers)


class TargetTable:
    """The scenario program on the control grid, one chunk of steps at a time (one
    vectorised call per chunk: memory stays bounded on long runs)."""

    def __init__(self, program: TargetProgram, base: Targets, dt: float) -> None:
        self.program, self.base, self.dt = program, base, dt
        self.k0 = self.k1 = 0

    def cover(self, k0: int, k1: int, block: int) -> int:
        """Make steps ``k0 .. k1 − 1`` available, loading ``block`` steps from ``k0`` when
        they are not (one program evaluation serves many compiled calls: its fixed cost
        per call was ~1 ms); returns the row of step ``k0``."""
        if not (self.k0 <= k0 and k1 <= self.k1):
            self.load(k0, max(k1, k0 + block))
        return k0 - self.k0

    def load(self, k0: int, k1: int) -> None:
        """Targets of steps ``k0 .. k1 − 1`` (rows 0 .. k1 − k0 − 1 of the arrays)."""
        self.k0, self.k1 = k0, k1
        times = np.arange(k0, k1) * self.dt
        self.p, self.R_base, self.v, self.omega = self.program.table(times, self.base)
        if not (np.isfinite(self.p).all() and np.isfinite(self.v).all()):
            raise AppError("the scenario program produced a non-finite target")
        if not np.isfinite(self.omega).all() or not np.isfinite(self.R_base).all():
            raise AppError("the scenario program produced a non-finite target")
        gram = np.einsum("kji,kjl->kil", self.R_base, self.R_base) - np.eye(3)
        if k1 > k0 and (np.abs(gram).max() > ROTATION_TOL or np.linalg.det(self.R_base).min() < 0):
            raise AppError("the scenario program produced a base target that is not a rotation")

    def at(self, k: int) -> Targets:
        """Step ``k``'s targets (``k`` in the loaded chunk) as a :class:`Targets`."""
        b, i = self.base, k - self.k0
        return Targets(
            p_world_ee=self.p[i].copy(),
            R_world_ee=b.R_world_ee.copy(),
            R_world_base=self.R_base[i].copy(),
            omega_ref_world=self.omega[i].copy(),
            v_ref_world_ee=self.v[i].copy(),
            obstacle_center=b.obstacle_center.copy(),
            obstacle_radius=float(b.obstacle_radius),
        )


def run_scenario_batch(
    robot: RobotModel,
    scenario: Scenario,
    solver: str,
    *,
    rate: float,
    duration: float,
    every: int,
    record_fps: float | None,
    progress: Any,
    on_step: Callable[[int], None] | None,
    trace_names: tuple[str, ...],
) -> tuple[TraceRecorder, list[float], float, Any]:
    """``(trace, planner step times [s], wall time [s], recorder)`` of one scenario run."""
    if solver not in SOLVER_NAMES:
        raise AppError(f"unknown algorithm '{solver}'")
    dt = 1.0 / rate
    steps = int(round(duration * rate))
    scenario = fit_to_robot(scenario, robot)  # its variant, reach-scaled lengths, absolute ranges
    settings = scenario.planner_settings(solver)
    planner = Planner(robot, settings)
    sim = Simulator(robot)
    q = robot.configuration(initial_theta(scenario, robot))
    base = planner.default_targets(q)
    if scenario.obstacle is not None:
        center, radius = scenario.obstacle
        base.obstacle_center, base.obstacle_radius = np.array(center, dtype=float), float(radius)
    validate_targets(base)
    schedule = sorted(
        (int(round(ch.t * rate)), robot.joint_names.index(ch.joint), ch.range_rad)
        for ch in scenario.joint_ranges
        if ch.t < duration
    )
    trace = TraceRecorder(robot, trace_names, steps // every + 1)
    recorder = None
    if record_fps:
        from .recording import SceneRecorder

        recorder = SceneRecorder(robot, base, fps=record_fps)
    wall0 = time.perf_counter()
    table = TargetTable(TargetProgram(scenario, robot), base, dt)
    names, _ = planner.report_labels()
    act_columns = np.array([trace_names.index(n) for n in names], dtype=np.int64)
    size = min(CHUNK, max(steps, 1))
    buf = Buffers.allocate(size, robot.nq, robot.n, len(names))
    step_times: list[float] = []
    next_change = 0
    k = 0
    try:
        while k < steps:
            while next_change < len(schedule) and schedule[next_change][0] <= k:
                _, i, rng = schedule[next_change]
                lo, hi = (robot.lower[i], robot.upper[i]) if rng is None else rng
                planner.set_joint_range(i, lo, hi)
                next_change += 1
            stop = min(steps, k + size)
            if next_change < len(schedule):
                stop = min(stop, schedule[next_change][0])
            sample = (k // SAMPLE_EVERY + 1) * SAMPLE_EVERY  # the next timed step
            chunk0 = k
            # rows used: the compiled steps up to the sample, and the Python step after
            row = table.cover(chunk0, min(stop, sample + 1), min(CHUNK, steps - chunk0))
            if k % SAMPLE_EVERY != 0:
                n_run, q_new = run_chunk(
                    planner, q, 0, min(stop, sample) - chunk0,
                    table.p[row:], table.R_base[row:], table.omega[row:], table.v[row:],
                    base.R_world_ee, base.obstacle_center, float(base.obstacle_radius), dt, buf,
                )  # fmt: skip
                k = chunk0 + n_run
            else:
                q_new = q
            if k < stop:  # a sampled step or one needing coal: the Python path, timed
                targets = table.at(k)
                t0 = time.perf_counter()
                try:
                    result = planner.step(q_new, targets, dt)
                except Exception as exc:  # as the loop engine reports a planner failure
                    raise AppError(f"step {k} (t = {k / rate:.3f} s): {exc}") from exc
                step_times.append(time.perf_counter() - t0)
                row = k - chunk0
                buf.q[row] = q_new
                buf.dtheta[row] = result.dtheta
                buf.attitude_error[row] = result.attitude_error
                buf.ee_error[row] = result.ee_position_error
                buf.activation[row] = result.constraints.activation
                buf.flags[row] = (
                    result.hard_stage_engaged,
                    result.hard_stage_attitude_exact,
                    result.ee_out_of_reach,
                )
                q_new = sim.step(q_new, result.dtheta, dt)
                buf.momentum[row] = momentum_residual(sim, q_new, result.dtheta)
                k += 1
            _record(trace, table, buf, act_columns, planner, chunk0, k, rate, every)
            if recorder is not None:
                for j in range(chunk0, k):
                    if recorder.due(j * dt):
                        recorder.frame(j * dt, buf.q[j - chunk0], table.at(j))
            if on_step is not None:
                for j in range(chunk0, k):
                    on_step(j)
            if progress is not None:
                progress.update(k)
            q = q_new
    except BaseException:
        if recorder is not None:
            recorder.close()
        raise
    wall = time.perf_counter() - wall0
    return trace, step_times, wall, recorder


def _record(
    trace: TraceRecorder,
    table: TargetTable,
    buf: Buffers,
    act_columns: np.ndarray,
    planner: Planner,
    k0: int,
    k1: int,
    rate: float,
    every: int,
) -> None:
    """Rows ``k0 .. k1 − 1`` (those with ``k % every == 0``) into the trace."""
    first = -(-k0 // every) * every
    ks = np.arange(first, k1, every)
    if ks.size == 0:
        return
    rows = ks - k0
    trace.extend(
        t=ks / rate,
        q=buf.q[rows],
        dq=buf.dtheta[rows],
        att_err=buf.attitude_error[rows],
        ee_err=buf.ee_error[rows],
        act_columns=act_columns,
        act=buf.activation[rows],
        target=table.p[ks - table.k0],
        momentum=buf.momentum[rows],
        lower=planner.lower,
        upper=planner.upper,
        hard_stage=buf.flags[rows, 0],
        out_of_reach=buf.flags[rows, 2],
    )

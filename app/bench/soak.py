"""Soak test of the control loop: long random runs, checked at every step.

``space-teleop bench soak --hours 1`` runs one simulated hour at 1 kHz (3.6
million steps) through :meth:`~space_teleop.app.loop.ControlLoop.run_steps`, the step
code the server runs in real time, with the real planner on the default robot:

- the end-effector target wanders between random goals (a new one every 2 s, some
  out of reach) and the base-attitude target wobbles by a few degrees;
- every 1.5 s one joint's range changes: narrowed around the current angle, locked
  (zero width), moved so that it *excludes* the current angle, or restored;
- every 2 s the solver switches to a random one.

Checked at every step: the state and the command are finite; no joint leaves a range
it was inside (by more than 1e-9 rad) and none moves further out of a range it was
outside; no joint exceeds its speed limit; the momentum residual ``‖h − h0‖`` stays
below 1e-9 of the run's momentum scale ``max ‖A_θ θ̇‖``; the planner never fails.
Resident memory (``VmRSS``) is read at the start (after a warm-up second) and at the
end. ``--seconds S`` runs a shorter soak (the test suite runs 10 s).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from space_teleop.planner.kinematics import momentum_scale
from space_teleop.planner.loader import default_robot
from space_teleop.planner.model import RobotModel
from space_teleop.planner.planner import SOLVER_NAMES

from ..errors import AppError
from ..loop.control import ControlLoop
from ..options import add_rate_option, add_robot_options, load_robot

LIMIT_TOL = 1e-9  # [rad] or [m]: allowed excursion past a range the joint was inside
SPEED_TOL = 1e-9  # relative excess over a speed limit
MOMENTUM_TOL = 1e-9  # residual relative to the run's momentum scale
RSS_LIMIT_MB = 20.0  # resident-memory growth allowed over the run
GOAL_EVERY = 2.0  # [s] new end-effector goal
RANGE_EVERY = 1.5  # [s] one joint-range change
SOLVER_EVERY = 2.0  # [s] solver switch
TARGET_EVERY = 10  # [steps] target update while wandering


def rss_mb() -> float:
    """Resident memory of this process [MB] (``VmRSS`` in /proc/self/status; 0 elsewhere)."""
    status = Path("/proc/self/status")
    if not status.exists():  # pragma: no cover - Linux only
        return 0.0
    for line in status.read_text().splitlines():
        if line.startswith("VmRSS:"):
            return float(line.split()[1]) / 1024.0
    return 0.0  # pragma: no cover


@dataclasses.dataclass
class SoakReport:
    """The figures of one soak run (``ok`` says whether every check held)."""

    steps: int = 0
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    nonfinite: int = 0  # steps with NaN/inf in q or θ̇
    limit_violations: int = 0  # joint-steps that left a range or moved further out
    braking_overshoots: int = 0  # joint-steps further out while braking at a_max (allowed)
    speed_violations: int = 0  # joint-steps above the speed limit
    planner_errors: int = 0  # steps the planner failed (arm held)
    notices: int = 0  # commands rejected in the loop
    worst_limit_excess: float = 0.0  # [rad] largest excursion past a range it was inside
    worst_speed_ratio: float = 0.0  # max |θ̇_i| / v_max_i
    worst_momentum_residual: float = 0.0  # [SI] max ‖h − h0‖
    momentum_scale: float = 0.0  # [SI] max ‖A_θ θ̇‖ over the run
    solver_switches: int = 0
    range_changes: int = 0
    ranges_excluding_angle: int = 0
    rss_start_mb: float = 0.0
    rss_end_mb: float = 0.0

    @property
    def momentum_relative(self) -> float:
        return self.worst_momentum_residual / max(self.momentum_scale, 1e-300)

    @property
    def rss_growth_mb(self) -> float:
        return self.rss_end_mb - self.rss_start_mb

    @property
    def step_us(self) -> float:
        return 1e6 * self.wall_seconds / max(self.steps, 1)

    @property
    def ok(self) -> bool:
        return (
            self.nonfinite == 0
            and self.limit_violations == 0
            and self.speed_violations == 0
            and self.planner_errors == 0
            and self.notices == 0
            and self.momentum_relative < MOMENTUM_TOL
            and self.rss_growth_mb < RSS_LIMIT_MB
        )

    def lines(self) -> list[str]:
        return [
            f"steps {self.steps} ({self.sim_seconds:.0f} simulated s) in "
            f"{self.wall_seconds:.1f} s wall ({self.step_us:.0f} µs/step)",
            f"non-finite steps {self.nonfinite} · planner errors {self.planner_errors} · "
            f"rejected commands {self.notices}",
            f"limit violations {self.limit_violations} (braking past a narrowed range, "
            f"allowed: {self.braking_overshoots}; worst excursion "
            f"{self.worst_limit_excess:.2e} rad) · speed violations {self.speed_violations} "
            f"(max |θ̇|/v_max {self.worst_speed_ratio:.6f})",
            f"momentum residual max {self.worst_momentum_residual:.2e} (scale "
            f"{self.momentum_scale:.3g}, relative {self.momentum_relative:.2e})",
            f"solver switches {self.solver_switches} · range changes {self.range_changes} "
            f"({self.ranges_excluding_angle} excluding the current angle)",
            f"RSS start {self.rss_start_mb:.1f} MB · end {self.rss_end_mb:.1f} MB · "
            f"growth {self.rss_growth_mb:+.2f} MB",
            "PASS" if self.ok else "FAIL",
        ]


class _Wander:
    """Random events of the soak: target goals, joint ranges, solver switches."""

    def __init__(self, loop: ControlLoop, rng: np.random.Generator) -> None:
        self.loop, self.rng, self.robot = loop, rng, loop.robot
        t0 = loop.snapshot.targets
        self.home_ee = t0.p_world_ee.copy()
        self.home_base = t0.R_world_base.copy()
        self.start = self.goal = self.home_ee.copy()
        self.goal_t = 0.0
        self.bounded = [i for i, j in enumerate(self.robot.joints) if j.bounded]

    def new_goal(self, t: float, p_now: np.ndarray) -> None:
        self.start, self.goal_t = p_now, t
        radius = 2.5 if self.rng.random() < 0.15 else 0.5  # sometimes out of reach
        self.goal = self.home_ee + self.rng.uniform(-radius, radius, size=3)
        axis = self.rng.normal(size=3)
        angle = np.radians(self.rng.uniform(0.0, 5.0))
        R = pin.exp3(axis / np.linalg.norm(axis) * angle) @ self.home_base
        self.loop.update_targets(R_world_base=R)

    def target(self, t: float) -> np.ndarray:
        s = min(1.0, (t - self.goal_t) / GOAL_EVERY)
        s = 0.5 - 0.5 * np.cos(np.pi * s)  # smooth start and stop
        return self.start + s * (self.goal - self.start)

    def change_range(self, theta: np.ndarray) -> bool:
        """Change one joint's range; True if the new range excludes the current angle."""
        i = int(self.rng.choice(self.bounded))
        lo_u, hi_u = float(self.robot.lower[i]), float(self.robot.upper[i])
        th = float(np.clip(theta[i], lo_u, hi_u))
        kind = self.rng.integers(4)
        if kind == 0:  # narrowed around the current angle
            lo, hi = th - self.rng.uniform(0.05, 0.5), th + self.rng.uniform(0.05, 0.5)
        elif kind == 1:  # locked
            lo = hi = th
        elif kind == 2:  # excluding the current angle, on the side with room
            gap, width = self.rng.uniform(0.02, 0.2), self.rng.uniform(0.0, 0.4)
            if hi_u - th > th - lo_u:
                lo, hi = th + gap, th + gap + width
            else:
                lo, hi = th - gap - width, th - gap
        else:  # restored
            lo, hi = lo_u, hi_u
        lo, hi = max(lo, lo_u), min(hi, hi_u)
        lo = min(lo, hi)
        self.loop.set_joint_range(i, lo, hi)
        return not (lo <= theta[i] <= hi)


def run_soak(
    seconds: float,
    *,
    rate: float = 1000.0,
    seed: int = 0,
    robot: RobotModel | None = None,
    progress: Callable[[SoakReport], None] | None = None,
    progress_every: float = 60.0,
) -> SoakReport:
    """Run the soak for ``seconds`` of simulated time; returns the figures."""
    robot = robot if robot is not None else default_robot()
    rng = np.random.default_rng(seed)
    loop = ControlLoop(robot, rate=rate, momentum_every=1, teaching_every=10**9)
    wander = _Wander(loop, rng)
    report = SoakReport()
    v_max = robot.velocity_limit
    bounded = np.array([j.bounded for j in robot.joints])
    steps = int(round(seconds * rate))
    warmup = min(int(rate), steps // 10)
    goal_every, range_every = int(GOAL_EVERY * rate), int(RANGE_EVERY * rate)
    solver_every = int(SOLVER_EVERY * rate)
    progress_steps = max(1, int(progress_every * rate))
    snap = loop.snapshot
    theta = robot.theta(snap.q)
    prev = np.zeros(robot.n)  # the previous command (the acceleration limit's reference)
    wall0 = time.perf_counter()
    for k in range(steps):
        t = k / rate
        if k == warmup:
            report.rss_start_mb = rss_mb()
        if k % goal_every == 0 and k > 0:
            wander.new_goal(t, wander.target(t))
        if k % TARGET_EVERY == 0:
            loop.update_targets(p_world_ee=wander.target(t))
        if k % range_every == range_every // 2:
            report.range_changes += 1
            report.ranges_excluding_angle += wander.change_range(theta)
        if k % solver_every == solver_every - 1:
            loop.set_solver(str(rng.choice(SOLVER_NAMES)))
            report.solver_switches += 1
        notice_before = snap.notice
        snap = loop.run_steps(1)
        if snap.notice is not None and snap.notice is not notice_before:
            report.notices += 1
        if snap.error is not None:
            report.planner_errors += 1
        q, dtheta = snap.q, snap.dtheta
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dtheta))):
            report.nonfinite += 1
            break  # nothing below means anything on a broken state
        theta_next = robot.theta(q)
        lower, upper = snap.lower, snap.upper  # the bounds this step used
        out_before = np.maximum(lower - theta, 0.0) + np.maximum(theta - upper, 0.0)
        out_after = np.maximum(lower - theta_next, 0.0) + np.maximum(theta_next - upper, 0.0)
        inside = bounded & (out_before <= LIMIT_TOL)
        left = inside & (out_after > LIMIT_TOL)
        further = bounded & ~inside & (out_after > out_before + 1e-12)
        # A range narrowed onto or past a moving joint (a zero-width range locks it
        # where it is): with the acceleration limit the joint brakes at a_max and
        # overshoots (by at most v²/2a) before it comes back; a step out of the range,
        # or further out, is allowed only while the speed drops by the full a_max·dt.
        a_step = loop.main.planner.acceleration_limits / rate
        braking = np.abs(dtheta) <= np.abs(prev) - a_step + 1e-12
        if loop.main.planner.settings.acceleration_limits_enabled:
            report.braking_overshoots += int(np.count_nonzero((left | further) & braking))
            left &= ~braking
            further &= ~braking
        report.limit_violations += int(np.count_nonzero(left | further))
        prev = dtheta.copy()
        if np.any(inside):
            report.worst_limit_excess = max(
                report.worst_limit_excess, float(out_after[inside].max())
            )
        ratio = float(np.max(np.abs(dtheta) / v_max))
        report.worst_speed_ratio = max(report.worst_speed_ratio, ratio)
        report.speed_violations += int(np.count_nonzero(np.abs(dtheta) > v_max * (1 + SPEED_TOL)))
        # The loop's residual (momentum_every=1): ‖h(q, v) − h0‖ after this step.
        report.worst_momentum_residual = max(report.worst_momentum_residual, snap.momentum_residual)
        if k % 10 == 0:  # the planner recomputes robot.data at its next step
            report.momentum_scale = max(report.momentum_scale, momentum_scale(robot, q, dtheta))
        theta = theta_next
        report.steps = k + 1
        if progress is not None and (k + 1) % progress_steps == 0:
            report.sim_seconds = (k + 1) / rate
            report.wall_seconds = time.perf_counter() - wall0
            progress(report)
    report.sim_seconds = report.steps / rate
    report.wall_seconds = time.perf_counter() - wall0
    report.rss_end_mb = rss_mb()
    if report.rss_start_mb == 0.0:
        report.rss_start_mb = report.rss_end_mb
    return report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    length = parser.add_mutually_exclusive_group()
    length.add_argument("--hours", type=float, help="simulated hours (default 1)")
    length.add_argument("--seconds", type=float, help="simulated seconds")
    add_rate_option(parser)
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument(
        "--progress-every", type=float, default=60.0, help="simulated seconds between reports"
    )
    add_robot_options(parser)


def run(args: argparse.Namespace) -> int:
    seconds = args.seconds if args.seconds is not None else 3600.0 * (args.hours or 1.0)
    if not (np.isfinite(seconds) and seconds > 0):
        raise AppError(f"the soak needs a positive duration, got {seconds} s")
    robot = load_robot(args)

    def progress(r: SoakReport) -> None:
        print(
            f"[soak] t = {r.sim_seconds:.0f}/{seconds:.0f} s sim · {r.wall_seconds:.0f} s wall · "
            f"violations {r.limit_violations + r.speed_violations} · non-finite {r.nonfinite} · "
            f"momentum max {r.worst_momentum_residual:.1e} · RSS {rss_mb():.1f} MB",
            flush=True,
        )

    print(
        f"[soak] {seconds:.0f} simulated s at {args.rate:g} Hz "
        f"({int(round(seconds * args.rate))} steps), seed {args.seed}",
        flush=True,
    )
    report = run_soak(
        seconds,
        rate=args.rate,
        seed=args.seed,
        robot=robot,
        progress=progress,
        progress_every=args.progress_every,
    )
    for line in report.lines():
        print(f"[soak] {line}", flush=True)
    return 0 if report.ok else 1

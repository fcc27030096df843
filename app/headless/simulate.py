"""``space-teleop simulate``: run a scenario headless and write trace, summary, plots, recording.

Two engines run the same steps. ``loop`` goes through :class:`~space_teleop.app.loop.ControlLoop`
(``run_steps(1)`` per control step, the code the server runs in real time): the
scenario's target program is the loop's motion, its joint-range changes are loop
commands applied at their times. ``batch`` (:mod:`.batch`, the default) runs the
same sequence in compiled batches, with a trace equal to the loop's
(tests/test_batch.py).
Outputs are written into a temporary directory next to ``--out`` and renamed into
place at the end (:mod:`.output`).
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from space_teleop.planner.model import RobotModel
from space_teleop.planner.planner import SOLVER_NAMES, Planner
from space_teleop.planner.torques import torque_report
from space_teleop.planner.types import PlannerSettings, Targets

from ..errors import AppError
from ..loop.control import ControlLoop
from ..options import (
    add_algorithm_option,
    add_duration_option,
    add_rate_option,
    add_robot_options,
    load_robot,
)
from ..scenarios import (
    BUILTIN,
    Scenario,
    TabulatedProgram,
    TargetProgram,
    check_robot,
    fit_to_robot,
    initial_theta,
    load_scenario,
)
from ..warmup import prepare_kernels
from .output import Progress, commit, prepare_out
from .trace import TraceRecorder

ENGINES = ("auto", "loop", "batch")


class _TimedPlanner:
    """The real planner, with the wall time of every ``step`` recorded (for the summary)."""

    def __init__(self, planner: Planner) -> None:
        self._planner = planner
        self.step_times: list[float] = []

    def step(self, q: np.ndarray, targets: Targets, dt: float):
        t0 = time.perf_counter()
        result = self._planner.step(q, targets, dt)
        self.step_times.append(time.perf_counter() - t0)
        return result

    def __getattr__(self, name: str) -> Any:  # settings, lower, upper, set_solver, ...
        return getattr(self._planner, name)


@dataclass
class RunResult:
    trace: TraceRecorder
    summary: dict[str, Any]
    recorder: Any  # SceneRecorder | None


def constraint_names(planner: Planner) -> tuple[str, ...]:
    """Every constraint the planner can report, in its report order."""
    return planner.constraint_names()


def run_with_progress(
    robot: RobotModel, scenario: Scenario, solver: str, *, rate: float, **options: Any
) -> RunResult:
    """:func:`run_scenario` with a terminal progress bar (shown only on a TTY)."""
    duration = scenario.duration if options.get("duration") is None else options["duration"]
    progress = Progress(f"{scenario.name} / {solver}", int(round(duration * rate)))
    try:
        return run_scenario(robot, scenario, solver, rate=rate, progress=progress, **options)
    finally:
        progress.close()


def run_scenario(
    robot: RobotModel,
    scenario: Scenario,
    solver: str,
    *,
    rate: float = 1000.0,
    duration: float | None = None,
    every: int = 1,
    record_fps: float | None = None,
    progress: Progress | None = None,
    on_step: Callable[[int], None] | None = None,
    engine: str = "auto",
) -> RunResult:
    """Run ``scenario`` with ``solver``; returns trace and summary.

    ``engine``: ``"loop"`` steps a :class:`~space_teleop.app.loop.ControlLoop` (the
    server's code, one Python tick per step); ``"batch"`` runs the same steps in
    compiled batches (:mod:`.batch`); ``"auto"`` is batch.
    """
    if solver not in SOLVER_NAMES:
        raise AppError(f"unknown algorithm '{solver}' (known: {', '.join(SOLVER_NAMES)})")
    if every < 1:
        raise AppError(f"--every must be ≥ 1, got {every}")
    check_robot(scenario, robot)
    scenario = fit_to_robot(scenario, robot)  # its variant, reach-scaled lengths, absolute ranges
    prepare_kernels()
    if engine not in ENGINES:
        raise AppError(f"unknown engine '{engine}' (known: {', '.join(ENGINES)})")
    if engine in ("auto", "batch"):  # every solver has a compiled path
        return _run_batch(
            robot, scenario, solver, rate, duration, every, record_fps, progress, on_step
        )
    settings: PlannerSettings = scenario.planner_settings(solver)
    theta0 = initial_theta(scenario, robot)
    q0 = robot.configuration(theta0)
    timed: dict[str, _TimedPlanner] = {}

    def factory(robot_: RobotModel, settings_: PlannerSettings, h0: np.ndarray | None):
        planner = _TimedPlanner(Planner(robot_, settings_, h0))
        timed["main"] = planner
        return planner

    loop = ControlLoop(
        robot, rate=rate, settings=settings, q0=q0, planner_factory=factory, momentum_every=every
    )
    planner = timed["main"]
    if scenario.obstacle is not None:
        center, radius = scenario.obstacle
        loop.update_targets(obstacle_center=np.array(center), obstacle_radius=radius)
    duration = scenario.duration if duration is None else float(duration)
    steps = int(round(duration * rate))
    loop.set_motion(TabulatedProgram(TargetProgram(scenario, robot), steps, 1.0 / rate))
    schedule = [
        (int(round(ch.t * rate)), robot.joint_names.index(ch.joint), ch.range_rad)
        for ch in scenario.joint_ranges
        if ch.t < duration
    ]
    trace = TraceRecorder(robot, constraint_names(planner._planner), steps // every + 1)
    recorder = None
    if record_fps:
        from .recording import SceneRecorder

        recorder = SceneRecorder(robot, loop.snapshot.targets, fps=record_fps)
    try:
        snap = loop.snapshot
        next_change = 0
        wall0 = time.perf_counter()
        for k in range(steps):
            while next_change < len(schedule) and schedule[next_change][0] <= k:
                _, i, rng = schedule[next_change]
                lo, hi = (robot.lower[i], robot.upper[i]) if rng is None else rng
                loop.set_joint_range(i, lo, hi)
                next_change += 1
            q = snap.q
            snap = loop.run_steps(1)
            if snap.error is not None:
                raise AppError(f"step {k} (t = {k / rate:.3f} s): {snap.error}")
            if snap.notice is not None:  # a rejected range change or a failed motion
                raise AppError(f"step {k} (t = {k / rate:.3f} s): {snap.notice.text}")
            if k % every == 0:
                trace.append(
                    k / rate,
                    q,
                    snap.dtheta,
                    snap.result,
                    snap.targets,
                    snap.momentum_residual,
                    snap.lower,
                    snap.upper,
                )
            if recorder is not None and recorder.due(k / rate):
                recorder.frame(k / rate, q, snap.targets)
            if progress is not None and k % 200 == 0:
                progress.update(k)
            if on_step is not None:
                on_step(k)
        wall = time.perf_counter() - wall0
        if progress is not None:
            progress.update(steps)
    except BaseException:
        if recorder is not None:
            recorder.close()
        raise
    return _result(trace, planner.step_times, wall, recorder, scenario, solver, rate, duration,
                   steps, every, "loop")  # fmt: skip


def _run_batch(
    robot: RobotModel,
    scenario: Scenario,
    solver: str,
    rate: float,
    duration: float | None,
    every: int,
    record_fps: float | None,
    progress: Progress | None,
    on_step: Callable[[int], None] | None,
) -> RunResult:
    from .batch import run_scenario_batch

    duration = scenario.duration if duration is None else float(duration)
    steps = int(round(duration * rate))
    names = constraint_names(Planner(robot, scenario.planner_settings(solver)))
    trace, step_times, wall, recorder = run_scenario_batch(
        robot, scenario, solver, rate=rate, duration=duration, every=every,
        record_fps=record_fps, progress=progress, on_step=on_step, trace_names=names,
    )  # fmt: skip
    if progress is not None:
        progress.update(steps)
    return _result(trace, step_times, wall, recorder, scenario, solver, rate, duration, steps,
                   every, "batch")  # fmt: skip


def _torques(trace: TraceRecorder, rate: float, every: int) -> dict[str, Any] | None:
    """Peak joint torques by inverse dynamics (:mod:`planner.torques`); needs every step
    recorded (``--every 1``): the accelerations are the steps' command changes."""
    if every != 1 or trace.count < 3:
        return None
    k = trace.count
    report = torque_report(trace.robot, trace.q[:k], trace.dq[:k], 1.0 / rate)
    names = [j.name for j in trace.robot.joints]
    return {
        "peak_Nm": {name: float(p) for name, p in zip(names, report.peak, strict=True)},
        "worst_effort_ratio": report.worst_ratio,  # max_i peak_i / effort_i
        "worst_joint": names[report.worst_joint],
        "base_residual": report.base_residual,  # [N, N m] the discretisation's, ≈ 0
    }


def _result(
    trace: TraceRecorder,
    step_times: list[float],
    wall: float,
    recorder: Any,
    scenario: Scenario,
    solver: str,
    rate: float,
    duration: float,
    steps: int,
    every: int,
    engine: str,
) -> RunResult:
    summary = trace.summary()
    summary["torque"] = _torques(trace, rate, every)
    if every == 1 and trace.count > 1:  # per-step command change over a_max·dt
        a_max = Planner(trace.robot, scenario.planner_settings(solver)).acceleration_limits
        change = np.abs(np.diff(trace.dq[: trace.count], axis=0))
        summary["max_accel_ratio"] = float((change / (a_max / rate)).max())
    st = np.array(step_times) * 1e6
    summary.update(
        {
            "scenario": scenario.name,
            "algorithm": solver,
            "rate_hz": rate,
            "duration_s": duration,
            "steps": steps,
            "every": every,
            "planner_step_us": {
                "median": float(np.median(st)) if len(st) else 0.0,
                "p99": float(np.percentile(st, 99)) if len(st) else 0.0,
                "timed_steps": int(len(st)),  # batch: every 50th step and coal steps
            },
            "engine": engine,
            "wall_time_s": wall,
            "realtime_factor": duration / wall if wall > 0 else float("inf"),
            "settings_overrides": scenario.settings,
        }
    )
    return RunResult(trace, summary, recorder)


def write_outputs(result: RunResult, tmp: Path, title: str, plots: bool = True) -> None:
    result.trace.write_csv(tmp / "trace.csv")
    (tmp / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    if plots:
        result.trace.write_plots(tmp / "plots.png", title)
    if result.recorder is not None:
        result.recorder.finish(tmp / "recording.viser")


# ----------------------------------------------------------------------------- CLI


def add_run_options(parser: argparse.ArgumentParser, scenario_required: bool = True) -> None:
    """What one scenario run takes: scenario, algorithm, duration, rate, robot, --out."""
    parser.add_argument(
        "--scenario",
        required=scenario_required,
        help=f"built-in name ({', '.join(BUILTIN)}), its number 1–6, or a scenario file",
    )
    add_algorithm_option(parser)
    add_duration_option(parser, "[s] (default: the scenario's)")
    add_rate_option(parser)
    add_robot_options(parser)
    parser.add_argument("--out", required=True, type=Path, help="output directory")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_run_options(parser, scenario_required=False)
    parser.add_argument(
        "--replay",
        type=Path,
        metavar="FILE",
        help="instead of a scenario: replay a session recording's commands.json (or its "
        "folder) headless; --algorithm, --duration, --rate, --every, --engine do not apply",
    )
    parser.add_argument("--every", type=int, default=1, help="record every N-th step")
    parser.add_argument("--fps", type=float, default=30.0, help="recording frame rate")
    parser.add_argument("--no-recording", action="store_true", help="skip recording.viser")
    parser.add_argument("--no-plots", action="store_true", help="skip plots.png")
    parser.add_argument(
        "--engine",
        default="auto",
        choices=ENGINES,
        help="loop: the server's ControlLoop, one Python tick per step; batch: the same "
        "steps in compiled batches; auto (default): batch",
    )


def run(args: argparse.Namespace) -> int:
    if args.replay is not None:
        if args.scenario is not None:
            raise AppError("simulate takes --scenario or --replay, not both")
        from .replay import run_replay

        return run_replay(args, load_robot(args))
    if args.scenario is None:
        raise AppError("simulate needs --scenario NAME (or --replay FILE)")
    scenario = load_scenario(args.scenario)
    robot = load_robot(args)
    tmp = prepare_out(args.out)
    try:
        result = run_with_progress(
            robot,
            scenario,
            args.algorithm,
            rate=args.rate,
            duration=args.duration,
            every=args.every,
            record_fps=None if args.no_recording else args.fps,
            engine=args.engine,
        )
        write_outputs(result, tmp, f"{scenario.name} — {args.algorithm}", not args.no_plots)
        commit(tmp, args.out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    s = result.summary
    print(
        f"{s['steps']} steps in {s['wall_time_s']:.2f} s wall = {s['realtime_factor']:.2f}× "
        f"real time at {args.rate:g} Hz, {s['engine']} engine (planner step median "
        f"{s['planner_step_us']['median']:.0f} µs, p99 {s['planner_step_us']['p99']:.0f} µs "
        f"over {s['planner_step_us']['timed_steps']} timed steps)"
    )
    print(
        f"attitude error max {s['attitude_err_deg']['max']:.4f}°, "
        f"ee error rms {s['ee_pos_err_mm']['rms']:.2f} mm "
        f"final {s['ee_pos_err_mm']['final']:.2f} mm, "
        f"joint-limit violations {s['joint_limit_violations']['count']}, "
        f"max ‖θ̇‖ {s['max_dtheta_norm']:.3g} rad/s → {args.out}"
    )
    return 0

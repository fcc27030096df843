"""``space-teleop simulate``: run a scenario headless and write trace, summary, plots, recording.

Two engines run the same steps. ``loop`` goes through :class:`~.loop.ControlLoop`
(``run_steps(1)`` per control step, the code the server runs in real time): the
scenario's target program is the loop's motion, its joint-range changes are loop
commands applied at their times. ``batch`` (:mod:`.batch`, the default) runs the
same sequence in compiled batches, with a trace equal to the loop's
(tests/test_batch.py).
Outputs are written into a temporary directory next to ``--out`` and renamed into
place at the end, so a failed or interrupted run never leaves a directory that looks
complete.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from space_teleop.planner.model import RobotModel, default_robot, from_urdf
from space_teleop.planner.planner import SOLVER_NAMES, Planner
from space_teleop.planner.types import PlannerSettings, Targets

from .errors import AppError, check_regular_file
from .loop import ControlLoop
from .scenarios import BUILTIN, Scenario, TabulatedProgram, load_scenario
from .trace import TraceRecorder
from .warmup import prepare_kernels

ENGINES = ("auto", "loop", "batch")

# A directory holding one of these is an earlier output and may be replaced.
MARKERS = ("summary.json", "comparison.json", "demo.json")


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


class Progress:
    """One ``\\r`` line on stderr when it is a terminal; silent otherwise."""

    def __init__(self, label: str, total: int, enabled: bool | None = None) -> None:
        self.label, self.total = label, max(int(total), 1)
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._last = -1.0

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.1 and done < self.total:
            return
        self._last = now
        frac = done / self.total
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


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

    ``engine``: ``"loop"`` steps a :class:`~.loop.ControlLoop` (the server's code, one
    Python tick per step); ``"batch"`` runs the same steps in compiled batches
    (:mod:`.batch`); ``"auto"`` is batch.
    """
    if solver not in SOLVER_NAMES:
        raise AppError(f"unknown algorithm '{solver}' (known: {', '.join(SOLVER_NAMES)})")
    if every < 1:
        raise AppError(f"--every must be ≥ 1, got {every}")
    scenario.check_robot(robot)
    prepare_kernels()
    if engine not in ENGINES:
        raise AppError(f"unknown engine '{engine}' (known: {', '.join(ENGINES)})")
    if engine in ("auto", "batch"):  # every solver has a compiled path
        return _run_batch(
            robot, scenario, solver, rate, duration, every, record_fps, progress, on_step
        )
    settings: PlannerSettings = scenario.planner_settings(solver)
    theta0 = scenario.initial_theta(robot)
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
    loop.set_motion(TabulatedProgram(scenario.motion(robot), steps, 1.0 / rate))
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


# ----------------------------------------------------------------------------- output


def prepare_out(out: Path) -> Path:
    """A fresh temporary directory next to ``out`` (renamed into place by :func:`commit`)."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    if out.exists() and not out.is_dir():
        raise AppError(f"--out '{out}' exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not any((out / m).exists() for m in MARKERS):
        raise AppError(
            f"--out '{out}' is a non-empty directory that is not an earlier space-teleop "
            "output (it would be replaced): choose a new or empty directory"
        )
    return Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=parent))


def commit(tmp: Path, out: Path) -> None:
    """Replace ``out`` by the finished ``tmp`` (the old ``out`` is removed last)."""
    out = Path(out)
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{time.time_ns()}")
        out.rename(old)
    tmp.chmod(0o755)  # mkdtemp makes it private
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def load_robot(urdf: str | None, ee_frame: str | None) -> RobotModel:
    if urdf is None:
        return default_robot()
    if ee_frame is None:
        raise AppError("--robot needs --ee-frame (the end-effector frame's name)")
    robot_file = check_regular_file(urdf, "--robot")
    return from_urdf(robot_file, ee_frame, package_dirs=[robot_file.resolve().parent])


def write_outputs(result: RunResult, tmp: Path, title: str, plots: bool = True) -> None:
    result.trace.write_csv(tmp / "trace.csv")
    (tmp / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    if plots:
        result.trace.write_plots(tmp / "plots.png", title)
    if result.recorder is not None:
        result.recorder.finish(tmp / "recording.viser")


# ----------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        required=True,
        help=f"built-in name ({', '.join(BUILTIN)}), its number 1–6, or a scenario file",
    )
    parser.add_argument("--algorithm", default="hybrid", choices=SOLVER_NAMES)
    parser.add_argument("--duration", type=float, help="[s] (default: the scenario's)")
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    parser.add_argument("--every", type=int, default=1, help="record every N-th step")
    parser.add_argument("--robot", help="URDF file (default: the embedded space robot)")
    parser.add_argument("--ee-frame", help="end-effector frame of --robot")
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
    parser.add_argument("--out", required=True, type=Path, help="output directory")


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.duration is not None and not args.duration > 0:
        raise AppError(f"--duration must be > 0, got {args.duration}")
    if not args.rate > 0:
        raise AppError(f"--rate must be > 0, got {args.rate}")
    robot = load_robot(args.robot, args.ee_frame)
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

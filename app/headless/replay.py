"""``space-teleop simulate --replay FILE``: run a recorded command log again, headless.

The loop is deterministic given its commands at their ticks: a
:class:`~..loop.control.ControlLoop` restored from the log's start state (state,
previous command, targets, settings, bounds, pause, a preset motion in progress) and
fed each command at the start of the tick the robot took it at makes the same steps.
The replay records itself with the same :class:`~..loop.record.StepRecorder`, so its
``trace.csv`` is comparable column by column with the recorded one; when the log's
folder holds that ``trace.csv`` the largest difference is printed (0 for a recording
of the compiled loop; the interpreted loop of a fast start differs in the last bits).
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from space_teleop.planner.model import RobotModel

from ..errors import AppError
from ..loop.control import ControlLoop
from ..loop.presets import make_preset
from ..loop.robot import PlannerFactory
from ..warmup import prepare_kernels
from .command_log import CommandLog, LogError, read_log
from .output import commit, prepare_out
from .session_files import RecordedSession, trace_of, write_scene
from .trace import read_csv


def replay(
    robot: RobotModel, log: CommandLog, planner_factory: PlannerFactory | None = None
) -> RecordedSession:
    """Run ``log`` on ``robot``; the replay's own recording."""
    if tuple(robot.joint_names) != log.joint_names:
        raise LogError(
            f"the command log was recorded with joints {', '.join(log.joint_names)}; this "
            f"robot has {', '.join(robot.joint_names)} (pass the recording's --arm/--urdf)"
        )
    s = log.start
    loop = ControlLoop(
        robot, rate=s.rate, settings=s.snapshot.settings, q0=s.q0, h0=s.h0,
        planner_factory=planner_factory, momentum_every=s.momentum_every,
        teaching_every=s.teaching_every, ghost_every=s.ghost_every,
    )  # fmt: skip
    loop.restore(s.snapshot)
    loop._initial_targets = s.initial_targets.copy()
    if s.motion is not None:  # a preset running when the recording started
        command, start_s, base = s.motion
        loop._motion = make_preset(*command.args)
        loop._motion_start, loop._motion_base = start_s, base.copy()
        loop._motion_command = command
    session = RecordedSession(0)
    loop.start_recording(0, session.add)
    by_tick: dict[int, list] = defaultdict(list)
    for taken in log.commands:
        by_tick[taken.tick].append(taken)
    for tick in range(log.ticks):
        for i, taken in enumerate(by_tick.get(tick, ())):
            try:
                loop.submit(taken.command, taken.origin)
            except (TypeError, ValueError, KeyError, IndexError) as exc:
                raise LogError(
                    f"command '{taken.command.name}' #{i} at tick {tick} has bad arguments "
                    f"({type(exc).__name__}: {exc})"
                ) from None
        loop.run_steps(1)
    loop.stop_recording("replayed")
    return session


def compare_traces(replayed: Path, recorded: Path) -> float:
    """Largest |difference| between two trace files (inf if their shapes differ)."""
    cols_a, a = read_csv(replayed)
    cols_b, b = read_csv(recorded)
    if cols_a != cols_b or a.shape != b.shape:
        return float("inf")
    with np.errstate(invalid="ignore"):
        diff = np.abs(a - b)
    diff[np.isnan(a) & np.isnan(b)] = 0.0
    return float(np.nanmax(diff)) if diff.size else 0.0


def run_replay(args: argparse.Namespace, robot: RobotModel) -> int:
    """The CLI: read (every error before anything is written), replay, write, compare."""
    log = read_log(args.replay)
    source = Path(args.replay)
    recorded = (source if source.is_dir() else source.parent) / "trace.csv"
    prepare_kernels()
    wall0 = time.perf_counter()
    session = replay(robot, log)
    wall = time.perf_counter() - wall0
    tmp = prepare_out(args.out)
    try:
        start = log.start
        rows = session.rows()
        if not rows:
            raise AppError("the command log has no steps to replay")
        trace = trace_of(robot, start, rows)
        trace.write_csv(tmp / "trace.csv")
        summary: dict[str, Any] = trace.summary()
        difference = compare_traces(tmp / "trace.csv", recorded) if recorded.is_file() else None
        summary.update(
            {
                "kind": "replay",
                "replay_of": str(source),
                "rate_hz": start.rate,
                "ticks": log.ticks,
                "steps": session.row_count,
                "commands": len(log.commands),
                "wall_time_s": wall,
                "max_abs_difference_to_recorded": difference,
            }
        )
        if not args.no_plots:
            trace.write_plots(tmp / "plots.png", f"replay of {source.name}")
        if not args.no_recording:
            write_scene(robot, start, rows, tmp / "recording.viser")
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        commit(tmp, args.out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    versus = (
        "no recorded trace.csv next to it to compare"
        if difference is None
        else f"max |replayed − recorded| = {difference:.3g} over {session.row_count} rows"
    )
    print(
        f"replayed {log.ticks} ticks ({session.row_count} steps, {len(log.commands)} "
        f"commands) at {start.rate:g} Hz in {wall:.2f} s wall · {versus} → {args.out}"
    )
    if log.rows != session.row_count:
        print(f"note: the recording has {log.rows} steps, the replay {session.row_count}")
    return 0

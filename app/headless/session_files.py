"""A recorded session's files: the chunks of a :class:`~..loop.record.StepRecorder`
gathered (:class:`RecordedSession`) and written as a run folder.

The folder holds ``trace.csv`` (the columns of ``simulate``, from the loop's own
steps: what the robot did), ``commands.json`` (:mod:`.command_log`: the start state
and every command with its tick, and the link delays), ``summary.json`` and
``recording.viser`` (the scene at 30 frames per second of simulated time). It is
written into a temporary folder next to its final name and renamed at the end
(:mod:`.output`), so a stop or a crash never leaves a half-written session that
looks complete.
"""

from __future__ import annotations

import io
import json
import shutil
import threading
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import Targets

from ..loop.record import RecordStart, StepChunk, TakenCommand, row_shapes
from .command_log import write_log
from .output import commit, prepare_out
from .trace import TraceRecorder

SCENE_FPS = 30.0  # frames per second of simulated time in recording.viser


class RecordedSession:
    """The chunks of one recording, in order: a ``StepRecorder``'s ``emit`` (any thread)."""

    def __init__(self, recording_id: int) -> None:
        self.recording_id = int(recording_id)
        self.start: RecordStart | None = None
        self.commands: list[TakenCommand] = []
        self.ticks = 0
        self.end: str | None = None
        self.done = threading.Event()  # the last chunk arrived
        self._rows: list[dict[str, np.ndarray]] = []
        self._count = 0
        self._lock = threading.Lock()

    def add(self, chunk: StepChunk) -> None:
        if chunk.recording_id != self.recording_id:
            return  # another (an earlier) recording's
        with self._lock:
            if chunk.start is not None:
                self.start = chunk.start
            if chunk.first_row != self._count:  # never expected: the queue keeps order
                raise ValueError(f"chunk at row {chunk.first_row}, expected {self._count}")
            self._rows.append(chunk.rows)
            self._count += len(chunk.rows["t"])
            self.commands.extend(chunk.commands)
            self.ticks = chunk.ticks
            if chunk.end is not None:
                self.end = chunk.end
                self.done.set()

    @property
    def row_count(self) -> int:
        return self._count

    @property
    def duration_s(self) -> float:
        """[s] simulated time recorded (executed steps)."""
        if self.start is None:
            return 0.0
        return self._count / self.start.rate

    def rows(self) -> dict[str, np.ndarray]:
        """Every recorded row, column by column."""
        with self._lock:
            parts = list(self._rows)
        if not parts:
            return {}
        return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


def trace_of(robot: RobotModel, start: RecordStart, rows: dict[str, np.ndarray]) -> TraceRecorder:
    """The rows as a :class:`~.trace.TraceRecorder` (simulate's columns and summary)."""
    count = len(rows["t"]) if rows else 0
    trace = TraceRecorder(robot, start.constraint_names, count)
    if count:
        trace.extend(
            t=rows["t"], q=rows["q"], dq=rows["dq"], att_err=rows["att_err"],
            ee_err=rows["ee_err"], act_columns=np.arange(len(start.constraint_names)),
            act=rows["act"], target=rows["target"], momentum=rows["momentum"],
            lower=rows["lower"], upper=rows["upper"], hard_stage=rows["hard_stage"],
            out_of_reach=rows["out_of_reach"],
        )  # fmt: skip
    return trace


def write_scene(
    robot: RobotModel, start: RecordStart, rows: dict[str, np.ndarray], path: Path
) -> int:
    """``recording.viser`` of the rows at :data:`SCENE_FPS`; returns its frame count."""
    from .recording import SceneRecorder

    recorder = SceneRecorder(robot, start.snapshot.targets, fps=SCENE_FPS)
    try:
        for k in range(len(rows.get("t", ()))):
            t = float(rows["t"][k])
            if recorder.due(t):
                ob = rows["obstacle"][k]
                targets = Targets(
                    p_world_ee=rows["target"][k], R_world_ee=np.eye(3),
                    R_world_base=rows["R_base"][k], obstacle_center=ob[:3],
                    obstacle_radius=float(ob[3]),
                )  # fmt: skip
                recorder.frame(t, rows["q"][k], targets)
    except BaseException:
        recorder.close()
        raise
    frames = recorder.frames
    recorder.finish(path)
    return frames


def write_session(
    out: Path,
    robot: RobotModel,
    session: RecordedSession,
    meta: dict[str, Any],
    *,
    scene: bool = True,
) -> dict[str, Any]:
    """Write the session folder ``out`` (temporary name first); returns its summary."""
    start = session.start
    if start is None:
        raise ValueError("the recording never started (no first chunk)")
    rows = session.rows() or _no_rows(robot, start)
    tmp = prepare_out(out)
    try:
        trace = trace_of(robot, start, rows)
        trace.write_csv(tmp / "trace.csv")
        meta = dict(meta, end=session.end or "incomplete (no last chunk)")
        write_log(tmp / "commands.json", start, session.commands, session.ticks,
                  session.row_count, tuple(robot.joint_names), meta)  # fmt: skip
        summary: dict[str, Any] = trace.summary() if trace.count else {"steps_recorded": 0}
        summary.update(
            {
                "kind": "session recording",
                "rate_hz": start.rate,
                "ticks": session.ticks,
                "steps": session.row_count,
                "duration_s": session.duration_s,
                "commands": len(session.commands),
                "end": meta["end"],
                "stopped_by": meta.get("stopped_by"),  # operator, limit, server stopping
                "link": meta.get("link"),
            }
        )
        if scene:
            summary["recording_frames"] = write_scene(robot, start, rows, tmp / "recording.viser")
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        commit(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


def _no_rows(robot: RobotModel, start: RecordStart) -> dict[str, np.ndarray]:
    shapes = row_shapes(robot.nq, robot.n, len(start.constraint_names))
    return {k: np.zeros((0, *shape), dtype) for k, (shape, dtype) in shapes.items()}


def session_name(now: float | None = None) -> str:
    """``session-YYYYmmdd-HHMMSS`` (UTC) of ``now`` [s, time.time()]."""
    return time.strftime("session-%Y%m%d-%H%M%S", time.gmtime(time.time() if now is None else now))


def unused_folder(runs_dir: Path, name: str) -> Path:
    """``runs_dir/name``, or ``name-2``, ``name-3``, ... if taken."""
    candidate, i = runs_dir / name, 1
    while candidate.exists():
        i += 1
        candidate = runs_dir / f"{name}-{i}"
    return candidate


def zip_folder(folder: Path) -> bytes:
    """The folder's files as one zip archive (in memory), under the folder's name."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.iterdir()):
            if path.is_file():
                archive.write(path, f"{folder.name}/{path.name}")
    return buffer.getvalue()

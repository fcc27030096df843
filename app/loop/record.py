"""Session recording inside the loop: every executed step and every command taken.

A :class:`StepRecorder` is attached to a :class:`~.control.ControlLoop` at a tick
boundary (:meth:`~.control.ControlLoop.start_recording`); from then on the loop hands
it, in its own thread and at its own rate,

- each tick's commands as the loop applied them (:meth:`StepRecorder.taken`: the raw
  :class:`~.messages.Command` objects in submission order, with the recording tick at
  whose start they were applied and, for a command that came over a simulated link, its
  :class:`LinkOrigin`), and
- each executed step (:meth:`StepRecorder.step`): the row ``simulate`` writes to
  ``trace.csv`` (the state *before* the step, the planner's result and command of the
  step, the targets, bounds and momentum figure after it).

Rows go into preallocated arrays of :data:`CHUNK_STEPS` rows (a few slice copies per
step, no allocation); a full chunk is handed to ``emit`` at the end of its tick (in the
loop process: put on a queue of its own, pickled by the queue's feeder thread, so it
never waits behind the snapshots) and a new one is allocated. The first chunk carries
the :class:`RecordStart` (state, motion in progress, loop parameters: what a replay
starts from), the last one the end reason.
Chunk boundaries are tick boundaries, so any prefix of chunks replays exactly.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from space_teleop.planner.types import Targets

from .messages import Command, Snapshot

CHUNK_STEPS = 1000  # rows per chunk: one message a second at 1 kHz
LIMIT = "limit"  # the end reason of a recording that reached its length limit


class LinkOrigin(NamedTuple):
    """Where a command taken over a simulated link came from (app/link)."""

    id: int  # the operator's command id (1, 2, ...)
    t_sent_s: float  # [s] operator send time, on the robot's clock
    delay_up_s: float  # [s] the uplink delay it was sent with
    robot_tick: int  # the robot clock's tick at which the loop took it


class TakenCommand(NamedTuple):
    """One command as the loop applied it."""

    tick: int  # recording tick (0 = the first tick after the start) at whose start it applied
    t_s: float  # [s] the loop's simulated time (executed steps · dt) then
    command: Command
    origin: LinkOrigin | None  # None: not over a link (or not known)


class RecordStart(NamedTuple):
    """What a replay starts from (the loop at the recording's first tick boundary)."""

    snapshot: Snapshot  # the state after the last tick before the recording
    motion: tuple[Command, float, Targets] | None  # (its command, start t_sim [s], base)
    initial_targets: Targets  # what a reset goes back to
    q0: np.ndarray  # (nq,) what a reset goes back to
    h0: np.ndarray  # (6,) [N s, N m s] the momentum the simulator keeps
    rate: float  # [Hz]
    momentum_every: int
    teaching_every: int
    ghost_every: int
    constraint_names: tuple[str, ...]
    wall_time: float  # [s, time.time()] when it started


class StepChunk(NamedTuple):
    """Consecutive recorded steps and the commands taken in their ticks."""

    recording_id: int
    first_row: int  # index of its first row in the recording
    ticks: int  # recording ticks completed at the end of this chunk
    rows: dict[str, np.ndarray]  # column -> (rows, ...) array (see :data:`ROW_SHAPES`)
    commands: list[TakenCommand]
    start: RecordStart | None  # on the first chunk only
    end: str | None  # on the last chunk: why it ended ("stopped", "handover", ...)


def row_shapes(nq: int, n: int, m: int) -> dict[str, tuple[tuple[int, ...], Any]]:
    """Column name -> (shape of one row, dtype) of a chunk's arrays."""
    return {
        "t": ((), float),  # [s] simulated time at the step's start
        "q": ((nq,), float),  # before the step
        "dq": ((n,), float),  # [rad/s] the step's command
        "att_err": ((3,), float),  # [rad]
        "ee_err": ((3,), float),  # [m]
        "act": ((m,), float),
        "target": ((3,), float),  # [m] end-effector target
        "R_base": ((3, 3), float),  # desired base attitude
        "obstacle": ((4,), float),  # centre [m], radius [m]
        "momentum": ((), float),  # [N s] the loop's residual figure
        "lower": ((n,), float),
        "upper": ((n,), float),
        "hard_stage": ((), bool),
        "out_of_reach": ((), bool),
    }


class StepRecorder:
    """Collects one recording's rows and commands; see the module."""

    def __init__(
        self,
        recording_id: int,
        emit: Callable[[StepChunk], None],
        start: RecordStart,
        nq: int,
        n: int,
        chunk_steps: int | None = None,
        max_rows: int | None = None,
    ) -> None:
        self.recording_id = int(recording_id)
        self.max_rows = max_rows  # rows (executed steps) after which it ends by itself
        self._emit = emit
        self._start: RecordStart | None = start
        self.constraint_names = start.constraint_names
        self._index = {name: i for i, name in enumerate(self.constraint_names)}
        self._shapes = row_shapes(nq, n, len(self.constraint_names))
        self._chunk_steps = max(1, int(CHUNK_STEPS if chunk_steps is None else chunk_steps))
        self.ticks = 0  # ticks completed since the start
        self.rows = 0  # rows recorded since the start
        self._first_row = 0
        self._count = 0  # rows in the current chunk
        self._commands: list[TakenCommand] = []
        self._buffers = self._allocate(self._chunk_steps)

    def _allocate(self, capacity: int) -> dict[str, np.ndarray]:
        shapes = self._shapes.items()
        return {k: np.zeros((capacity, *shape), dtype) for k, (shape, dtype) in shapes}

    # ------------------------------------------------------------------ from the loop

    def taken(self, commands: list[tuple[Command, Any]], t_s: float) -> None:
        """The raw commands applied at the start of the current tick."""
        tick = self.ticks
        for command, origin in commands:
            self._commands.append(TakenCommand(tick, t_s, command, origin))

    def step(
        self,
        t_s: float,
        q_before: np.ndarray,
        dtheta: np.ndarray,
        result: Any,
        targets: Targets,
        momentum: float,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> None:
        """One executed step (the loop calls it after the step)."""
        b, k = self._buffers, self._count
        if k == len(b["t"]):  # many single steps in one tick: grow (rare)
            grown = self._allocate(2 * k)
            for name, array in b.items():
                grown[name][:k] = array
            b = self._buffers = grown
        b["t"][k] = t_s
        b["q"][k] = q_before
        b["dq"][k] = dtheta
        b["target"][k] = targets.p_world_ee
        b["R_base"][k] = targets.R_world_base
        b["obstacle"][k, :3] = targets.obstacle_center
        b["obstacle"][k, 3] = targets.obstacle_radius
        b["momentum"][k] = momentum
        b["lower"][k] = lower
        b["upper"][k] = upper
        if result is not None:
            b["att_err"][k] = result.attitude_error
            b["ee_err"][k] = result.ee_position_error
            c = result.constraints
            if c.names == self.constraint_names:
                b["act"][k] = c.activation
            else:  # another solver's rows: by name
                for name, h in zip(c.names, c.activation, strict=True):
                    i = self._index.get(name)
                    if i is not None:
                        b["act"][k, i] = h
            b["hard_stage"][k] = result.hard_stage_engaged
            b["out_of_reach"][k] = result.ee_out_of_reach
        self._count = k + 1

    def tick_done(self) -> bool:
        """End of a tick: hand over a full chunk; True when the recording has reached
        ``max_rows`` and ended (its last chunk says ``"limit"``)."""
        self.ticks += 1
        if self.max_rows is not None and self.rows + self._count >= self.max_rows:
            self._flush(LIMIT)
            return True
        if self._count >= self._chunk_steps:
            self._flush(None)
        return False

    def finish(self, why: str) -> None:
        """End the recording: the last chunk (possibly empty) carries ``why``."""
        self._flush(why)

    def _flush(self, end: str | None) -> None:
        k = self._count
        rows = {name: array[:k] for name, array in self._buffers.items()}
        chunk = StepChunk(
            self.recording_id,
            self._first_row,
            self.ticks,
            rows,
            self._commands,
            self._start,
            end,
        )
        self._start = None
        self._commands = []
        self._first_row += k
        self.rows += k
        self._count = 0
        if end is None:
            self._buffers = self._allocate(self._chunk_steps)
        self._emit(chunk)


def record_start(loop: Any) -> RecordStart:
    """The :class:`RecordStart` of ``loop`` (a ControlLoop) now, at a tick boundary."""
    motion = None
    if loop._motion is not None and loop._motion_command is not None:
        motion = (loop._motion_command, float(loop._motion_start), loop._motion_base.copy())
    planner = loop.planner
    names_of = getattr(planner, "constraint_names", None)
    if callable(names_of):
        names = tuple(names_of())
    else:  # a stand-in planner: the rows of its last result
        result = loop.main.result
        names = () if result is None else tuple(result.constraints.names)
    return RecordStart(
        snapshot=loop.snapshot,
        motion=motion,
        initial_targets=loop._initial_targets.copy(),
        q0=loop.q0.copy(),
        h0=loop.h0.copy(),
        rate=float(loop.rate),
        momentum_every=int(loop._momentum_every),
        teaching_every=int(loop._teaching_every),
        ghost_every=int(loop.ghost_every),
        constraint_names=names,
        wall_time=time.time(),
    )

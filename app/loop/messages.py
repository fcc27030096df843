"""What goes into the control loop (commands) and what comes out (snapshots, notices).

A command is a :class:`Command`: a name and arguments that were validated before it was
made (:mod:`.validation`); :func:`queue` records it in the pending :class:`Commands`,
which the loop applies (and clears) at the start of its next tick. The same commands
travel through a pipe to a loop in another process (:mod:`.process`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from space_teleop.planner.types import PlannerSettings, StepResult, Targets

Motion = Callable[[float, Targets], Targets]
"""A target motion: ``(seconds since start, targets at start) -> targets``."""


class Command(NamedTuple):
    """One validated command for the loop (picklable unless it carries a motion)."""

    name: str  # a key of QUEUE
    args: tuple[Any, ...] = ()


@dataclasses.dataclass
class Commands:
    """Pending commands, applied (and cleared) at the start of the next tick."""

    targets: Targets | None = None
    target_fields: dict[str, Any] = dataclasses.field(default_factory=dict)
    motion: Motion | None = None
    cancel_motion: bool = False
    settings: dict[str, Any] = dataclasses.field(default_factory=dict)
    bounds: dict[int, tuple[float, float]] = dataclasses.field(default_factory=dict)
    solver: str | None = None
    ghost_solver: str | None = None
    ghost_off: bool = False
    paused: bool | None = None
    single_steps: int = 0
    reset: bool = False

    def cancel(self) -> None:
        """Stop a running motion at the next tick (the targets hold)."""
        self.motion = None
        self.cancel_motion = True


def _targets(c: Commands, targets: Targets, keep_motion: bool) -> None:
    c.targets = targets
    if not keep_motion:
        c.cancel()


def _target_fields(c: Commands, fields: dict[str, Any]) -> None:
    c.target_fields.update(fields)
    if not set(fields) <= {"obstacle_center", "obstacle_radius"}:  # the obstacle keeps it
        c.cancel()


def _motion(c: Commands, motion: Motion | None) -> None:
    c.motion = motion
    c.cancel_motion = motion is None


def _preset(c: Commands, name: str, p_world_shoulder: np.ndarray) -> None:
    from .presets import make_preset

    _motion(c, make_preset(name, p_world_shoulder))


def _ghost(c: Commands, solver: str | None) -> None:
    c.ghost_solver = solver
    c.ghost_off = solver is None


def _resume(c: Commands) -> None:
    c.paused = False
    c.single_steps = 0


def _single_step(c: Commands, count: int) -> None:
    c.paused = True
    c.single_steps += count


def _reset(c: Commands) -> None:
    c.reset = True
    c.cancel()
    c.targets = None
    c.target_fields.clear()


QUEUE: dict[str, Callable[..., None]] = {
    "targets": _targets,
    "target_fields": _target_fields,
    "motion": _motion,
    "preset": _preset,
    "settings": lambda c, changes: c.settings.update(changes),
    "joint_range": lambda c, i, lo, hi: c.bounds.__setitem__(i, (lo, hi)),
    "solver": lambda c, name: setattr(c, "solver", name),
    "ghost": _ghost,
    "pause": lambda c: setattr(c, "paused", True),
    "resume": _resume,
    "single_step": _single_step,
    "reset": _reset,
}


def starts_motion(command: Command) -> bool:
    """``command`` starts a target motion (a preset, or a motion that is not None)."""
    return command.name == "preset" or (command.name == "motion" and command.args[0] is not None)


def queue(commands: Commands, command: Command) -> None:
    """Record a validated ``command`` in the pending ``commands``."""
    QUEUE[command.name](commands, *command.args)


class RobotSnapshot(NamedTuple):
    """State of one simulated robot (the comparison robot in :attr:`Snapshot.ghost`)."""

    solver: str
    q: np.ndarray
    dtheta: np.ndarray
    result: StepResult | None
    error: str | None


class Notice(NamedTuple):
    """The latest thing the user should be told (kept until the next one or a reset)."""

    seq: int  # 1, 2, ...: a new notice has a higher number
    source: str  # "command" (rejected in the loop) | "motion" | "planner" | "loop"
    text: str
    step: int  # executed steps when it happened


class Snapshot(NamedTuple):
    """Everything the publisher shows, read without locking the loop."""

    seq: int  # executed steps
    t: float  # simulated time [s]
    q: np.ndarray  # (nq,)
    dtheta: np.ndarray  # (n,) last applied joint velocity
    result: StepResult | None  # last planner result (None before the first step)
    targets: Targets
    settings: PlannerSettings
    lower: np.ndarray  # (n,) current planner bounds
    upper: np.ndarray
    paused: bool
    momentum_residual: float  # ‖h − h0‖ [N s or N m s]
    error: str | None  # last planner error, None after a successful step
    ghost: RobotSnapshot | None
    teaching: Any  # planner.teaching(q) (TeachingInfo), refreshed every few ticks
    notice: Notice | None = None  # last rejected command / failed motion / planner error

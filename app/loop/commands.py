"""The loop's command interface, shared by the loop thread and the loop process.

Each method validates its arguments once (:mod:`.validation` and the planner's
validators) and hands one :class:`~.messages.Command` to :meth:`submit`: the
:class:`~.control.ControlLoop` queues it for its next tick, the
:class:`~.process.LoopProcess` sends it to its child, which queues it unchecked.
Commands are called from any thread (GUI callbacks) and never block for long.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import Targets, check_joint_range, check_setting, validate_targets

from .messages import Command, Motion
from .presets import check_preset
from .validation import (
    check_single_steps,
    check_solver,
    check_target_fields,
)


class LoopCommands:
    """Validated commands; subclasses define :meth:`submit` and :attr:`robot`."""

    robot: RobotModel

    def submit(self, command: Command) -> None:
        raise NotImplementedError

    def set_targets(self, targets: Targets, *, keep_motion: bool = False) -> None:
        """Replace the targets from the next tick on (cancels a preset motion)."""
        self.submit(Command("targets", (validate_targets(targets), keep_motion)))

    def update_targets(self, **fields: Any) -> None:
        """Change some target fields (e.g. ``p_world_ee=...``) at the next tick.

        Cancels a running preset motion (unless only the obstacle changes); fields set
        by different callers merge.
        """
        self.submit(Command("target_fields", (check_target_fields(fields),)))

    def start_preset(self, name: str, p_world_shoulder: np.ndarray) -> None:
        """Start the preset motion ``name`` (see :mod:`.presets`); unknown names raise."""
        shoulder = np.array(p_world_shoulder, dtype=float).reshape(3)
        self.submit(Command("preset", (check_preset(name), shoulder)))

    def set_motion(self, motion: Motion | None) -> None:
        """Start a target motion (or stop it with ``None``: targets hold)."""
        self.submit(Command("motion", (motion,)))

    def update_settings(self, **changes: Any) -> None:
        """Change planner settings fields at the next tick.

        Unknown names and values outside their range raise :class:`InvalidSetting`
        naming the field; nothing of a rejected call is applied.
        """
        checked = {name: check_setting(name, value) for name, value in changes.items()}
        self.submit(Command("settings", (checked,)))

    def set_joint_range(self, i: int, lower: float, upper: float) -> None:
        """Narrow or widen joint ``i``'s bounds (within the URDF's) from the next tick."""
        lo, hi = check_joint_range(self.robot, i, lower, upper)
        self.submit(Command("joint_range", (int(i), lo, hi)))

    def set_solver(self, name: str) -> None:
        """Switch the main solver at the next tick (unknown names raise UnknownSolver)."""
        self.submit(Command("solver", (check_solver(name),)))

    def set_ghost_solver(self, name: str | None) -> None:
        """Run a comparison robot with solver ``name`` from the current state (None: off)."""
        self.submit(Command("ghost", (None if name is None else check_solver(name),)))

    def pause(self) -> None:
        self.submit(Command("pause"))

    def resume(self) -> None:
        self.submit(Command("resume"))

    def single_step(self, count: int = 1) -> None:
        """While paused, execute ``count`` more steps (pauses if running)."""
        self.submit(Command("single_step", (check_single_steps(count),)))

    def reset(self) -> None:
        """Back to the initial state and targets (bounds, settings and solver are kept)."""
        self.submit(Command("reset"))

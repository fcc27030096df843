"""Jog controls: ± steps of the end-effector target along world or tool axes (issue #15),
for a phone or a touch screen where dragging the gizmo is awkward.

:func:`jog_position` is the step's maths; :class:`JogTab` the panel section: a frame
dropdown (``world``: the world axes; ``tool``: the end-effector *target's* own axes, the
ones its gizmo draws), a step field [mm] (:data:`STEP_MIN_MM`–:data:`STEP_MAX_MM`,
default :data:`STEP_DEFAULT_MM`; typed text checked as the other numeric fields, a step
out of range refused with a message) and one −/+ button pair per axis. A press moves
the target shown by the gizmo (:meth:`~.ee_target.EeTarget.shown`) by one step through
:class:`~.ee_target.EeTarget`: sent at once in continuous mode, the pending target in
supervisory mode. The orientation target is kept. No link is needed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import AppError
from .ee_target import EeTarget
from .gate import ClientGate, near_target
from .number_field import NumberField
from .scene import Shown

STEP_DEFAULT_MM = 10.0  # [mm]
STEP_MIN_MM = 0.1  # [mm]
STEP_MAX_MM = 100.0  # [mm]
FRAMES = ("world", "tool")
AXES = {"x": 0, "y": 1, "z": 2}
MINUS = "\u2212"  # the buttons' minus sign
EXPLAIN = (
    "Each press moves the end-effector target by one step: along the **world** axes, or "
    "the **tool** axes (the target's own, as its gizmo draws them). The orientation is "
    "kept; in supervisory mode (Link tab) the pending target moves."
)


class JogError(AppError, ValueError):
    """A jog step or button that cannot be applied (the message says why)."""


def check_step_mm(step_mm: Any) -> float:
    """``step_mm`` [mm] if it is a finite number in [STEP_MIN_MM, STEP_MAX_MM]."""
    try:
        step = float(step_mm)
    except (TypeError, ValueError):
        raise JogError(f"jog step must be a number of mm, got {step_mm!r}") from None
    if not (math.isfinite(step) and STEP_MIN_MM <= step <= STEP_MAX_MM):
        raise JogError(
            f"jog step must be in [{STEP_MIN_MM:g}, {STEP_MAX_MM:g}] mm, got {step_mm!r}"
        )
    return step


def parse_button(label: str) -> tuple[int, float]:
    """``"+x"`` / ``"−z"`` (or ``"-z"``) as (axis index, sign)."""
    text = str(label).replace(MINUS, "-").strip()
    if len(text) != 2 or text[0] not in "+-" or text[1] not in AXES:
        raise JogError(f"unknown jog button {label!r}")
    return AXES[text[1]], (1.0 if text[0] == "+" else -1.0)


def jog_position(
    p_world_ee: Any, R_world_ee: Any, axis: int, sign: float, step_mm: float, frame: str
) -> np.ndarray:
    """The target position [m, world] one step of ``step_mm`` [mm] from ``p_world_ee``
    along ``sign`` · axis ``axis`` (0, 1, 2 = x, y, z) of ``frame``: ``"world"`` or
    ``"tool"`` (the columns of ``R_world_ee``, the target's orientation)."""
    if frame not in FRAMES:
        raise JogError(f"jog frame must be one of {', '.join(FRAMES)}, got {frame!r}")
    if axis not in (0, 1, 2) or sign not in (-1.0, 1.0):
        raise JogError(f"jog axis {axis!r} / sign {sign!r} unknown")
    step_m = 1e-3 * check_step_mm(step_mm)
    p = np.array(p_world_ee, dtype=float).reshape(3)
    direction_world = np.eye(3)[axis] if frame == "world" else np.asarray(R_world_ee)[:, axis]
    return p + sign * step_m * direction_world


class JogTab:
    """Builds the jog controls in the current GUI container; presses go to ``target``."""

    def __init__(
        self,
        gui: Any,
        gate: ClientGate,
        target: EeTarget,
        base_position: Callable[[], np.ndarray],
        on_jog: Callable[[], None] | None = None,
    ) -> None:
        self.gate, self.target = gate, target
        self._base_position = base_position  # [m, world] the satellite's centre, for near_target
        self._on_jog = on_jog
        self.presses = 0  # steps applied
        # The buttons first: on a phone they are what the bottom sheet shows unscrolled.
        self.buttons = {
            name: gui.add_button_group(f"Jog {name}", (f"{MINUS}{name}", f"+{name}"))
            for name in AXES
        }
        self.frame = gui.add_dropdown("Jog frame", FRAMES, initial_value="world")
        self._frame_value = "world"  # the last valid choice
        self.step = NumberField(
            gui, "Jog step [mm]", [STEP_DEFAULT_MM], 2,
            hint=f"one number, {STEP_MIN_MM:g} to {STEP_MAX_MM:g} mm (a bad one is refused)",
        )  # fmt: skip
        self.numbers = {"jog_step": self.step}  # settled with the panel's fields
        self.status = gui.add_markdown("")
        gui.add_markdown(EXPLAIN)
        for group in self.buttons.values():
            gate.on(group, self._on_press, "on_click")
        gate.on(self.step.handle, self._on_step)
        gate.on(self.frame, self._on_frame)
        self.status.content = self.status_text()

    @property
    def step_mm(self) -> float:
        """[mm] the step in force (the field's last valid value)."""
        return float(self.step.shown[0])

    def status_text(self) -> str:
        pose = self.target.shown()
        p = pose.p_world_ee
        where = "pending (not sent)" if self.target.supervisory and self.target.pending else ""
        return (
            f"Target **({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m** {where} · step "
            f"**{self.step_mm:g} mm** along the {self.frame.value} axes"
        )

    def refresh(self, shown: Shown) -> None:
        """The panel's 4 Hz refresh: the target line."""
        shown.set("jog_status", self.status, "content", self.status_text())

    # ------------------------------------------------------------------ callbacks

    def jog(self, label: str) -> np.ndarray:
        """Apply the button ``label`` (``"+x"``, ``"−y"``, …); the new target [m]."""
        axis, sign = parse_button(label)
        with self.target.lock:  # from the target as it is to the moved one, uninterrupted
            pose = self.target.shown()
            frame = self.frame.value
            p = jog_position(pose.p_world_ee, pose.R_world_ee, axis, sign, self.step_mm, frame)
            near_target(p, self._base_position(), "the jogged end-effector target")
            if self._on_jog is not None:
                self._on_jog()
            self.target.move(p_world_ee=p, R_world_ee=pose.R_world_ee)
            self.presses += 1
        return p

    def _on_press(self, event: Any) -> None:
        if self.gate.spectator(event):
            return
        self.gate.command(event, self.jog, event.target.value)

    def _on_step(self, event: Any) -> None:
        if event.client_id is None:  # the echo of the server's own write
            return
        if self.gate.spectator(event):
            self.step.revert()
            return
        now = time.monotonic()
        values = self.step.typed(event, now, self.gate.notify)
        if values is None:  # refused (told), or unfinished (refused later if left so)
            return
        try:
            step = check_step_mm(values[0])
        except JogError as exc:
            self.step.revert()
            self.gate.notify(event, "Rejected", f"'Jog step [mm]': {exc}")
            return
        self.step.remember([step])

    def _on_frame(self, event: Any) -> None:
        if self.gate.spectator(event) or self.frame.value not in FRAMES:
            if self.frame.value != self._frame_value:  # a spectator's, or an unknown one
                self.frame.value = self._frame_value
            return
        self._frame_value = self.frame.value

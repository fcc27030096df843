"""The Limits tab: per bounded joint a range slider (its label shows the current angle),
a "lower, upper" field (a :class:`~.number_field.NumberField`: typed text parsed by the
server, malformed text refused with a message), and "restore URDF range" buttons (per
joint and all).

Every edit goes to the loop as ``set_joint_range`` through the :class:`~.gate.ClientGate`
(the loop checks the range against the URDF's: out-of-range or reversed values are
refused with a notification and the fields show the planner's bounds again).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from space_teleop.planner.model import RobotModel

from ..loop.messages import Snapshot
from .gate import ClientGate
from .number_field import NumberField

RESTORE = "Restore URDF range"
RESTORE_ALL = "Restore all URDF ranges"


def joint_scale(kind: str) -> tuple[float, str]:
    """(display units per SI unit, unit) of a joint kind: degrees, or metres."""
    return (1.0, "m") if kind == "prismatic" else (float(np.rad2deg(1.0)), "°")


class LimitsTab:
    """Builds the tab's elements in the current GUI container; :meth:`refresh` shows the
    planner's bounds and the joint angles."""

    def __init__(
        self,
        gui: Any,
        gate: ClientGate,
        loop: Any,
        robot: RobotModel,
        last_edit: dict[str, float] | None = None,
    ) -> None:
        self.gate, self.loop, self.robot = gate, loop, robot
        self.last_edit = {} if last_edit is None else last_edit  # key -> time of an edit
        gui.add_markdown(
            "Narrow or widen each joint's range within the URDF limits (drag, or type "
            "the lower and upper bound); the planner uses the new bounds at the next "
            "step. **Reset** (Control tab) restores the URDF ranges too."
        )
        self.restore_all = gui.add_button_group("All joints", (RESTORE_ALL,))
        gate.on(self.restore_all, self._on_restore_all, "on_click")
        self.sliders: dict[int, viser.GuiMultiSliderHandle] = {}
        self.fields: dict[int, NumberField] = {}
        self.labels: dict[int, str] = {}
        for i, joint in enumerate(robot.joints):
            if not joint.bounded:
                gui.add_markdown(f"{joint.name}: continuous (no range)")
                continue
            scale, unit = joint_scale(joint.kind)
            lo, hi = float(joint.lower * scale), float(joint.upper * scale)
            step = 0.5 if unit == "°" else 0.005
            label = f"{joint.name} [{unit}]"
            self.labels[i] = label
            slider = gui.add_multi_slider(label, lo, hi, step, (lo, hi), min_range=step)
            field = NumberField(
                gui, f"{joint.name} lower, upper [{unit}]", (lo, hi), 3,
                hint=f"two numbers separated by a comma; URDF range [{lo:.1f}, {hi:.1f}] {unit}",
            )  # fmt: skip
            restore = gui.add_button_group(f"{joint.name} URDF", (RESTORE,))
            gate.on(slider, self._on_range(i, slider, scale))
            gate.on(field.handle, self._on_field(i, field, scale))
            gate.on(restore, self._on_restore(i), "on_click")
            self.sliders[i], self.fields[i] = slider, field

    @property
    def numbers(self) -> dict[str, NumberField]:
        """The lower/upper fields by their key in ``last_edit`` (``limit_field:i``)."""
        return {f"limit_field:{i}": field for i, field in self.fields.items()}

    # ------------------------------------------------------------------ callbacks

    def _send(self, event: Any, i: int, lo: float, hi: float) -> bool:
        return self.gate.command(event, self.loop.set_joint_range, i, lo, hi)

    def _on_range(self, i: int, handle: Any, scale: float) -> Callable[[viser.GuiEvent], None]:
        def callback(event: viser.GuiEvent) -> None:
            if self.gate.spectator(event):
                self.show_bounds(i, self.loop.snapshot)
                return
            lo, hi = (float(v) / scale for v in handle.value)
            # The slider rounds to its step: clamp into the URDF range before sending
            # (only a rounding's worth: a client sending far-out values is refused).
            step = 1.0 / scale
            if self.robot.lower[i] - step <= lo < self.robot.lower[i]:
                lo = float(self.robot.lower[i])
            if self.robot.upper[i] < hi <= self.robot.upper[i] + step:
                hi = float(self.robot.upper[i])
            if not self._send(event, i, lo, hi):
                self.show_bounds(i, self.loop.snapshot)

        return callback

    def _on_field(
        self, i: int, field: NumberField, scale: float
    ) -> Callable[[viser.GuiEvent], None]:
        key = f"limit_field:{i}"

        def callback(event: viser.GuiEvent) -> None:
            if event.client_id is None:  # the echo of the server's own write
                return
            if self.gate.spectator(event):
                self.show_bounds(i, self.loop.snapshot)
                return
            now = time.monotonic()
            self.last_edit[key] = now
            values = field.typed(event, now, self.gate.notify)
            if values is None:
                if not field.pending:  # refused: the field shows the bounds again
                    self.last_edit.pop(key, None)
                return
            lo, hi = (float(v) / scale for v in values)
            if self._send(event, i, lo, hi):
                field.remember(values)
            else:
                self.last_edit.pop(key, None)
                self.show_bounds(i, self.loop.snapshot)

        return callback

    def _on_restore(self, i: int) -> Callable[[viser.GuiEvent], None]:
        def callback(event: viser.GuiEvent) -> None:
            if self.gate.spectator(event):
                return
            if event.target.value != RESTORE:
                self.gate.notify(event, "Rejected", f"unknown action {event.target.value!r}")
                return
            self._send(event, i, float(self.robot.lower[i]), float(self.robot.upper[i]))

        return callback

    def _on_restore_all(self, event: viser.GuiEvent) -> None:
        if self.gate.spectator(event):
            return
        if event.target.value != RESTORE_ALL:
            self.gate.notify(event, "Rejected", f"unknown action {event.target.value!r}")
            return
        self.gate.command(event, self.restore_urdf_ranges)

    def restore_urdf_ranges(self) -> None:
        """Every bounded joint back to its URDF range (the Reset button does this too)."""
        for i in self.sliders:
            self.loop.set_joint_range(i, float(self.robot.lower[i]), float(self.robot.upper[i]))

    # ------------------------------------------------------------------ refresh

    def show_bounds(self, i: int, snap: Snapshot) -> None:
        """Joint ``i``'s slider and fields show the planner's bounds."""
        scale, _ = joint_scale(self.robot.joints[i].kind)
        value = (float(snap.lower[i] * scale), float(snap.upper[i] * scale))
        self.sliders[i].value = value
        self.fields[i].write(value)

    def refresh(self, snap: Snapshot, shown: Any, recent: set[str]) -> None:
        """Bounds from the planner (unless just edited) and each joint's angle in its
        slider's label."""
        theta = self.robot.theta(snap.q)
        for i, slider in self.sliders.items():
            scale, unit = joint_scale(self.robot.joints[i].kind)
            value = (float(snap.lower[i] * scale), float(snap.upper[i] * scale))
            if abs(slider.value[0] - value[0]) > 0.3 or abs(slider.value[1] - value[1]) > 0.3:
                shown.set(f"limit:{i}", slider, "value", value, 1e-3)
            if f"limit_field:{i}" not in recent:
                self.fields[i].show(value, 1e-3)
            angle = round(float(theta[i] * scale), 1 if unit == "°" else 3)
            shown.set(f"limit_label:{i}", slider, "label", f"{self.labels[i]} · now {angle:+g}")

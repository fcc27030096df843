"""Supervisory mode's controls in the Link tab (issue #15): move and wait for long delays.

A checkbox switches :class:`~.ee_target.EeTarget` between continuous and supervisory
mode; *Send* puts the pending target on the uplink, *Discard* drops it; a line says what
is pending, when a command sent now would be taken (robot clock) and the last target
sent. The command queue with its arrival times is the Link tab's in-flight list.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .ee_target import EeTarget, SentTarget
from .gate import ClientGate
from .scene import Shown

SEND, DISCARD = "Send", "Discard"
EXPLAIN = (
    "**Supervisory mode** (move and wait): the gizmo, the jog buttons and the target "
    "fields only change a *pending* target; the phantom previews its motion; **Send** puts "
    "it on the uplink. Switching back to continuous discards a pending target unsent."
)


def _mm(a: np.ndarray, b: np.ndarray) -> float:
    return float(1e3 * np.linalg.norm(np.asarray(a) - np.asarray(b)))


def pending_text(target: EeTarget, now_s: float, delay_up_s: float) -> str:
    """The supervisory line: the mode, what is pending, the last target sent."""
    if not target.supervisory:
        return "Mode: **continuous** (every edit goes on the uplink at once)"
    lines = ["Mode: **supervisory**"]
    pending = target.pending
    if pending is None:
        lines.append("pending target: none (drag the gizmo or jog to make one)")
    else:
        p = pending.p_world_ee
        away = _mm(p, target.commanded().p_world_ee)
        lines.append(
            f"pending target **({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m**, {away:.0f} mm from "
            f"the commanded one: not sent; Send now and it is taken at robot "
            f"t ≈ {now_s + delay_up_s:.2f} s"
        )
    last: SentTarget | None = target.last_send
    if last is not None and not math.isnan(last.t_sent_s):
        lines.append(f"last sent: #{last.command_id} at robot t = {last.t_sent_s:.2f} s")
    return " · ".join(lines)


class SupervisoryControls:
    """Builds the checkbox, the Send/Discard buttons and the pending line."""

    def __init__(self, gui: Any, gate: ClientGate, target: EeTarget, loop: Any) -> None:
        self.gate, self.target, self.loop = gate, target, loop
        # called after switching back to continuous mode (the panel: a drag in progress
        # is then ignored until it ends, Scene.interrupt_drags)
        self.on_continuous: Callable[[], None] | None = None
        gui.add_markdown(EXPLAIN)
        self.checkbox = gui.add_checkbox("Supervisory mode", False)
        self.buttons = gui.add_button_group("Pending target", (SEND, DISCARD))
        self.line = gui.add_markdown(self.text())
        gate.on(self.checkbox, self._on_checkbox)
        gate.on(self.buttons, self._on_button, "on_click")

    def text(self) -> str:
        loop = self.loop
        return pending_text(self.target, loop.now_s(), loop.settings_link.up.delay_s)

    def refresh(self, shown: Shown) -> None:
        shown.set("supervisory_mode", self.checkbox, "value", bool(self.target.supervisory))
        shown.set("supervisory_line", self.line, "content", self.text())

    def _on_checkbox(self, event: Any) -> None:
        if self.gate.spectator(event):
            self.checkbox.value = bool(self.target.supervisory)
            return
        on = bool(self.checkbox.value)
        if on == self.target.supervisory:
            return
        message = self.target.set_supervisory(on)
        if not on and self.on_continuous is not None:
            self.on_continuous()
        if message is not None:
            self.gate.notify(event, "Pending target discarded", message)
        self.line.content = self.text()

    def _on_button(self, event: Any) -> None:
        if self.gate.spectator(event):
            return
        action = event.target.value
        if action == SEND:
            self.gate.command(event, self.target.send)
        elif action == DISCARD:
            self.target.discard()
        else:
            self.gate.notify(event, "Rejected", f"unknown action {action!r}")
            return
        self.line.content = self.text()

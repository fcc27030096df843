"""The Control tab's "Gains and weights" folder: one slider per planner gain, one
checkbox per switch; an edit becomes ``loop.update_settings`` (split out of
:mod:`.panel`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from space_teleop.planner.types import setting_fields

from .gate import ClientGate

# PlannerSettings fields exposed as sliders: (field, label, step); the slider's range is
# the setting's own (planner.types.setting_fields).
GAIN_SLIDERS = (
    ("attitude_gain", "K_b attitude gain [1/s]", 0.1),
    ("attitude_max_rate", "max ‖ω̃‖ [rad/s]", 0.005),
    ("ee_gain", "K_e end-effector gain [1/s]", 0.1),
    ("ee_max_speed", "max ee speed [m/s]", 0.01),
    ("constraint_weight", "constraint weight w_c", 0.5),
    ("constraint_gain", "constraint gain k_c [1/s]", 0.1),
    ("joint_limit_buffer", "joint-limit buffer [rad]", 0.01),
    ("clearance_buffer", "clearance buffer [m]", 0.01),
    ("damping_max", "damping λ_max", 0.005),
)
SWITCHES = (
    ("attitude_enabled", "attitude task"),
    ("joint_limits_enabled", "joint-limit constraints"),
    ("velocity_limits_enabled", "joint-speed constraints"),
    ("clearance_enabled", "clearance constraints"),
    ("hard_stage", "hard stage (final bound enforcement)"),
)


def slider_range(field: str, step: float) -> tuple[float, float]:
    """``(min, max)`` of a setting's slider: its accepted range (an open lower end
    starts one step up)."""
    info = setting_fields()[field]
    return (info.lo if info.lo_inclusive else info.lo + step), info.hi


def build_gains(gui: Any, gate: ClientGate, loop: Any, settings: Any) -> dict[str, Any]:
    """The sliders and checkboxes in the current container, from ``settings``; their
    handles by field name."""
    handles: dict[str, Any] = {}
    for field, label, step in GAIN_SLIDERS:
        lo, hi = slider_range(field, step)
        value = float(np.clip(getattr(settings, field), lo, hi))
        handle = gui.add_slider(label, lo, hi, step, value)
        gate.on(handle, _setting_callback(gate, loop, field, handle))
        handles[field] = handle
    for field, label in SWITCHES:
        handle = gui.add_checkbox(label, bool(getattr(settings, field)))
        gate.on(handle, _setting_callback(gate, loop, field, handle))
        handles[field] = handle
    return handles


def _setting_callback(
    gate: ClientGate, loop: Any, field: str, handle: Any
) -> Callable[[Any], None]:
    def callback(event: Any) -> None:
        if gate.spectator(event):
            handle.value = type(handle.value)(getattr(loop.snapshot.settings, field))
            return
        if not gate.command(event, loop.update_settings, **{field: handle.value}):
            # Keep the last valid value (the loop kept it too).
            handle.value = type(handle.value)(getattr(loop.snapshot.settings, field))

    return callback

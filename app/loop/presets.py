"""Preset target motions: functions ``(seconds since start, targets at start) -> targets``.

They only move targets; the loop evaluates them every tick, so a preset is as smooth
as the control rate. Each one illustrates something: a circle (tracking), a reach
past the workspace (out of reach, joints pressed into their limit zones) and a base
reorientation with the end effector held (attitude changed by arm motion only).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from space_teleop.planner.types import Targets

from ..errors import AppError


def _ramp(t: float, duration: float) -> float:
    """Smooth 0 → 1 over ``duration`` [s] (cosine), then 1."""
    x = float(np.clip(t / duration, 0.0, 1.0))
    return 0.5 * (1.0 - np.cos(np.pi * x))


def circle(radius: float = 0.12, period: float = 12.0) -> Callable[[float, Targets], Targets]:
    """End effector on a horizontal circle through its start position.

    It starts along +y and bends towards −x (into the workspace); on the default robot
    this circle stays clear of algorithmic singularities of the hybrid law.
    """
    e1 = np.array([0.0, 1.0, 0.0])
    e2 = np.array([1.0, 0.0, 0.0])

    def motion(t: float, start: Targets) -> Targets:
        w = 2.0 * np.pi / period  # [rad/s]
        out = start.copy()
        out.p_world_ee = start.p_world_ee + radius * (np.sin(w * t) * e1 + (np.cos(w * t) - 1) * e2)
        out.v_ref_world_ee = radius * w * (np.cos(w * t) * e1 - np.sin(w * t) * e2)  # [m/s]
        return out

    return motion


def reach(
    p_world_shoulder: np.ndarray, distance: float = 1.5, duration: float = 6.0
) -> Callable[[float, Targets], Targets]:
    """Target pulled ``distance`` [m] further out along shoulder → end effector.

    It ends beyond the arm's reach: the arm stretches (elbow into its limit zone) and
    the panel reports the target as out of reach.
    """

    def motion(t: float, start: Targets) -> Targets:
        direction = start.p_world_ee - p_world_shoulder
        direction = direction / max(np.linalg.norm(direction), 1e-9)
        out = start.copy()
        out.p_world_ee = start.p_world_ee + distance * _ramp(t, duration) * direction
        return out

    return motion


def reorient_base(
    angle_deg: float = 4.0, axis: tuple[float, float, float] = (0.0, 1.0, 0.0), duration=10.0
) -> Callable[[float, Targets], Targets]:
    """Base attitude target turned by ``angle_deg`` about a world axis; ee target held.

    Only the arm's reaction turns the base, so a few degrees take large joint motions;
    the default pitch axis is the one the default arm turns the base most easily about
    (largest singular direction of ``J_b`` at home), where the end effector barely moves.
    """
    axis_arr = np.asarray(axis, dtype=float) / np.linalg.norm(axis)

    def motion(t: float, start: Targets) -> Targets:
        out = start.copy()
        angle = np.deg2rad(angle_deg) * _ramp(t, duration)
        out.R_world_base = pin.exp3(angle * axis_arr) @ start.R_world_base
        return out

    return motion


PRESET_NAMES = ("circle", "reach past the workspace", "base reorientation (arm only)")


def check_preset(name: str) -> str:
    """``name`` if it is one of :data:`PRESET_NAMES`; :class:`AppError` otherwise."""
    if name not in PRESET_NAMES:
        raise AppError(f"unknown preset '{name}' (known: {', '.join(PRESET_NAMES)})")
    return name


def make_preset(name: str, p_world_shoulder: np.ndarray) -> Callable[[float, Targets], Targets]:
    """The preset motion called ``name`` (one of :data:`PRESET_NAMES`)."""
    check_preset(name)
    if name == "circle":
        return circle()
    if name == "reach past the workspace":
        return reach(p_world_shoulder)
    return reorient_base()

"""Pure checks of the loop's commands: no planner, no loop, no state.

Targets and settings are checked by the validators next to their types
(:mod:`space_teleop.planner.types`); this module adds what only the loop takes: joint
ranges, solver names, the loop rate and single-step counts. Every check returns the
value to use or raises the package's error naming the problem, so the loop (and the
parent of a loop process, which validates before it sends) calls each exactly once.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from space_teleop.planner.errors import InvalidJointRange, InvalidTarget, UnknownSolver
from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import Targets, check_target_field, setting_fields

from ..errors import AppError

MAX_RATE = 10_000.0  # [Hz] highest loop rate accepted
MAX_SINGLE_STEPS = 100_000
RANGE_TOL = 1e-9  # [rad or m] a bound this far outside the URDF's is rounding, not an error

# Accepted values of the numeric PlannerSettings fields: (lowest, highest, lowest allowed?),
# derived from the settings' own metadata (planner.types).
SETTING_RANGES: dict[str, tuple[float, float, bool]] = {
    name: (info.lo, info.hi, info.lo_inclusive) for name, info in setting_fields().items()
}
_TARGET_FIELDS = frozenset(f.name for f in dataclasses.fields(Targets))


def check_rate(rate: float) -> float:
    """The loop rate [Hz] if it is in (0, MAX_RATE]; :class:`AppError` otherwise."""
    if not (np.isfinite(rate) and 0.0 < rate <= MAX_RATE):
        raise AppError(f"loop rate must be in (0, {MAX_RATE:g}] Hz, got {rate}")
    return float(rate)


def check_joint_range(robot: RobotModel, i: Any, lower: Any, upper: Any) -> tuple[float, float]:
    """Joint ``i``'s new bounds ``(lo, hi)``, clipped to the URDF limits by rounding only.

    A zero-width range (``lower == upper``) is allowed: it locks the joint. A range
    excluding the current angle is allowed too: the planner brings the joint back.
    Raises :class:`InvalidJointRange` for a bad index, non-numbers, a continuous joint,
    non-finite, reversed or out-of-URDF bounds.
    """
    if not isinstance(i, int | np.integer) or not 0 <= i < robot.n:
        raise InvalidJointRange(f"joint index {i!r} out of range 0..{robot.n - 1}")
    try:
        lo, hi = float(lower), float(upper)
    except (TypeError, ValueError):
        raise InvalidJointRange(
            f"joint range needs two numbers, got {lower!r}, {upper!r}"
        ) from None
    i = int(i)
    joint = robot.joints[i]
    lo_urdf, hi_urdf = float(robot.lower[i]), float(robot.upper[i])
    if not joint.bounded:
        raise InvalidJointRange(f"{joint.name}: continuous joint, it has no range")
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise InvalidJointRange(f"{joint.name}: range must be finite, got [{lo}, {hi}]")
    if lo > hi:
        raise InvalidJointRange(f"{joint.name}: lower {lo:.4f} > upper {hi:.4f}")
    if lo < lo_urdf - RANGE_TOL or hi > hi_urdf + RANGE_TOL:
        raise InvalidJointRange(
            f"{joint.name}: [{lo:.4f}, {hi:.4f}] is outside the URDF limits "
            f"[{lo_urdf:.4f}, {hi_urdf:.4f}]"
        )
    return max(lo, lo_urdf), min(hi, hi_urdf)


def solver_names() -> tuple[str, ...]:
    """The planner's solver names (empty if the planner is not built yet)."""
    try:
        from space_teleop.planner.planner import SOLVER_NAMES
    except ModuleNotFoundError:  # pragma: no cover - only while planner/ is being built
        return ()
    return tuple(SOLVER_NAMES)


def check_solver(name: str) -> str:
    """``name`` if the planner has such a solver; :class:`UnknownSolver` otherwise."""
    names = solver_names()
    if names and name not in names:
        raise UnknownSolver(f"unknown solver '{name}' (known: {', '.join(names)})")
    return name


def check_target_fields(fields: dict[str, Any]) -> dict[str, Any]:
    """Validated copies of some :class:`Targets` fields (:class:`InvalidTarget` names one)."""
    checked: dict[str, Any] = {}
    for name, value in fields.items():
        if name not in _TARGET_FIELDS:
            raise InvalidTarget(f"unknown target field '{name}'")
        checked[name] = check_target_field(name, value)
    return checked


def check_single_steps(count: Any) -> int:
    count = int(count)
    if not 0 <= count <= MAX_SINGLE_STEPS:
        raise AppError(f"single_step count must be in 0..{MAX_SINGLE_STEPS}, got {count}")
    return count

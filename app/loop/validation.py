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

from space_teleop.planner.errors import InvalidTarget, UnknownSolver
from space_teleop.planner.types import (
    Targets,
    check_target_field,
    setting_fields,
)

from ..errors import AppError

MAX_RATE = 10_000.0  # [Hz] highest loop rate accepted
MAX_SINGLE_STEPS = 100_000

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

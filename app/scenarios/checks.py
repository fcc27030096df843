"""Field checks of scenario files: every error names the file and the field."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from space_teleop.planner.errors import SpaceTeleopError


class ScenarioError(SpaceTeleopError, ValueError):
    """A scenario file is missing, unreadable or has a bad field."""


class Checker:
    """Field checks that raise :class:`ScenarioError` naming the file and the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, message: str) -> ScenarioError:
        return ScenarioError(f"scenario '{self.source}': {where}: {message}")

    def number(self, value: Any, where: str, *, positive: bool = False, min_: float | None = None):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(where, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(where, f"must be finite, got {value!r}")
        if positive and value <= 0.0:
            raise self.fail(where, f"must be > 0, got {value:g}")
        if min_ is not None and value < min_:
            raise self.fail(where, f"must be ≥ {min_:g}, got {value:g}")
        return value

    def vector(self, value: Any, where: str, size: int = 3, *, unit: bool = False) -> np.ndarray:
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(where, f"expected a list of {size} numbers, got {value!r}")
        out = np.array([self.number(v, f"{where}[{i}]") for i, v in enumerate(value)])
        if unit:
            norm = float(np.linalg.norm(out))
            if norm < 1e-9:
                raise self.fail(where, "must be a non-zero vector")
            out = out / norm
        return out

    def keys(self, obj: Any, where: str, allowed: set[str], required: set[str]) -> dict:
        if not isinstance(obj, dict):
            raise self.fail(where, f"expected an object, got {type(obj).__name__}")
        for key in obj:
            if key not in allowed:
                raise self.fail(
                    f"{where}.{key}" if where else key,
                    f"unknown field (expected one of {', '.join(sorted(allowed))})",
                )
        for key in sorted(required):
            if key not in obj:
                raise self.fail(f"{where}.{key}" if where else key, "missing required field")
        return obj

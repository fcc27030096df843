"""Constraint interface: scalar margins, their Jacobians and smooth activations.

A constraint kind yields ``m`` scalar rows. Row ``i`` has a margin ``c_i`` (distance to
its limit, ≥ 0 on the safe side), an activation ``h_i = raised_cosine(c_i, b_i)`` and,
when active, a task row ``J_i θ̇ ≈ ẋ_i`` that pushes the margin back toward the edge of
its buffer: ``ẋ_i = k_c (b_i − c_i)`` (method §5).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from ..activation import raised_cosine
from ..kinematics import FreeFloatingKinematics
from ..model import RobotModel
from ..types import PlannerSettings, Targets

MAX_DEPTH = 10.0  # rates saturate for violations deeper than this many buffer widths


class ConstraintContext(NamedTuple):
    """What a constraint reads at one step."""

    robot: RobotModel
    kin: FreeFloatingKinematics
    theta: np.ndarray  # (n,) joint coordinates
    dtheta_ref: np.ndarray  # (n,) joint velocity the speed margins are measured on
    lower: np.ndarray  # (n,) current joint bounds
    upper: np.ndarray  # (n,)
    targets: Targets
    settings: PlannerSettings


class ConstraintRows(NamedTuple):
    """All rows of one constraint kind; ``jacobian``/``rate`` only for active rows."""

    names: tuple[str, ...]
    kind: str
    margin: np.ndarray  # (m,)
    activation: np.ndarray  # (m,) h ∈ [0, 1]
    active: np.ndarray  # (k,) indices with h > 0
    jacobian: np.ndarray  # (k, n) rows of the active constraints
    rate: np.ndarray  # (k,) desired rates of the active constraints


class Constraint(ABC):
    """One kind of constraint (joint position, joint speed, clearance)."""

    kind: str

    @abstractmethod
    def names(self) -> tuple[str, ...]:
        """Names of the scalar rows, stable for the constraint's life."""

    @abstractmethod
    def compute_error(self, ctx: ConstraintContext) -> np.ndarray:
        """(m,) margins ``c_i`` (distance to the limit, ≥ 0 on the safe side)."""

    @abstractmethod
    def compute_jacobian(self, ctx: ConstraintContext, rows: np.ndarray) -> np.ndarray:
        """(len(rows), n) ``∂ċ_i/∂θ̇`` for the given rows."""

    @abstractmethod
    def compute_rate(
        self, ctx: ConstraintContext, margin: np.ndarray, rows: np.ndarray
    ) -> np.ndarray:
        """(len(rows),) desired rates ``ẋ_i`` of the given rows (right side of ``J θ̇ ≈ ẋ``)."""

    @abstractmethod
    def evaluate(self, ctx: ConstraintContext) -> ConstraintRows:
        """Margins, activations and the active rows' tasks."""


def inactive_rows(
    constraint: Constraint, ctx: ConstraintContext, margin: np.ndarray
) -> ConstraintRows:
    """Rows of a constraint kind none of whose rows is active (all h = 0)."""
    n = ctx.theta.shape[0]
    return ConstraintRows(
        constraint.names(),
        constraint.kind,
        margin,
        np.zeros(margin.shape[0]),
        _NO_ROWS,
        np.zeros((0, n)),
        _NO_RATES,
    )


_NO_ROWS = np.zeros(0, dtype=int)
_NO_RATES = np.zeros(0)


def push_back_rate(ctx: ConstraintContext, margin: np.ndarray, buffer: float) -> np.ndarray:
    """``k_c (b − c)``: back toward the buffer's edge (saturating beyond MAX_DEPTH·b)."""
    return ctx.settings.constraint_gain * (buffer - np.maximum(margin, -MAX_DEPTH * buffer))


def rows_from_margins(
    constraint: Constraint,
    ctx: ConstraintContext,
    margin: np.ndarray,
    buffer: float | np.ndarray,
) -> ConstraintRows:
    """Standard evaluation: raised-cosine activation and ``ẋ = k_c (b − c)``."""
    if (margin >= buffer).all():  # the common case: nothing in its buffer
        return inactive_rows(constraint, ctx, margin)
    h = raised_cosine(margin, buffer)
    active = np.flatnonzero(h > 0.0)
    if active.size == 0:
        return inactive_rows(constraint, ctx, margin)
    rate = constraint.compute_rate(ctx, margin, active)
    J = constraint.compute_jacobian(ctx, active)
    return ConstraintRows(constraint.names(), constraint.kind, margin, h, active, J, rate)

"""Margins, activations and the stacked rows of every enabled constraint kind.

Row ``i`` of a kind has a margin ``c_i``, an activation ``h_i`` (:mod:`.activation`)
and, when ``h_i > 0``, a task row ``J_i θ̇ ≈ ẋ_i`` weighted ``w_c h_i`` in the
secondary least squares. An ``override`` array (NaN: none) forces chosen
activations, for teaching and for the invariance tests; its layout is the report's
(joint position, clearance, joint speed; only the enabled kinds).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..kernels import kernel
from . import clearance, joint_position, joint_velocity
from .activation import raised_cosine


class ConstraintRows(NamedTuple):
    """Active rows ``J θ̇ ≈ rate`` with weights ``w_c h`` (for the solvers)."""

    J: np.ndarray  # (k, n)
    rate: np.ndarray  # (k,)
    weight: np.ndarray  # (k,)


class Activations(NamedTuple):
    """Margins and activations of one kind (all its rows, active or not)."""

    margin: np.ndarray  # (m,)
    h: np.ndarray  # (m,)


@kernel
def activate(
    margin: np.ndarray, buffer: np.ndarray, enabled: bool, override: np.ndarray
) -> Activations:
    """Raised-cosine activations of ``margin`` (zero when the kind is disabled); NaN in
    ``override`` (same length) keeps the computed value, a number in [0, 1] replaces it."""
    m = margin.shape[0]
    h = np.zeros(m)
    if enabled:
        for k in range(m):
            if margin[k] < buffer[k]:
                h[k] = raised_cosine(margin[k], buffer[k])
    for k in range(m):
        if not math.isnan(override[k]):
            h[k] = min(max(override[k], 0.0), 1.0)
    return Activations(margin, h)


@kernel
def count_active(h: np.ndarray) -> int:
    count = 0
    for k in range(h.shape[0]):
        if h[k] > 0.0:
            count += 1
    return count


@kernel
def position_rows(t, S, K, joints: Activations, pairs: Activations, witness, s) -> ConstraintRows:
    """Rows of the active joint-position and clearance constraints, in that order."""
    n = K.shape[1]
    k_total = count_active(joints.h) + count_active(pairs.h)
    J = np.zeros((k_total, n))
    rate = np.empty(k_total)
    weight = np.empty(k_total)
    r = 0
    for k in range(joints.h.shape[0]):
        if joints.h[k] > 0.0:
            J[r] = joint_position.compute_jacobian(t.bounded, n, k)
            rate[r] = joint_position.compute_rate(joints.margin[k], s)
            weight[r] = s.constraint_weight * joints.h[k]
            r += 1
    for k in range(pairs.h.shape[0]):
        if pairs.h[k] > 0.0:
            J[r] = clearance.compute_jacobian(t, S, K, witness, k)
            rate[r] = clearance.compute_rate(pairs.margin[k], s)
            weight[r] = s.constraint_weight * pairs.h[k]
            r += 1
    return ConstraintRows(J, rate, weight)


@kernel
def speed_rows(dtheta, v_max, speeds: Activations, s) -> ConstraintRows:
    """Rows of the active joint-speed constraints, measured on ``dtheta``."""
    n = dtheta.shape[0]
    k_total = count_active(speeds.h)
    J = np.zeros((k_total, n))
    rate = np.empty(k_total)
    weight = np.empty(k_total)
    r = 0
    for i in range(n):
        if speeds.h[i] > 0.0:
            J[r] = joint_velocity.compute_jacobian(dtheta, i)
            rate[r] = joint_velocity.compute_rate(v_max[i], s)
            weight[r] = s.constraint_weight * speeds.h[i]
            r += 1
    return ConstraintRows(J, rate, weight)


@kernel
def stack(a: ConstraintRows, b: ConstraintRows) -> ConstraintRows:
    """Rows of ``a`` then ``b``."""
    ka, kb = a.J.shape[0], b.J.shape[0]
    n = a.J.shape[1]
    J = np.empty((ka + kb, n))
    rate = np.empty(ka + kb)
    weight = np.empty(ka + kb)
    J[:ka] = a.J
    J[ka:] = b.J
    rate[:ka] = a.rate
    rate[ka:] = b.rate
    weight[:ka] = a.weight
    weight[ka:] = b.weight
    return ConstraintRows(J, rate, weight)

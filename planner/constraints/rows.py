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

from ..kernels import inline_kernel, kernel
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
def smoothstep(x: float) -> float:
    """0 for ``x ≤ 0``, 1 for ``x ≥ 1``, ``3x² − 2x³`` between (C¹)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@inline_kernel
def _row(t, S, K, witness, s, k: int, joint: bool, n: int) -> np.ndarray:
    if joint:
        return joint_position.compute_jacobian(t.bounded, n, k)
    return clearance.compute_jacobian(t, S, K, witness, k)


@kernel
def position_rows(
    t, S, K, joints: Activations, pairs: Activations, witness, s, dtheta_free, forced
) -> ConstraintRows:
    """Rows of the active joint-position and clearance constraints, in that order.

    Two forms [ours]:

    - damper (``s.damper_rows``, the default): a row in its buffer acts only when the
      command without it, ``dtheta_free``, closes the margin faster than ``k_c c``; it
      then asks ``ċ = −k_c c`` (approach the limit no faster than in proportion to the
      margin, back out at that rate past it), weighted ``w_c h g(ξ)`` with ``ξ`` the
      excess approach rate over ``k_c b`` and ``g`` a smoothstep: no row fights a
      motion that leaves, or approaches slowly enough;
    - push-back: the row asks the margin to return to the buffer's edge,
      ``ċ = k_c (b − c)``, weighted ``w_c h``, whatever the motion.

    ``forced`` (joint rows then pair rows): activations overridden by the caller; such a
    row always acts (``g = 1``).
    """
    n = K.shape[1]
    m_j = joints.h.shape[0]
    m = m_j + pairs.h.shape[0]
    J = np.zeros((m, n))
    rate = np.empty(m)
    weight = np.empty(m)
    r = 0
    h_joint, h_pair, c_joint, c_pair = joints.h, pairs.h, joints.margin, pairs.margin
    for k in range(m):
        joint = k < m_j
        h = h_joint[k] if joint else h_pair[k - m_j]
        if h <= 0.0:
            continue
        c = c_joint[k] if joint else c_pair[k - m_j]
        b = s.joint_limit_buffer if joint else s.clearance_buffer
        row = _row(t, S, K, witness, s, k if joint else k - m_j, joint, n)
        if s.damper_rows:
            target = -s.constraint_gain * c
            g = 1.0
            if not forced[k]:
                approach = 0.0
                for a in range(n):
                    approach += row[a] * dtheta_free[a]
                g = smoothstep((target - approach) / (s.constraint_gain * b))
            if g <= 0.0:
                continue
            J[r] = row
            rate[r] = target
            weight[r] = s.constraint_weight * h * g
        else:
            J[r] = row
            if joint:
                rate[r] = joint_position.compute_rate(c, s)
            else:
                rate[r] = clearance.compute_rate(c, s)
            weight[r] = s.constraint_weight * h
        r += 1
    return ConstraintRows(J[:r].copy(), rate[:r].copy(), weight[:r].copy())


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

"""Smooth activation of a constraint as it nears its limit (C¹, no jumps), and the rate
its row asks for. [ours]

For a margin ``m`` (distance to the limit, ≥ 0 on the safe side) and a buffer width
``b``::

    h(m) = 1                          m ≤ 0       (at or past the limit)
    h(m) = ½ (1 + cos(π m / b))       0 < m < b   (in the buffer zone)
    h(m) = 0                          m ≥ b       (inactive)

``h`` and ``dh/dm`` are continuous everywhere (``dh/dm = 0`` at both ends). An active
row asks the margin to return to the buffer's edge: ``ċ = k_c (b − m)``, saturated for
violations deeper than ``MAX_DEPTH`` buffers.
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel

MAX_DEPTH = 10.0  # rates saturate for violations deeper than this many buffer widths


@kernel
def raised_cosine(margin: float, buffer: float) -> float:
    """Activation ``h ∈ [0, 1]`` of one margin (any finite margin is fine)."""
    x = min(max(margin, 0.0), buffer) / buffer  # clip first: no overflow
    return 0.5 * (1.0 + math.cos(math.pi * x))


@kernel
def raised_cosine_derivative(margin: float, buffer: float) -> float:
    """``dh/dm`` (for the smoothness tests)."""
    if margin <= 0.0 or margin >= buffer:
        return 0.0
    return -0.5 * math.pi / buffer * math.sin(math.pi * margin / buffer)


@kernel
def push_back_rate(margin: float, buffer: float, gain: float) -> float:
    """``k_c (b − m)``: back toward the buffer's edge (saturating beyond MAX_DEPTH·b)."""
    return gain * (buffer - max(margin, -MAX_DEPTH * buffer))


def activation(margin: np.ndarray, buffer: float) -> np.ndarray:
    """Vectorised :func:`raised_cosine` for Python callers (reports, tests)."""
    x = np.clip(np.asarray(margin, dtype=float), 0.0, buffer) / buffer
    return 0.5 * (1.0 + np.cos(np.pi * x))

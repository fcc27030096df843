"""Smooth activation of a constraint as it nears its limit (C¹, no jumps).

For a margin ``m`` (distance to the limit, ≥ 0 on the safe side) and a buffer width
``b``::

    h(m) = 1                          m ≤ 0       (at or past the limit)
    h(m) = ½ (1 + cos(π m / b))       0 < m < b   (in the buffer zone)
    h(m) = 0                          m ≥ b       (inactive)

``h`` and ``dh/dm`` are continuous everywhere (``dh/dm = 0`` at both ends). [ours]
"""

from __future__ import annotations

import numpy as np


def raised_cosine(margin: np.ndarray, buffer: float | np.ndarray) -> np.ndarray:
    """Activation ``h ∈ [0, 1]`` for each margin (vectorised; any finite margin is fine)."""
    x = np.clip(np.asarray(margin, dtype=float), 0.0, buffer) / buffer  # clip first: no overflow
    return 0.5 * (1.0 + np.cos(np.pi * x))


def raised_cosine_derivative(margin: np.ndarray, buffer: float | np.ndarray) -> np.ndarray:
    """``dh/dm`` (for tests of smoothness)."""
    m = np.asarray(margin, dtype=float)
    inside = (m > 0.0) & (m < buffer)
    return np.where(inside, -0.5 * np.pi / buffer * np.sin(np.pi * m / buffer), 0.0)

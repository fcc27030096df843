"""Smooth activation: bounds, end values and C¹ continuity (property tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from space_teleop.planner.constraints.activation import (
    activation,
    raised_cosine,
    raised_cosine_derivative,
)

buffers = st.floats(min_value=1e-3, max_value=10.0)
margins = st.floats(min_value=-20.0, max_value=20.0)


@given(margins, buffers)
def test_activation_in_unit_interval(m, b):
    h = float(raised_cosine(m, b))
    assert 0.0 <= h <= 1.0
    if m <= 0:
        assert h == 1.0
    if m >= b:
        assert h == 0.0


@given(margins, buffers)
def test_activation_is_monotone(m, b):
    assert raised_cosine(m, b) >= raised_cosine(m + 0.01 * b, b)


@given(st.floats(min_value=0.0, max_value=1.0), buffers)
def test_derivative_matches_finite_difference(x, b):
    """dh/dm is the derivative of h: central difference, step 1e-6·b, tol 1e-5/b."""
    m, step = x * b, 1e-6 * b
    fd = (raised_cosine(m + step, b) - raised_cosine(m - step, b)) / (2 * step)
    assert abs(fd - raised_cosine_derivative(m, b)) < 1e-5 / b


def test_c1_at_the_buffer_ends():
    """No jump in h or dh/dm entering or leaving the buffer (the cosine's slope is 0)."""
    b = 0.15
    for edge in (0.0, b):
        for side in (-1e-9, 1e-9):
            assert abs(raised_cosine(edge + side, b) - raised_cosine(edge, b)) < 1e-12
            assert abs(raised_cosine_derivative(edge + side, b)) < 1e-6
    assert np.isclose(raised_cosine(b / 2, b), 0.5)


def test_extreme_margins_do_not_overflow():
    """Margins of ±1e307 (a blown-up baseline's speeds) give h without overflow warnings,
    in the kernel the step uses and in the vectorised copy reports use."""
    margins = [-1e307, 1e307, -np.inf, np.inf]
    with np.errstate(all="raise"):
        h = activation(np.array(margins), 0.01)
    np.testing.assert_array_equal(h, [1.0, 0.0, 1.0, 0.0])
    assert [raised_cosine(m, 0.01) for m in margins] == [1.0, 0.0, 1.0, 0.0]

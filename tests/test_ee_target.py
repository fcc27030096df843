"""The end-effector target router's memory of a quick series (app/sandbox/ee_target.py)."""

from __future__ import annotations

from collections import deque

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from space_teleop.app.sandbox.ee_target import EePose, Series

POOL = [  # a few poses, so that a drawn one is often in the series
    EePose(np.array([1.0, 0.1 * k, 0.5]), np.eye(3) if k % 2 else np.diag([1.0, -1.0, -1.0]))
    for k in range(6)
]


def _reference_shows_earlier(chain: deque[EePose], pose: EePose) -> bool:
    """The rule as it was written before (a deque, allclose one by one)."""
    return any(
        np.allclose(pose.p_world_ee, p.p_world_ee, rtol=0.0, atol=1e-9)
        and np.allclose(pose.R_world_ee, p.R_world_ee, rtol=0.0, atol=1e-9)
        for p in list(chain)[:-1]
    )


@settings(max_examples=200, deadline=None)
@given(
    size=st.integers(2, 6),
    ops=st.lists(st.tuples(st.sampled_from(["append", "clear", "ask"]), st.integers(0, 5))),
)
def test_series_answers_as_the_deque_did(size: int, ops: list[tuple[str, int]]) -> None:
    """Appends (wrapping the ring), clears and questions in any order: the same answers
    and length as a deque of ``size`` scanned with allclose (the old code)."""
    series, chain = Series(size), deque(maxlen=size)
    for op, k in ops:
        if op == "append":
            series.append(POOL[k])
            chain.append(POOL[k])
        elif op == "clear":
            series.clear()
            chain.clear()
        else:
            assert series.shows_earlier(POOL[k]) == _reference_shows_earlier(chain, POOL[k])
        assert len(series) == len(chain)


def test_a_pose_within_1e_9_is_the_same_and_one_beyond_is_not() -> None:
    series = Series(4)
    series.append(POOL[0])
    series.append(POOL[1])  # the newest: not "earlier"
    assert not series.shows_earlier(POOL[1])
    near = EePose(POOL[0].p_world_ee + 0.9e-9, POOL[0].R_world_ee.copy())
    far = EePose(POOL[0].p_world_ee + [0.0, 0.0, 2e-9], POOL[0].R_world_ee.copy())
    assert series.shows_earlier(near) and not series.shows_earlier(far)
    tilted = EePose(POOL[0].p_world_ee.copy(), POOL[0].R_world_ee + 2e-9)
    assert not series.shows_earlier(tilted)

"""Search for a reach the law alone does not find: reconfigure first, then reach. [ours]

The local law moves the end effector greedily; with the attitude held the joints keep
to a nearly integrable family of motions, and a greedy path can end at a fold of its
image (σ_k(J_g P) → 0, an algorithmic singularity) short of a target that the same
law reaches from another arm configuration (README, "Reach"). The search tries the
law from differently reconfigured arms: each candidate first moves the joints toward
a posture θ_bias inside the reaction null space for ``release`` seconds (the
end-effector task off, the posture reference of :mod:`planner.tasks.posture` in the
secondary: the attitude stays the strict primary task), then lets the law reach the
target in the time that is left. Candidate 0 is the law alone;
the others are seeded draws. A candidate is a rollout of the planner's own compiled
steps in the simulator, so the attitude, bounds and acceleration limits of a found
reach are those a live run has, and following the winner reproduces it exactly.

Two uses: the sweep's *ceiling* (a generous number of candidates on every target:
how many are reachable with the attitude held), and *planned* mode (a few candidates
when a target is set, stopping at the first within 5 mm; the sandbox then runs the
winning schedule).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..planner import Planner
from ..simulator import Simulator
from .episode import SUCCESS_RADIUS, PostureBias, ReachResult, run_reach

RANGE_SHARE = 0.8  # θ_bias is drawn in the central 80 % of each joint's range
MAX_OFFSET = 1.5  # [rad] ... and within this of the start posture
RELEASE = (0.2, 0.6)  # share of the move time spent reconfiguring (the reach has the rest)


class SearchResult(NamedTuple):
    """The best reach found and how it was found."""

    result: ReachResult  # the chosen candidate's reach
    candidate: int  # 0: the law alone
    bias: PostureBias | None  # None for the law alone
    tried: int  # candidates run
    law_alone: ReachResult  # candidate 0
    wall_time: float  # [s] the whole search


def draw_biases(
    planner: Planner, q0: np.ndarray, count: int, move: float, seed: int
) -> list[PostureBias]:
    """``count`` seeded reconfigurations around the start posture, inside the ranges."""
    rng = np.random.default_rng(seed)
    theta0 = planner.robot.theta(q0)
    lower, upper = planner.lower, planner.upper
    bounded = np.isfinite(lower) & np.isfinite(upper)  # continuous joints: ± MAX_OFFSET
    lower, upper = np.where(bounded, lower, 0.0), np.where(bounded, upper, 0.0)
    mid = np.where(bounded, 0.5 * (lower + upper), theta0)
    half = np.where(bounded, 0.5 * RANGE_SHARE * (upper - lower), MAX_OFFSET)
    lo = np.maximum(mid - half, theta0 - MAX_OFFSET)
    hi = np.minimum(mid + half, theta0 + MAX_OFFSET)
    hi = np.maximum(lo, hi)
    return [
        PostureBias(rng.uniform(lo, hi), float(rng.uniform(*RELEASE) * move)) for _ in range(count)
    ]


def search_reach(
    planner: Planner,
    sim: Simulator,
    q0: np.ndarray,
    p_target: np.ndarray,
    *,
    move: float = 5.0,
    hold: float = 3.0,
    rate: float = 1000.0,
    candidates: int = 8,
    seed: int = 0,
    first_success: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> SearchResult:
    """The law alone, then up to ``candidates`` reconfigured reaches; the best one.

    ``first_success``: stop at the first candidate within 5 mm with the attitude held
    (planned mode); otherwise run them all (the best end error wins). ``progress``:
    called with (candidate about to run, candidates) before each (0: the law alone).
    """
    wall0 = time.perf_counter()
    kw = {"move": move, "hold": hold, "rate": rate}
    if progress is not None:
        progress(0, candidates)
    alone = run_reach(planner, sim, q0, p_target, **kw)
    best, best_i, best_bias = alone, 0, None
    tried = 1
    if not (first_success and _succeeded(alone)):
        for i, bias in enumerate(draw_biases(planner, q0, candidates, move, seed), start=1):
            if progress is not None:
                progress(i, candidates)
            result = run_reach(planner, sim, q0, p_target, **kw, posture=bias)
            tried += 1
            if _better(result, best):
                best, best_i, best_bias = result, i, bias
            if first_success and _succeeded(best):
                break
    return SearchResult(best, best_i, best_bias, tried, alone, time.perf_counter() - wall0)


def _succeeded(r: ReachResult) -> bool:
    return r.end_error < SUCCESS_RADIUS and _clean(r)


def _clean(r: ReachResult) -> bool:
    return r.position_violations == 0 and r.speed_violations == 0 and r.acceleration_violations == 0


def _better(a: ReachResult, b: ReachResult) -> bool:
    """``a`` beats ``b``: clean before unclean, then the smaller end error."""
    if _clean(a) != _clean(b):
        return _clean(a)
    return a.end_error < b.end_error

"""Why the end effector is not at its target: one line from what a step already reports.

Used by the sandbox's Control tab (every panel refresh) and by a headless run's summary
(``summary.json``'s ``why``). The reasons, checked in this order once the error exceeds
:data:`THRESHOLD_MM`:

- **out of reach**: the planner flags the target beyond the arm's reach;
- **closing in** (not a fault): the error shrinks (fast enough to be gone within
  :data:`MAX_ETA_S`); **speed-limited** when it shrinks at the end-effector speed cap;
- the error does not shrink and **a constraint holds the arm** (the most active one,
  "range narrowed" when its joint's range is narrower than the URDF's);
- **near an algorithmic singularity** (σ_k(J_g P)/σ_min(J_g) below 0.1);
- **stalled**: none of the above explains it (the hard stage clipping, if engaged).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

THRESHOLD_MM = 10.0  # [mm] ee error below which nothing needs explaining
WINDOW_S = 1.0  # [s] the closing rate is measured over this much history
PROGRESS_MM_S = 2.0  # [mm/s] a closing rate below this is no progress
MAX_ETA_S = 30.0  # [s] closing slower than error / this is a creep, not progress
SPEED_FRACTION = 0.8  # of the ee speed cap: closing this fast is "speed-limited"
AS_NEAR = 0.1  # algorithmic-singularity distance below which it is named


@dataclass(frozen=True)
class Why:
    """The reason, as a short ``kind`` (for tests and traces) and a sentence."""

    kind: str  # out_of_reach | speed_limited | closing | limited | singularity | paused | stalled
    text: str


@dataclass(frozen=True)
class ActiveConstraint:
    """One constraint with h > 0 (its name, activation and whether at its limit)."""

    name: str
    activation: float
    at_limit: bool


def closing_rate(times: Iterable[float], errors_mm: Iterable[float]) -> float | None:
    """[mm/s] how fast the error shrank over the last :data:`WINDOW_S` of history
    (positive: closing in); None with less than half a window of history."""
    t, e = list(times), list(errors_mm)
    if len(t) < 2:
        return None
    k = len(t) - 1
    j = k
    while j > 0 and t[k] - t[j - 1] <= WINDOW_S:
        j -= 1
    span = t[k] - t[j]
    if span < 0.5 * WINDOW_S:
        return None
    return (e[j] - e[k]) / span


def explain(
    ee_mm: float,
    *,
    out_of_reach: bool,
    active: list[ActiveConstraint],
    narrowed: set[str] | frozenset[str] = frozenset(),
    as_distance: float | None = None,
    rate_mm_s: float | None = None,
    ee_max_speed: float | None = None,
    hard_stage: bool = False,
    paused: bool = False,
) -> Why | None:
    """The reason the error ``ee_mm`` [mm] persists, or None when it is small.

    ``rate_mm_s``: :func:`closing_rate` (None: unknown, taken as no progress);
    ``ee_max_speed`` [m/s]: the cap; ``narrowed``: joints whose range is narrowed;
    ``paused``: the loop is paused (no progress is expected then).
    """
    if ee_mm <= THRESHOLD_MM:
        return None
    if out_of_reach:
        return Why(
            "out_of_reach",
            f"out of reach: the target is beyond the arm's reach ({ee_mm:.0f} mm short); "
            "the arm stretches toward it",
        )
    if paused:
        rate_mm_s = None
    if rate_mm_s is not None and rate_mm_s >= max(PROGRESS_MM_S, ee_mm / MAX_ETA_S):
        eta = ee_mm / rate_mm_s
        if ee_max_speed is not None and rate_mm_s >= SPEED_FRACTION * 1e3 * ee_max_speed:
            return Why(
                "speed_limited",
                f"speed-limited: closing at the ee speed cap ({1e3 * ee_max_speed:.0f} mm/s), "
                f"about {eta:.0f} s to go",
            )
        return Why("closing", f"closing in at {rate_mm_s:.0f} mm/s, about {eta:.0f} s to go")
    if active:
        top = max(active, key=lambda c: (c.at_limit, c.activation))
        state = "at its limit" if top.at_limit else f"in its buffer, h = {top.activation:.3g}"
        joint = top.name.split(" ")[0]
        note = " — its range is narrowed (Limits tab)" if joint in narrowed else ""
        more = f" (+{len(active) - 1} more)" if len(active) > 1 else ""
        return Why("limited", f"limited by **{top.name}** ({state}){note}{more}")
    if as_distance is not None and as_distance < AS_NEAR:
        return Why(
            "singularity",
            f"near an algorithmic singularity: σ_k(J_g P)/σ_min(J_g) = {as_distance:.3f} "
            f"(< {AS_NEAR:g}): the end-effector task has little room left in the "
            "attitude task's null space",
        )
    if paused:
        return Why("paused", f"paused with the target {ee_mm:.0f} mm away: press Resume or Step")
    clipped = "; the hard stage clips the command" if hard_stage else ""
    return Why(
        "stalled",
        f"stalled: the error ({ee_mm:.0f} mm) is not shrinking and no constraint is "
        f"active{clipped}",
    )

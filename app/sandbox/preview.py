"""The supervisory preview: the pending end-effector target's motion played on the
phantom before it is sent (issue #15).

The preview is the robot's law (a :class:`~..loop.control.ControlLoop` of its own, made by
:meth:`~..link.live.LinkedLoop.preview_loop`) restored from the phantom's predicted state
(the state the robot will have when a command sent now arrives), given the pending
target, and stepped at the pace of wall time, one publish frame's worth of steps at a
time, for at most :data:`PREVIEW_S`; it then holds :data:`HOLD_S` and plays again from
the prediction of that moment. A change of the pending target starts it again (at most
every :data:`RESTART_GAP_S`, so a drag does not rebuild it at every update). So the
phantom shows what Send would do now, without anything going on the uplink.
"""

from __future__ import annotations

import math
from typing import Any

from ..loop.messages import Snapshot
from .ee_target import EeTarget

PREVIEW_S = 6.0  # [s] of robot time played per preview
HOLD_S = 1.0  # [s] the preview's last state stays on screen before it plays again
RESTART_GAP_S = 0.2  # [s, wall] at most one restart this often while the target changes
MAX_FRAME_S = 0.1  # [s] of robot time stepped per frame at most (a late frame lags)


class MotionPreview:
    """Call :meth:`frame` every publish; it returns the preview's state or None."""

    def __init__(self, loop: Any) -> None:
        self._loop = loop
        self._control: Any = None  # made on first use (a planner of its own)
        self.seq = -1  # the pending target's change counter previewed
        self.started = -math.inf  # [s, wall] of the running preview's start
        self.steps = 0  # steps run since then
        self.snapshot: Snapshot | None = None  # the preview's last state (None: off)
        self.restarts = 0

    @property
    def active(self) -> bool:
        return self.snapshot is not None

    def frame(self, target: EeTarget, now: float, predicted: Snapshot) -> Snapshot | None:
        """The preview's state at wall time ``now`` [s] (None: nothing pending);
        ``predicted``: the phantom's snapshot now (the start of a new preview)."""
        pending = target.pending if target.supervisory else None
        if pending is None:
            self.seq, self.snapshot = -1, None
            return None
        control = self._control
        if control is None:
            control = self._control = self._loop.preview_loop()
        rate = float(control.rate)
        elapsed = now - self.started
        changed = target.pending_seq != self.seq and elapsed >= RESTART_GAP_S
        if self.snapshot is None or changed or elapsed >= PREVIEW_S + HOLD_S:
            control.restore(predicted)
            control.update_targets(p_world_ee=pending.p_world_ee, R_world_ee=pending.R_world_ee)
            self.seq, self.started, self.steps = target.pending_seq, now, 0
            self.restarts += 1
            elapsed = 0.0
        due = min(round(elapsed * rate), round(PREVIEW_S * rate))
        count = min(due - self.steps, round(MAX_FRAME_S * rate))
        if count > 0:
            control.run_steps(count)
            self.steps += count
        self.snapshot = control.snapshot
        return self.snapshot

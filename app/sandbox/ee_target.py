"""The end-effector target as the operator commands it: continuous or supervisory
(issue #15).

Every way of moving the end-effector target in the panel (the gizmo, the numeric
fields, the jog buttons) goes through one :class:`EeTarget`:

- **continuous** (the default): :meth:`EeTarget.move` puts the target on the uplink at
  once (``loop.update_targets``), as a drag always did;
- **supervisory** (:meth:`EeTarget.set_supervisory`): :meth:`EeTarget.move` only changes a
  *pending* target (validated as the loop would, nothing sent); the phantom previews its
  motion (:mod:`.preview`); :meth:`EeTarget.send` puts exactly the pending target on the
  uplink (move and wait), :meth:`EeTarget.discard` drops it. Switching supervisory off
  with a pending target *discards* it (nothing is sent: leaving the mode must not move
  the robot) and says so.

:meth:`EeTarget.commanded` is the target last commanded: the last one sent from here
while the loop's view does not show it yet (in flight on a link, or not yet in a
snapshot), else the loop's. The gizmo shows :meth:`EeTarget.shown` (the pending target
in supervisory mode, else the commanded one), and a jog step starts from it, so two
presses within a round trip add up.
"""

from __future__ import annotations

import threading
import time
from typing import Any, NamedTuple

import numpy as np

from ..errors import AppError
from ..loop.validation import check_target_fields

CONFIRM_S = 1.0  # [s] without a link: a target sent is the commanded one this long at most
CHAIN = 512  # targets of a quick series (a drag) remembered without a link


class EePose(NamedTuple):
    p_world_ee: np.ndarray  # (3,) [m]
    R_world_ee: np.ndarray  # (3, 3)


class SentTarget(NamedTuple):
    """An end-effector target this router put on the uplink."""

    pose: EePose
    command_id: int  # the link's command id (0 without a link)
    t_sent_s: float  # [s] robot clock (without a link: nan)
    wall_s: float  # [s, time.monotonic] when it was sent


class Series:
    """The targets of a quick series (without a link): the loop's target before it,
    then each one sent, the last :data:`CHAIN` in all. :meth:`shows_earlier` asks
    whether a pose is one of them but the newest, in one array comparison (a flood of
    drags keeps the series full: 512 ``allclose`` calls per update took ~10 ms)."""

    def __init__(self, size: int = CHAIN) -> None:
        self._p = np.empty((size - 1, 3))  # ring of the earlier ones (order not needed)
        self._R = np.empty((size - 1, 3, 3))
        self._count = 0
        self._next = 0
        self.newest: EePose | None = None

    def __len__(self) -> int:
        return self._count + (self.newest is not None)

    def clear(self) -> None:
        self._count, self._next, self.newest = 0, 0, None

    def append(self, pose: EePose) -> None:
        if self.newest is not None:
            self._p[self._next], self._R[self._next] = self.newest
            self._next = (self._next + 1) % len(self._p)
            self._count = min(self._count + 1, len(self._p))
        self.newest = pose

    def shows_earlier(self, pose: EePose) -> bool:
        """``pose`` equals (to 1e-9) one of the series but the newest."""
        n = self._count
        if n == 0:
            return False
        p_same = np.all(np.abs(self._p[:n] - pose.p_world_ee) <= 1e-9, axis=1)
        R_same = np.all(np.abs(self._R[:n] - pose.R_world_ee) <= 1e-9, axis=(1, 2))
        return bool(np.any(p_same & R_same))


def _pose(p_world_ee: Any, R_world_ee: Any) -> EePose:
    return EePose(np.array(p_world_ee, dtype=float).reshape(3), np.array(R_world_ee, dtype=float))


class EeTarget:
    """Routes end-effector target edits to the loop (continuous) or to a pending
    target (supervisory). Thread-safe: GUI callbacks and the publisher use it."""

    def __init__(self, loop: Any) -> None:
        self.loop = loop
        self.linked = hasattr(loop, "in_flight") and hasattr(loop, "last_sent")
        self._lock = threading.RLock()
        self.supervisory = False
        self.pending: EePose | None = None  # supervisory: edited, not sent
        self.pending_seq = 0  # +1 at every change of the pending target (the preview's cue)
        self.last: SentTarget | None = None  # sent from here, not yet in the loop's view
        self.last_send: SentTarget | None = None  # the last one Send put on the uplink
        # Without a link: the loop's target before a quick series of sends, then each one
        # sent (the loop may show any of them until it shows the last).
        self._chain = Series(CHAIN)
        self.sends = 0  # Send presses that put a target on the uplink

    # ------------------------------------------------------------------ reading

    @property
    def lock(self) -> threading.RLock:
        """Held across a read of :meth:`shown` and the :meth:`move` made from it (a jog),
        so that two edits at once (two buttons' callbacks run in viser's thread pool)
        both count."""
        return self._lock

    def _loop_pose(self) -> EePose:
        t = self.loop.snapshot.targets
        return _pose(t.p_world_ee, t.R_world_ee)

    def _unconfirmed(self, sent: SentTarget, shown: EePose) -> bool:
        """``sent`` is not in the loop's view yet (it is still the commanded target)."""
        if self.linked and sent.command_id:
            if any(row.id == sent.command_id for row in self.loop.in_flight()):
                return True
            self.last = None  # taken (the telemetry shows it) or lost
            return False
        # Without a link: the loop shows the targets in order; until it shows the last
        # one sent it shows the target before the first of a quick series or one of the
        # series. Anything else (a reset, a preset, another caller) overrides ours.
        on_the_way = self._chain.shows_earlier(shown)
        if on_the_way and time.monotonic() - sent.wall_s < CONFIRM_S:
            return True
        self.last = None  # shown (or overridden, or never will be): the loop's targets rule
        self._chain.clear()
        return False

    def commanded(self) -> EePose:
        """The target last commanded (see the module)."""
        with self._lock:
            shown = self._loop_pose()  # first: a link delivers the telemetry due
            last = self.last
            if last is not None and self._unconfirmed(last, shown):
                return _pose(*last.pose)
            return shown

    def shown(self) -> EePose:
        """What the gizmo shows and a jog starts from: the pending target in
        supervisory mode, else the commanded one."""
        with self._lock:
            if self.supervisory and self.pending is not None:
                return _pose(*self.pending)
            return self.commanded()

    # ------------------------------------------------------------------ edits

    def move(self, p_world_ee: Any = None, R_world_ee: Any = None) -> None:
        """A new end-effector target (None: that part as :meth:`shown`); checked as the
        loop checks it (:class:`~space_teleop.planner.errors.InvalidTarget`, nothing
        changed). Continuous: sent now; supervisory: the pending target."""
        with self._lock:
            base = self.shown()
            p = base.p_world_ee if p_world_ee is None else p_world_ee
            R = base.R_world_ee if R_world_ee is None else R_world_ee
            fields = check_target_fields({"p_world_ee": p, "R_world_ee": R})
            pose = _pose(fields["p_world_ee"], fields["R_world_ee"])
            if self.supervisory:
                self.pending = pose
                self.pending_seq += 1
            else:
                self._send(pose)

    def _send(self, pose: EePose) -> SentTarget:
        before = self._loop_pose() if self.last is None else None
        self.loop.update_targets(p_world_ee=pose.p_world_ee, R_world_ee=pose.R_world_ee)
        if before is not None:
            self._chain.clear()
            self._chain.append(before)
        self._chain.append(_pose(*pose))
        sent = getattr(self.loop, "last_sent", None) if self.linked else None
        self.last = SentTarget(
            _pose(*pose),
            0 if sent is None else int(sent.id),
            float("nan") if sent is None else float(sent.t_sent_s),
            time.monotonic(),
        )
        return self.last

    def send(self) -> SentTarget:
        """Supervisory: put the pending target on the uplink (it stays the gizmo's until
        the loop shows it). :class:`~..errors.AppError` when nothing is pending."""
        with self._lock:
            if not self.supervisory:
                raise AppError("Send is for supervisory mode (continuous mode sends at once)")
            if self.pending is None:
                raise AppError("no pending target to send: move the target first")
            sent = self.last_send = self._send(self.pending)
            self.pending = None
            self.pending_seq += 1
            self.sends += 1
            return sent

    def discard(self) -> bool:
        """Drop the pending target (True if there was one)."""
        with self._lock:
            had = self.pending is not None
            self.pending = None
            self.pending_seq += 1
            return had

    def set_supervisory(self, on: bool) -> str | None:
        """Switch supervisory mode; a message when switching off discarded a pending
        target (it is not sent)."""
        with self._lock:
            on = bool(on)
            message = None
            if not on and self.pending is not None:
                p = self.pending.p_world_ee
                message = (
                    f"continuous mode: the pending target ({p[0]:.3f}, {p[1]:.3f}, "
                    f"{p[2]:.3f}) m was discarded, not sent"
                )
            if not on:
                self.discard()
            self.supervisory = on
            return message

    def forget(self) -> None:
        """After a reset: the loop's targets are the commanded ones again (a pending
        target goes too)."""
        with self._lock:
            self.last = None
            self._chain.clear()
            self.discard()

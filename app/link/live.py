"""The simulated link in the live sandbox: the loop process's robot end and the
operator's end (issue #15).

Time is the robot's clock, ``tick·dt`` (ticks of the loop process, paused ones
included), as in :mod:`.session`:

- the operator's end (:class:`LinkedLoop`, a :class:`~..loop.process.LoopProcess`)
  stamps each validated command with its estimate of the robot's clock
  (:meth:`LinkedLoop.now_s`: the newest telemetry's tick plus the wall time since the
  child sent it) and an id, and sends it through the pipe at once, with the uplink's
  settings at that moment (a change of delay applies to the packets sent after it);
- the robot's end (:class:`~.robot_end.RobotLink`, in the loop process) puts each packet on its
  uplink :class:`~.model.Channel` and, after each tick, hands the ones that have arrived
  to the loop in order (:class:`~.predictor.RobotEnd`), for the next tick; it sends
  :class:`~.predictor.Telemetry` (snapshot, tick, last command taken) instead of bare
  snapshots. The 1 kHz law is untouched: one comparison per tick when nothing arrives;
- the operator's end puts the telemetry on its downlink channel and shows a snapshot
  (:attr:`LinkedLoop.snapshot`) only once it has arrived; the :class:`LivePredictor`
  runs the phantom from the telemetry received and the commands in flight.

The pipe's own latency (well below a millisecond) is not part of the link: with an
uplink delay of a few milliseconds or more every command reaches the loop process
before it is due, so robot and phantom take it at the same tick.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from collections import deque
from typing import Any, NamedTuple

from ..loop.control import ControlLoop
from ..loop.messages import Command, Snapshot
from ..loop.process import LoopProcess
from .model import ChannelSettings, Link, LinkSettings, LinkSettingsError
from .predictor import (
    PoseDifference,
    PoseReader,
    Predictor,
    SentCommand,
    Telemetry,
    due_tick,
)

# ----------------------------------------------------------------------------- phantom


class LivePredictor(Predictor):
    """A :class:`~.predictor.Predictor` whose uplink delay may change: each command is
    replayed with the delay it was sent with (:meth:`sent_with`)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._delay_of: dict[int, float] = {}  # command id -> uplink delay when sent [s]
        self._jitter_of: dict[int, float] = {}  # command id -> uplink jitter when sent [s]

    def sent_with(
        self, command: SentCommand, delay_up_s: float, jitter_up_s: float | None = None
    ) -> None:
        self._delay_of[command.id] = float(delay_up_s)
        jitter = self.jitter_up_s if jitter_up_s is None else float(jitter_up_s)
        self._jitter_of[command.id] = jitter
        if len(self._delay_of) > 4 * len(self._pending) + 64:  # forget settled ones
            oldest = self._pending[0].id if self._pending else command.id
            self._delay_of = {k: v for k, v in self._delay_of.items() if k >= oldest}
            self._jitter_of = {k: v for k, v in self._jitter_of.items() if k >= oldest}
        self.sent(command)

    def _delay(self, command: SentCommand) -> float:
        return self._delay_of.get(command.id, self.delay_up_s)

    def _jitter(self, command: SentCommand) -> float:
        return self._jitter_of.get(command.id, self.jitter_up_s)

    def due(self, command: SentCommand) -> int:
        return due_tick(command.t_sent_s + self._delay(command), self.dt)

    def _settled(self, command: SentCommand, telemetry: Telemetry) -> bool:
        latest = due_tick(command.t_sent_s + self._delay(command) + self._jitter(command), self.dt)
        return command.id <= telemetry.last_command_id or latest < telemetry.tick

    def restart_from_latest(self) -> None:
        """Start again from the newest telemetry (after the uplink delay changed)."""
        if self._latest is not None:
            self._restart(self._latest)


class InFlight(NamedTuple):
    """A command on the uplink, for the Link tab."""

    id: int
    name: str
    arrives_in_s: float  # [s] of robot time from now (nominal, no jitter)
    arrival_s: float = math.nan  # [s] robot clock of its nominal arrival (t_sent + delay)


# ----------------------------------------------------------------------------- operator end


class LinkedLoop(LoopProcess):
    """A :class:`~..loop.process.LoopProcess` behind a simulated link (see the module).

    Commands are stamped and travel the uplink; :attr:`snapshot` is the newest
    telemetry that has arrived through the downlink; :meth:`predict` is the phantom
    (the predictive display) for now. ``link``: the initial settings
    (:meth:`set_delays` changes the delays live).
    """

    def __init__(self, robot: Any, link: LinkSettings, **kwargs: Any) -> None:
        super().__init__(robot, **kwargs)
        self.link_seed = int(link.seed)
        self.settings_link = link
        self._down = Link(link).downlink  # the operator's end of the downlink
        self._link_lock = threading.RLock()
        self._next_id = 1
        self._last_stamp = 0.0  # [s]
        self._raw: Telemetry | None = None  # newest telemetry sent by the robot
        self._raw_wall = 0.0  # [s, monotonic] when it was made
        self._shown: Telemetry | None = None  # newest telemetry arrived
        self._initial: Snapshot | None = None  # shown until the first telemetry arrives
        self._unacked: deque[tuple[SentCommand, ChannelSettings]] = deque()
        self.record = False  # keep every telemetry shown in received_log (tests)
        self.received_log: deque[tuple[float, Telemetry]] = deque(maxlen=100_000)
        settings = self._kwargs.get("settings")
        self.predictor = LivePredictor(
            robot,
            delay_up_s=link.up.delay_s,
            rate=self.rate,
            settings=settings,
            q0=self._kwargs.get("q0"),
            h0=self._kwargs.get("h0"),
            planner_factory=self._kwargs.get("planner_factory"),
            jitter_up_s=link.up.jitter_s,
            resync_every_s=0.25,
            tolerance=1e-9,  # the interpreted loop (fast start) differs in the last bits
        )
        self._poses = PoseReader(robot)
        self.predicted: Snapshot | None = None  # the phantom's last state (predict())
        self.predicted_tick = -1
        self.last_sent: SentCommand | None = None  # the newest command put on the uplink
        # (wall time [s, time.time()], robot clock [s], up [s], down [s]) of each change
        self.delay_log: deque[tuple[float, float, float, float]] = deque(maxlen=10_000)

    # --- settings ---------------------------------------------------------------------
    @property
    def ideal(self) -> bool:
        """No delay, no jitter, no drops: nothing to predict."""
        s = self.settings_link
        return s.ideal and s.round_trip_s == 0.0

    def set_delays(self, up_s: float | None = None, down_s: float | None = None) -> LinkSettings:
        """New one-way delays [s] (None: unchanged), for the packets sent from now on."""
        with self._link_lock:
            old = self.settings_link
            up = dataclasses.replace(old.up, delay_s=old.up.delay_s if up_s is None else up_s)
            down = dataclasses.replace(
                old.down, delay_s=old.down.delay_s if down_s is None else down_s
            )
            self.settings_link = LinkSettings(up, down, old.seed)
            self._down.settings = down
            self.delay_log.append((time.time(), self.now_s(), up.delay_s, down.delay_s))
            if up.delay_s != self.predictor.delay_up_s:
                self.predictor.delay_up_s = up.delay_s
                self.predictor.restart_from_latest()
            return self.settings_link

    def set_noise(
        self, jitter_s: float | None = None, drop_rate: float | None = None
    ) -> LinkSettings:
        """New jitter bound [s] and drop rate (probability, [0, 1)) of both directions
        (None: unchanged), for the packets sent from now on; a value out of range raises
        :class:`~.model.LinkSettingsError` and changes nothing."""
        with self._link_lock:
            old = self.settings_link

            def changed(channel: ChannelSettings) -> ChannelSettings:
                return dataclasses.replace(
                    channel,
                    jitter_s=channel.jitter_s if jitter_s is None else jitter_s,
                    drop_rate=channel.drop_rate if drop_rate is None else drop_rate,
                )

            up, down = changed(old.up), changed(old.down)  # validated (may raise)
            self.settings_link = LinkSettings(up, down, old.seed)
            self._down.settings = down
            self.predictor.jitter_up_s = up.jitter_s  # for the commands sent from now on
            return self.settings_link

    # --- clock ------------------------------------------------------------------------
    def now_s(self) -> float:
        """The robot's clock now [s] (estimated from the newest telemetry sent)."""
        with self._link_lock:
            raw = self._raw
            if raw is None:
                return self._last_stamp
            t = raw.tick * self.dt + (time.monotonic() - self._raw_wall)
            return max(t, self._last_stamp)

    # --- commands ---------------------------------------------------------------------
    def submit(self, command: Command) -> None:
        """Stamp ``command`` and put it on the uplink (the loop takes it on arrival)."""
        with self._send_lock, self._link_lock:
            t = self.now_s()
            self._last_stamp = t
            sent = SentCommand(self._next_id, t, command)
            up = self.settings_link.up
            super().submit(Command("link", (sent, up)))  # raises if the loop is down
            self._next_id += 1
            self._unacked.append((sent, up))
            self.predictor.sent_with(sent, up.delay_s, up.jitter_s)
            self.last_sent = sent

    def reset_stats(self) -> None:
        LoopProcess.submit(self, Command("reset_stats"))

    # --- telemetry --------------------------------------------------------------------
    def _telemetry(self, value: Any) -> None:
        telemetry, wall = value
        with self._link_lock:
            self._raw, self._raw_wall = telemetry, wall
            self._snapshot = telemetry.snapshot  # the state a restarted child continues from
            while self._unacked and self._unacked[0][0].id <= telemetry.last_command_id:
                self._unacked.popleft()
            with contextlib.suppress(LinkSettingsError):  # a clock gone back: skip one
                self._down.send(telemetry.tick * self.dt, telemetry)

    def _deliver(self) -> Telemetry | None:
        with self._link_lock:
            now = self.now_s()
            for telemetry in self._down.deliver(now):
                if self._shown is None or telemetry.tick >= self._shown.tick:
                    self._shown = telemetry
                self.predictor.received(telemetry)
                if self.record:
                    self.received_log.append((time.monotonic(), telemetry))
            return self._shown

    @property
    def snapshot(self) -> Snapshot:
        shown = self._deliver()
        if shown is not None:
            return shown.snapshot
        if self._initial is not None:  # the ready state, until the first telemetry arrives
            return self._initial
        return super().snapshot

    @property
    def telemetry(self) -> Telemetry | None:
        """The newest telemetry that has arrived (None before the first)."""
        return self._deliver()

    def _go(self, child: Any, snap: Snapshot | None) -> None:
        """Start ``child`` on the robot clock, then resend what it has not taken."""
        with self._link_lock:
            raw = self._raw
            if raw is None:
                self._initial = self._snapshot  # the state at start (not the robot's later)
                child.send_command(Command("go", (snap, 0, 0)))
                return
            tick = max(raw.tick, round(self.now_s() / self.dt))
            child.send_command(Command("go", (snap, tick, raw.last_command_id)))
            for sent, up in self._unacked:
                child.send_command(Command("link", (sent, up)))

    # --- the predictive display -------------------------------------------------------
    def predict(self) -> Snapshot:
        """The phantom now: the state the robot will have when a command sent now
        arrives (see :class:`~.predictor.Predictor`)."""
        self._deliver()
        with self._link_lock:
            now = self.now_s()
            try:
                snap = self.predictor.predict(now)
            except ValueError:  # asked for a tick behind the phantom with no telemetry
                self.predictor.restart_from_latest()
                snap = self.predictor.predict(now)
            self.predicted, self.predicted_tick = snap, self.predictor.tick
            return snap

    def preview_loop(self) -> ControlLoop:
        """A new loop like the phantom's (robot, rate, start state, planner), stepped by
        hand: a supervisory preview runs a pending target on it (app/sandbox/preview.py)."""
        k = self._kwargs
        return ControlLoop(
            self.robot,
            rate=self.rate,
            settings=k.get("settings"),
            q0=k.get("q0"),
            h0=k.get("h0"),
            planner_factory=k.get("planner_factory"),
            teaching_every=10**12,  # never: these figures do not feed back
            momentum_every=10**12,
        )

    def difference(self) -> PoseDifference | None:
        """Predicted vs received (end effector, base attitude), from the last
        :meth:`predict` and the telemetry shown."""
        shown, predicted = self._shown, self.predicted
        if shown is None or predicted is None:
            return None
        return self._poses.difference(predicted.q, shown.snapshot.q)

    def in_flight(self) -> list[InFlight]:
        """Commands on the uplink (not yet known taken or lost), oldest first."""
        with self._link_lock:
            now = self.now_s()
            rows = []
            for c in self.predictor.in_flight():
                arrival = self.predictor.due(c) * self.dt
                rows.append(InFlight(c.id, c.command.name, max(0.0, arrival - now), arrival))
            return rows

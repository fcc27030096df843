"""The loop process's end of the simulated link (issue #15): an uplink channel in front
of the loop, telemetry out. Imported by the loop process's child; knows nothing of the
operator's end (:mod:`.live`), so the child does not import the process that spawns it.
"""

from __future__ import annotations

import time

import numpy as np

from ..loop.control import ControlLoop
from ..loop.record import LinkOrigin
from .model import Channel, ChannelSettings, LinkSettingsError
from .predictor import RobotEnd, SentCommand, Telemetry, tick_deadline


class RobotLink:
    """The loop process's end: an uplink channel in front of the loop, telemetry out.

    The child calls :meth:`receive` for each ``link`` packet from the pipe,
    :meth:`after_tick` after each tick, then :meth:`telemetry` (when it reports) and
    :meth:`before_tick` (the arrivals for the next tick).
    """

    def __init__(self, loop: ControlLoop, seed: int, clock_dt: float | None = None) -> None:
        self.loop = loop
        # The clock counts ticks of clock_dt (the server's loop period); a loop at a
        # lower rate (the interpreted one of a fast start) advances it by dt/clock_dt.
        self.dt = loop.dt if clock_dt is None else float(clock_dt)  # [s]
        self._per_step = loop.dt / self.dt
        self._whole = abs(self._per_step - round(self._per_step)) < 1e-9
        self._steps = 0.0  # clock ticks as a float (a non-integer ratio)
        self.end = RobotEnd(loop)
        up_seed = np.random.SeedSequence(int(seed)).spawn(2)[0]  # Link's uplink stream
        self.uplink = Channel(ChannelSettings(), np.random.default_rng(up_seed))
        self.tick = 0  # the robot's clock: ticks run (paused ones included)
        self._newest_id = 0  # highest packet id received (a resend after a restart)
        self._last_sent_s = 0.0  # [s]
        self._delay_of: dict[int, float] = {}  # packet id -> its uplink delay [s] (in flight)

    def start(self, tick: int, last_command_id: int) -> None:
        """Continue another loop process's clock and acknowledgements (a restart)."""
        self.tick = int(tick)
        self._steps = float(self.tick)
        self.end.last_command_id = int(last_command_id)
        self._newest_id = max(self._newest_id, int(last_command_id))

    def receive(self, sent: SentCommand, up: ChannelSettings) -> None:
        if sent.id <= self._newest_id:  # taken by a previous loop process already
            return
        self._newest_id = sent.id
        self.uplink.settings = up
        self._delay_of[sent.id] = up.delay_s
        t = max(float(sent.t_sent_s), self._last_sent_s)
        self._last_sent_s = t
        try:
            self.uplink.send(t, sent)
        except LinkSettingsError:  # a non-finite stamp: never let it stop the loop
            self.uplink.send(self._last_sent_s, sent)

    def after_tick(self) -> None:
        self.end.after_tick()
        if self._whole:
            self.tick += round(self._per_step)
        else:
            self._steps += self._per_step
            self.tick = int(round(self._steps))

    def before_tick(self) -> None:
        for sent in self.uplink.deliver(tick_deadline(self.tick, self.dt)):
            delay = self._delay_of.pop(sent.id, float("nan"))
            if len(self._delay_of) > 10_000:  # dropped packets never arrive: forget old ones
                self._delay_of = {k: v for k, v in self._delay_of.items() if k > sent.id}
            self.end.take(sent, LinkOrigin(sent.id, float(sent.t_sent_s), delay, self.tick))

    def telemetry(self) -> tuple[Telemetry, float]:
        """The telemetry now, with the wall time it was made (``time.monotonic``)."""
        return self.end.telemetry(self.tick), time.monotonic()

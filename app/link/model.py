"""A simulated communication link between the operator and the robot (issue #15).

Time here is simulated time in seconds (the loop's ``t_sim``), never wall time: the
link is a pure function of the send times, the settings and the seed, so a run can be
repeated exactly.

- :class:`ChannelSettings`: one direction's delay, jitter and drop rate, validated;
- :class:`LinkSettings`: the uplink (operator → robot: commands) and the downlink
  (robot → operator: telemetry), and the seed; :meth:`LinkSettings.from_options` is
  what ``--delay``, ``--delay-up``, ``--delay-down`` and ``--link-preset`` map to;
- :data:`PRESETS`: named round trips with their sources;
- :class:`Channel`: one direction, :meth:`Channel.send` / :meth:`Channel.deliver`;
- :class:`Link`: both channels, with independent random streams from one seed.

Ordering: a channel delivers in send order (a stream link, as a CCSDS telecommand or
telemetry stream is). With jitter, a message's arrival is
``max(previous arrival, t_sent + delay + u)``, ``u ~ U[0, jitter]``: a late message
holds back the ones behind it rather than being overtaken. Jitter therefore only adds
latency: every arrival lies in ``[t_sent + delay, t_sent + delay + jitter]`` (the
previous arrival is at most its own ``t_sent + delay + jitter``, and send times do not
decrease). Dropped messages are lost silently and hold nothing back.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from ..errors import AppError

MAX_DELAY_S = 10.0  # [s] largest one-way delay (and jitter) accepted


class LinkSettingsError(AppError, ValueError):
    """A link setting is outside its range (the message names it)."""


def _check_seconds(name: str, value: float, upper: float = MAX_DELAY_S) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise LinkSettingsError(f"{name} must be a number of seconds, got {value!r}") from None
    if not (math.isfinite(x) and 0.0 <= x <= upper):
        raise LinkSettingsError(f"{name} must be in [0, {upper:g}] s, got {value!r}")
    return x


@dataclasses.dataclass(frozen=True)
class ChannelSettings:
    """One direction of the link."""

    delay_s: float = 0.0  # [s] fixed one-way latency, in [0, 10]
    jitter_s: float = 0.0  # [s] extra latency ~ U[0, jitter_s], in [0, 10]
    drop_rate: float = 0.0  # probability that a message is lost, in [0, 1)

    def __post_init__(self) -> None:
        object.__setattr__(self, "delay_s", _check_seconds("delay", self.delay_s))
        object.__setattr__(self, "jitter_s", _check_seconds("jitter", self.jitter_s))
        try:
            p = float(self.drop_rate)
        except (TypeError, ValueError):
            raise LinkSettingsError(f"drop rate must be a number, got {self.drop_rate!r}") from None
        if not (math.isfinite(p) and 0.0 <= p < 1.0):
            raise LinkSettingsError(f"drop rate must be in [0, 1), got {self.drop_rate!r}")
        object.__setattr__(self, "drop_rate", p)

    @property
    def ideal(self) -> bool:
        """No jitter and no drops: arrival is exactly ``t_sent + delay_s``."""
        return self.jitter_s == 0.0 and self.drop_rate == 0.0


class LinkPreset(NamedTuple):
    """A named link with the source of its round trip."""

    name: str
    round_trip_s: float  # [s] split evenly between uplink and downlink
    source: str


PRESETS: tuple[LinkPreset, ...] = (
    LinkPreset(
        "LEO via GEO relay (0.6 s)",
        0.6,
        "LEO spacecraft through a GEO data-relay satellite: 0.5-0.6 s round trip; "
        "ESA ARTEMIS relay about 0.6 s (figures as quoted in issue #15)",
    ),
    LinkPreset(
        "ISS via TDRSS (1 s)",
        1.0,
        "ISS through NASA's Tracking and Data Relay Satellite System: about 1 s round "
        "trip (figure as quoted in issue #15)",
    ),
    LinkPreset(
        "ETS-VII (7 s)",
        7.0,
        "NASDA ETS-VII ground-space teleoperation, about 7 s round trip: Imaida et al., "
        "IEEE Transactions on Robotics and Automation 20(3), 2004",
    ),
)
PRESET_NAMES = tuple(p.name for p in PRESETS)


def preset(name: str) -> LinkPreset:
    """The preset called ``name``; :class:`LinkSettingsError` listing the known ones."""
    for p in PRESETS:
        if p.name == name:
            return p
    raise LinkSettingsError(f"unknown link preset {name!r} (known: {', '.join(PRESET_NAMES)})")


@dataclasses.dataclass(frozen=True)
class LinkSettings:
    """Both directions and the seed of the jitter and drop draws."""

    up: ChannelSettings = ChannelSettings()  # operator → robot (commands)
    down: ChannelSettings = ChannelSettings()  # robot → operator (telemetry)
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool):
            raise LinkSettingsError(f"link seed must be an integer, got {self.seed!r}")
        if self.seed < 0:
            raise LinkSettingsError(f"link seed must be >= 0, got {self.seed!r}")

    @property
    def round_trip_s(self) -> float:
        """Nominal round trip [s] (without jitter)."""
        return self.up.delay_s + self.down.delay_s

    @property
    def ideal(self) -> bool:
        return self.up.ideal and self.down.ideal

    @classmethod
    def from_options(
        cls,
        *,
        delay: float | None = None,
        delay_up: float | None = None,
        delay_down: float | None = None,
        preset_name: str | None = None,
        jitter: float = 0.0,
        drop_rate: float = 0.0,
        seed: int = 0,
    ) -> LinkSettings:
        """The settings of the command-line options.

        ``delay`` (``--delay``) and ``preset_name`` (``--link-preset``) are round trips,
        split evenly; ``delay_up`` / ``delay_down`` (``--delay-up``, ``--delay-down``)
        are one-way and may be given alone (the other direction is then 0). A round trip
        and one-way delays together, or a preset and ``delay``, are refused. ``jitter``
        and ``drop_rate`` apply to both directions.
        """
        one_way = delay_up is not None or delay_down is not None
        if preset_name is not None and (delay is not None or one_way):
            raise LinkSettingsError("give either a link preset or delays, not both")
        if delay is not None and one_way:
            raise LinkSettingsError("give either --delay (round trip) or --delay-up/--delay-down")
        if preset_name is not None:
            delay = preset(preset_name).round_trip_s
        if delay is not None:
            round_trip = _check_seconds("round-trip delay", delay, 2.0 * MAX_DELAY_S)
            up = down = round_trip / 2.0
        else:
            up = 0.0 if delay_up is None else delay_up
            down = 0.0 if delay_down is None else delay_down
        return cls(
            ChannelSettings(up, jitter, drop_rate),
            ChannelSettings(down, jitter, drop_rate),
            seed,
        )


class Packet(NamedTuple):
    """A message on its way (or delivered)."""

    index: int  # 0, 1, ...: order of sending on this channel (dropped ones included)
    t_sent_s: float  # [s]
    t_arrival_s: float  # [s]
    message: Any


class Channel:
    """One direction: messages in, the same messages out after the delay, in order."""

    def __init__(self, settings: ChannelSettings, rng: np.random.Generator) -> None:
        self.settings = settings
        self._rng = rng
        self._queue: list[Packet] = []  # in flight, in send (= arrival) order
        self._last_sent_s = -math.inf  # [s]
        self._last_arrival_s = -math.inf  # [s]
        self.sent = 0  # messages sent (dropped included)
        self.dropped = 0
        self.delivered = 0

    def send(self, t_sent_s: float, message: Any) -> Packet | None:
        """Put ``message`` on the link at ``t_sent_s`` [s]; the packet, or None if lost.

        Send times must not decrease. Every send draws one drop and one jitter number
        (when the rate or the jitter is 0 the draw is skipped), so a given seed and send
        sequence always loses and delays the same messages.
        """
        t = float(t_sent_s)
        if not math.isfinite(t):
            raise LinkSettingsError(f"send time must be finite, got {t_sent_s!r}")
        if t < self._last_sent_s:
            raise LinkSettingsError(
                f"send times must not decrease ({t!r} s after {self._last_sent_s!r} s)"
            )
        s = self.settings
        self._last_sent_s = t
        index = self.sent
        self.sent += 1
        lost = s.drop_rate > 0.0 and bool(self._rng.random() < s.drop_rate)
        jitter = float(self._rng.uniform(0.0, s.jitter_s)) if s.jitter_s > 0.0 else 0.0
        if lost:
            self.dropped += 1
            return None
        arrival = max(self._last_arrival_s, t + s.delay_s + jitter)
        self._last_arrival_s = arrival
        packet = Packet(index, t, arrival, message)
        self._queue.append(packet)
        return packet

    def deliver_packets(self, t_now_s: float) -> list[Packet]:
        """The packets with arrival ≤ ``t_now_s`` [s], in send order (removed)."""
        n = 0
        while n < len(self._queue) and self._queue[n].t_arrival_s <= t_now_s:
            n += 1
        out, self._queue = self._queue[:n], self._queue[n:]
        self.delivered += n
        return out

    def deliver(self, t_now_s: float) -> list[Any]:
        """The messages with arrival ≤ ``t_now_s`` [s], in send order (removed)."""
        return [p.message for p in self.deliver_packets(t_now_s)]

    def in_flight(self) -> list[Packet]:
        """What is on its way (send time, arrival time, message), oldest first."""
        return list(self._queue)

    def clear(self) -> None:
        """Lose everything in flight (a link outage); counters and streams go on."""
        self.dropped += len(self._queue)
        self._queue = []


class Link:
    """Uplink and downlink; their random streams are independent children of ``seed``."""

    def __init__(self, settings: LinkSettings | None = None) -> None:
        self.settings = settings if settings is not None else LinkSettings()
        up_seed, down_seed = np.random.SeedSequence(self.settings.seed).spawn(2)
        self.uplink = Channel(self.settings.up, np.random.default_rng(up_seed))
        self.downlink = Channel(self.settings.down, np.random.default_rng(down_seed))

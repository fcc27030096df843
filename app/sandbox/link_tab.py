"""The Link tab: the simulated communication link and the predictive display (issue #15).

With a :class:`~..link.live.LinkedLoop` the tab has the uplink and downlink delay fields
(0–10 s; a change applies to the packets sent after it), the jitter and drop-rate
fields (both directions, same rules), a preset dropdown with the preset's source, the
supervisory controls (:mod:`.supervisory`), the commands in flight with their arrival
on the robot clock and the predicted-vs-received difference; the
:class:`~.phantom.Phantom` is drawn at the predicted state whenever the link has a delay
(the normal robot shows the delayed telemetry), or plays the supervisory preview of a
pending target (:mod:`.preview`). With a plain loop (no link) the tab says how to start
one.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from space_teleop.planner.model import RobotModel

from ..link.live import InFlight, LinkedLoop
from ..link.model import MAX_DELAY_S, PRESET_NAMES, LinkSettings, LinkSettingsError, preset
from .ee_target import EeTarget
from .gate import ClientGate
from .phantom import Phantom
from .preview import MotionPreview
from .scene import Shown
from .supervisory import SupervisoryControls

CUSTOM = "custom"
EDIT_GRACE_S = 1.0  # [s] a field written this recently is not refreshed (its callback runs)
NO_LINK = (
    "No simulated link: commands reach the robot at its next tick and the robot is shown "
    "as it is. Start the sandbox with `--delay S` (round trip), `--delay-up S` / "
    "`--delay-down S` or `--link-preset NAME` to simulate one."
)
EXPLAIN = (
    "Commands travel the **uplink**, telemetry the **downlink**; the robot's 1 kHz loop "
    "runs unaffected. The solid robot is the **telemetry** (as old as the downlink "
    "delay); the translucent green one is the **phantom**: the same law run ahead from "
    "the last telemetry on the commands still in flight, the state the robot will have "
    "when a command sent now arrives."
)


def preset_of(settings: LinkSettings) -> str:
    """The preset whose even split the settings are (else ``custom``)."""
    for name in PRESET_NAMES:
        half = preset(name).round_trip_s / 2.0
        if abs(settings.up.delay_s - half) < 1e-9 and abs(settings.down.delay_s - half) < 1e-9:
            return name
    return CUSTOM


def link_text(settings: LinkSettings) -> str:
    s = settings
    line = (
        f"uplink **{s.up.delay_s:.2f} s** · downlink **{s.down.delay_s:.2f} s** · "
        f"round trip **{s.round_trip_s:.2f} s**"
    )
    if not s.ideal:
        line += (
            f" · jitter ≤ {s.up.jitter_s:.2f} s · drops {100 * s.up.drop_rate:.1f} % "
            f"(seed {s.seed})"
        )
    return line


def in_flight_text(rows: list[InFlight]) -> str:
    """The command queue: each command in flight with its arrival on the robot clock
    (nominal: with jitter up to the jitter bound later) and the time until then."""
    if not rows:
        return "**Commands in flight:** none"

    def row(r: InFlight) -> str:
        at = "" if np.isnan(r.arrival_s) else f"at robot t = {r.arrival_s:.2f} s, "
        return f"{r.name} (#{r.id}, {at}in {r.arrives_in_s:.2f} s)"

    shown = ", ".join(row(r) for r in rows[:8])
    more = f" … and {len(rows) - 8} more" if len(rows) > 8 else ""
    return f"**Commands in flight ({len(rows)}):** {shown}{more}"


def drop_percent(settings: LinkSettings) -> float:
    """[%] the uplink's drop rate as the tab shows it."""
    return round(100.0 * settings.up.drop_rate, 3)


def check_drop_percent(value: float) -> float:
    """A drop rate typed in [%] as a probability; :class:`LinkSettingsError` outside
    [0, 100) % (the message in the field's unit)."""
    try:
        p = float(value)
    except (TypeError, ValueError):
        raise LinkSettingsError(f"drop rate must be a number of %, got {value!r}") from None
    if not (np.isfinite(p) and 0.0 <= p < 100.0):
        raise LinkSettingsError(f"drop rate must be in [0, 100) %, got {value!r}")
    return p / 100.0


def difference_text(difference: Any, tick_gap_s: float | None) -> str:
    if difference is None:
        return "**Predicted vs received:** no telemetry yet"
    text = (
        f"**Predicted vs received:** end effector **{1e3 * difference.ee_position_m:.1f} mm**,"
        f" attitude **{np.rad2deg(difference.ee_attitude_rad):.2f}°** · base attitude "
        f"{np.rad2deg(difference.base_attitude_rad):.2f}°"
    )
    if tick_gap_s is not None:
        text += f" (phantom {tick_gap_s:.2f} s ahead of the telemetry)"
    return text


class LinkTab:
    """Builds the tab in the current GUI container; :meth:`frame` (every publish)
    draws the phantom, :meth:`refresh` (4 Hz) the text."""

    def __init__(
        self,
        gui: Any,
        gate: ClientGate,
        loop: Any,
        robot: RobotModel,
        server: Any,
        target: EeTarget | None = None,
    ) -> None:
        self.gate, self.loop, self.robot = gate, loop, robot
        self.linked = isinstance(loop, LinkedLoop)
        self.phantom: Phantom | None = None
        self.target = target if target is not None else EeTarget(loop)
        self.supervisory: SupervisoryControls | None = None
        self.preview: MotionPreview | None = None
        self._last_text = 0.0
        self._written: dict[int, float] = {}  # id(field) -> update stamp of our last write
        if not self.linked:
            self.status = gui.add_markdown(NO_LINK)
            return
        gui.add_markdown(EXPLAIN)
        s = loop.settings_link
        self.status = gui.add_markdown(link_text(s))
        self.up = gui.add_number(
            "Uplink delay [s]", round(s.up.delay_s, 3), min=0.0, max=MAX_DELAY_S, step=0.05
        )
        self.down = gui.add_number(
            "Downlink delay [s]", round(s.down.delay_s, 3), min=0.0, max=MAX_DELAY_S, step=0.05
        )
        self.jitter = gui.add_number(
            "Jitter [s] (both ways)", round(s.up.jitter_s, 3), min=0.0, max=MAX_DELAY_S,
            step=0.01,
        )  # fmt: skip
        self.drop = gui.add_number(
            "Drop rate [%] (both ways)", drop_percent(s), min=0.0, max=99.9, step=0.5
        )
        self.preset = gui.add_dropdown(
            "Preset", (CUSTOM, *PRESET_NAMES), initial_value=preset_of(s)
        )
        self.source = gui.add_markdown(self._source_text(self.preset.value))
        self.supervisory = SupervisoryControls(gui, gate, self.target, loop)
        self.flight = gui.add_markdown(in_flight_text([]))
        self.difference = gui.add_markdown(difference_text(None, None))
        gate.on(self.up, lambda event: self._on_delay(event, up=True))
        gate.on(self.down, lambda event: self._on_delay(event, up=False))
        gate.on(self.jitter, self._on_noise)
        gate.on(self.drop, self._on_noise)
        gate.on(self.preset, self._on_preset)
        self.phantom = Phantom(server, robot)
        self.preview = MotionPreview(loop)

    # ------------------------------------------------------------------ callbacks

    @staticmethod
    def _source_text(name: str) -> str:
        if name == CUSTOM:
            return "Preset: custom delays"
        p = preset(name)
        return f"Source ({p.round_trip_s:g} s round trip): {p.source}"

    def _fields(self, s: LinkSettings) -> tuple[tuple[Any, float], ...]:
        """Each field with the link's value for it, as the field shows it."""
        return (
            (self.up, round(s.up.delay_s, 3)),
            (self.down, round(s.down.delay_s, 3)),
            (self.jitter, round(s.up.jitter_s, 3)),
            (self.drop, drop_percent(s)),
        )

    def _show_fields(self, *only: Any) -> None:
        """Fields back on the link's values: the ``only`` ones at once (a refused or a
        spectator's edit, the delays a preset set), else each one but those a client
        edited in the last :data:`EDIT_GRACE_S` — the link's settings may predate such
        an edit while its callback has not run yet (viser stores the value, then runs
        the callback in a thread pool), and writing them back would undo it unread."""
        fresh = time.time() - EDIT_GRACE_S
        for handle, value in self._fields(self.loop.settings_link):
            stamp = handle.update_timestamp
            if only:
                if not any(handle is h for h in only):
                    continue
            elif stamp > fresh and stamp != self._written.get(id(handle)):
                continue  # a client's recent edit, not this tab's own write
            if not isinstance(handle.value, int | float) or abs(handle.value - value) > 1e-4:
                handle.value = value
                self._written[id(handle)] = handle.update_timestamp

    def _show_link(self) -> None:
        """The preset (its write's callback sees no client: nothing more happens), its
        source and the status line, from the link; never the fields."""
        s = self.loop.settings_link
        name = preset_of(s)
        if self.preset.value != name:
            self.preset.value = name
        self.source.content = self._source_text(name)
        self.status.content = link_text(s)

    def _not_driving(self, event: Any) -> bool:
        """True if ``event`` is no driver's edit: the echo of a server-side write (no
        client; nothing to do: redrawing the other fields from there undid a client's
        edit pending on one of them) or a spectator's (told by the gate; the element
        it edited shows the link's value again, the others are left alone)."""
        if not self.gate.spectator(event):
            return False
        if getattr(event, "client_id", None) is not None:
            if event.target is self.preset:
                self._show_link()
            else:
                self._show_fields(event.target)
        return True

    def _on_delay(self, event: Any, up: bool) -> None:
        if self._not_driving(event):
            return
        handle = self.up if up else self.down
        kwargs = {"up_s": handle.value} if up else {"down_s": handle.value}
        if not self.gate.command(event, self.loop.set_delays, **kwargs):
            self._show_fields(handle)  # a refused value reverts
        self._show_link()

    def _on_noise(self, event: Any) -> None:
        """The jitter or drop-rate field: applied to both directions, or refused (the
        sender told) and the field shows the link's value again. Only the edited
        quantity changes: the other field may still show a stale value for a moment
        (a refresh racing an edit), which must not be sent back as a command."""
        if self._not_driving(event):
            return
        value = event.target.value

        def apply() -> None:
            if event.target is self.jitter:
                self.loop.set_noise(jitter_s=value)
            else:
                self.loop.set_noise(drop_rate=check_drop_percent(value))

        if not self.gate.command(event, apply):
            self._show_fields(event.target)  # a refused value reverts
        self._show_link()

    def _on_preset(self, event: Any) -> None:
        """A preset sets both delays (and the two fields); ``custom`` changes nothing."""
        if self._not_driving(event):
            return
        name = self.preset.value
        if name != CUSTOM:
            half = preset(name).round_trip_s / 2.0
            if self.gate.command(event, self.loop.set_delays, up_s=half, down_s=half):
                self._show_fields(self.up, self.down)
        self._show_link()

    # ------------------------------------------------------------------ frames

    @property
    def active(self) -> bool:
        """The phantom is drawn: a link with a delay (or jitter, drops)."""
        return self.linked and not self.loop.ideal

    def frame(self, shown: Shown) -> None:
        """Every publish: predict and pose the phantom (hidden with an ideal link), or
        the supervisory preview of a pending target."""
        if self.phantom is None or self.preview is None:
            return
        active = self.active
        now = time.monotonic()
        previewing = self.target.supervisory and self.target.pending is not None
        if active or previewing:
            predicted = self.loop.predict()
            preview = self.preview.frame(self.target, now, predicted)
            self.phantom.pose((predicted if preview is None else preview).q)
        else:
            self.preview.frame(self.target, now, self.loop.snapshot)  # switches it off
        self.phantom.show(active or previewing, shown)
        if now - self._last_text >= 0.25:
            self._last_text = now
            self.refresh(shown)

    def refresh(self, shown: Shown) -> None:
        loop = self.loop
        s = loop.settings_link  # the fields follow the link (also when set from code)
        shown.set("link_status", self.status, "content", link_text(s))
        # The fields against their own value, not the last one written: a refused edit
        # is put back by the inbound gate or a callback thread, past Shown's memory.
        self._show_fields()
        if self.supervisory is not None:
            self.supervisory.refresh(shown)
        name = preset_of(s)
        shown.set("link_preset", self.preset, "value", name)
        shown.set("link_source", self.source, "content", self._source_text(name))
        shown.set("link_flight", self.flight, "content", in_flight_text(loop.in_flight()))
        gap = None
        telemetry = loop.telemetry
        if telemetry is not None and loop.predicted_tick >= 0:
            gap = (loop.predicted_tick - telemetry.tick) * loop.dt
        diff = loop.difference() if self.active else None
        text = difference_text(diff, gap) if self.active else "Phantom: off (no delay)"
        if self.preview is not None and self.preview.active:  # the phantom is not the prediction
            text = (
                "**Phantom: preview** of the pending target (what Send would do now; the "
                f"figures below are the prediction's)\n\n{text}"
            )
        shown.set("link_difference", self.difference, "content", text)

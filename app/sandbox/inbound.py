"""One gate for every client → server websocket message, in front of viser's handlers.

viser applies whatever a client sends: any attribute of a GUI element, a gizmo pose of
any length, 10 MB values it then re-sends to everyone. :class:`InboundGate` sees each
frame before viser decodes it (it wraps each client connection's ``recv``, see
:func:`~.viser_internals.on_websocket_open`) and lets through only:

- the message types a browser sends to this app (:data:`ALLOWED`), each below its own
  size limit (:data:`SIZE_LIMITS`; frames above :data:`FRAME_LIMIT` close that
  connection, code 1009);
- for ``GuiUpdateMessage``, only the ``value`` of an existing input element, of the
  element's own kind, finite, within its range or among its options;
- for gizmo messages, only the app's gizmo names, with a position of 3 and an
  orientation of 4 finite numbers (a quaternion with a direction), both bounded;
- at most one update per element and client every :data:`COALESCE_S` (a burst
  becomes its latest message) and :data:`CLIENT_RATE` messages per second per client
  (token bucket): a flood costs the sender, not the loop or the other viewers.

A refused message is logged once per kind (repeats counted, values cut to a snippet),
its sender told (at most once a second), and the element's current value re-sent to
every client, so nobody keeps seeing a value the planner does not use.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import msgspec
import viser

from ..ratelog import ThrottledLog, snippet
from . import viser_internals as vi

if TYPE_CHECKING:
    from .panel import SandboxGui

log = logging.getLogger(__name__)

FRAME_LIMIT = 64 * 1024  # [bytes] larger frames close the connection (viser allows 50 MB)
SIZE_LIMITS = {  # [bytes] per message type, checked before decoding
    "ViewerCameraMessage": 1024,
    "GuiUpdateMessage": 2048,
    "TransformControlsUpdateMessage": 512,
    "TransformControlsDragStartMessage": 256,
    "TransformControlsDragEndMessage": 256,
}
ALLOWED = frozenset(SIZE_LIMITS)
COALESCE_S = 1.0 / 60.0  # [s] per client and element: at most one update released
CLIENT_RATE = 200.0  # [messages/s] per client after coalescing (token bucket)
CLIENT_BURST = 100.0  # [messages] bucket size
READY_LIMIT = 256  # [messages] released but not yet read by viser, per client
POSITION_LIMIT = 1e3  # [m] |coordinate| of a gizmo position or camera vector
TEXT_LIMIT = 200  # [characters] of a string value
NOTIFY_RATE = 1.0  # [notifications/s] of refusals to one client, after a burst of
NOTIFY_BURST = 10.0
GIZMO_FIELDS = {
    "TransformControlsUpdateMessage": {"type", "name", "wxyz", "position", "owner"},
    "TransformControlsDragStartMessage": {"type", "name", "owner"},
    "TransformControlsDragEndMessage": {"type", "name", "owner"},
}
CAMERA_FIELDS = {
    "type",
    "wxyz",
    "position",
    "fov",
    "near",
    "far",
    "image_height",
    "image_width",
    "look_at",
    "up_direction",
}


class Refused(Exception):
    """A client message the gate does not pass on (the text names why, briefly);
    ``handle`` is the element whose value is re-sent to everyone, if any."""

    handle: Any = None


@dataclass(frozen=True)
class Verdict:
    """What to do with one accepted frame: ``key`` groups the updates that coalesce
    (None: never coalesced, e.g. a drag start), ``name`` is the gizmo's for a drag."""

    type: str
    key: str | None
    name: str | None = None


def _finite_numbers(value: Any, size: int, what: str, limit: float = math.inf) -> list[float]:
    """``value`` as ``size`` finite numbers of magnitude ≤ ``limit`` (raises Refused)."""
    if not isinstance(value, list | tuple) or len(value) != size:
        raise Refused(f"{what} must be {size} numbers")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise Refused(f"{what} must be {size} numbers")
        f = float(v)
        if not math.isfinite(f) or abs(f) > limit:
            bound = f" of magnitude ≤ {limit:g}" if math.isfinite(limit) else ""
            raise Refused(f"{what} must be finite numbers{bound}")
        out.append(f)
    return out


def _number(value: Any, what: str) -> float:
    return _finite_numbers([value], 1, what)[0]


def check_value(handle: Any, value: Any) -> None:
    """Raise :class:`Refused` unless ``value`` is a valid value of the input ``handle``."""
    label = snippet(getattr(handle, "label", "?"), 40)
    current = handle.value
    if isinstance(handle, viser.GuiButtonHandle):
        if value is not True:
            raise Refused(f"'{label}': a button takes only true")
        return
    options = getattr(handle, "options", None)
    if options is not None:
        if not isinstance(value, str) or value not in options:
            raise Refused(f"'{label}': {snippet(value, 40)} is not one of its options")
        return
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise Refused(f"'{label}' takes true or false")
        return
    if isinstance(current, str):
        if not isinstance(value, str) or len(value) > TEXT_LIMIT:
            raise Refused(f"'{label}' takes a text of at most {TEXT_LIMIT} characters")
        return
    lo, hi = getattr(handle, "min", None), getattr(handle, "max", None)
    if isinstance(current, tuple):
        numbers = _finite_numbers(value, len(current), f"'{label}'")
    elif isinstance(current, int | float):
        numbers = [_number(value, f"'{label}'")]
    else:
        raise Refused(f"'{label}' cannot be set by a client")
    for x in numbers:
        if isinstance(lo, int | float) and x < lo or isinstance(hi, int | float) and x > hi:
            raise Refused(f"'{label}': {x:g} is outside [{lo:g}, {hi:g}]")


class _TokenBucket:
    def __init__(self, rate: float, burst: float) -> None:
        self.rate, self.burst = rate, burst
        self.tokens = burst
        self.t = time.monotonic()

    def take(self, now: float) -> bool:
        self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class _Inbox:
    """One client's frames between the socket and viser: checked, coalesced, metered."""

    def __init__(self, gate: InboundGate, client_id: int, recv: Any) -> None:
        self.gate = gate
        self.client_id = client_id
        self._recv = recv
        self.ready: collections.deque[bytes] = collections.deque()
        self.pending: dict[str, tuple[bytes, float]] = {}  # key -> (latest frame, due)
        self.last: dict[str, float] = {}  # key -> [s, monotonic] last release
        self.bucket = _TokenBucket(gate.client_rate, gate.client_burst)

    async def recv(self) -> bytes:
        """The next frame viser may decode (what viser's consumer awaits)."""
        while True:
            now = time.monotonic()
            self._release_due(now)
            if self.ready:
                return self.ready.popleft()
            if self.pending:
                due = min(d for _, d in self.pending.values())
                try:
                    raw = await asyncio.wait_for(self._recv(), max(0.0, due - now))
                except TimeoutError:
                    continue  # recv() may be cancelled safely (websockets ≥ 13)
            else:
                raw = await self._recv()
            self._admit(raw, time.monotonic())

    def _admit(self, raw: Any, now: float) -> None:
        gate = self.gate
        gate.received += 1
        try:
            verdict = gate.check(raw)
        except Refused as exc:
            gate.refuse(self.client_id, str(exc), exc.handle)
            return
        key = verdict.key
        if key is None:  # drag start/end: after any pending update of that gizmo
            pending = self.pending.pop(f"gizmo:{verdict.name}", None)
            if pending is not None:
                self._push(pending[0], now, None)
            self._push(raw, now, None)
            return
        last = self.last.get(key, -math.inf)
        if key not in self.pending and now - last >= gate.coalesce_s:
            self._push(raw, now, key)
        else:
            if key in self.pending:
                gate.coalesced += 1
            self.pending[key] = (raw, max(now, last + gate.coalesce_s))

    def _release_due(self, now: float) -> None:
        for key, (raw, due) in list(self.pending.items()):
            if due <= now:
                del self.pending[key]
                self._push(raw, now, key)

    def _push(self, raw: bytes, now: float, key: str | None) -> None:
        if len(self.ready) >= READY_LIMIT or not self.bucket.take(now):
            self.gate.dropped += 1
            self.gate.flood_log.warning(
                f"flood:{self.client_id}",
                "client %d sends more than %d messages/s: the excess is dropped",
                self.client_id,
                int(self.gate.client_rate),
            )
            return
        if key is not None:
            self.last[key] = now
        self.gate.passed += 1
        self.ready.append(raw)


class InboundGate:
    """Checks, coalesces and meters every client message before viser handles it."""

    def __init__(
        self,
        server: viser.ViserServer,
        gizmos: dict[str, Any],
        notify: Any = None,
        *,
        coalesce_s: float = COALESCE_S,
        client_rate: float = CLIENT_RATE,
        client_burst: float = CLIENT_BURST,
        frame_limit: int = FRAME_LIMIT,
    ) -> None:
        self.server = server
        self.gizmos = gizmos  # scene name -> TransformControlsHandle
        self.coalesce_s = float(coalesce_s)
        self.client_rate = float(client_rate)
        self.client_burst = float(client_burst)
        self.frame_limit = int(frame_limit)
        self.refusal_log = ThrottledLog(log, interval=5.0)
        self.flood_log = ThrottledLog(log, interval=5.0)
        self.received = 0  # frames read from clients
        self.passed = 0  # frames handed to viser
        self.refused = 0  # frames refused by a check
        self.coalesced = 0  # updates replaced by a newer one before release
        self.dropped = 0  # frames over a client's rate
        self.last_refusal = ""  # the latest refusal's text (bounded)
        self.notify = notify  # (client, title, body) -> None; None: viser's notification
        self._notified: dict[int, _TokenBucket] = {}  # client id -> its notification budget

    @classmethod
    def install(cls, server: viser.ViserServer, gui: SandboxGui) -> InboundGate:
        """Put a gate in front of every client of ``server`` (connections opened later)."""
        gizmos = {handle.name: handle for handle in gui.scene.gizmos.values()}
        gate = cls(server, gizmos, gui.gate.notify_client)
        gui.inbound = gate  # its counters go to the Loop tab
        vi.on_websocket_open(server, gate.attach)
        server.on_client_disconnect(lambda client: gate._notified.pop(client.client_id, None))
        return gate

    def attach(self, client_id: int, connection: Any) -> None:
        """Filter ``connection``'s frames from now on; lower its frame size limit."""
        protocol = getattr(connection, "protocol", None)
        if protocol is not None and hasattr(protocol, "max_message_size"):
            protocol.max_message_size = self.frame_limit
        inbox = _Inbox(self, client_id, connection.recv)
        connection.recv = inbox.recv

    # ------------------------------------------------------------------ checks

    def check(self, raw: Any) -> Verdict:
        """The verdict on one frame, or :class:`Refused` (never decodes an oversized one)."""
        if not isinstance(raw, bytes):
            raise Refused("text frames are not part of the protocol")
        if len(raw) > max(SIZE_LIMITS.values()):
            raise Refused(f"message of {len(raw)} bytes is too large")
        try:
            message = msgspec.msgpack.decode(raw)
        except (msgspec.DecodeError, ValueError):
            raise Refused("malformed message") from None
        if not isinstance(message, dict):
            raise Refused("malformed message")
        kind = message.get("type")
        if not isinstance(kind, str) or kind not in ALLOWED:
            raise Refused(f"message type {snippet(kind, 40)} is not accepted")
        if len(raw) > SIZE_LIMITS[kind]:
            raise Refused(f"{kind} of {len(raw)} bytes is too large")
        if kind == "GuiUpdateMessage":
            return self._check_gui(message)
        if kind == "ViewerCameraMessage":
            self._check_camera(message)
            return Verdict(kind, "camera")
        return self._check_gizmo(kind, message)

    def _check_gui(self, message: dict[str, Any]) -> Verdict:
        if set(message) != {"type", "uuid", "updates"}:
            raise Refused("GuiUpdateMessage with unexpected fields")
        uuid, updates = message["uuid"], message["updates"]
        if not isinstance(updates, dict) or set(updates) != {"value"}:
            keys = sorted(map(str, updates)) if isinstance(updates, dict) else "?"
            raise Refused(f"a client may set only 'value', not {snippet(keys, 60)}")
        handle = vi.input_handle(self.server, uuid) if isinstance(uuid, str) else None
        if handle is None:
            raise Refused(f"no input element {snippet(uuid, 40)}")
        try:
            check_value(handle, updates["value"])
        except Refused as exc:
            exc.handle = handle
            raise
        return Verdict("GuiUpdateMessage", f"gui:{uuid}")

    def _check_camera(self, message: dict[str, Any]) -> None:
        if set(message) != CAMERA_FIELDS:
            raise Refused("ViewerCameraMessage with unexpected fields")
        _finite_numbers(message["wxyz"], 4, "camera orientation", 1e6)
        for field in ("position", "look_at", "up_direction"):
            _finite_numbers(message[field], 3, f"camera {field}", POSITION_LIMIT * 1e3)
        for field in ("fov", "near", "far", "image_height", "image_width"):
            _number(message[field], f"camera {field}")

    def _check_gizmo(self, kind: str, message: dict[str, Any]) -> Verdict:
        name = message.get("name")
        if not isinstance(name, str) or name not in self.gizmos:
            raise Refused(f"no gizmo named {snippet(name, 40)}")
        try:
            return self._check_pose(kind, name, message)
        except Refused as exc:
            exc.handle = self.gizmos[name]
            raise

    def _check_pose(self, kind: str, name: str, message: dict[str, Any]) -> Verdict:
        required = GIZMO_FIELDS[kind] - {"owner"}
        if not required <= set(message) <= GIZMO_FIELDS[kind]:
            raise Refused(f"{kind} with unexpected fields")
        owner = message.get("owner", "")
        if not isinstance(owner, str) or len(owner) > 64:
            raise Refused("gizmo owner must be a short text")
        if kind != "TransformControlsUpdateMessage":
            return Verdict(kind, None, name)
        _finite_numbers(message["position"], 3, f"'{name}' position", POSITION_LIMIT)
        wxyz = _finite_numbers(message["wxyz"], 4, f"'{name}' orientation", 1e6)
        if math.sqrt(sum(v * v for v in wxyz)) < 1e-6:
            raise Refused(f"'{name}' orientation quaternion has no direction")
        return Verdict(kind, f"gizmo:{name}", name)

    # ------------------------------------------------------------------ refusals

    def refuse(self, client_id: int, reason: str, handle: Any = None) -> None:
        """Log (throttled), tell the sender (at most once a second), put values back."""
        self.refused += 1
        reason = snippet(reason, 160)
        self.last_refusal = reason
        kind = reason.split(" ")[0]
        self.refusal_log.warning(
            f"refused:{kind}", "client %d: message refused: %s", client_id, reason
        )
        if handle is not None:  # everyone's view back to the value the planner uses
            try:
                if isinstance(handle, viser.TransformControlsHandle):
                    vi.resend_pose(handle)
                else:
                    vi.resend_value(handle)
            except Exception as exc:  # a handle being removed: nothing to put back
                log.debug("re-sending a refused value failed: %r", exc)
        budget = self._notified.setdefault(client_id, _TokenBucket(NOTIFY_RATE, NOTIFY_BURST))
        if not budget.take(time.monotonic()):
            return
        client = self.server.get_clients().get(client_id)
        if client is None:
            return
        try:
            if self.notify is not None:
                self.notify(client, "Refused", reason)
            else:
                client.add_notification("Refused", reason, auto_close_seconds=5.0, color="red")
        except Exception:  # the client is leaving
            log.debug("refusal notification failed", exc_info=True)

    def summary(self) -> str:
        """One line for the Loop tab."""
        return (
            f"client messages: {self.received} received · {self.passed} passed · "
            f"{self.refused} refused · {self.coalesced} coalesced · {self.dropped} over rate"
        )

    def figures(self) -> dict[str, int]:
        """Counters since the start (tests, the Loop tab)."""
        return {
            "received": self.received,
            "passed": self.passed,
            "refused": self.refused,
            "coalesced": self.coalesced,
            "dropped": self.dropped,
        }

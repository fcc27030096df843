"""Between a browser and the loop: guard each callback, check the role, parse raw values,
forward the command, tell the client that sent it when something is refused.

Callbacks never call the planner: they validate and hand commands to the loop, which
applies them at its next tick; a command the loop itself later rejects comes back as a
:class:`~space_teleop.app.loop.messages.Notice` in a snapshot and is shown by
:meth:`ClientGate.show_notice`.
"""

from __future__ import annotations

import collections
import logging
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
import viser

from space_teleop.planner.errors import InvalidTarget, SpaceTeleopError

from ..loop.messages import Notice, Snapshot
from ..ratelog import snippet
from .roles import Roles
from .viser_internals import restore_value

log = logging.getLogger(__name__)


class ClientGate:
    """Guards callbacks and forwards their commands; keeps the notifications it sent."""

    def __init__(self, server: viser.ViserServer, roles: Roles) -> None:
        self.server = server
        self.roles = roles
        self.last_message = ""  # shown in the status panel
        self.last_client: Any = None  # the client whose command the loop applies next
        self.notice_seen = 0  # seq of the last loop notice shown
        self.event_seen = 0  # seq of the last loop-process event shown
        self.notice_shown_at = -np.inf  # [s, time.monotonic]
        self.notifications: collections.deque[tuple[int | None, str, str]] = collections.deque(
            maxlen=50
        )  # (client id or None for all, title, body) of the latest notifications sent

    def on(self, handle: Any, callback: Callable[[Any], None], kind: str = "on_update") -> None:
        """Register ``callback`` on ``handle``, guarded against malformed client messages.

        viser stores whatever value a client sends before our callback runs; a value
        of another type than the element's own (e.g. a file upload sent to a slider)
        is put back to the last valid value and the sender told. Anything a callback
        still raises is logged in one line: the loop and the other clients go on.
        """
        last_valid = {"value": handle.value}
        # viser runs a client's update callbacks in a thread pool, so two updates of one
        # element may be handled at once; one at a time, each reads the element's value
        # and submits it in the order of its reads: the last command is the value the
        # element ended at. A server-side write of `.value` runs the callbacks at once in
        # the writing thread (client None: nothing to submit): it takes no lock, so a
        # thread holding another lock while it writes (a NumberField's) cannot deadlock.
        one_at_a_time = threading.Lock()

        def guarded(event: Any) -> None:
            if getattr(event, "client_id", None) is None:
                checked(event)
                return
            with one_at_a_time:
                checked(event)

        def checked(event: Any) -> None:
            value = handle.value
            if not same_kind(value, last_valid["value"]):
                restore_value(handle, last_valid["value"])
                self.notify(event, "Rejected", f"malformed value for '{handle.label}'")
                return
            try:
                callback(event)
            except Exception as exc:  # a bad message must not reach the log as a traceback
                log.error("GUI callback for '%s' failed: %r", handle.label, exc)
                restore_value(handle, last_valid["value"])
                self.notify(event, "Rejected", f"could not apply '{handle.label}'")
                return
            # The callback may have written a valid value back; a message handled
            # meanwhile may have stored another malformed one (viser stores values
            # before callbacks run): that one never becomes the last valid value.
            current = handle.value
            last_valid["value"] = current if same_kind(current, value) else value

        getattr(handle, kind)(guarded)

    def command(self, event: Any, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> bool:
        """Forward a command to the loop; show a rejection to the client that sent it."""
        client_id = getattr(event, "client_id", None)
        if not self.roles.may_drive(client_id):
            self.notify(event, "Spectator", "Only the driver may change the robot's targets.")
            return False
        try:
            fn(*args, **kwargs)
        except SpaceTeleopError as exc:
            self.last_message = f"rejected: {snippet(str(exc), 200)}"
            self.notify(event, "Rejected", str(exc))
            return False
        client = getattr(event, "client", None)
        if client is not None:
            self.last_client = client
        return True

    def spectator(self, event: Any) -> bool:
        """True if this event must be ignored: a spectator's input (the client is told)
        or the echo of a server-side write (viser calls callbacks with no client then)."""
        client_id = getattr(event, "client_id", None)
        if client_id is None:
            return True
        if self.roles.may_drive(client_id):
            return False
        self.notify(event, "Spectator", "Only the driver may change the sandbox.")
        return True

    def notify(self, event: Any, title: str, body: str) -> None:
        self.notify_client(getattr(event, "client", None), title, body)

    def notify_client(self, client: Any, title: str, body: str) -> None:
        """A red notification in ``client``'s browser (``None``: nobody to tell)."""
        if client is None:
            return
        body = snippet(body, 300)  # nothing from a client comes back whole
        self.notifications.append((client.client_id, title, body))
        try:
            client.add_notification(title, body, auto_close_seconds=5.0, color="red")
        except Exception:  # the client may have just left
            log.debug("notification to a leaving client failed", exc_info=True)

    def forget_client(self, client_id: int) -> None:
        if self.last_client is not None and self.last_client.client_id == client_id:
            self.last_client = None

    def show_loop_event(self, event: Notice | None) -> None:
        """Tell every client about a new loop-process event (it died, was restarted)."""
        if event is None or event.seq <= self.event_seen:
            return
        self.event_seen = event.seq
        self.last_message = event.text
        for client in dict(self.server.get_clients()).values():
            self.notify_client(client, "Control loop", event.text)

    def show_notice(self, snap: Snapshot, now: float) -> None:
        """Tell the user about a new loop notice: a command rejected in the loop or a
        failed motion goes to the client that sent the last command (everyone if it
        left); a planner failure goes to every client."""
        notice = snap.notice
        if notice is None or notice.seq <= self.notice_seen:
            return
        self.notice_seen = notice.seq
        self.notice_shown_at = now
        title = {"planner": "Planner error", "motion": "Motion stopped"}.get(
            notice.source, "Command rejected"
        )
        clients = dict(self.server.get_clients())
        last = self.last_client
        caused = notice.source in ("command", "motion")
        if caused and last is not None and last.client_id in clients:
            clients = {last.client_id: last}
        for client in clients.values():
            self.notify_client(client, title, notice.text)


# ----------------------------------------------------------------------------- raw values


def same_kind(value: Any, reference: Any) -> bool:
    """``value`` has the GUI element's value type (numbers interchangeable, tuples alike)."""
    if isinstance(reference, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(reference, bool)
    if isinstance(reference, int | float):
        return isinstance(value, int | float)
    if isinstance(reference, tuple):
        return (
            isinstance(value, tuple)
            and len(value) == len(reference)
            and all(same_kind(v, r) for v, r in zip(value, reference, strict=True))
        )
    return type(value) is type(reference)


def finite_vector(value: Any, what: str, size: int = 3) -> np.ndarray:
    """``value`` as a finite float vector of ``size`` (raises :class:`InvalidTarget`)."""
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidTarget(f"{what} needs {size} numbers, got {value!r}") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise InvalidTarget(f"{what} must be {size} finite numbers, got {value!r}")
    return arr


TARGET_DISTANCE_LIMIT = 10.0  # [m] from the satellite's centre; the arm reaches about 3 m


def near_target(p_world: np.ndarray, base_world: np.ndarray, what: str) -> np.ndarray:
    """``p_world`` if it is within :data:`TARGET_DISTANCE_LIMIT` of the base (raises
    :class:`InvalidTarget` naming the distance otherwise): a target kilometres away
    is a typing slip, not a command."""
    distance = float(np.linalg.norm(np.asarray(p_world) - np.asarray(base_world)))
    if distance > TARGET_DISTANCE_LIMIT:
        raise InvalidTarget(
            f"{what} is {distance:.1f} m from the satellite: targets farther than "
            f"{TARGET_DISTANCE_LIMIT:g} m are refused (the arm reaches about 3 m)"
        )
    return p_world


def rotation_from_wxyz(wxyz: Any) -> np.ndarray:
    """The rotation matrix of viser's (w, x, y, z) quaternion, normalised.

    Raises :class:`InvalidTarget` for a non-finite or (near-)zero quaternion.
    """
    w, x, y, z = finite_vector(wxyz, "orientation quaternion", 4)
    norm = float(np.sqrt(w * w + x * x + y * y + z * z))
    if norm < 1e-6:
        raise InvalidTarget(f"orientation quaternion {(w, x, y, z)} has no direction")
    return pin.Quaternion(w / norm, x / norm, y / norm, z / norm).toRotationMatrix()


def rpy_deg(R: np.ndarray) -> tuple[float, float, float]:
    r = np.rad2deg(pin.rpy.matrixToRpy(np.asarray(R)))
    return (float(r[0]), float(r[1]), float(r[2]))


def matrix_from_rpy_deg(rpy: Any) -> np.ndarray:
    return pin.rpy.rpyToMatrix(*np.deg2rad(np.asarray(rpy, dtype=float)))

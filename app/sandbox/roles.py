"""Who may drive the robot: every client, or with ``--view-only`` one driver at a time."""

from __future__ import annotations

import threading


class Roles:
    """Who may drive: everyone (default) or, with ``view_only``, one driver at a time.

    Rule with ``view_only``: the earliest-connected client still present drives; every
    other client is a spectator whose inputs are rejected (and reverted). When the
    driver leaves, the next-oldest client becomes the driver.
    """

    def __init__(self, view_only: bool = False) -> None:
        self.view_only = view_only
        self._clients: list[int] = []
        self._lock = threading.Lock()

    def add(self, client_id: int) -> None:
        with self._lock:
            if client_id not in self._clients:
                self._clients.append(client_id)

    def remove(self, client_id: int) -> None:
        with self._lock:
            if client_id in self._clients:
                self._clients.remove(client_id)

    @property
    def clients(self) -> tuple[int, ...]:
        with self._lock:
            return tuple(self._clients)

    def may_drive(self, client_id: int | None) -> bool:
        if client_id is None or not self.view_only:
            return True  # server-side changes, or everybody drives
        with self._lock:
            return bool(self._clients) and self._clients[0] == client_id

    def describe(self, client_id: int) -> str:
        n = len(self.clients)
        others = f"{n} client{'s' if n != 1 else ''} connected"
        if not self.view_only:
            return f"**Role: driver** (all clients may drive; {others})"
        if self.may_drive(client_id):
            return f"**Role: driver** (view-only mode: you are the only driver; {others})"
        return (
            f"**Role: spectator** (view-only mode: the first connected client drives; "
            f"you take over when it leaves; {others})"
        )

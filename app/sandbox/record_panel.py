"""The sandbox's session recording: the *Record* / *Stop recording* buttons, the files.

*Record* starts a :class:`~..loop.record.StepRecorder` in the control loop (in the loop
process, at the loop's rate, out of band: a simulated link does not delay it); its
chunks come back once a second into a :class:`~..headless.session_files.RecordedSession`.
*Stop recording* ends it at the loop's next tick; a thread of this process then writes
the run folder ``RUNS_DIR/session-YYYYmmdd-HHMMSS`` (trace, command log, summary,
scene recording: :mod:`..headless.session_files`) and sends it, zipped, to the browser
that pressed Stop (``ClientHandle.send_file_download``). Only the driver records.

A server that stops while recording ends the recording first and writes the folder
(temporary name, renamed when complete); nothing is sent then. The loop ends a
recording by itself after ``limit_s`` of robot time (``serve --record-limit``, default
:data:`DEFAULT_LIMIT_S`: the rows are held in memory, ≈ 48 MB a minute at 1 kHz on the
default robot); it is then saved and sent as if Stop had been pressed, and says so.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from pathlib import Path
from typing import Any

import viser

from space_teleop.planner.model import RobotModel

from ..headless.session_files import (
    RecordedSession,
    session_name,
    unused_folder,
    write_session,
    zip_folder,
)
from ..loop.child import load_spec
from ..loop.record import LIMIT
from .gate import ClientGate

log = logging.getLogger(__name__)

DEFAULT_RUNS_DIR = Path("runs")
RECORD, STOP = "Record", "Stop recording"
LAST_CHUNK_TIMEOUT_S = 5.0  # [s] for the loop's last chunk after a stop
DEFAULT_LIMIT_S = 300.0  # [s] of robot time a recording may last (≈ 240 MB at 1 kHz)
MAX_LIMIT_S = 3600.0  # [s] the largest --record-limit


class SessionRecording:
    """The buttons, the status line and the recording in progress (one at a time)."""

    def __init__(
        self,
        gui: viser.GuiApi,
        gate: ClientGate,
        loop: Any,
        robot: RobotModel,
        runs_dir: Path | None = None,
        limit_s: float = DEFAULT_LIMIT_S,
    ) -> None:
        self.gate, self.loop, self.robot = gate, loop, robot
        self.limit_s = float(limit_s)  # [s] robot time, then the recording stops itself
        self.runs_dir = Path(DEFAULT_RUNS_DIR if runs_dir is None else runs_dir)
        self.buttons = gui.add_button_group("Session", (RECORD, STOP))
        gate.on(self.buttons, self._on_click, "on_click")
        self.status = gui.add_markdown(
            f"Session recording: off · saves to `{self.runs_dir}/` · at most "
            f"{self.limit_s:g} s each"
        )
        self._lock = threading.Lock()
        self._ids = 0
        self.session: RecordedSession | None = None  # the one recording now
        self._meta: dict[str, Any] = {}
        self._client: Any = None  # the browser that pressed Record (for a limit's stop)
        self._ticker: threading.Thread | None = None
        self._writer: threading.Thread | None = None
        self.saved: list[Path] = []  # folders written, oldest first

    @property
    def recording(self) -> bool:
        return self.session is not None

    # ------------------------------------------------------------------ buttons

    def _on_click(self, event: viser.GuiEvent) -> None:
        if self.gate.spectator(event):
            return
        action = event.target.value
        if action == RECORD:
            self.start(event)
        else:
            self.stop(event)

    def start(self, event: Any = None) -> bool:
        with self._lock:
            if self.session is not None:
                self.gate.notify(event, "Recording", "already recording: stop it first")
                return False
            if self._writer is not None and self._writer.is_alive():
                self.gate.notify(event, "Recording", "the last session is still being saved")
                return False
            self._ids += 1
            session = RecordedSession(self._ids)
            self._meta = {"started_utc": _utc(), "link_at_start": _link(self.loop)}
            self._client = getattr(event, "client", None)
            try:
                self.loop.start_recording(session.recording_id, session.add, self.limit_s)
            except Exception as exc:  # the loop is down or restarting
                self.gate.notify(event, "Recording", f"could not start: {exc}")
                return False
            self.session = session
        self._ticker = threading.Thread(target=self._tick_status, daemon=True, name="rec-status")
        self._ticker.start()
        return True

    def stop(
        self, event: Any = None, *, send: bool = True, why: str = "operator"
    ) -> threading.Thread | None:
        """End the recording and save it in a thread (returned); None if none ran.
        ``why`` (who stopped it) goes into the summary."""
        with self._lock:
            session, self.session = self.session, None
            if session is None:
                self.gate.notify(event, "Recording", "not recording")
                return None
            try:
                self.loop.stop_recording()
            except Exception as exc:  # the loop is gone: save what came
                log.warning("stopping the recording in the loop failed: %r", exc)
            # the browser that pressed Stop; stopped by the limit: the one that pressed Record
            client = self._client if event is None else getattr(event, "client", None)
            client = client if send else None
            self._meta["stopped_by"] = why
            self._set_status("Session recording: saving …")
            writer = threading.Thread(
                target=self._save, args=(session, dict(self._meta), client), daemon=True,
                name="rec-writer",
            )  # fmt: skip
            self._writer = writer
        writer.start()
        return writer

    def shutdown(self, timeout: float = 60.0) -> None:
        """The server stops: end and write a recording in progress, wait for a save."""
        writer = self.stop(send=False, why="server stopping") if self.session else self._writer
        if writer is not None:
            writer.join(timeout)

    # ------------------------------------------------------------------ saving

    def _save(self, session: RecordedSession, meta: dict[str, Any], client: Any) -> None:
        if not session.done.wait(LAST_CHUNK_TIMEOUT_S):
            log.warning("the recording's last chunk did not come: saving what arrived")
        start = session.start
        if start is None:
            self._set_status("Session recording: nothing recorded (the loop did not start it)")
            return
        meta.update(
            stopped_utc=_utc(),
            link_at_stop=_link(self.loop),
            delay_changes=_delay_changes(self.loop, start.wall_time),
            robot={"loader": load_spec(self.robot).loader,
                   "args": [[k, repr(v)] for k, v in load_spec(self.robot).args]},
        )  # fmt: skip
        try:
            self.runs_dir.mkdir(parents=True, exist_ok=True)
            folder = unused_folder(self.runs_dir, session_name(start.wall_time))
            write_session(folder, self.robot, session, meta)
        except Exception as exc:
            log.error("saving the session failed: %r", exc)
            self._set_status(f"Session recording: saving failed ({exc})")
            self.gate.notify_client(client, "Recording", f"saving failed: {exc}")
            return
        self.saved.append(folder)
        at_limit = meta["stopped_by"] == "limit"
        limit = f"; stopped at its {self.limit_s:g} s limit" if at_limit else ""
        self._set_status(
            f"Session recording: saved `{folder}` ({session.duration_s:.1f} s, "
            f"{len(session.commands)} commands{limit})"
        )
        if at_limit:
            self.gate.notify_client(
                client, "Recording",
                f"stopped at its {self.limit_s:g} s limit (serve --record-limit) and saved",
            )  # fmt: skip
        log.info("session recording saved to %s", folder)
        if client is not None:
            try:
                client.send_file_download(f"{folder.name}.zip", zip_folder(folder), 1 << 20, True)
            except Exception as exc:  # the browser left meanwhile
                log.info("the session download could not be sent: %r", exc)

    def _tick_status(self) -> None:
        while True:
            session = self.session
            if session is None:
                return
            if session.done.is_set() and session.end == LIMIT:  # the loop ended it
                self.stop(why="limit")
                return
            self._set_status(
                f"Session recording: ● {session.duration_s:.1f} s, {len(session.commands)} commands"
            )
            session.done.wait(0.5)

    def _set_status(self, text: str) -> None:
        try:
            self.status.content = text
        except Exception:  # the server is going away
            log.debug("status update failed", exc_info=True)


def _utc() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _link(loop: Any) -> dict[str, Any] | None:
    """The simulated link's settings now (None: no link)."""
    settings = getattr(loop, "settings_link", None)
    if settings is None:
        return None
    return {"up": dataclasses.asdict(settings.up), "down": dataclasses.asdict(settings.down),
            "seed": int(settings.seed)}  # fmt: skip


def _delay_changes(loop: Any, since: float) -> list[dict[str, float]]:
    """The link's delay changes since ``since`` [s, time.time()]: robot clock [s], delays."""
    return [
        {"t_s": t, "delay_up_s": up, "delay_down_s": down}
        for wall, t, up, down in list(getattr(loop, "delay_log", ()))
        if wall >= since
    ]

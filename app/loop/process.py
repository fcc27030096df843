"""The control loop in its own process: a GIL of its own, so browsers never stall it.

:class:`LoopProcess` has the command and reading interface of
:class:`~.control.ControlLoop` (what the GUI uses). Commands are validated here, once,
by the pure validators (:class:`~.commands.LoopCommands`), then sent through a pipe;
the child process (:mod:`.child`) runs the identical :class:`~.control.ControlLoop`
on its main thread, queues the commands unchecked for its next tick and sends a snapshot back
every few ticks (and its statistics four times a second) through a queue that a
reader thread here drains, keeping only the latest.

In the child the loop is the only busy Python thread, so viser serving clients,
uploading meshes or running callbacks in this process cannot hold it off.

Lifecycle (issue 12):

- the child ignores SIGINT/SIGHUP/SIGTERM (the parent stops it) and exits by itself, with one
  log line, as soon as its parent dies or its command pipe closes;
- a supervisor thread here notices a child that died, says why (exit code or
  signal), and starts a new one from the last snapshot, at most ``max_restarts``
  times; then :attr:`LoopProcess.failed` says why it gave up;
- with ``fast_start`` the loop starts at once with the planner's kernels interpreted
  (``NUMBA_DISABLE_JIT``, at ``interpreted_rate``) while a second child compiles
  them; when that one is ready it takes over from the interpreted loop's last
  snapshot (same state, same previous command: no jump).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import queue
import signal
import threading
import time
from collections.abc import Iterator
from typing import Any

from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import PlannerSettings

from ..errors import LoopError
from .child import HANDOVER, RECORD_STOP, RESET_STATS, STOP, child_main, load_spec
from .commands import LoopCommands
from .messages import Command, Motion, Notice, Snapshot
from .robot import PlannerFactory
from .statistics import LoopStats, idle_stats
from .validation import check_rate

log = logging.getLogger(__name__)

_CONTEXT = mp.get_context("spawn")  # no fork of a process with running threads
_ENV_LOCK = threading.Lock()  # os.environ is changed around a spawn (interpreted child)
INTERPRETED_RATE = 250.0  # [Hz] loop rate while the kernels run interpreted (~1–3 ms/step)
MAX_RESTARTS = 3


class _Child:
    """One spawned loop process, its two channels and the thread reading its output."""

    def __init__(self, owner: LoopProcess, compiled: bool, rate: float, realtime: bool) -> None:
        self.owner = owner
        self.compiled = compiled
        self.rate = rate
        self.ready = threading.Event()
        self.final_event = threading.Event()
        self.first_snapshot: Snapshot | None = None
        self.final: Snapshot | None = None
        self.stopping = False
        self.started_at = time.monotonic()
        receive, self.send = _CONTEXT.Pipe(duplex=False)
        self.out = _CONTEXT.Queue()
        self.record_out = _CONTEXT.Queue()  # a session recording's chunks (app/loop/record.py)
        robot = owner.robot
        spec = load_spec(robot)
        kwargs = dict(owner._kwargs, rate=rate)
        snapshot_every = max(1, round(rate / owner.snapshot_rate))
        self.process = _CONTEXT.Process(
            target=child_main,
            args=(spec, kwargs, receive, self.out, realtime, snapshot_every, os.getpid()),
            kwargs={
                "link_seed": owner.link_seed,
                "link_dt": owner.dt,
                "record_out": self.record_out,
            },  # fmt: skip
            name="space-teleop-loop" if compiled else "space-teleop-loop-interpreted",
            daemon=True,
        )
        with _ENV_LOCK:
            old = os.environ.get("NUMBA_DISABLE_JIT")
            if not compiled:
                os.environ["NUMBA_DISABLE_JIT"] = "1"
            try:
                self.process.start()
            finally:
                if old is None:
                    os.environ.pop("NUMBA_DISABLE_JIT", None)
                else:
                    os.environ["NUMBA_DISABLE_JIT"] = old
        receive.close()
        self.reader = threading.Thread(target=self._read, name="loop-reader", daemon=True)
        self.reader.start()
        self.record_reader = threading.Thread(
            target=self._read_records, name="loop-record-reader", daemon=True
        )
        self.record_reader.start()

    @property
    def alive(self) -> bool:
        return self.process.is_alive()

    def _received(self, source: Any) -> Iterator[Any]:
        """What the child puts on ``source``, until it is gone or the queue is closed."""
        while True:
            try:
                item = source.get(timeout=0.5)
            except queue.Empty:
                if not self.process.is_alive():
                    return
                continue
            except (EOFError, OSError, ValueError):
                return
            yield item

    def _read(self) -> None:
        for kind, value in self._received(self.out):
            if kind == "ready":
                self.first_snapshot = value
                self.ready.set()
            elif kind == "snapshot":
                if self.owner._active is self:
                    self.owner._snapshot = value
            elif kind == "telemetry":  # a simulated link's robot end (app/link/live.py)
                if self.owner._active is self:
                    self.owner._telemetry(value)
            elif kind == "stats":
                if self.owner._active is self:
                    self.owner._stats = value
            elif kind == "final":
                self.final = value
                self.final_event.set()
                return
            elif kind == "stopped":
                return

    def _read_records(self) -> None:
        """A recording's chunks, on their own queue: never behind a backlog of snapshots."""
        for chunk in self._received(self.record_out):
            if chunk is None:  # close(): the child is gone, its chunks were read before
                return
            sink = self.owner._record_sink
            if sink is not None:
                try:
                    sink(chunk)
                except Exception:  # a broken sink must not stop the reading
                    log.exception("session recording chunk rejected")

    def send_command(self, command: Command) -> None:
        try:
            self.send.send(command)
        except (OSError, ValueError):  # the child is gone: the supervisor handles it
            log.debug("command to a dead loop process dropped")

    def stop(self, timeout: float = 1.5) -> None:
        """Ask the child to stop; kill it if it does not (≤ timeout + 0.5 s)."""
        self.stopping = True
        if not self.ready.is_set():  # still importing or compiling: nothing to keep
            timeout = 0.0
        self.send_command(STOP)
        self.process.join(timeout)
        if self.process.is_alive():  # it ignores SIGTERM: the parent decides
            self.process.kill()
            self.process.join(0.5)
        self.close()

    def close(self) -> None:
        self.reader.join(1.0)
        if not self.process.is_alive():  # its last chunks are in the queue before this
            with contextlib.suppress(OSError, ValueError):
                self.record_out.put(None)
        self.record_reader.join(1.0)
        with contextlib.suppress(OSError):
            self.send.close()
        for q in (self.out, self.record_out):
            q.close()
            q.cancel_join_thread()


def describe_exit(code: int | None) -> str:
    """``exit code 3`` or ``killed by signal 9 (SIGKILL)``."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = "unknown"
        return f"killed by signal {-code} ({name})"
    return f"exit code {code}"


class LoopProcess(LoopCommands):
    """A :class:`ControlLoop` running in a child process (same commands and readings)."""

    link_seed: int | None = None  # a simulated link's uplink seed (None: no link)

    def __init__(
        self,
        robot: RobotModel,
        *,
        rate: float = 1000.0,
        settings: PlannerSettings | None = None,
        planner_factory: PlannerFactory | None = None,
        snapshot_rate: float = 120.0,
        fast_start: bool = False,
        interpreted_rate: float = INTERPRETED_RATE,
        max_restarts: int = MAX_RESTARTS,
        **loop_kwargs: Any,
    ) -> None:
        self.robot = robot
        self.rate = check_rate(rate)
        self.dt = 1.0 / self.rate
        self.snapshot_rate = float(snapshot_rate)
        self._kwargs = dict(
            loop_kwargs, rate=rate, settings=settings, planner_factory=planner_factory
        )
        # Interpreted first only for the real planner (a test's stand-in has no kernels).
        self.fast_start = bool(fast_start) and planner_factory is None
        self.interpreted_rate = min(check_rate(interpreted_rate), self.rate)
        self.max_restarts = int(max_restarts)
        self.restarts = 0
        self.failed: str | None = None  # why the supervisor gave up (None: all well)
        self.event: Notice | None = None  # the latest thing every browser must be told
        self._event_seq = 0
        self._snapshot: Snapshot | None = None  # the child's first one arrives at start()
        self._stats: LoopStats = idle_stats(self.rate)
        self._active: _Child | None = None
        self._standby: _Child | None = None  # compiling the kernels (fast start)
        self._compile_started: float | None = None  # [s, time.monotonic]
        self._compile_done: float | None = None  # seconds it took, once switched
        self._realtime = False
        self._send_lock = threading.RLock()
        self._closing = threading.Event()
        self._supervisor: threading.Thread | None = None
        self._record_sink: Any = None  # receives a recording's chunks (reader threads)

    # --- reading ----------------------------------------------------------------------
    @property
    def snapshot(self) -> Snapshot:
        if self._snapshot is None:
            raise LoopError("the loop process is not running (no snapshot yet)")
        return self._snapshot

    def stats(self) -> LoopStats:
        return self._stats

    @property
    def running(self) -> bool:
        active = self._active
        return active is not None and active.alive

    @property
    def compiled(self) -> bool:
        """True when the running loop uses the compiled kernels."""
        active = self._active
        return active is not None and active.compiled

    def planner_status(self) -> str:
        """One line for the panel: the planner path in use (and compiling progress)."""
        active = self._active
        if active is None:
            return "control loop not running"
        if active.compiled:
            if self._compile_done is not None:
                return f"compiled planner (ready after {self._compile_done:.0f} s)"
            return "compiled planner"
        if self._standby is not None and self._compile_started is not None:
            seconds = time.monotonic() - self._compile_started
            return (
                f"compiling the fast planner … {seconds:.0f} s · meanwhile the interpreted "
                f"planner runs the loop at {active.rate:.0f} Hz"
            )
        return f"interpreted planner at {active.rate:.0f} Hz (the compiled one did not start)"

    # --- commands: validated by LoopCommands, then sent -------------------------------
    def submit(self, command: Command) -> None:
        with self._send_lock:  # held during a handover: the command reaches the new child
            active = self._active
            if active is None:
                raise LoopError("the loop process is not running")
            if not active.alive and not active.stopping:
                raise LoopError("the control loop is being restarted: try again in a moment")
            active.send_command(command)

    def set_motion(self, motion: Motion | None) -> None:
        if motion is not None:
            raise LoopError("the loop process takes presets by name: use start_preset()")
        super().set_motion(None)

    def reset_stats(self) -> None:
        self.submit(RESET_STATS)

    def start_recording(self, recording_id: int, emit: Any, limit_s: float | None = None) -> None:
        """Record in the loop process from its next tick; its chunks go to ``emit``
        (:class:`~.record.StepChunk`, called in a reader thread). Out of band: never
        delayed by a simulated link. ``limit_s``: as :meth:`ControlLoop.start_recording`."""
        self._record_sink = emit
        LoopProcess.submit(self, Command("record_start", (int(recording_id), limit_s)))

    def stop_recording(self, why: str = "stopped") -> None:
        """End the recording; its last chunk follows through ``emit``."""
        LoopProcess.submit(self, RECORD_STOP)

    # --- process ----------------------------------------------------------------------
    def start(self, realtime: bool = False, timeout: float = 60.0) -> None:
        if self._active is not None:
            return
        self._realtime = realtime
        self._closing.clear()
        deadline = time.monotonic() + timeout
        if self.fast_start:
            self._compile_started = time.monotonic()
            self._standby = _Child(self, True, self.rate, realtime)
            first = _Child(self, False, self.interpreted_rate, realtime)
        else:
            first = _Child(self, True, self.rate, realtime)
        while True:
            standby = self._standby
            if standby is not None and standby.ready.is_set():  # warm cache: compiled wins
                first.stop()
                self._standby = None
                first = standby
                self._compiled_active(first, " (cached kernels, no handover)")
            if first.ready.is_set():
                break
            if not first.alive:
                code = first.process.exitcode
                first.close()
                self._stop_standby()
                raise LoopError(
                    f"the loop process exited at start ({describe_exit(code)}); a script that "
                    "starts the sandbox needs an `if __name__ == '__main__':` guard"
                )
            if time.monotonic() > deadline:
                first.stop()
                self._stop_standby()
                raise LoopError(f"the loop process did not start within {timeout:.0f} s")
            time.sleep(0.02)
        self._snapshot = first.first_snapshot
        self._stats = idle_stats(first.rate)
        self._active = first
        self._go(first, None)
        self._supervisor = threading.Thread(
            target=self._supervise, name="loop-supervisor", daemon=True
        )
        self._supervisor.start()

    def _go(self, child: _Child, snap: Snapshot | None) -> None:
        """Start ``child``'s loop (from ``snap``, if given); called with the send lock."""
        child.send_command(Command("go", (snap,)))

    def _telemetry(self, value: Any) -> None:
        """Telemetry from a child with a simulated link (see app/link/live.py)."""
        raise LoopError("telemetry from a loop process without a link")

    def _tell(self, text: str) -> None:
        """Record something every browser must be told (shown by the GUI)."""
        self._event_seq += 1
        self.event = Notice(self._event_seq, "loop", text, 0)

    def _supervise(self) -> None:
        while not self._closing.wait(0.05):
            active = self._active
            if active is not None and not active.alive and not active.stopping:
                self._on_death(active)
                continue
            standby = self._standby
            if standby is None:
                continue
            if standby.ready.is_set():
                self._hand_over(standby)
            elif not standby.alive:
                self._on_standby_death(standby)

    def _on_standby_death(self, standby: _Child) -> None:
        """The compiling child died: start another (counted as a restart) or go on
        interpreted."""
        why = describe_exit(standby.process.exitcode)
        standby.close()
        active = self._active
        rate = active.rate if active is not None else 0.0
        if self.restarts >= self.max_restarts or self._closing.is_set():
            self._standby = None
            log.error(
                "the compiling loop process died (%s); the interpreted planner goes on at %.0f Hz",
                why,
                rate,
            )
            self._tell(f"⚠ the fast planner could not be compiled ({why}); still interpreted")
            return
        self.restarts += 1
        log.error(
            "the compiling loop process died (%s); starting it again (%d/%d)",
            why,
            self.restarts,
            self.max_restarts,
        )
        self._standby = _Child(self, True, self.rate, self._realtime)

    def _hand_over(self, standby: _Child) -> None:
        """The compiled child takes over from the interpreted one's last snapshot."""
        with self._send_lock:
            old = self._active
            snap = self._snapshot
            if old is not None and old.alive:
                old.stopping = True
                old.send_command(HANDOVER)
                if old.final_event.wait(2.0) and old.final is not None:
                    snap = old.final
            self._standby = None
            self._stats = idle_stats(standby.rate)
            self._active = standby
            self._go(standby, snap)
        self._compiled_active(standby)
        if old is not None:
            old.stop(timeout=1.0)

    def _compiled_active(self, child: _Child, how: str = "") -> None:
        """Note and log that the compiled child runs the loop (after a handover, or from
        the start when cached kernels made it ready first): the line tests wait for."""
        self._compile_done = time.monotonic() - (self._compile_started or 0.0)
        log.info(
            "compiled planner active after %.1f s%s; loop at %.0f Hz",
            self._compile_done,
            how,
            child.rate,
        )

    def _on_death(self, dead: _Child) -> None:
        why = describe_exit(dead.process.exitcode)
        dead.close()
        if self.restarts >= self.max_restarts:
            self.failed = f"the control loop process died ({why}) after {self.restarts} restarts"
            log.error("%s; giving up", self.failed)
            self._tell(f"⚠ {self.failed}: the server stops")
            self._active = None
            self._closing.set()
            return
        self.restarts += 1
        log.error(
            "the control loop process died (%s); restarting it from the last state (%d/%d)",
            why,
            self.restarts,
            self.max_restarts,
        )
        self._tell(f"⚠ the control loop died ({why}); restarting it from the last state")
        compiled = dead.compiled or self._standby is None
        rate = self.rate if compiled else self.interpreted_rate
        child = _Child(self, compiled, rate, self._realtime)
        while not child.ready.wait(0.05):
            if self._closing.is_set() or not child.alive:
                break
        if self._closing.is_set():
            child.stop()
            return
        with self._send_lock:
            self._active = child
            self._stats = idle_stats(child.rate)
            self._go(child, self._snapshot)
        if child.alive:
            log.info(
                "control loop process restarted (%s)", "compiled" if compiled else "interpreted"
            )
            self._tell("the control loop was restarted from the last state")

    def _stop_standby(self) -> None:
        standby, self._standby = self._standby, None
        if standby is not None:
            standby.stop(timeout=0.5)

    def stop(self, timeout: float = 1.5) -> None:
        """Stop every child (the loop and a compiling one) within about ``timeout`` s."""
        self._closing.set()
        supervisor, self._supervisor = self._supervisor, None
        if supervisor is not None and supervisor is not threading.current_thread():
            supervisor.join(timeout + 2.0)
        standby, self._standby = self._standby, None
        with self._send_lock:
            active, self._active = self._active, None
        for child in (standby, active):
            if child is not None:
                child.stopping = True
                child.send_command(STOP)
        for child in (active, standby):
            if child is not None:
                child.stop(timeout)

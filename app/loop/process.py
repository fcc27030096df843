"""The control loop in its own process: a GIL of its own, so browsers never stall it.

:class:`LoopProcess` has the command and reading interface of
:class:`~.control.ControlLoop` (what the GUI uses). Commands are validated here, once,
by the pure validators (:class:`~.commands.LoopCommands`), then sent through a pipe;
the child process runs the identical :class:`~.control.ControlLoop` on its main
thread, queues the commands unchecked for its next tick and sends a snapshot back
every few ticks (and its statistics four times a second) through a queue that a
reader thread here drains, keeping only the latest.

In the child the loop is the only busy Python thread, so viser serving clients,
uploading meshes or running callbacks in this process cannot hold it off.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import queue
import threading
import time
from typing import Any

from space_teleop.planner.model import LoadSpec, RobotModel
from space_teleop.planner.planner import warm_up
from space_teleop.planner.types import PlannerSettings

from ..errors import LoopError
from .commands import LoopCommands
from .control import ControlLoop
from .messages import Command, Motion, Snapshot
from .robot import PlannerFactory
from .scheduler import try_realtime_priority
from .statistics import LoopStats, idle_stats
from .validation import check_rate

log = logging.getLogger(__name__)

_CONTEXT = mp.get_context("spawn")  # no fork of a process with running threads
_STOP = Command("stop")
_RESET_STATS = Command("reset_stats")


def _child_main(
    spec: LoadSpec,
    loop_kwargs: dict[str, Any],
    commands: Any,
    out: Any,
    realtime: bool,
    snapshot_every: int,
) -> None:
    if realtime:  # first: the queue's feeder thread, started below, inherits the class
        try_realtime_priority()
    robot = spec.load()  # the same robot as the parent's (SRDF home, locks, mounting)
    warm_up()  # load the compiled kernels now: "ready" means the first tick runs at speed
    loop = ControlLoop(robot, **loop_kwargs)
    out.put(("snapshot", loop.snapshot))
    out.put(("stats", loop.stats()))
    state = {"ticks": 0, "last_stats": time.perf_counter()}

    def hook() -> None:
        while commands.poll():
            command = commands.recv()
            if command == _STOP:
                loop.request_stop()
                return
            try:
                if command == _RESET_STATS:
                    loop.reset_stats()
                else:
                    loop.submit(command)  # validated in the parent
            except Exception as exc:  # report, go on
                log.warning("command %s rejected in the loop process: %s", command.name, exc)
                loop.post_notice("command", f"{type(exc).__name__}: {exc}")
        state["ticks"] += 1
        if state["ticks"] % snapshot_every == 0:
            out.put(("snapshot", loop.snapshot))
        now = time.perf_counter()
        if now - state["last_stats"] > 0.25:
            state["last_stats"] = now
            out.put(("stats", loop.stats()))

    loop.run(hook, realtime=realtime)
    out.put(("stats", loop.stats()))
    out.put(("stopped", None))


class LoopProcess(LoopCommands):
    """A :class:`ControlLoop` running in a child process (same commands and readings)."""

    def __init__(
        self,
        robot: RobotModel,
        *,
        rate: float = 1000.0,
        settings: PlannerSettings | None = None,
        planner_factory: PlannerFactory | None = None,
        snapshot_rate: float = 120.0,
        **loop_kwargs: Any,
    ) -> None:
        self.robot = robot
        self.rate = check_rate(rate)
        self.dt = 1.0 / self.rate
        self._kwargs = dict(
            loop_kwargs, rate=rate, settings=settings, planner_factory=planner_factory
        )
        self._snapshot_every = max(1, round(self.rate / snapshot_rate))
        self._snapshot: Snapshot | None = None  # the child's first one arrives at start()
        self._stats: LoopStats = idle_stats(self.rate)
        self._process: Any = None
        self._send: Any = None
        self._out: Any = None
        self._reader: threading.Thread | None = None
        self._send_lock = threading.Lock()
        self._ready = threading.Event()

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
        return self._process is not None and self._process.is_alive()

    # --- commands: validated by LoopCommands, then sent -------------------------------
    def submit(self, command: Command) -> None:
        if self._send is None:
            raise LoopError("the loop process is not running")
        with self._send_lock:
            self._send.send(command)

    def set_motion(self, motion: Motion | None) -> None:
        if motion is not None:
            raise LoopError("the loop process takes presets by name: use start_preset()")
        super().set_motion(None)

    def reset_stats(self) -> None:
        self.submit(_RESET_STATS)

    # --- process ----------------------------------------------------------------------
    def start(self, realtime: bool = False, timeout: float = 60.0) -> None:
        if self.running:
            return
        receive, self._send = _CONTEXT.Pipe(duplex=False)
        self._out = _CONTEXT.Queue()
        robot = self.robot
        spec = robot.spec
        if spec is None:  # built by hand: the URDF, its end effector and package folders
            spec = LoadSpec(
                "urdf",
                (
                    ("path", robot.urdf_path),
                    ("ee_frame", robot.ee_frame),
                    ("package_dirs", tuple(robot.package_dirs)),
                ),
            )
        self._process = _CONTEXT.Process(
            target=_child_main,
            args=(spec, self._kwargs, receive, self._out, realtime, self._snapshot_every),
            name="space-teleop-loop",
            daemon=True,
        )
        self._process.start()
        receive.close()
        self._reader = threading.Thread(target=self._read, name="loop-reader", daemon=True)
        self._reader.start()
        deadline = time.monotonic() + timeout
        while not self._ready.wait(0.05):
            if not self._process.is_alive():
                code = self._process.exitcode
                self.stop()
                raise LoopError(
                    f"the loop process exited at start (code {code}); a script that starts "
                    "the sandbox needs an `if __name__ == '__main__':` guard (spawned child)"
                )
            if time.monotonic() > deadline:
                self.stop()
                raise LoopError(f"the loop process did not start within {timeout:.0f} s")

    def _read(self) -> None:
        while True:
            try:
                kind, value = self._out.get(timeout=0.5)
            except queue.Empty:
                if self._process is None or not self._process.is_alive():
                    return
                continue
            except (EOFError, OSError):
                return
            if kind == "snapshot":
                self._snapshot = value
                self._ready.set()
            elif kind == "stats":
                self._stats = value
            elif kind == "stopped":
                return

    def stop(self, timeout: float = 5.0) -> None:
        process, self._process = self._process, None
        if process is None:
            return
        try:
            with self._send_lock:
                self._send.send(_STOP)
        except (OSError, BrokenPipeError):
            pass
        process.join(timeout)
        if process.is_alive():
            process.terminate()
            process.join(1.0)
        if self._reader is not None:
            self._reader.join(2.0)
            self._reader = None
        self._send.close()
        self._send = None
        self._out.close()
        self._out.join_thread()

"""The control loop in its own process: a GIL of its own, so browsers never stall it.

:class:`LoopProcess` has the command and reading interface of
:class:`~.loop.ControlLoop` (what the GUI uses). Commands are validated here, with the
same code as in the loop, then sent through a pipe; the child process runs the
identical :class:`~.loop.ControlLoop` on its main thread, applies the commands at its
next tick and sends a snapshot back every few ticks (and its statistics four times a
second) through a queue that a reader thread here drains, keeping only the latest.

In the child the loop is the only busy Python thread, so viser serving clients,
uploading meshes or running callbacks in this process cannot hold it off.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import queue
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from space_teleop.planner.model import RobotModel, from_urdf
from space_teleop.planner.planner import warm_up
from space_teleop.planner.types import PlannerSettings, Targets

from .errors import LoopError
from .loop import ControlLoop, LoopStats, PlannerFactory, Snapshot, _try_realtime_priority

log = logging.getLogger(__name__)

_CONTEXT = mp.get_context("spawn")  # no fork of a process with running threads


def _child_main(
    spec: tuple[str, str, tuple[str, ...]],
    loop_kwargs: dict[str, Any],
    commands: Any,
    out: Any,
    realtime: bool,
    snapshot_every: int,
) -> None:
    if realtime:  # first: the queue's feeder thread, started below, inherits the class
        _try_realtime_priority()
    urdf_path, ee_frame, package_dirs = spec
    robot = from_urdf(Path(urdf_path), ee_frame, package_dirs=[Path(d) for d in package_dirs])
    warm_up()  # load the compiled kernels now: "ready" means the first tick runs at speed
    loop = ControlLoop(robot, **loop_kwargs)
    loop._realtime = realtime
    out.put(("snapshot", loop.snapshot))
    out.put(("stats", loop.stats()))
    state = {"ticks": 0, "last_stats": time.perf_counter()}

    def hook() -> None:
        while commands.poll():
            name, args, kwargs = commands.recv()
            if name == "stop":
                loop._stop.set()
                return
            try:
                getattr(loop, name)(*args, **kwargs)
            except Exception as exc:  # validated in the parent already; report, go on
                log.warning("command %s rejected in the loop process: %s", name, exc)
                loop.post_notice("command", f"{type(exc).__name__}: {exc}")
        state["ticks"] += 1
        if state["ticks"] % snapshot_every == 0:
            out.put(("snapshot", loop.snapshot))
        now = time.perf_counter()
        if now - state["last_stats"] > 0.25:
            state["last_stats"] = now
            out.put(("stats", loop.stats()))

    loop._stop.clear()
    loop._run(hook)
    out.put(("stats", loop.stats()))
    out.put(("stopped", None))


class LoopProcess:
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
        kwargs = dict(loop_kwargs, rate=rate, settings=settings, planner_factory=planner_factory)
        self._kwargs = kwargs
        # A local loop, never started: validation with the loop's own code, first snapshot.
        self._local = ControlLoop(robot, **kwargs)
        self.rate = self._local.rate
        self.dt = self._local.dt
        self._snapshot_every = max(1, round(self.rate / snapshot_rate))
        self._snapshot: Snapshot = self._local.snapshot
        self._stats: LoopStats = self._local.stats()
        self._process: Any = None
        self._send: Any = None
        self._out: Any = None
        self._reader: threading.Thread | None = None
        self._send_lock = threading.Lock()
        self._ready = threading.Event()

    # --- reading ----------------------------------------------------------------------
    @property
    def snapshot(self) -> Snapshot:
        return self._snapshot

    def stats(self) -> LoopStats:
        return self._stats

    @property
    def running(self) -> bool:
        return self._process is not None and self._process.is_alive()

    # --- commands: validate locally, then forward -------------------------------------
    def _forward(self, name: str, *args: Any, **kwargs: Any) -> None:
        getattr(self._local, name)(*args, **kwargs)  # raises the loop's own errors
        self._local._cmd = type(self._local._cmd)()  # the local loop never runs them
        if self._send is None:
            raise LoopError("the loop process is not running")
        with self._send_lock:
            self._send.send((name, args, kwargs))

    def set_targets(self, targets: Targets, *, keep_motion: bool = False) -> None:
        self._forward("set_targets", targets, keep_motion=keep_motion)

    def update_targets(self, **fields: Any) -> None:
        self._forward("update_targets", **fields)

    def start_preset(self, name: str, p_world_shoulder: np.ndarray) -> None:
        self._forward("start_preset", name, np.asarray(p_world_shoulder, dtype=float))

    def set_motion(self, motion: None) -> None:
        if motion is not None:
            raise LoopError("the loop process takes presets by name: use start_preset()")
        self._forward("set_motion", None)

    def update_settings(self, **changes: Any) -> None:
        self._forward("update_settings", **changes)

    def set_joint_range(self, i: int, lower: float, upper: float) -> None:
        self._forward("set_joint_range", i, lower, upper)

    def set_solver(self, name: str) -> None:
        self._forward("set_solver", name)

    def set_ghost_solver(self, name: str | None) -> None:
        self._forward("set_ghost_solver", name)

    def pause(self) -> None:
        self._forward("pause")

    def resume(self) -> None:
        self._forward("resume")

    def single_step(self, count: int = 1) -> None:
        self._forward("single_step", count)

    def reset(self) -> None:
        self._forward("reset")

    def reset_stats(self) -> None:
        self._forward("reset_stats")

    # --- process ----------------------------------------------------------------------
    def start(self, realtime: bool = False, timeout: float = 60.0) -> None:
        if self.running:
            return
        receive, self._send = _CONTEXT.Pipe(duplex=False)
        self._out = _CONTEXT.Queue()
        robot = self.robot
        spec = (str(robot.urdf_path), robot.ee_frame, tuple(str(d) for d in robot.package_dirs))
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
                self._send.send(("stop", (), {}))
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

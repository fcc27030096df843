"""The fixed-rate control loop: read commands → plan → integrate → publish a snapshot.

One :class:`ControlLoop` owns a :class:`~.robot.SimulatedRobot` (planner, simulator,
``q``, ``θ̇``) and, when comparing solvers, a second one (the ghost). Everything
outside the loop (GUI callbacks, tests, a headless runner) talks to it through the
validated commands of :class:`~.commands.LoopCommands`; the loop applies pending
commands at the start of the next tick, so a callback never blocks the control thread
for longer than one lock acquisition.

Timing (:mod:`.scheduler`): absolute deadlines ``t0 + k·dt``, overruns counted and
skipped. Simulated time advances by exactly ``dt`` per executed step (``t_sim = steps ·
dt``); the lag of simulated time behind wall time is reported (:mod:`.statistics`).
:meth:`ControlLoop.run_steps` runs the identical step code synchronously (tests,
headless runs).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from space_teleop.planner.errors import SpaceTeleopError
from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import PlannerSettings, validate_targets

from ..errors import LoopError
from .commands import LoopCommands
from .messages import Command, Commands, Motion, Notice, Snapshot, queue, starts_motion
from .record import StepChunk, StepRecorder, record_start
from .robot import PlannerFactory, PlannerLike, SimulatedRobot, real_planner_factory
from .scheduler import run_fixed_rate, try_realtime_priority
from .statistics import LoopStats, TickStatistics
from .validation import check_rate

log = logging.getLogger(__name__)


class ControlLoop(LoopCommands):
    """Fixed-rate planner + simulator loop with a thread-safe command interface."""

    def __init__(
        self,
        robot: RobotModel,
        *,
        rate: float = 1000.0,
        settings: PlannerSettings | None = None,
        q0: np.ndarray | None = None,
        h0: np.ndarray | None = None,
        planner_factory: PlannerFactory | None = None,
        max_lag_periods: int = 20,
        momentum_every: int = 10,
        teaching_every: int = 100,
        ghost_every: int = 4,
    ) -> None:
        self.robot = robot
        self.rate = check_rate(rate)
        self.dt = 1.0 / self.rate  # [s]
        self.h0 = np.zeros(6) if h0 is None else np.asarray(h0, dtype=float).copy()
        self.max_lag_periods = int(max_lag_periods)
        self._momentum_every = max(1, int(momentum_every))
        self._teaching_every = max(1, int(teaching_every))
        self._teaching: Any = None
        # The comparison robot steps every ghost_every ticks with dt·ghost_every, so the
        # pair fits in the tick budget (its solver runs at rate / ghost_every).
        self.ghost_every = max(1, int(ghost_every))
        self._factory = planner_factory or real_planner_factory
        self.q0 = robot.q_home() if q0 is None else np.asarray(q0, dtype=float).copy()
        settings = settings if settings is not None else PlannerSettings()
        self.main = SimulatedRobot(robot, self._factory, settings, self.h0, self.q0)
        self.ghost: SimulatedRobot | None = None

        self._lock = threading.Lock()
        self._cmd = Commands()
        self._raw: list[tuple[Command, Any]] = []  # the same commands as sent (a recording's)
        self._pending = False  # a command is queued (read without the lock: a tick late at worst)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

        # State (touched by the loop thread only, or by run_steps when no thread runs).
        self.steps = 0
        self.paused = False
        self.targets = self.planner.default_targets(self.q)
        self._initial_targets = self.targets.copy()
        self._motion: Motion | None = None
        self._motion_start = 0.0
        self._motion_base = self.targets
        self._motion_command: Command | None = None  # the command that started the motion
        self.recorder: StepRecorder | None = None  # a session recording (:mod:`.record`)
        self._record_requests: list[tuple[Any, ...]] = []  # start/stop at the next tick
        self._notice: Notice | None = None
        self._notice_seq = 0
        self._momentum_residual = 0.0
        self._stats = TickStatistics(self.rate)
        self._settings_copy: PlannerSettings | None = None
        self._snapshot = self._make_snapshot()

    # ------------------------------------------------------------------ the main robot

    @property
    def planner(self) -> PlannerLike:
        return self.main.planner

    @property
    def q(self) -> np.ndarray:
        return self.main.q

    # ------------------------------------------------------------------ commands

    def submit(self, command: Command, origin: Any = None) -> None:
        """Queue a validated command for the next tick (any thread); ``origin``: where it
        came from, for a recording (a :class:`~.record.LinkOrigin`, or None)."""
        with self._lock:
            queue(self._cmd, command)
            self._raw.append((command, origin))
            self._pending = True

    # ------------------------------------------------------------------ recording

    def start_recording(
        self,
        recording_id: int,
        emit: Callable[[StepChunk], None],
        limit_s: float | None = None,
    ) -> None:
        """Record every step and command from the next tick on (:mod:`.record`); the
        chunks go to ``emit`` in the loop's thread. With the loop thread running the
        switch happens at its next tick, else at once (a tick boundary either way).
        ``limit_s`` [s]: the recording ends by itself after that much robot time."""
        self._switch_recording(("start", int(recording_id), emit, limit_s))

    def stop_recording(self, why: str = "stopped") -> None:
        """End a recording (its last chunk goes to ``emit``); nothing if none runs."""
        self._switch_recording(("stop", why))

    def _switch_recording(self, request: tuple[Any, ...]) -> None:
        if self.running and threading.current_thread() is not self._thread:
            with self._lock:  # the loop thread takes it at its next tick
                self._record_requests.append(request)
            return
        if request[0] == "start":
            if self.recorder is not None:
                self.recorder.finish("replaced by a new recording")
            _, recording_id, emit, limit_s = request
            start = record_start(self)
            rows = None if limit_s is None else max(1, math.ceil(limit_s * self.rate - 1e-9))
            self.recorder = StepRecorder(
                recording_id, emit, start, self.robot.nq, self.robot.n, max_rows=rows
            )
        elif self.recorder is not None:
            recorder, self.recorder = self.recorder, None
            recorder.finish(request[1])

    def reset_stats(self) -> None:
        """Forget the stall maximum and the counters (e.g. after start-up)."""
        self._stats.reset()

    def post_notice(self, source: str, text: str) -> None:
        """Record something the user must be told (shown by the GUI, checked by runs)."""
        self._notice_seq += 1
        self._notice = Notice(self._notice_seq, source, text, self.steps)

    # ------------------------------------------------------------------ reading

    @property
    def snapshot(self) -> Snapshot:
        """The latest published state (immutable; replaced every tick)."""
        return self._snapshot

    @property
    def t_sim(self) -> float:
        return self.steps * self.dt

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stats(self) -> LoopStats:
        """Timing statistics (computed in the caller's thread from copies)."""
        return self._stats.stats(self.steps)

    # ------------------------------------------------------------------ stepping

    def _apply_commands(self) -> int:
        """Apply pending commands; returns the number of single steps requested."""
        if not self._pending:
            return 0
        with self._lock:
            cmd, self._cmd = self._cmd, Commands()
            raw, self._raw = self._raw, []
            self._pending = False
        if self.recorder is not None:
            self.recorder.taken(raw, self.t_sim)
        self._settings_copy = None  # settings may change below: copy them again
        if cmd.reset:
            self._guard(self._do_reset)
        if cmd.solver is not None and self._guard(self.planner.set_solver, cmd.solver):
            self.planner.settings.solver = cmd.solver
        robots = [r for r in (self.main, self.ghost) if r is not None]
        for name, value in cmd.settings.items():
            for r in robots:
                setattr(r.planner.settings, name, value)
        for i, (lo, hi) in cmd.bounds.items():
            for r in robots:
                self._guard(r.planner.set_joint_range, i, lo, hi)
        if cmd.ghost_off:
            self.ghost = None
        elif cmd.ghost_solver is not None:
            self._guard(self._start_ghost, cmd.ghost_solver)
        if cmd.cancel_motion:
            self._motion = None
        if cmd.targets is not None:
            self.targets = cmd.targets
        if cmd.target_fields:
            self.targets = dataclasses.replace(self.targets, **cmd.target_fields)
        if cmd.motion is not None:
            self._motion = cmd.motion
            self._motion_start = self.t_sim
            self._motion_base = self.targets.copy()
            self._motion_command = next((c for c, _ in reversed(raw) if starts_motion(c)), None)
        if cmd.paused is not None:
            self.paused = cmd.paused
        return cmd.single_steps

    def _guard(self, fn: Callable[..., Any], *args: Any) -> bool:
        """Run a command; a failure becomes a notice (the loop goes on). True if it ran."""
        try:
            fn(*args)
        except Exception as exc:  # a command must never stop the loop
            text = f"{type(exc).__name__}: {exc}"
            if not isinstance(exc, SpaceTeleopError):
                log.exception("command %s failed", getattr(fn, "__name__", fn))
            else:
                log.warning("command rejected: %s", text)
            self.post_notice("command", text)
            return False
        return True

    def _start_ghost(self, solver: str) -> None:
        settings = dataclasses.replace(self.planner.settings, solver=solver)
        ghost = SimulatedRobot(self.robot, self._factory, settings, self.h0, self.q)
        ghost.copy_bounds_from(self.planner, lambda fn, *args: fn(*args))
        self.ghost = ghost

    def _do_reset(self) -> None:
        self._notice = None
        old = self.planner
        self.main = SimulatedRobot(self.robot, self._factory, old.settings, self.h0, self.q0)
        self.main.copy_bounds_from(old, self._guard)
        self.targets = self._initial_targets.copy()
        self._motion = None
        if self.ghost is not None:
            self._start_ghost(self.ghost.solver)

    def _step_once(self) -> None:
        """One planner + simulator step of the main (and ghost) robot."""
        if self._motion is not None:
            try:
                self.targets = validate_targets(
                    self._motion(self.t_sim - self._motion_start, self._motion_base)
                )
            except Exception as exc:  # a broken preset must not stop the loop
                self.post_notice("motion", f"motion stopped: {type(exc).__name__}: {exc}")
                self._motion = None
        previous_error = self.main.error
        q_before = self.main.q  # advance() replaces q (never changes it in place)
        self._stats.errors += self.main.advance(self.targets, self.dt)
        if self.main.error is not None and self.main.error != previous_error:
            self.post_notice("planner", f"{self.main.error} (arm held)")
        if self.ghost is not None and self.steps % self.ghost_every == 0:
            self._stats.errors += self.ghost.advance(self.targets, self.dt * self.ghost_every)
        self.steps += 1
        if (self.steps - 1) % self._teaching_every == 0 and hasattr(self.planner, "teaching"):
            try:
                self._teaching = self.planner.teaching(self.q)
            except Exception as exc:  # teaching info is optional
                self._teaching = None
                log.debug("teaching() failed: %s", exc)
        if self.steps % self._momentum_every == 0:
            self._momentum_residual = self.main.momentum_residual()
        recorder = self.recorder
        if recorder is not None:
            main = self.main
            recorder.step(
                (self.steps - 1) * self.dt, q_before, main.dtheta, main.result, self.targets,
                self._momentum_residual, main.planner.lower, main.planner.upper,
            )  # fmt: skip

    def _tick(self, now: float) -> None:
        """One loop tick: commands, maybe a step, statistics, snapshot."""
        if self._record_requests:
            with self._lock:
                requests, self._record_requests = self._record_requests, []
            for request in requests:
                self._switch_recording(request)
        single = self._apply_commands()
        t_start = time.perf_counter()
        if not self.paused:
            self._step_once()
            self._stats.run_sim += self.dt
        else:
            for _ in range(single):
                self._step_once()
        self._stats.tick(now, time.perf_counter() - t_start, self.paused)
        self._snapshot = self._make_snapshot()
        if self.recorder is not None and self.recorder.tick_done():
            self.recorder = None  # it reached its limit and ended

    def _make_snapshot(self) -> Snapshot:
        main = self.main
        return Snapshot(
            seq=self.steps,
            t=self.t_sim,
            q=main.q,
            dtheta=main.dtheta,
            result=main.result,
            targets=self.targets,
            settings=self._settings(),
            lower=main.planner.lower.copy(),
            upper=main.planner.upper.copy(),
            paused=self.paused,
            momentum_residual=self._momentum_residual,
            error=main.error,
            ghost=None if self.ghost is None else self.ghost.snapshot(),
            teaching=self._teaching,
            notice=self._notice,
        )

    def restore(self, snap: Snapshot) -> None:
        """Continue from another loop's snapshot (a restarted or a faster loop process).

        State, last command, targets, settings, bounds, pause and the ghost are taken
        over, so the next step is the one the other loop would have made: the planner's
        previous command is the snapshot's θ̇ (no jump). Simulated time carries on; a
        preset motion in progress does not (it stops, the targets hold). Call before
        :meth:`run` (loop thread not running).
        """
        if self.running:
            raise LoopError("restore() needs a stopped loop")
        settings = dataclasses.replace(snap.settings)
        self.main = SimulatedRobot(self.robot, self._factory, settings, self.h0, snap.q)
        self.main.dtheta = np.array(snap.dtheta, dtype=float)
        self.main.result = snap.result
        _carry_command(self.main.planner, snap.dtheta)
        for i in range(self.robot.n):
            lo, hi = float(snap.lower[i]), float(snap.upper[i])
            if np.isfinite(lo) and np.isfinite(hi) and self.robot.joints[i].bounded:
                self._guard(self.planner.set_joint_range, i, lo, hi)
        self.targets = snap.targets.copy()
        self._motion = None
        self.paused = bool(snap.paused)
        self.steps = int(round(snap.t / self.dt))
        self._momentum_residual = float(snap.momentum_residual)  # until the next check
        self.ghost = None
        self._settings_copy = None
        if snap.ghost is not None:
            ghost_settings = dataclasses.replace(settings, solver=snap.ghost.solver)
            ghost = SimulatedRobot(self.robot, self._factory, ghost_settings, self.h0, snap.ghost.q)
            ghost.dtheta = np.array(snap.ghost.dtheta, dtype=float)
            _carry_command(ghost.planner, snap.ghost.dtheta)
            ghost.copy_bounds_from(self.planner, lambda fn, *args: fn(*args))
            self.ghost = ghost
        self._snapshot = self._make_snapshot()

    def _settings(self) -> PlannerSettings:
        """A copy of the main planner's settings for the snapshots (the planner's own
        object changes in place: a reader in another thread must never see that)."""
        if (
            self._settings_copy is None
            or self._settings_copy.solver != self.planner.settings.solver
        ):
            self._settings_copy = dataclasses.replace(self.planner.settings)
        return self._settings_copy

    def run_steps(self, n: int) -> Snapshot:
        """Run ``n`` ticks synchronously (no thread, no sleeping); returns the snapshot."""
        if self.running:
            raise LoopError("run_steps() cannot be used while the loop thread runs")
        for _ in range(int(n)):
            self._tick(time.perf_counter())
        return self._snapshot

    # ------------------------------------------------------------------ real time

    def start(self, realtime: bool = False) -> None:
        """Run :meth:`run` in a thread (idempotent).

        ``realtime``: ask the OS for a real-time scheduling class (``SCHED_FIFO``) for the
        loop thread, so other processes (browsers on the same machine) cannot preempt
        it; silently stays a normal thread where that is not permitted.
        """
        if self.running:
            return
        self._stop.clear()
        self._thread = threading.Thread(
            target=self.run, kwargs={"realtime": realtime}, name="control-loop", daemon=True
        )
        self._thread.start()

    def request_stop(self) -> None:
        """Make :meth:`run` return after the current tick (any thread, or the hook)."""
        self._stop.set()

    def stop(self, timeout: float = 2.0) -> None:
        self.request_stop()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def run(self, hook: Callable[[], None] | None = None, *, realtime: bool = False) -> None:
        """The fixed-rate loop in the calling thread until :meth:`request_stop`;
        ``hook`` runs after every tick (the loop process's I/O)."""
        if realtime:
            try_realtime_priority()
        self._warm_up()
        self._stats.last_tick = None

        def tick(now: float) -> None:
            self._tick(now)
            if hook is not None:
                hook()

        run_fixed_rate(tick, self.dt, self._stop, self._stats, max_lag_periods=self.max_lag_periods)

    def _warm_up(self) -> None:
        """One throw-away planner step and teaching call: lazy imports and first-call
        costs happen before the first deadline, not as a stall at start. The planner's
        previous command is kept (a restored loop continues from the snapshot's)."""
        previous = getattr(self.planner, "dtheta_prev", None)
        saved = previous.copy() if isinstance(previous, np.ndarray) else None
        try:
            self.planner.step(self.q, self.targets, self.dt)
            if hasattr(self.planner, "teaching"):
                self.planner.teaching(self.q)
        except Exception:  # the real step reports it
            log.debug("warm-up step failed", exc_info=True)
        finally:
            if saved is not None:
                _carry_command(self.planner, saved)


def _carry_command(planner: Any, dtheta: np.ndarray) -> None:
    """Make ``dtheta`` [rad/s] the planner's previous command (its acceleration limits
    start from it), if the planner keeps one (``dtheta_prev``)."""
    previous = getattr(planner, "dtheta_prev", None)
    if isinstance(previous, np.ndarray) and previous.shape == np.shape(dtheta):
        previous[:] = dtheta

"""The fixed-rate control loop: read commands → plan → integrate → publish a snapshot.

One :class:`ControlLoop` owns the robot state (``q``, ``θ̇``, ``t_sim``), a planner and
a simulator. Everything outside the loop (GUI callbacks, tests, a headless runner)
talks to it through a small thread-safe command structure; the loop applies pending
commands at the start of the next tick, so a callback never blocks the control
thread for longer than one lock acquisition.

Timing: the thread runs on ``time.perf_counter`` with absolute deadlines
``t0 + k·dt`` (no drift). If it falls behind by more than ``max_lag_periods`` it
counts an overrun, logs a warning at most once per second and skips the missed
deadlines instead of spinning to catch up. Simulated time advances by exactly ``dt``
per executed step (``t_sim = steps · dt``); the lag of simulated time behind wall
time is reported. :meth:`ControlLoop.run_steps` runs the identical step code
synchronously (tests, headless runs).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from space_teleop.planner.errors import InvalidJointRange, InvalidTarget, SpaceTeleopError
from space_teleop.planner.model import RobotModel
from space_teleop.planner.planner import validate_targets
from space_teleop.planner.simulator import Simulator
from space_teleop.planner.types import (
    PlannerSettings,
    StepResult,
    Targets,
    check_setting,
    check_target_field,
    setting_fields,
)

from .errors import AppError, LoopError

log = logging.getLogger(__name__)

RING = 4096  # samples kept for the timing statistics
MAX_RATE = 10_000.0  # [Hz] highest loop rate accepted

# Accepted values of the numeric PlannerSettings fields: (lowest, highest, lowest allowed?),
# derived from the settings' own metadata (planner.types).
SETTING_RANGES: dict[str, tuple[float, float, bool]] = {
    name: (info.lo, info.hi, info.lo_inclusive) for name, info in setting_fields().items()
}


class PlannerLike(Protocol):
    """What the loop needs from a planner (the real one is ``planner.planner.Planner``)."""

    settings: PlannerSettings
    lower: np.ndarray
    upper: np.ndarray

    def set_joint_range(self, i: int, lower: float, upper: float) -> None: ...
    def set_solver(self, name: str) -> None: ...
    def default_targets(self, q: np.ndarray) -> Targets: ...
    def step(self, q: np.ndarray, targets: Targets, dt: float) -> StepResult: ...


PlannerFactory = Callable[[RobotModel, PlannerSettings, "np.ndarray | None"], PlannerLike]
Motion = Callable[[float, Targets], Targets]
"""A preset target motion: ``(seconds since start, targets at start) -> targets``."""


def real_planner_factory(
    robot: RobotModel, settings: PlannerSettings, h0: np.ndarray | None
) -> PlannerLike:
    """Build the package's planner (imported lazily: the app must load without it)."""
    try:
        from space_teleop.planner.planner import Planner
    except ModuleNotFoundError as exc:  # pragma: no cover - only while planner/ is being built
        raise AppError(f"the planner is not available in this build ({exc})") from None
    return Planner(robot, settings, h0)


def solver_names() -> tuple[str, ...]:
    """The planner's solver names (empty if the planner is not built yet)."""
    try:
        from space_teleop.planner.planner import SOLVER_NAMES
    except ModuleNotFoundError:  # pragma: no cover
        return ()
    return tuple(SOLVER_NAMES)


class LoopStats(NamedTuple):
    """Timing of the control loop (window: the last ``RING`` ticks)."""

    target_rate: float  # [Hz]
    achieved_rate: float  # [Hz] over the last second (or fewer ticks)
    step_median_us: float  # planner + simulator time per tick [µs]
    step_p99_us: float  # [µs]
    step_max_us: float  # [µs] in the window
    overruns: int  # times the loop was more than max_lag_periods behind
    skipped: int  # deadlines skipped to catch up
    late_ticks: int  # ticks that started more than one period late
    max_stall_ms: float  # longest gap between consecutive ticks since stats reset [ms]
    ticks: int  # ticks since start (paused ticks included)
    steps: int  # executed simulation steps
    lag_s: float  # wall time running − simulated time [s] (pauses excluded)
    behind: bool  # an overrun happened in the last second
    errors: int  # planner exceptions caught
    measured_at: float = 0.0  # time.perf_counter() when computed [s] (CLOCK_MONOTONIC)


class GhostSnapshot(NamedTuple):
    """State of the comparison robot (second solver, same targets)."""

    solver: str
    q: np.ndarray
    dtheta: np.ndarray
    result: StepResult | None
    error: str | None


class Notice(NamedTuple):
    """The latest thing the user should be told (kept until the next one or a reset)."""

    seq: int  # 1, 2, ...: a new notice has a higher number
    source: str  # "command" (rejected in the loop) | "motion" | "planner" | "loop"
    text: str
    step: int  # executed steps when it happened


class Snapshot(NamedTuple):
    """Everything the publisher shows, read without locking the loop."""

    seq: int  # executed steps
    t: float  # simulated time [s]
    q: np.ndarray  # (nq,)
    dtheta: np.ndarray  # (n,) last applied joint velocity
    result: StepResult | None  # last planner result (None before the first step)
    targets: Targets
    settings: PlannerSettings
    lower: np.ndarray  # (n,) current planner bounds
    upper: np.ndarray
    paused: bool
    momentum_residual: float  # ‖h − h0‖ [N s or N m s]
    error: str | None  # last planner error, None after a successful step
    ghost: GhostSnapshot | None
    teaching: Any  # planner.teaching(q) (TeachingInfo), refreshed every few ticks
    notice: Notice | None = None  # last rejected command / failed motion / planner error


@dataclasses.dataclass
class _Commands:
    """Pending commands, applied (and cleared) at the start of the next tick."""

    targets: Targets | None = None
    target_fields: dict[str, Any] = dataclasses.field(default_factory=dict)
    motion: Motion | None = None
    cancel_motion: bool = False
    settings: dict[str, Any] = dataclasses.field(default_factory=dict)
    bounds: dict[int, tuple[float, float]] = dataclasses.field(default_factory=dict)
    solver: str | None = None
    ghost_solver: str | None = None
    ghost_off: bool = False
    paused: bool | None = None
    single_steps: int = 0
    reset: bool = False


def _check_targets(targets: Targets) -> Targets:
    """A validated copy of ``targets`` (:class:`InvalidTarget` naming a bad field)."""
    validate_targets(targets)
    return targets.copy()


class ControlLoop:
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
        if not (np.isfinite(rate) and 0.0 < rate <= MAX_RATE):
            raise AppError(f"loop rate must be in (0, {MAX_RATE:g}] Hz, got {rate}")
        self.robot = robot
        self.rate = float(rate)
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
        settings = dataclasses.replace(settings) if settings is not None else PlannerSettings()
        self.planner = self._factory(robot, settings, self.h0)
        self.planner.set_solver(settings.solver)
        self.sim = Simulator(robot, self.h0)
        self._data = robot.model.createData()  # own data for the momentum check
        self.ghost_planner: PlannerLike | None = None
        self.ghost_sim: Simulator | None = None

        self._lock = threading.Lock()
        self._cmd = _Commands()
        self._pending = False  # a command is queued (read without the lock: a tick late at worst)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

        # State (touched by the loop thread only, or by run_steps when no thread runs).
        self.q = self.q0.copy()
        self.dtheta = np.zeros(robot.n)
        self.steps = 0
        self.paused = False
        self.targets = self.planner.default_targets(self.q)
        self._initial_targets = self.targets.copy()
        self._motion: Motion | None = None
        self._motion_start = 0.0
        self._motion_base = self.targets
        self._result: StepResult | None = None
        self._error: str | None = None
        self._notice: Notice | None = None
        self._notice_seq = 0
        self._momentum_residual = 0.0
        self.ghost_q: np.ndarray | None = None
        self.ghost_dtheta = np.zeros(robot.n)
        self._ghost_result: StepResult | None = None
        self._ghost_error: str | None = None

        # Statistics.
        self._tick_times = np.zeros(RING)  # tick start [s, perf_counter]
        self._step_times = np.zeros(RING)  # [s]
        self._ticks = 0
        self._overruns = 0
        self._skipped = 0
        self._late = 0
        self._errors = 0
        self._max_gap = 0.0
        self._last_tick: float | None = None
        self._last_overrun = -np.inf
        self._last_warning = -np.inf
        self._last_error_log = -np.inf
        self._run_wall = 0.0  # wall time spent running (not paused) [s]
        self._run_sim = 0.0  # simulated time stepped while running [s]

        self._snapshot = self._make_snapshot()

    # ------------------------------------------------------------------ commands
    # Called from any thread (GUI callbacks): validate, then store; never block long.

    def set_targets(self, targets: Targets, *, keep_motion: bool = False) -> None:
        """Replace the targets from the next tick on (cancels a preset motion)."""
        checked = _check_targets(targets)
        with self._lock:
            self._queued().targets = checked
            if not keep_motion:
                self._queued().motion = None
                self._queued().cancel_motion = True

    def update_targets(self, **fields: Any) -> None:
        """Change some target fields (e.g. ``p_world_ee=...``) at the next tick.

        Cancels a running preset motion; fields set by different callers merge.
        """
        known = {f.name for f in dataclasses.fields(Targets)}
        checked: dict[str, Any] = {}
        for name, value in fields.items():
            if name not in known:
                raise InvalidTarget(f"unknown target field '{name}'")
            checked[name] = check_target_field(name, value)
        keep_motion = set(checked) <= {"obstacle_center", "obstacle_radius"}
        with self._lock:
            self._queued().target_fields.update(checked)
            if not keep_motion:
                self._queued().motion = None
                self._queued().cancel_motion = True

    def start_preset(self, name: str, p_world_shoulder: np.ndarray) -> None:
        """Start the preset motion ``name`` (see :mod:`.presets`); unknown names raise."""
        from .presets import make_preset

        self.set_motion(make_preset(name, np.asarray(p_world_shoulder, dtype=float)))

    def set_motion(self, motion: Motion | None) -> None:
        """Start a preset target motion (or stop it with ``None``: targets hold)."""
        with self._lock:
            self._queued().motion = motion
            self._queued().cancel_motion = motion is None

    def update_settings(self, **changes: Any) -> None:
        """Change planner settings fields at the next tick.

        Unknown names and values outside :data:`SETTING_RANGES` raise :class:`InvalidSetting`
        naming the field; nothing of a rejected call is applied (the last valid values
        stay).
        """
        checked = {name: check_setting(name, value) for name, value in changes.items()}
        with self._lock:
            self._queued().settings.update(checked)

    def set_joint_range(self, i: int, lower: float, upper: float) -> None:
        """Narrow or widen joint ``i``'s bounds (within the URDF's) from the next tick.

        A zero-width range (``lower == upper``) is allowed: it locks the joint. A range
        excluding the current angle is allowed too: the planner brings the joint back.
        """
        if not isinstance(i, int | np.integer) or not 0 <= i < self.robot.n:
            raise InvalidJointRange(f"joint index {i!r} out of range 0..{self.robot.n - 1}")
        try:
            lower, upper = float(lower), float(upper)
        except (TypeError, ValueError):
            raise InvalidJointRange(
                f"joint range needs two numbers, got {lower!r}, {upper!r}"
            ) from None
        i = int(i)
        lo_urdf, hi_urdf = self.robot.lower[i], self.robot.upper[i]
        name = self.robot.joint_names[i]
        if not (np.isfinite(lower) and np.isfinite(upper)):
            raise InvalidJointRange(f"{name}: range must be finite, got [{lower}, {upper}]")
        if lower > upper:
            raise InvalidJointRange(f"{name}: lower {lower:.4f} > upper {upper:.4f}")
        tol = 1e-9
        if lower < lo_urdf - tol or upper > hi_urdf + tol:
            raise InvalidJointRange(
                f"{name}: [{lower:.4f}, {upper:.4f}] is outside the URDF limits "
                f"[{lo_urdf:.4f}, {hi_urdf:.4f}]"
            )
        lower, upper = max(lower, lo_urdf), min(upper, hi_urdf)
        with self._lock:
            self._queued().bounds[i] = (lower, upper)

    def set_solver(self, name: str) -> None:
        """Switch the main solver at the next tick (unknown names raise UnknownSolver)."""
        self._check_solver(name)
        with self._lock:
            self._queued().solver = name

    def set_ghost_solver(self, name: str | None) -> None:
        """Run a comparison robot with solver ``name`` from the current state (None: off)."""
        if name is not None:
            self._check_solver(name)
        with self._lock:
            self._queued().ghost_solver = name
            self._queued().ghost_off = name is None

    def pause(self) -> None:
        with self._lock:
            self._queued().paused = True

    def resume(self) -> None:
        with self._lock:
            self._queued().paused = False
            self._queued().single_steps = 0

    def single_step(self, count: int = 1) -> None:
        """While paused, execute ``count`` more steps (pauses if running)."""
        count = int(count)
        if not 0 <= count <= 100_000:
            raise AppError(f"single_step count must be in 0..100000, got {count}")
        with self._lock:
            self._queued().paused = True
            self._queued().single_steps += count

    def reset(self) -> None:
        """Back to the initial state and targets (bounds, settings and solver are kept)."""
        with self._lock:
            self._queued().reset = True
            self._queued().motion = None
            self._queued().cancel_motion = True
            self._queued().targets = None
            self._queued().target_fields.clear()

    def _check_solver(self, name: str) -> None:
        names = solver_names()
        if names and name not in names:
            from space_teleop.planner.errors import UnknownSolver

            raise UnknownSolver(f"unknown solver '{name}' (known: {', '.join(names)})")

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
        ticks = self._ticks
        count = min(ticks, RING)
        if count == 0:
            times = steps = np.zeros(0)
        else:
            idx = (np.arange(ticks - count, ticks)) % RING
            times = self._tick_times[idx]
            steps = self._step_times[idx]
        achieved = 0.0
        if len(times) >= 2:
            recent = times[times >= times[-1] - 1.0]
            if len(recent) >= 2 and recent[-1] > recent[0]:
                achieved = (len(recent) - 1) / (recent[-1] - recent[0])
        if len(steps):
            median, p99 = np.percentile(steps, [50.0, 99.0]) * 1e6
            smax = float(steps.max()) * 1e6
        else:
            median = p99 = smax = 0.0
        now = time.perf_counter()
        return LoopStats(
            target_rate=self.rate,
            achieved_rate=float(achieved),
            step_median_us=float(median),
            step_p99_us=float(p99),
            step_max_us=smax,
            overruns=self._overruns,
            skipped=self._skipped,
            late_ticks=self._late,
            max_stall_ms=self._max_gap * 1e3,
            ticks=ticks,
            steps=self.steps,
            lag_s=max(0.0, self._run_wall - self._run_sim),
            behind=now - self._last_overrun < 1.0,
            errors=self._errors,
            measured_at=now,
        )

    def reset_stats(self) -> None:
        """Forget the stall maximum and the counters (e.g. after start-up)."""
        self._max_gap = 0.0
        self._overruns = self._skipped = self._late = 0

    # ------------------------------------------------------------------ stepping

    def _queued(self) -> _Commands:
        """The commands for the next tick, marked pending (call with the lock held)."""
        self._pending = True
        return self._cmd

    def _apply_commands(self) -> int:
        """Apply pending commands; returns the number of single steps requested."""
        if not self._pending:
            return 0
        with self._lock:
            cmd, self._cmd = self._cmd, _Commands()
            self._pending = False
        if cmd.reset:
            self._guard(self._do_reset)
        if cmd.solver is not None and self._guard(self.planner.set_solver, cmd.solver):
            self.planner.settings.solver = cmd.solver
        for name, value in cmd.settings.items():
            setattr(self.planner.settings, name, value)
            if self.ghost_planner is not None:
                setattr(self.ghost_planner.settings, name, value)
        for i, (lo, hi) in cmd.bounds.items():
            self._guard(self.planner.set_joint_range, i, lo, hi)
            if self.ghost_planner is not None:
                self._guard(self.ghost_planner.set_joint_range, i, lo, hi)
        if cmd.ghost_off:
            self.ghost_planner = self.ghost_sim = self.ghost_q = None
            self._ghost_result = self._ghost_error = None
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

    def post_notice(self, source: str, text: str) -> None:
        """Record something the user must be told (shown by the GUI, checked by runs)."""
        self._notice_seq += 1
        self._notice = Notice(self._notice_seq, source, text, self.steps)

    def _start_ghost(self, solver: str) -> None:
        settings = dataclasses.replace(self.planner.settings, solver=solver)
        ghost = self._factory(self.robot, settings, self.h0)
        ghost.set_solver(solver)
        for i in range(self.robot.n):
            lo, hi = float(self.planner.lower[i]), float(self.planner.upper[i])
            if np.isfinite(lo) and np.isfinite(hi):
                ghost.set_joint_range(i, lo, hi)
        self.ghost_planner = ghost
        self.ghost_sim = Simulator(self.robot, self.h0)
        self.ghost_q = self.q.copy()
        self.ghost_dtheta = np.zeros(self.robot.n)
        self._ghost_result = self._ghost_error = None

    def _do_reset(self) -> None:
        self._notice = None
        settings = dataclasses.replace(self.planner.settings)
        lower, upper = self.planner.lower.copy(), self.planner.upper.copy()
        self.planner = self._factory(self.robot, settings, self.h0)
        self.planner.set_solver(settings.solver)
        for i in range(self.robot.n):
            if np.isfinite(lower[i]) and np.isfinite(upper[i]):
                self._guard(self.planner.set_joint_range, i, lower[i], upper[i])
        self.q = self.q0.copy()
        self.dtheta = np.zeros(self.robot.n)
        self.targets = self._initial_targets.copy()
        self._motion = None
        self._result = None
        self._error = None
        if self.ghost_planner is not None:
            self._start_ghost(self.ghost_planner.settings.solver)

    def _step_once(self) -> None:
        """One planner + simulator step of the main (and ghost) robot."""
        if self._motion is not None:
            try:
                self.targets = _check_targets(
                    self._motion(self.t_sim - self._motion_start, self._motion_base)
                )
            except Exception as exc:  # a broken preset must not stop the loop
                self.post_notice("motion", f"motion stopped: {type(exc).__name__}: {exc}")
                self._motion = None
        previous_error = self._error
        self.q, self.dtheta, self._result, self._error = self._advance(
            self.planner, self.sim, self.q, self._result, self.dt
        )
        if self._error is not None and self._error != previous_error:
            self.post_notice("planner", f"{self._error} (arm held)")
        ghost_due = self.steps % self.ghost_every == 0
        if self.ghost_planner is not None and self.ghost_sim is not None and ghost_due:
            assert self.ghost_q is not None
            self.ghost_q, self.ghost_dtheta, self._ghost_result, self._ghost_error = self._advance(
                self.ghost_planner,
                self.ghost_sim,
                self.ghost_q,
                self._ghost_result,
                self.dt * self.ghost_every,
            )
        self.steps += 1
        if (self.steps - 1) % self._teaching_every == 0 and hasattr(self.planner, "teaching"):
            try:
                self._teaching = self.planner.teaching(self.q)
            except Exception as exc:  # teaching info is optional
                self._teaching = None
                log.debug("teaching() failed: %s", exc)
        if self.steps % self._momentum_every == 0:
            v = self.sim.velocity(self.q, self.dtheta)
            h = pin.computeCentroidalMomentum(self.robot.model, self._data, self.q, v)
            self._momentum_residual = float(
                np.linalg.norm(np.concatenate((h.linear, h.angular)) - self.h0)
            )

    def _advance(
        self,
        planner: PlannerLike,
        sim: Simulator,
        q: np.ndarray,
        last: StepResult | None,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray, StepResult | None, str | None]:
        """Plan and integrate; a planner exception holds the arm (θ̇ = 0) for this step."""
        error = None
        try:
            result = planner.step(q, self.targets, dt)
            dtheta = np.asarray(result.dtheta, dtype=float)
            if dtheta.shape != (self.robot.n,) or not np.isfinite(dtheta).all():
                raise LoopError(f"planner returned an invalid θ̇ (shape {dtheta.shape})")
        except Exception as exc:  # the loop must survive any planner failure
            error = f"{type(exc).__name__}: {exc}"
            self._errors += 1
            now = time.monotonic()
            if now - self._last_error_log > 1.0:
                self._last_error_log = now
                log.error("planner step failed, holding the arm: %s", error)
            result, dtheta = last, np.zeros(self.robot.n)
        try:
            q_next = sim.step(q, dtheta, dt)
            if not np.isfinite(q_next).all():
                raise LoopError("the simulator produced a non-finite state")
        except Exception as exc:  # never publish or keep a broken state
            error = f"{type(exc).__name__}: {exc}"
            self._errors += 1
            q_next, dtheta = q, np.zeros(self.robot.n)
        return q_next, dtheta, result, error

    def _tick(self, now: float) -> None:
        """One loop tick: commands, maybe a step, statistics, snapshot."""
        single = self._apply_commands()
        t_start = time.perf_counter()
        if not self.paused:
            self._step_once()
            self._run_sim += self.dt
        else:
            for _ in range(single):
                self._step_once()
        step_time = time.perf_counter() - t_start
        slot = self._ticks % RING
        self._tick_times[slot] = now
        self._step_times[slot] = step_time
        if self._last_tick is not None:
            gap = now - self._last_tick
            self._max_gap = max(self._max_gap, gap)
            if not self.paused:
                self._run_wall += gap
        self._last_tick = now
        self._ticks += 1
        self._snapshot = self._make_snapshot()

    def _make_snapshot(self) -> Snapshot:
        ghost = None
        if self.ghost_planner is not None and self.ghost_q is not None:
            ghost = GhostSnapshot(
                solver=self.ghost_planner.settings.solver,
                q=self.ghost_q,
                dtheta=self.ghost_dtheta,
                result=self._ghost_result,
                error=self._ghost_error,
            )
        return Snapshot(
            seq=self.steps,
            t=self.t_sim,
            q=self.q,
            dtheta=self.dtheta,
            result=self._result,
            targets=self.targets,
            settings=self.planner.settings,
            lower=self.planner.lower.copy(),
            upper=self.planner.upper.copy(),
            paused=self.paused,
            momentum_residual=self._momentum_residual,
            error=self._error,
            ghost=ghost,
            teaching=self._teaching,
            notice=self._notice,
        )

    def run_steps(self, n: int) -> Snapshot:
        """Run ``n`` ticks synchronously (no thread, no sleeping); returns the snapshot."""
        if self.running:
            raise LoopError("run_steps() cannot be used while the loop thread runs")
        for _ in range(int(n)):
            self._tick(time.perf_counter())
        return self._snapshot

    # ------------------------------------------------------------------ thread

    def start(self, realtime: bool = False) -> None:
        """Start the real-time thread (idempotent).

        ``realtime``: ask the OS for a real-time scheduling class (``SCHED_FIFO``) for the
        loop thread, so other processes (browsers on the same machine) cannot preempt
        it; silently stays a normal thread where that is not permitted.
        """
        if self.running:
            return
        self._realtime = realtime
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def _warm_up(self) -> None:
        """One throw-away planner step and teaching call: lazy imports and first-call
        costs happen before the first deadline, not as a stall at start."""
        try:
            self.planner.step(self.q, self.targets, self.dt)
            if hasattr(self.planner, "teaching"):
                self.planner.teaching(self.q)
        except Exception:  # the real step reports it
            log.debug("warm-up step failed", exc_info=True)

    def _run(self, hook: Callable[[], None] | None = None) -> None:
        """The fixed-rate loop; ``hook`` runs after every tick (process mode I/O)."""
        if getattr(self, "_realtime", False):
            _try_realtime_priority()
        self._warm_up()
        period = self.dt
        t0 = time.perf_counter()
        k = 0
        self._last_tick = None
        while not self._stop.is_set():
            deadline = t0 + k * period
            now = time.perf_counter()
            if now < deadline:
                time.sleep(deadline - now)
                now = time.perf_counter()
            late = now - deadline
            if late > period:
                self._late += 1
            if late > self.max_lag_periods * period:
                missed = int(late / period)
                self._overruns += 1
                self._skipped += missed
                k += missed
                self._last_overrun = now
                if now - self._last_warning > 1.0:
                    self._last_warning = now
                    log.warning(
                        "control loop behind by %.1f ms (%d periods); skipping ahead, "
                        "simulated time now lags wall time",
                        late * 1e3,
                        missed,
                    )
            try:
                self._tick(now)
                if hook is not None:
                    hook()
            except Exception:  # never let the thread die silently
                log.exception("control loop tick failed")
                self._errors += 1
            k += 1


def _try_realtime_priority(priority: int = 10) -> bool:
    """Give the calling thread ``SCHED_FIFO`` priority if the OS allows it (Linux)."""
    import os

    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        log.info("control loop stays a normal-priority thread (%s)", exc)
        return False
    log.info("control loop thread runs with SCHED_FIFO priority %d", priority)
    return True

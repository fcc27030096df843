"""The predictive display's phantom: the robot's own loop, run ahead on the operator's side.

The operator sees telemetry that is ``delay_down`` old, and a command sent now takes
effect ``delay_up`` later. The phantom (Bejczy's predictive display) shows the state the
robot will have when a command sent now arrives: it takes the newest telemetry (the
robot's :class:`~..loop.messages.Snapshot` at robot time ``t_r``), replays the commands
still in flight at the ticks they will arrive, and steps the robot's law to the
operator's ``t + delay_up``. With no jitter and no drops that is exactly the telemetry the
operator will receive one round trip later (the law is deterministic).

Exactly the robot's law: the phantom is a :class:`~..loop.control.ControlLoop`, stepped
with :meth:`~..loop.control.ControlLoop.run_steps` (no thread, no clock), restored from
the telemetry with :meth:`~..loop.control.ControlLoop.restore` (state, previous command,
targets, settings, solver, bounds, pause), and fed the same validated
:class:`~..loop.messages.Command` objects the robot gets. The only planner state a step
carries over is the previous command, which ``restore`` takes over; the phantom loop
skips the teaching and momentum figures (they do not feed back into the state) and the
comparison robot (``ghost`` commands are not replayed).

Ticks: the loop applies pending commands at the start of a tick; tick ``k`` of the
robot's clock runs at simulated time ``k·dt``. That clock counts ticks, paused ones
included, so it is not the loop's ``steps`` / ``t_sim`` (executed steps, which stand
still while paused): the telemetry carries the clock tick (:attr:`Telemetry.tick`) and
the phantom keeps its own (:attr:`Predictor.tick`). A message whose arrival time is
``t`` is taken at the first tick ``k`` with ``t <= k·dt + TICK_TOLERANCE_S``
(:func:`due_tick`); the session's robot side delivers with the same comparison
(:func:`tick_deadline`), so robot and phantom agree on the tick of every command bit for
bit.

A preset motion in progress is not part of a snapshot (``restore`` stops it), so the
telemetry says which command started it, when, and from which targets
(:class:`MotionState`: picklable, no callable on the downlink); the robot's end of the
link (:class:`RobotEnd`) finds that out, the phantom rebuilds the motion from its own
copy of the command. Both read or write the loop's private motion fields
(``_motion``, ``_motion_start``, ``_motion_base``): a public ``ControlLoop`` accessor
would be the clean way (see the report of issue #15).
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import PlannerSettings, Targets

from ..loop.control import ControlLoop
from ..loop.messages import Command, Motion, Snapshot, starts_motion
from ..loop.presets import make_preset
from ..loop.robot import PlannerFactory

TICK_TOLERANCE_S = 1e-9  # [s] an arrival this close after a tick counts as on it
_NEVER = 10**12  # teaching/momentum period of the phantom: never (they do not feed back)


def tick_deadline(k: int, dt: float) -> float:
    """The latest arrival time [s] taken at tick ``k`` (deliver with this ``t_now``)."""
    return k * dt + TICK_TOLERANCE_S


def due_tick(t_arrival_s: float, dt: float) -> int:
    """The first tick ``k >= 0`` with ``t_arrival_s <= tick_deadline(k, dt)``."""
    k = max(0, math.ceil((t_arrival_s - TICK_TOLERANCE_S) / dt))
    while k > 0 and t_arrival_s <= tick_deadline(k - 1, dt):
        k -= 1
    while t_arrival_s > tick_deadline(k, dt):
        k += 1
    return k


class SentCommand(NamedTuple):
    """A command as the operator sent it (what travels the uplink)."""

    id: int  # 1, 2, ...: order of sending
    t_sent_s: float  # [s] operator time
    command: Command


class MotionState(NamedTuple):
    """A target motion in progress at the robot (not part of a :class:`Snapshot`)."""

    command_id: int  # the ``preset`` or ``motion`` command that started it
    start_s: float  # [s] the loop's t_sim when it started
    base: Targets  # the targets it started from


class Telemetry(NamedTuple):
    """What travels the downlink: the robot's snapshot and what it has taken."""

    tick: int  # robot clock ticks run before the snapshot (sent at tick·dt)
    snapshot: Snapshot
    # Highest command id the robot had taken before this snapshot (0: none). The uplink
    # keeps order, so every command with a lower id was taken too, or was lost.
    last_command_id: int
    motion: MotionState | None


def motion_of(command: Command) -> Motion:
    """A motion equal to the one ``command`` starts, of its own (a preset is rebuilt, a
    motion object copied: a tabulated program caches per start and must not be shared)."""
    if command.name == "preset":
        return make_preset(*command.args)
    return copy.copy(command.args[0])


class RobotEnd:
    """The robot's end of the link: takes commands into its loop, makes telemetry.

    Call :meth:`take` for each command that has arrived (before the tick that applies
    them), :meth:`after_tick` after each tick, :meth:`telemetry` when sending.
    """

    def __init__(self, loop: ControlLoop) -> None:
        self.loop = loop
        self.last_command_id = 0  # highest command id taken
        self._starters: list[int] = []  # motion-starting commands taken for the next tick
        self._motion: object = loop._motion  # the loop's motion object we know of
        self._motion_id = 0  # the command that started it (0: none, or not ours)

    def take(self, sent: SentCommand, origin: object = None) -> None:
        """Queue ``sent`` for the loop's next tick (``origin``: for a recording)."""
        self.loop.submit(sent.command, origin)
        self.last_command_id = sent.id
        if starts_motion(sent.command):
            self._starters.append(sent.id)

    def after_tick(self) -> None:
        motion = self.loop._motion
        if motion is not self._motion:  # a new motion started (the last starter wins), or none
            self._motion = motion
            self._motion_id = self._starters[-1] if motion is not None and self._starters else 0
        self._starters.clear()

    def telemetry(self, tick: int) -> Telemetry:
        """The telemetry after ``tick`` ticks of the robot's clock."""
        loop, motion = self.loop, None
        if loop._motion is not None and self._motion_id:
            motion = MotionState(
                self._motion_id, float(loop._motion_start), loop._motion_base.copy()
            )
        return Telemetry(int(tick), loop.snapshot, self.last_command_id, motion)


def restore_telemetry(
    loop: ControlLoop, telemetry: Telemetry, motion: Callable[[int], Motion] | None = None
) -> None:
    """Continue ``loop`` from ``telemetry``: its snapshot, no ghost, and its motion,
    ``motion(command_id)`` (required when the telemetry has one)."""
    loop.restore(telemetry.snapshot)
    loop.ghost = None
    if telemetry.motion is not None:
        if motion is None:
            raise ValueError("the telemetry has a motion in progress: pass motion=")
        loop._motion = motion(telemetry.motion.command_id)
        loop._motion_start = telemetry.motion.start_s
        loop._motion_base = telemetry.motion.base.copy()


class Pose(NamedTuple):
    p_world_ee: np.ndarray  # (3,) [m]
    R_world_ee: np.ndarray  # (3, 3)
    R_world_base: np.ndarray  # (3, 3)


class PoseDifference(NamedTuple):
    """Predicted vs received (what the panel shows)."""

    ee_position_m: float  # [m] ‖p_a − p_b‖
    ee_attitude_rad: float  # [rad] angle of R_a^T R_b
    base_attitude_rad: float  # [rad]


class PoseReader:
    """End-effector and base pose of a configuration ``q`` (own pinocchio data)."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self._data = robot.model.createData()

    def pose(self, q: np.ndarray) -> Pose:
        model, data = self.robot.model, self._data
        pin.framesForwardKinematics(model, data, np.ascontiguousarray(q, dtype=float))
        T_ee = data.oMf[self.robot.ee_frame_id]
        return Pose(T_ee.translation.copy(), T_ee.rotation.copy(), data.oMi[1].rotation.copy())

    def difference(self, q_a: np.ndarray, q_b: np.ndarray) -> PoseDifference:
        a, b = self.pose(q_a), self.pose(q_b)
        return PoseDifference(
            float(np.linalg.norm(a.p_world_ee - b.p_world_ee)),
            _angle(a.R_world_ee, b.R_world_ee),
            _angle(a.R_world_base, b.R_world_base),
        )


def _angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Rotation angle [rad] between two attitudes (log map: exact near zero)."""
    return float(np.linalg.norm(pin.log3(R_a.T @ R_b)))


class _State(NamedTuple):
    """What the phantom checks a telemetry against (its own state at that tick)."""

    q: np.ndarray
    dtheta: np.ndarray
    last_command_id: int
    paused: bool


class Predictor:
    """The phantom robot on the operator's side.

    Tell it what the operator sends (:meth:`sent`) and what arrives (:meth:`received`);
    :meth:`predict` returns the phantom's snapshot for operator time ``t``: the robot's
    state at the tick a command sent at ``t`` will be taken (``due_tick(t + delay_up)``).
    Between calls it runs on from its own state (one operator frame's worth of steps per
    call, as a second robot would).

    Checking and restarting: the phantom keeps its own state at every tick it passed
    since the telemetry it is based on. When newer telemetry has arrived (and at least
    ``resync_every_s`` of robot time since the last check), the phantom compares it with
    its own state at that tick (``q``, ``θ̇``, commands taken, pause): equal within
    ``tolerance`` (0: bit for bit) and it runs on; otherwise (jitter or a drop made it
    take a command at another tick than the robot) it restarts from that telemetry,
    replaying the commands still in flight: a round trip's worth of steps at once. With
    ``verify=False`` it restarts at every check (the cost of a round trip per check;
    the states are the same when nothing was mispredicted).

    ``jitter_up_s``: the uplink's jitter bound. A command that telemetry does not
    acknowledge although the robot must have taken it by then (``t_sent + delay_up +
    jitter_up`` before the snapshot) is known lost: the in-order acknowledgement cannot
    tell that of the last commands sent, nothing newer having arrived.

    The phantom assumes every command arrives at its nominal time (``t_sent +
    delay_up``): under jitter it is early by up to the jitter, until the next check.

    The constructor's robot, rate, settings, ``q0`` and ``h0`` must be the robot's (the
    phantom starts as the robot does, before any telemetry, and a replayed ``reset``
    goes back to ``q0``).
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        delay_up_s: float,
        rate: float = 1000.0,
        settings: PlannerSettings | None = None,
        q0: np.ndarray | None = None,
        h0: np.ndarray | None = None,
        planner_factory: PlannerFactory | None = None,
        resync_every_s: float = 0.0,
        jitter_up_s: float = 0.0,
        verify: bool = True,
        tolerance: float = 0.0,
    ) -> None:
        self.delay_up_s = float(delay_up_s)  # [s]
        self.jitter_up_s = float(jitter_up_s)  # [s]
        self.resync_every_s = float(resync_every_s)  # [s]
        self.verify = bool(verify)
        self.tolerance = float(tolerance)  # [rad, m, rad/s]
        self.phantom = ControlLoop(
            robot,
            rate=rate,
            settings=settings,
            q0=q0,
            h0=h0,
            planner_factory=planner_factory,
            teaching_every=_NEVER,
            momentum_every=_NEVER,
        )
        self.dt = self.phantom.dt  # [s]
        self._pending: deque[SentCommand] = deque()  # sent, not known taken or lost
        self._base = RobotEnd(self.phantom).telemetry(0)  # the last telemetry checked
        self._starters: dict[int, Command] = {}  # motion-starting commands sent, by id
        self.tick = 0  # the phantom's clock: ticks run (paused ones included)
        self._latest: Telemetry | None = None  # newest telemetry received
        self._applied = 0  # highest command id the phantom has taken
        self._history: dict[int, _State] = {0: self._state()}
        self.checks = 0  # telemetry compared with the phantom's own state
        self.restores = 0  # restarts from telemetry

    # ------------------------------------------------------------------ inputs

    def sent(self, command: SentCommand) -> None:
        """Record a command the operator has just put on the uplink (ids increasing)."""
        if self._pending and command.id <= self._pending[-1].id:
            raise ValueError(
                f"command ids must increase ({command.id} after {self._pending[-1].id})"
            )
        if starts_motion(command.command):
            self._starters[command.id] = command.command
            if command.command.name == "motion":  # the phantom's own object, not the robot's
                own = Command("motion", (motion_of(command.command),))
                command = command._replace(command=own)
        self._pending.append(command)

    def received(self, telemetry: Telemetry) -> None:
        """Record telemetry that has arrived (older than the newest: ignored)."""
        if self._latest is None or telemetry.tick >= self._latest.tick:
            self._latest = telemetry

    @property
    def latest(self) -> Telemetry | None:
        """The newest telemetry received (None before the first)."""
        return self._latest

    def in_flight(self) -> list[SentCommand]:
        """Commands sent and not yet known to be taken by the robot (or lost), oldest
        first: what a command-queue display lists."""
        if self._latest is None:
            return list(self._pending)
        return [c for c in self._pending if not self._settled(c, self._latest)]

    def _settled(self, command: SentCommand, telemetry: Telemetry) -> bool:
        """Taken before ``telemetry`` (acknowledged), or lost (overdue: it would have been
        taken before that snapshot)."""
        latest_tick = due_tick(command.t_sent_s + self.delay_up_s + self.jitter_up_s, self.dt)
        return command.id <= telemetry.last_command_id or latest_tick < telemetry.tick

    # ------------------------------------------------------------------ prediction

    def target_tick(self, t_op_s: float) -> int:
        """The robot tick a command sent at operator time ``t_op_s`` [s] is taken."""
        return due_tick(t_op_s + self.delay_up_s, self.dt)

    def due(self, command: SentCommand) -> int:
        """The tick the phantom takes ``command`` (its nominal arrival: no jitter)."""
        return due_tick(command.t_sent_s + self.delay_up_s, self.dt)

    def predict(self, t_op_s: float) -> Snapshot:
        """The phantom's snapshot for operator time ``t_op_s`` [s] (robot clock tick
        :attr:`tick` ``= target_tick(t_op_s)``)."""
        target = self.target_tick(t_op_s)
        latest = self._latest
        if latest is not None and latest.tick > self._base.tick and latest.tick <= target:
            age = (latest.tick - self._base.tick) * self.dt  # [s]
            behind = target < self.tick  # asked for the past: start again
            if behind or age >= self.resync_every_s - TICK_TOLERANCE_S:
                if not behind and self.verify and self._on_track(latest):
                    self._checked(latest)
                else:
                    self._restart(latest)
        if target < self.tick:
            raise ValueError(
                f"cannot predict robot tick {target}: the phantom is at {self.tick} "
                "and no telemetry that old is kept"
            )
        self._advance(target)
        return self.phantom.snapshot

    def _state(self) -> _State:
        snap = self.phantom.snapshot
        return _State(snap.q.copy(), snap.dtheta.copy(), self._applied, bool(snap.paused))

    def _on_track(self, telemetry: Telemetry) -> bool:
        """The phantom was at ``telemetry``'s state at its tick."""
        self.checks += 1
        own = self._history.get(telemetry.tick)
        if own is None:
            return False
        snap, tol = telemetry.snapshot, self.tolerance
        return (
            own.last_command_id == telemetry.last_command_id
            and own.paused == bool(snap.paused)
            and bool(np.all(np.abs(own.q - snap.q) <= tol))
            and bool(np.all(np.abs(own.dtheta - snap.dtheta) <= tol))
        )

    def _checked(self, telemetry: Telemetry) -> None:
        """``telemetry`` agrees: it becomes the base, older history and settled commands
        are forgotten (settled ones the phantom has taken already)."""
        self._base = telemetry
        for tick in [k for k in self._history if k < telemetry.tick]:
            del self._history[tick]
        while self._pending and self._settled(self._pending[0], telemetry):
            self._pending.popleft()

    def _restart(self, telemetry: Telemetry) -> None:
        restore_telemetry(self.phantom, telemetry, lambda i: motion_of(self._starters[i]))
        self._base = telemetry
        self.tick = telemetry.tick
        # Settled commands form a prefix (ids and send times increase): never replayed.
        self._applied = telemetry.last_command_id
        while self._pending and self._settled(self._pending[0], telemetry):
            self._applied = max(self._applied, self._pending.popleft().id)
        self._history = {self.tick: self._state()}
        self.restores += 1

    def _advance(self, target: int) -> None:
        """Step the phantom to tick ``target``, taking each command at its due tick
        (one that is overdue, held up by jitter, at the next tick)."""
        loop = self.phantom
        commands = [c for c in self._pending if c.id > self._applied]
        i = 0
        while self.tick < target:
            while i < len(commands) and self.due(commands[i]) <= self.tick:
                if commands[i].command.name != "ghost":  # the phantom has no comparison robot
                    loop.submit(commands[i].command)
                self._applied = commands[i].id
                i += 1
            loop.run_steps(1)  # one clock tick: a step unless paused (or single steps)
            self.tick += 1
            self._history[self.tick] = self._state()

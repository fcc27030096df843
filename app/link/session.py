"""A headless delayed session: robot loop, link and predictor in one simulated clock.

One :class:`DelayedSession` tick (simulated time ``T = j·dt``):

1. operator side: the telemetry arrived by ``T`` goes to the predictor; the script's
   actions due by ``T`` call :attr:`DelayedSession.operator` (the loop's validated
   command interface), each command going onto the uplink with send time ``T``; on a
   display frame the predictor's phantom is computed for ``T``;
2. robot side: the commands arrived by ``T`` are submitted to the robot's
   :class:`~..loop.control.ControlLoop` in order, which then makes one step (its 1 kHz
   law, untouched by the link); the new snapshot (robot time ``T + dt``) goes onto the
   downlink as :class:`~.predictor.Telemetry`.

Both sides take a message at the first tick ``k`` with arrival ``<= k·dt + 1 ns``
(:func:`~.predictor.tick_deadline`), the rule the predictor replays with.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import NamedTuple

import numpy as np

from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import PlannerSettings

from ..loop.commands import LoopCommands
from ..loop.control import ControlLoop
from ..loop.messages import Command, Snapshot
from ..loop.robot import PlannerFactory
from .model import Link, LinkSettings
from .predictor import Predictor, RobotEnd, SentCommand, Telemetry, due_tick, tick_deadline


class ScriptStep(NamedTuple):
    """An operator action at a time: ``action(operator)`` at ``t_s`` [s]."""

    t_s: float  # [s] operator time
    action: Callable[[LoopCommands], None]


class Frame(NamedTuple):
    """What the operator's display shows at one time."""

    tick: int
    t_s: float  # [s] operator time
    received: Telemetry | None  # newest telemetry that has arrived
    predicted: Snapshot | None  # the phantom (None when the session does not predict)
    predicted_tick: int  # robot clock tick the phantom shows (-1: none)


class OperatorCommands(LoopCommands):
    """The operator's command interface: validated here, then put on the uplink."""

    def __init__(self, session: DelayedSession) -> None:
        self.robot = session.robot
        self._session = session

    def submit(self, command: Command) -> None:
        self._session.send(command)


class DelayedSession:
    """The real robot, the link and the phantom, stepped together at the loop's rate.

    ``resync_every_s``, ``verify``: the predictor's (:class:`~.predictor.Predictor`).
    ``telemetry_every``: the robot sends a snapshot every this many ticks (1: every
    tick). ``predict``: run the phantom on display frames (:meth:`run`).
    ``record``: keep every received telemetry with its receipt tick
    (:attr:`received_log`) and every command the robot took with its tick
    (:attr:`taken_log`), for tests.
    """

    def __init__(
        self,
        robot: RobotModel,
        link: LinkSettings | None = None,
        *,
        rate: float = 1000.0,
        settings: PlannerSettings | None = None,
        q0: np.ndarray | None = None,
        h0: np.ndarray | None = None,
        planner_factory: PlannerFactory | None = None,
        telemetry_every: int = 1,
        resync_every_s: float = 0.0,
        verify: bool = True,
        predict: bool = True,
        record: bool = False,
    ) -> None:
        self.robot = robot
        self.link = Link(link)
        self.robot_loop = ControlLoop(
            robot, rate=rate, settings=settings, q0=q0, h0=h0, planner_factory=planner_factory
        )
        self.dt = self.robot_loop.dt  # [s]
        self.predictor: Predictor | None = None
        if predict:
            self.predictor = Predictor(
                robot,
                delay_up_s=self.link.settings.up.delay_s,
                rate=rate,
                settings=settings,
                q0=q0,
                h0=h0,
                planner_factory=planner_factory,
                resync_every_s=resync_every_s,
                jitter_up_s=self.link.settings.up.jitter_s,
                verify=verify,
            )
        self.operator = OperatorCommands(self)
        self.telemetry_every = max(1, int(telemetry_every))
        self.record = bool(record)
        self.received_log: list[tuple[int, Telemetry]] = []  # (receipt tick, telemetry)
        self.taken_log: list[tuple[int, SentCommand]] = []  # (robot tick, command)
        self.tick = 0  # the next tick to run
        self._next_id = 1
        self.robot_end = RobotEnd(self.robot_loop)
        self.latest: Telemetry | None = None  # newest telemetry at the operator
        self.link.downlink.send(0.0, self.robot_end.telemetry(0))  # the initial state

    @property
    def t_s(self) -> float:
        """Current simulated time [s] (operator and robot share the clock)."""
        return self.tick * self.dt

    def send(self, command: Command) -> SentCommand:
        """Put a validated command on the uplink now (what :attr:`operator` calls)."""
        sent = SentCommand(self._next_id, self.t_s, command)
        self._next_id += 1
        self.link.uplink.send(sent.t_sent_s, sent)
        if self.predictor is not None:
            self.predictor.sent(sent)
        return sent

    def _operator_receives(self) -> None:
        for telemetry in self.link.downlink.deliver(tick_deadline(self.tick, self.dt)):
            if self.latest is None or telemetry.tick >= self.latest.tick:
                self.latest = telemetry
            if self.predictor is not None:
                self.predictor.received(telemetry)
            if self.record:
                self.received_log.append((self.tick, telemetry))

    def _robot_step(self) -> None:
        end = self.robot_end
        for sent in self.link.uplink.deliver(tick_deadline(self.tick, self.dt)):
            end.take(sent)
            if self.record:
                self.taken_log.append((self.tick, sent))
        self.robot_loop.run_steps(1)
        end.after_tick()
        tick = self.tick + 1  # the snapshot is the state at (tick + 1)·dt
        if tick % self.telemetry_every == 0:
            self.link.downlink.send(tick * self.dt, end.telemetry(tick))

    def run(
        self,
        duration_s: float,
        script: Iterable[ScriptStep] = (),
        *,
        frame_every_s: float | None = None,
        on_tick: Callable[[int, Snapshot], None] | None = None,
    ) -> list[Frame]:
        """Run ``duration_s`` [s] of simulated time; the operator's display frames.

        ``script``: actions at operator times (from the session's start; ones already
        past run at the first tick). A frame is taken every ``frame_every_s`` [s] (None:
        none), with the phantom when the session predicts. ``on_tick(tick, snapshot)``
        sees the robot's own (undelayed) snapshot after each of its ticks (a trace).
        """
        steps = due_tick(self.t_s + duration_s, self.dt) - self.tick
        pending = sorted(script, key=lambda s: s.t_s)
        every = None if frame_every_s is None else max(1, round(frame_every_s / self.dt))
        frames: list[Frame] = []
        i = 0
        for _ in range(steps):
            self._operator_receives()
            while i < len(pending) and due_tick(pending[i].t_s, self.dt) <= self.tick:
                pending[i].action(self.operator)
                i += 1
            if every is not None and self.tick % every == 0:
                predicted, shown = None, -1
                if self.predictor is not None:
                    predicted, shown = self.predictor.predict(self.t_s), self.predictor.tick
                frames.append(Frame(self.tick, self.t_s, self.latest, predicted, shown))
            self._robot_step()
            if on_tick is not None:
                on_tick(self.tick, self.robot_loop.snapshot)
            self.tick += 1
        return frames

"""The loop process's supervisor (app/loop/process.py): which child runs, and what the
log says about it. The children are stand-ins here (no process is spawned), so the
order in which they become ready is forced, not left to the machine's timing."""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import pytest

from space_teleop.app.loop import process
from space_teleop.app.loop.process import LoopProcess
from space_teleop.planner.model import RobotModel


class _Exited:
    exitcode = 0


class FakeChild:
    """A ``_Child`` that never spawns: the compiled one is ready at once (a warm kernel
    cache), the interpreted one never (it is still importing)."""

    made: list[FakeChild] = []

    def __init__(self, owner: LoopProcess, compiled: bool, rate: float, realtime: bool) -> None:
        self.compiled, self.rate = compiled, rate
        self.ready, self.final_event = threading.Event(), threading.Event()
        self.first_snapshot: Any = object()
        self.final = None
        self.stopping = False
        self.stopped = False
        self.sent: list[str] = []
        self.process = _Exited()
        if compiled:
            self.ready.set()
        FakeChild.made.append(self)

    @property
    def alive(self) -> bool:
        return not self.stopped

    def send_command(self, command: Any) -> None:
        self.sent.append(command.name)
        if command.name == "handover":  # a real child answers with its final snapshot
            self.final_event.set()

    def stop(self, timeout: float = 1.5) -> None:
        self.stopped = True

    def close(self) -> None:
        self.stopped = True


@pytest.fixture
def fake_children(monkeypatch: pytest.MonkeyPatch) -> list[FakeChild]:
    FakeChild.made = []
    monkeypatch.setattr(process, "_Child", FakeChild)
    return FakeChild.made


def test_a_warm_cache_start_logs_the_compiled_planner_active(
    space_robot: RobotModel, fake_children: list[FakeChild], caplog: pytest.LogCaptureFixture
) -> None:
    """With cached kernels the compiled child is ready before the interpreted one and
    runs from the start (no handover): the log still says the compiled planner is active
    (CI waited 60 s for that line, which only the handover wrote)."""
    loop = LoopProcess(space_robot, fast_start=True)
    with caplog.at_level(logging.INFO, logger=process.__name__):
        loop.start()
        try:
            compiled, interpreted = fake_children
            assert compiled.compiled and not interpreted.compiled
            assert loop.compiled and interpreted.stopped
            assert compiled.sent == ["go"]
            assert loop.planner_status().startswith("compiled planner (ready after")
            assert any("compiled planner active" in r.getMessage() for r in caplog.records)
        finally:
            loop.stop()
    assert compiled.stopped


def test_a_cold_start_runs_interpreted_until_the_handover(
    space_robot: RobotModel,
    fake_children: list[FakeChild],
    caplog: pytest.LogCaptureFixture,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The interpreted child runs first when it is ready first; the log line comes with
    the handover, once the compiled child is ready."""

    class ColdChild(FakeChild):
        def __init__(self, *args: Any) -> None:
            super().__init__(*args)
            self.ready.clear()
            if not self.compiled:
                self.ready.set()

    monkeypatch.setattr(process, "_Child", ColdChild)
    loop = LoopProcess(space_robot, fast_start=True)
    with caplog.at_level(logging.INFO, logger=process.__name__):
        loop.start()
        try:
            compiled, interpreted = fake_children
            assert not loop.compiled
            assert not any("compiled planner active" in r.getMessage() for r in caplog.records)
            compiled.ready.set()
            for _ in range(200):  # the supervisor polls every 0.05 s
                if loop.compiled:
                    break
                time.sleep(0.05)
            assert loop.compiled
            assert "handover" in interpreted.sent and compiled.sent == ["go"]
            assert any("compiled planner active" in r.getMessage() for r in caplog.records)
        finally:
            loop.stop()

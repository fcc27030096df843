"""Planned reach (app/sandbox/planned.py): the state machine; the panel's cancel and refusal."""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from space_teleop.app.errors import AppError
from space_teleop.app.sandbox import planned
from space_teleop.app.sandbox.planned import PlannedReach
from space_teleop.planner.reach.episode import ReachResult
from space_teleop.planner.reach.search import PostureBias, SearchResult
from space_teleop.planner.types import PlannerSettings, Targets

N = 7
GOAL = np.array([1.5, 0.2, 0.4])


def reach(error: float) -> ReachResult:
    return ReachResult(error, 0.0, 0, 0.0, 0, 0, 0.0, 0.0, 0.1, 100)


def found(bias: PostureBias | None, error: float = 2e-3, alone: float = 47e-3) -> SearchResult:
    return SearchResult(reach(error), 0 if bias is None else 3, bias, 4, reach(alone), 0.5)


class FakeLoop:
    """Records the commands; its snapshot is set by the test."""

    def __init__(self) -> None:
        self.commands: list[tuple[str, dict[str, Any]]] = []
        self.snapshot = self.snap(0.0)

    def snap(self, t: float, paused: bool = False) -> SimpleNamespace:
        targets = Targets(p_world_ee=GOAL.copy(), R_world_ee=np.eye(3), R_world_base=np.eye(3))
        ee = np.array([1.4, 0.2, 0.4])
        result = SimpleNamespace(p_world_ee=ee, ee_position_error=np.zeros(3))
        return SimpleNamespace(
            t=t, q=np.zeros(7 + N), targets=targets, settings=PlannerSettings(),
            lower=-np.ones(N), upper=np.ones(N), paused=paused, result=result,
        )  # fmt: skip

    def at(self, t: float) -> SimpleNamespace:
        self.snapshot = self.snap(t)
        return self.snapshot

    def update_settings(self, **changes: Any) -> None:
        self.commands.append(("settings", changes))

    def update_targets(self, **fields: Any) -> None:
        self.commands.append(("targets", fields))

    def resume(self) -> None:
        self.commands.append(("resume", {}))

    def last(self, kind: str, key: str) -> Any:
        for k, fields in reversed(self.commands):
            if k == kind and key in fields:
                return fields[key]
        raise AssertionError(f"no {kind} command with {key}")


BIAS = PostureBias(np.linspace(-0.5, 0.5, N), 1.0)


def runner(loop: FakeLoop, result: SearchResult) -> PlannedReach:
    calls = []

    def search(q0, p_target, settings, lower, upper, progress):
        calls.append(p_target)
        progress(0, 8)
        progress(3, 8)
        return result

    pr = PlannedReach(loop, search, background=False)
    pr.calls = calls  # type: ignore[attr-defined]
    return pr


def test_a_found_plan_reconfigures_then_reaches_then_ends() -> None:
    loop = FakeLoop()
    loop.at(2.0)
    pr = runner(loop, found(BIAS))
    pr.request()
    assert pr.message == (
        "plan found: reconfigure 1.0 s, then reach (2.0 mm predicted; law alone 47.0 mm)"
    )
    assert pr.phase == planned.RECONFIGURING and pr.posture_active
    assert loop.last("settings", "ee_enabled") is False
    np.testing.assert_allclose(loop.last("targets", "theta_ref"), BIAS.theta)
    pr.tick(loop.at(2.6))
    assert pr.phase == planned.RECONFIGURING
    assert pr.phase_text(2.6) == (
        "planned path: reconfiguring inside the reaction null space, 0.4 s left · "
        "posture task active (EE task off)"
    )
    pr.tick(loop.at(3.0))
    assert pr.phase == planned.REACHING and not pr.posture_active
    assert pr.phase_text(3.0) == "planned path: reaching"
    assert loop.last("settings", "ee_enabled") is True
    assert loop.last("targets", "theta_ref").size == 0
    start = loop.last("targets", "p_world_ee")
    np.testing.assert_allclose(start, [1.4, 0.2, 0.4])  # the line starts where the ee is
    pr.tick(loop.at(5.0))  # halfway along the 4 s line
    np.testing.assert_allclose(loop.last("targets", "p_world_ee"), [1.45, 0.2, 0.4], atol=1e-9)
    pr.tick(loop.at(7.1))
    np.testing.assert_allclose(loop.last("targets", "p_world_ee"), GOAL)
    assert pr.phase == planned.REACHING
    pr.tick(loop.at(2.0 + planned.MOVE + planned.HOLD))
    assert pr.phase == planned.IDLE and pr.message.startswith("plan done")
    count = len(loop.commands)
    pr.tick(loop.at(20.0))
    assert len(loop.commands) == count  # nothing more is sent


@pytest.mark.parametrize("phase_time", [0.5, 2.0])  # reconfiguring, reaching
def test_cancel_restores_the_ee_task_and_clears_theta_ref(phase_time: float) -> None:
    loop = FakeLoop()
    pr = runner(loop, found(BIAS))
    pr.request()
    for t in (0.5, 1.0, 2.0):  # reconfiguring; reaching from 1.0 s, mid-line at 2.0 s
        if t <= phase_time:
            pr.tick(loop.at(t))
    assert pr.cancel("Reset pressed")
    assert pr.phase == planned.IDLE and pr.message == "plan cancelled: Reset pressed"
    assert loop.last("settings", "ee_enabled") is True
    assert loop.last("targets", "theta_ref").size == 0
    assert loop.last("targets", "dtheta_ref").size == 0
    np.testing.assert_array_equal(loop.last("targets", "v_ref_world_ee"), np.zeros(3))
    count = len(loop.commands)
    pr.tick(loop.at(phase_time + 0.5))
    assert len(loop.commands) == count  # the cancelled plan sends nothing more
    assert not pr.cancel("again")  # nothing left to cancel


def test_a_reset_of_the_loop_cancels_the_plan() -> None:
    loop = FakeLoop()
    loop.at(4.0)
    pr = runner(loop, found(BIAS))
    pr.request()
    pr.tick(loop.at(4.2))
    pr.tick(loop.at(0.0))  # simulated time went back: the loop was reset
    assert pr.phase == planned.IDLE and "reset" in pr.message
    assert loop.last("settings", "ee_enabled") is True


def test_law_alone_and_no_plan_are_reported_and_send_nothing() -> None:
    loop = FakeLoop()
    pr = runner(loop, found(None, error=1e-3, alone=1e-3))
    pr.request()
    assert pr.message == "law alone reaches: tracking directly" and pr.phase == planned.IDLE
    pr = runner(loop, SearchResult(reach(43e-3), 2, BIAS, 9, reach(47e-3), 1.0))
    pr.request()
    assert pr.message == "no plan within 5 mm: best 43 mm, law alone 47 mm"
    assert pr.phase == planned.IDLE and loop.commands == []


def test_a_second_search_is_refused_and_a_cancelled_one_is_dropped() -> None:
    loop = FakeLoop()
    started, release = threading.Event(), threading.Event()

    def search(q0, p_target, settings, lower, upper, progress):
        progress(3, 8)
        started.set()
        release.wait(5.0)
        return found(BIAS)

    pr = PlannedReach(loop, search)
    pr.request()
    assert started.wait(5.0)
    assert pr.phase == planned.SEARCHING and pr.message == "planning: candidate 3/8…"
    with pytest.raises(AppError, match="already running"):
        pr.request()
    assert pr.cancel("the target was dragged")
    release.set()
    assert pr.thread is not None
    pr.thread.join(5.0)
    assert pr.phase == planned.IDLE and pr.message == "plan cancelled: the target was dragged"
    assert loop.commands == []  # the stale result started nothing


def test_a_search_from_a_paused_loop_resumes_it_to_run_the_plan() -> None:
    loop = FakeLoop()
    loop.snapshot = loop.snap(0.0, paused=True)
    pr = runner(loop, found(BIAS))
    pr.request()
    assert pr.phase == planned.RECONFIGURING
    assert loop.commands[-1] == ("resume", {})  # after the plan's first commands
    assert loop.last("settings", "ee_enabled") is False
    loop.commands.clear()
    pr = runner(loop, SearchResult(reach(43e-3), 2, BIAS, 9, reach(47e-3), 1.0))
    pr.request()
    assert pr.phase == planned.IDLE and loop.commands == []  # no plan: it stays paused


# ----------------------------------------------------------------------------- in the sandbox


@pytest.fixture(scope="module")
def sandbox(space_robot):
    from fake_planner import in_process_sandbox

    sb = in_process_sandbox(space_robot)
    yield sb
    sb.stop()


def _plan_in(sandbox, search) -> PlannedReach:
    """The sandbox's plan runner, with ``search`` instead of the real one."""
    planned_reach = sandbox.gui.planned
    planned_reach.search = search
    return planned_reach


def _button(sandbox, label: str):
    for handle in sandbox.server.gui._gui_input_handle_from_uuid.values():
        if getattr(handle._impl.props, "label", None) == label:
            return handle
    raise KeyError(label)


def _acting(sandbox) -> bool:
    snap = sandbox.loop.snapshot
    return not snap.settings.ee_enabled and snap.targets.theta_ref.size == N


def _restored(sandbox) -> bool:
    snap = sandbox.loop.snapshot
    return snap.settings.ee_enabled and snap.targets.theta_ref.size == 0


LONG = PostureBias(np.linspace(-0.2, 0.2, N), 30.0)  # reconfigures for the whole test


@pytest.mark.parametrize("how", ["Pause", "Reset", "drag"])
def test_the_operator_cancels_a_running_plan(sandbox, how: str) -> None:
    from viser import _messages
    from ws_client import WsClient, wait_until

    pr = _plan_in(sandbox, lambda *args: found(LONG))
    with WsClient(sandbox.port) as ws:
        wait_until(lambda: sandbox.roles.clients, what="the client")
        sandbox.loop.resume()
        wait_until(lambda: not sandbox.loop.snapshot.paused, what="running")
        pr.background = False
        try:
            pr.request()
        finally:
            pr.background = True
        assert pr.phase == planned.RECONFIGURING
        wait_until(lambda: _acting(sandbox), what="the plan's commands in the loop")
        if how == "drag":
            p = sandbox.loop.snapshot.targets.p_world_ee
            ws.drag("/targets/ee", [tuple(p + [0.0, 0.0, 0.01])])
        else:
            uuid = _button(sandbox, "Run")._impl.uuid
            ws.send(_messages.GuiUpdateMessage(uuid, {"value": how}))
        wait_until(lambda: pr.phase == planned.IDLE, what="the plan cancelled")
        wait_until(lambda: _restored(sandbox), what="ee task back, theta_ref cleared")
        assert pr.message.startswith("plan cancelled")


@pytest.fixture
def own_sandbox(space_robot):
    """A sandbox of its own: no callback left over from another test's drag or click
    (viser runs them in a thread pool) can cancel this test's search."""
    from fake_planner import in_process_sandbox

    sb = in_process_sandbox(space_robot)
    yield sb
    sb.stop()


def test_a_second_click_while_searching_is_refused_with_a_notification(own_sandbox) -> None:
    from viser import _messages
    from ws_client import WsClient, wait_until

    started, release = threading.Event(), threading.Event()

    def search(*args):
        started.set()
        release.wait(60.0)  # held until the refusal is seen
        return found(None, error=1e-3, alone=1e-3)

    pr = _plan_in(own_sandbox, search)
    with WsClient(own_sandbox.port) as ws:
        wait_until(lambda: own_sandbox.roles.clients, what="the client")
        client_id = max(own_sandbox.roles.clients)
        uuid = _button(own_sandbox, "Planned path")._impl.uuid
        ws.send(_messages.GuiUpdateMessage(uuid, {"value": "Plan reach"}))
        assert started.wait(10.0)
        ws.send(_messages.GuiUpdateMessage(uuid, {"value": "Plan reach"}))
        try:
            wait_until(
                lambda: any(
                    cid == client_id and "already running" in body
                    for cid, _, body in own_sandbox.gui.notifications
                ),
                timeout=20.0,
                what="the refusal",
            )
        except AssertionError as exc:
            notes = list(own_sandbox.gui.notifications)[-3:]
            raise AssertionError(f"{exc}; phase {pr.phase}, {pr.message!r}, {notes}") from None
        finally:
            release.set()
        assert pr.thread is not None
        pr.thread.join(10.0)
        assert pr.message == "law alone reaches: tracking directly"

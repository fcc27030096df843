"""Faults: a failing planner, a broken state, many clients coming and going (issue 6)."""

from __future__ import annotations

import gc
import threading
from pathlib import Path

import numpy as np
import pytest
from fake_planner import FakePlanner, fake_factory, in_process_sandbox
from viser import _messages
from ws_client import WsClient, wait_until

from space_teleop.app.loop import ControlLoop

CLIENTS = 50
BATCH = 10
RSS_GROWTH_MB = 25.0  # see test_many_clients_leave_the_loop_running_and_memory_flat


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return float(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


def test_planner_exception_holds_the_arm_and_reset_recovers(space_robot):
    loop = ControlLoop(space_robot, planner_factory=fake_factory)
    loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + [0.0, 0.05, 0.0])
    loop.run_steps(50)
    loop.planner.fail = True
    q_held = loop.snapshot.q.copy()
    snap = loop.run_steps(30)
    assert snap.seq == 80  # the loop kept ticking
    assert "fake planner failure" in snap.error
    assert np.array_equal(snap.q, q_held) and not np.any(snap.dtheta)  # held
    assert snap.notice.source == "planner" and "arm held" in snap.notice.text
    assert snap.notice.seq == 1  # one notice for the failure, not one per step
    assert loop.stats().errors == 30
    loop.reset()
    loop.run_steps(1)
    loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + [0.0, 0.05, 0.0])
    snap = loop.run_steps(30)
    assert snap.error is None and snap.notice is None
    assert np.any(snap.dtheta) and np.all(np.isfinite(snap.q))


class _BadOutputPlanner(FakePlanner):
    """Returns a NaN command, then one so large the integrator overflows."""

    def step(self, q, targets, dt):
        result = super().step(q, targets, dt)
        value = np.nan if self.steps % 2 else 1e300
        return result._replace(dtheta=np.full(self.robot.n, value))


def test_non_finite_or_overflowing_commands_never_reach_the_state(space_robot):
    loop = ControlLoop(space_robot, planner_factory=lambda r, s, h: _BadOutputPlanner(r, s, h))
    q0 = loop.snapshot.q.copy()
    snap = loop.run_steps(10)
    assert np.array_equal(snap.q, q0) and np.all(np.isfinite(snap.dtheta))
    assert snap.error is not None and snap.notice.source == "planner"


def test_planner_failure_in_the_server_is_shown_to_every_client(space_robot):
    sandbox = in_process_sandbox(space_robot)
    try:
        with WsClient(sandbox.port), WsClient(sandbox.port):
            ids = wait_until(lambda: len(sandbox.roles.clients) == 2 and sandbox.roles.clients)
            sandbox.loop.planner.fail = True
            for cid in ids:
                wait_until(
                    lambda cid=cid: any(
                        c == cid and t == "Planner error" and "fake planner failure" in b
                        for c, t, b in sandbox.gui.notifications
                    ),
                    what=f"planner error shown to client {cid}",
                )
            wait_until(lambda: "planner" in sandbox.gui.status.content, what="status line")
            steps = sandbox.loop.stats().steps
            wait_until(lambda: sandbox.loop.stats().steps > steps + 20, what="the loop ticking")
            assert sandbox.loop.running
            sandbox.loop.reset()  # a fresh planner: the loop goes on
            wait_until(lambda: sandbox.loop.snapshot.error is None, what="recovery")
    finally:
        sandbox.stop()


def _client_session(port: int, k: int, errors: list[BaseException]) -> None:
    try:
        ws = WsClient(port)
        if k % 2:  # every other client leaves mid-drag (no drag end)
            ws.drag("/targets/ee", [(2.5 + 0.001 * k, 0.3, 0.5)], end=False)
        ws.close()
    except BaseException as exc:  # reported by the test
        errors.append(exc)


def _batch(port: int, start: int, count: int) -> None:
    errors: list[BaseException] = []
    threads = [
        threading.Thread(target=_client_session, args=(port, start + i, errors))
        for i in range(count)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60.0)
    assert not errors, errors


def test_many_clients_leave_the_loop_running_and_memory_flat(space_robot):
    """50 clients connect (each is sent the whole scene and panel) and leave, half of
    them mid-drag. Afterwards no client state survives anywhere (viser's, the roles, the
    role labels, the drags), the loop still runs and serves a new client, and resident
    memory grew by less than RSS_GROWTH_MB after a warm-up batch. Measured on the dev VM:
    +4…7 MB (allocator high-water of 10 concurrent connections, not per client); the
    bound leaves room for a loaded machine, and the state checks catch a leak exactly."""
    sandbox = in_process_sandbox(space_robot)
    try:
        port = sandbox.port
        websock = sandbox.server._websock_server
        _batch(port, 0, BATCH)  # warm-up: first-connection allocations are not a leak
        wait_until(lambda: not sandbox.roles.clients, what="warm-up clients gone")
        gc.collect()
        rss0, steps0 = _rss_mb(), sandbox.loop.stats().steps
        for start in range(0, CLIENTS, BATCH):
            _batch(port, start, BATCH)
        wait_until(lambda: not sandbox.roles.clients, timeout=30, what="all clients gone")
        wait_until(lambda: not websock._client_state_from_id, what="viser client state freed")
        sandbox.gui.scene.drain_events()  # the drags' and the departures' events handled
        assert not sandbox.gui._role_handles and not sandbox.gui.scene.dragging
        assert not sandbox.server.get_clients()
        gc.collect()
        growth = _rss_mb() - rss0
        steps = sandbox.loop.stats().steps
        assert sandbox.loop.running and steps > steps0
        wait_until(lambda: sandbox.loop.stats().steps > steps + 20, what="the loop ticking")
        print(f"RSS {rss0:.1f} MB -> {rss0 + growth:.1f} MB after {CLIENTS} clients")
        assert growth < RSS_GROWTH_MB, f"RSS grew by {growth:.1f} MB"
        # The targets of the clients that left mid-drag stay where they were; the robot
        # state is intact, and a new client is served as usual.
        assert np.all(np.isfinite(sandbox.loop.snapshot.q))
        with WsClient(port) as ws:
            wait_until(lambda: sandbox.roles.clients, what="a new client")
            ws.send(
                _messages.GuiUpdateMessage(
                    sandbox.gui.gain_handles["ee_gain"]._impl.uuid, {"value": 1.1}
                )
            )
            wait_until(lambda: sandbox.loop.snapshot.settings.ee_gain == 1.1)
    finally:
        sandbox.stop()


if __name__ == "__main__":  # pragma: no cover
    pytest.main([__file__, "-q"])

"""Hostile clients (issue 16): each attack over a raw websocket, then checks that the
other clients can still drive, publishing goes on, nobody sees a refused value, and
memory, log and traffic stay bounded. The gate is app/sandbox/inbound.py."""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Iterator
from pathlib import Path

import msgspec
import numpy as np
import pytest
from fake_planner import in_process_sandbox
from viser import _messages
from websockets.exceptions import ConnectionClosed
from ws_client import WsClient, wait_until

from space_teleop.app.sandbox import Sandbox
from space_teleop.app.sandbox.inbound import FRAME_LIMIT, Refused
from space_teleop.app.sandbox.net import free_port
from space_teleop.planner.model import RobotModel

GIZMOS = ("/targets/ee", "/targets/base_attitude", "/obstacle")


@pytest.fixture(scope="module")
def sandbox(space_robot: RobotModel) -> Iterator[Sandbox]:
    sb = in_process_sandbox(space_robot, publish_rate=30.0)
    yield sb
    sb.stop()


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


def _handle(sandbox: Sandbox, label: str):
    for handle in sandbox.server.gui._gui_input_handle_from_uuid.values():
        if getattr(handle._impl.props, "label", None) == label:
            return handle
    raise KeyError(label)


def _uuid(handle) -> str:
    return handle._impl.uuid


def _update(ws: WsClient, handle, updates: dict) -> None:
    ws.send_dict({"type": "GuiUpdateMessage", "uuid": _uuid(handle), "updates": updates})


def _pose(ws: WsClient, name: str, position, wxyz=(1.0, 0.0, 0.0, 0.0)) -> None:
    ws.send_dict(
        {"type": "TransformControlsUpdateMessage", "name": name, "wxyz": wxyz, "position": position}
    )


def _values(tree) -> list:
    """Every ``value`` entry anywhere in a decoded message."""
    if isinstance(tree, dict):
        found = [tree["value"]] if "value" in tree else []
        return found + [v for k, sub in tree.items() if k != "value" for v in _values(sub)]
    if isinstance(tree, list | tuple):
        return [v for sub in tree for v in _values(sub)]
    return []


def _publishing(sandbox: Sandbox) -> None:
    """Frames keep being published, none fails."""
    count = sandbox.gui.publisher.count
    wait_until(lambda: sandbox.gui.publisher.count > count + 5, what="publishing")
    assert sandbox.gui.publisher.errors == 0


def _others_still_drive(sandbox: Sandbox) -> None:
    """A fresh client pauses, switches the solver, sets a gain, resumes."""
    loop, gui = sandbox.loop, sandbox.gui
    with WsClient(sandbox.port) as other:
        run = _handle(sandbox, "Run")
        _update(other, run, {"value": "Pause"})
        wait_until(lambda: loop.snapshot.paused, what="Pause from another client")
        _update(other, run, {"value": "Resume"})
        wait_until(lambda: not loop.snapshot.paused, what="Resume")
        solver = "chiaverini" if loop.snapshot.settings.solver != "chiaverini" else "hybrid"
        _update(other, gui.algorithm, {"value": solver})
        wait_until(lambda: loop.snapshot.settings.solver == solver, what="solver switch")
        gain = 1.5 if loop.snapshot.settings.ee_gain != 1.5 else 2.0
        _update(other, gui.gain_handles["ee_gain"], {"value": gain})
        wait_until(lambda: loop.snapshot.settings.ee_gain == gain, what="gain")


# ----------------------------------------------------------------------------- the checks


@pytest.mark.parametrize(
    "payload",
    [
        {"type": "ShareUrlRequest"},
        {"type": "FileTransferStartUpload", "source_component_uuid": "x"},
        {"type": "GuiUpdateMessage", "uuid": "nope", "updates": {"value": 1}},
        {"type": "GuiUpdateMessage", "uuid": "nope", "updates": {"value": 1}, "extra": 1},
        {"type": "TransformControlsUpdateMessage", "name": "/nope", "wxyz": [1, 0, 0, 0]},
        {"type": "TransformControlsDragStartMessage", "name": "/targets/ee", "x": 1},
        {"type": "ViewerCameraMessage", "wxyz": [1, 0, 0, 0]},
        [1, 2, 3],
        "text",
    ],
)
def test_only_known_message_shapes_pass(sandbox, payload):
    with pytest.raises(Refused) as refused:
        sandbox.inbound.check(msgspec.msgpack.encode(payload))
    assert len(str(refused.value)) < 200


def test_gate_refusals_are_bounded_snippets(sandbox):
    huge = "A" * 1500
    with pytest.raises(Refused) as refused:
        sandbox.inbound.check(
            msgspec.msgpack.encode(
                {
                    "type": "GuiUpdateMessage",
                    "uuid": _uuid(sandbox.gui.algorithm),
                    "updates": {"value": huge},
                }
            )
        )
    assert "not one of its options" in str(refused.value) and len(str(refused.value)) < 200
    with pytest.raises(Refused, match="too large"):
        sandbox.inbound.check(b"\x80" * 5000)
    with pytest.raises(Refused, match="malformed"):
        sandbox.inbound.check(b"\xc1 not msgpack")


# ----------------------------------------------------------------------------- attacks


def test_setting_other_attributes_is_refused_and_controls_keep_working(sandbox):
    """Issue 16 item 1: update_cb / removed / gui_api from a client."""
    gui = sandbox.gui
    with WsClient(sandbox.port) as attacker:
        _update(attacker, _handle(sandbox, "Run"), {"update_cb": []})
        _update(attacker, gui.gain_handles["ee_gain"], {"update_cb": []})
        _update(attacker, gui.gain_handles["ee_gain"], {"value": 1e10})
        _update(attacker, gui.algorithm, {"removed": True})
        _update(attacker, gui.ee_position, {"gui_api": 0})
        _update(attacker, gui.ee_position, {"value": [1.0, 2.0, 3.0], "label": "x"})
        wait_until(lambda: sandbox.inbound.refused >= 6, what="six refusals")
    for handle in (_handle(sandbox, "Run"), gui.algorithm, gui.ee_position):
        impl = handle._impl
        assert impl.update_cb and not impl.removed and impl.gui_api is sandbox.server.gui
    assert gui.gain_handles["ee_gain"].value != 1e10
    _others_still_drive(sandbox)
    _publishing(sandbox)


def test_a_leaving_client_leaves_no_state_behind(sandbox):
    """Per-client state (the notification budget of a refused sender) is released when
    the client leaves, so 20 hostile clients that come and go cost nothing lasting."""
    gui = sandbox.gui
    before = set(sandbox.inbound._notified)
    for _ in range(20):
        with WsClient(sandbox.port) as attacker:
            refused = sandbox.inbound.refused
            _update(attacker, gui.ee_position, {"label": "x"})
            wait_until(lambda r=refused: sandbox.inbound.refused > r, what="a refusal")
            assert set(sandbox.inbound._notified) - before  # its budget exists meanwhile
    wait_until(lambda: set(sandbox.inbound._notified) <= before, what="budgets released")
    _others_still_drive(sandbox)


def test_bad_gizmo_poses_are_refused_and_publishing_goes_on(sandbox):
    """Issue 16 items 2 and 7: wrong lengths, nesting, NaN mid-drag on every gizmo."""
    scene = sandbox.gui.scene
    with WsClient(sandbox.port) as attacker:
        refused = sandbox.inbound.refused
        for name in GIZMOS:
            for position, wxyz in [
                ([1, 2, 3, 4], [1, 0, 0, 0]),
                ([1, 2], [1, 0, 0, 0]),
                ([[1], [2], [3]], [1, 0, 0, 0]),
                ([1, 2, 3], [1, 0, 0]),
                ([1, 2, 3], [1, 0, 0, 0, 0]),
                ([1, 2, 3], "wxyz"),
            ]:
                _pose(attacker, name, position, wxyz)
            attacker.send(_messages.TransformControlsDragStartMessage(name=name))
            _pose(attacker, name, [math.nan, math.nan, 1e308])  # and no drag end
        wait_until(lambda: sandbox.inbound.refused >= refused + 7 * len(GIZMOS))
        with WsClient(sandbox.port, keep=5000) as fresh:  # what a new client is sent
            wait_until(lambda: fresh.of_type("SetPositionMessage"), what="poses")
            _publishing(sandbox)
            for m in fresh.of_type("SetPositionMessage"):
                assert len(m["position"]) == 3 and np.all(np.isfinite(m["position"])), m
        for gizmo in scene.gizmos.values():
            assert gizmo.position.shape == (3,) and np.all(np.isfinite(gizmo.position))
            assert gizmo.wxyz.shape == (4,) and np.all(np.isfinite(gizmo.wxyz))
    _others_still_drive(sandbox)


def test_a_refused_value_is_put_back_for_every_client(sandbox):
    """Issue 16 item 3: nobody, not even a client that connects later, sees it."""
    gui = sandbox.gui
    uuid = _uuid(gui.ee_position)
    with WsClient(sandbox.port, keep=5000) as watcher, WsClient(sandbox.port) as attacker:
        wait_until(lambda: len(sandbox.roles.clients) >= 2)
        before = len(watcher.of_type("GuiUpdateMessage"))
        _update(attacker, gui.ee_position, {"value": [1.0, 2.0, 3.0, 4.0, 5.0]})
        _update(attacker, gui.obstacle_radius, {"value": 1e9})

        def resent() -> list:
            return [
                m
                for m in watcher.of_type("GuiUpdateMessage")[before:]
                if m["uuid"] == uuid and "value" in m["updates"]
            ]

        updates = wait_until(resent, what="the valid value re-sent to the watcher")
        field = gui.numbers["ee_position"]  # a text of three numbers
        assert all(len(field.parse(m["updates"]["value"])) == 3 for m in updates)
        assert len(field.parse(gui.ee_position.value)) == 3 and gui.obstacle_radius.value <= 1.0
        with WsClient(sandbox.port, keep=5000) as fresh:
            wait_until(lambda: fresh.received > 5)
            time.sleep(0.3)
            values = [v for m in fresh.messages if m.get("uuid") == uuid for v in _values(m)]
            assert values and all(len(field.parse(v)) == 3 for v in values), values
            radius = _uuid(gui.obstacle_radius)
            values = [v for m in fresh.messages if m.get("uuid") == radius for v in _values(m)]
            assert values and all(v <= 1.0 for v in values), values


def test_huge_messages_cost_neither_memory_nor_log(sandbox, caplog):
    """Issue 16 items 4 and 5: 10 MB gizmo messages to a nonexistent name, a 5 MB
    string: the connection is closed (1009) before the frame is read; memory, log and
    the traffic to a watcher stay small."""
    caplog.set_level(logging.INFO)
    rss = _rss_mb()
    blob = msgspec.msgpack.encode(
        {
            "type": "TransformControlsUpdateMessage",
            "name": "/x" * (5 * 1024 * 1024),
            "wxyz": [1, 0, 0, 0],
            "position": [0, 0, 0],
        }
    )
    assert len(blob) > 10 * 1024 * 1024
    codes = []
    for _ in range(15):
        attacker = WsClient(sandbox.port)
        with contextlib.suppress(ConnectionClosed, OSError):
            attacker.send_raw(blob)
        wait_until(lambda a=attacker: a.closed_code is not None, what="the close")
        codes.append(attacker.closed_code)
        attacker.close()
    assert set(codes) == {1009}
    with WsClient(sandbox.port, keep=200) as watcher, WsClient(sandbox.port) as attacker:
        _update(attacker, sandbox.gui.algorithm, {"value": "B" * FRAME_LIMIT * 80})  # 5 MB
        wait_until(lambda: attacker.closed_code == 1009, what="the 5 MB string refused")
        with WsClient(sandbox.port) as second:
            start = watcher.bytes_received
            for _ in range(50):
                _update(second, sandbox.gui.algorithm, {"value": "C" * 1800})
            time.sleep(1.0)
            assert watcher.bytes_received - start < 500_000  # bytes/s to a watcher
    assert _rss_mb() - rss < 60.0
    ours = [r.getMessage() for r in caplog.records]
    assert sum(len(m) for m in ours) < 10_000, ours[:5]
    assert max(len(m) for m in ours) < 400
    assert all("C" * 100 not in body for _, _, body in sandbox.gui.notifications)
    _others_still_drive(sandbox)


def test_flood_costs_the_sender_not_the_loop_or_the_watchers(space_robot, caplog):
    """Issue 16 item 6: 10 000 target updates at up to 5 000/s from one client; the loop runs
    in its own process at 1 kHz, a watcher counts its frames."""
    caplog.set_level(logging.WARNING)
    from fake_planner import fake_factory

    # realtime (SCHED_FIFO where allowed), as `serve` runs it: the gap then measures the
    # flood, not the other jobs on a shared machine.
    sb = Sandbox(space_robot, port=free_port(), planner_factory=fake_factory)
    sb.start()
    try:
        wait_until(lambda: sb.loop.stats().steps > 200, what="the loop running")
        with WsClient(sb.port) as watcher, WsClient(sb.port) as flooder:
            wait_until(lambda: len(sb.roles.clients) >= 2)
            sb.loop.reset_stats()
            time.sleep(0.3)
            p0 = sb.loop.snapshot.targets.p_world_ee.copy()
            frames0, t0 = watcher.received, time.monotonic()
            sent, last = 0, p0
            while sent < 10_000:  # 2 s at the target rate; a loaded machine's test
                for _ in range(50):  # client may send slower: the count makes the flood
                    sent += 1
                    last = p0 + [0.0, 0.1 * math.sin(sent * 1e-3), 0.0]
                    _pose(flooder, "/targets/ee", [float(v) for v in last])
                time.sleep(max(0.0, t0 + sent / 5000.0 - time.monotonic()))
            fps = (watcher.received - frames0) / (time.monotonic() - t0)
            stats = sb.loop.stats()
            with WsClient(sb.port) as other:  # another client is served at once
                t_end = time.monotonic()
                _update(other, _handle(sb, "Run"), {"value": "Pause"})
                wait_until(lambda: sb.loop.snapshot.paused, 1.0, what="Pause within 1 s")
                paused_after = time.monotonic() - t_end
            # The flooder's own backlog (it shares this process's GIL with the server)
            # may take a while longer on a loaded machine (once > 10 s in a full suite
            # run); what is asserted is that its latest target is never lost.
            wait_until(
                lambda: np.allclose(sb.loop.snapshot.targets.p_world_ee, last, atol=1e-9),
                timeout=30.0,
                what="the flood's last target applied",
            )
        assert paused_after < 1.0
        assert fps >= 10.0, f"watcher got {fps:.1f} frames/s"
        assert stats.max_stall_ms < 100.0, stats
        assert sb.inbound.coalesced + sb.inbound.dropped > sent // 2
        assert len(caplog.records) < 20
    finally:
        sb.stop()

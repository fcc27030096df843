"""Supervisory mode (app/sandbox/ee_target.py, supervisory.py, preview.py) and the Link
tab's live jitter and drop fields (link_tab.py), issue #15.

The router's rules are checked on a recording stand-in loop; the rest on a sandbox with a
0.5 s + 0.5 s link and the fake planner at 250 Hz, driven through the websocket as a
browser drives it, and once in Chromium. Robot-clock checks are exact (the rule of
app/link/predictor.py); wall-clock waits are generous bounds."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import SimpleNamespace

import numpy as np
import pytest
from viser import _messages
from ws_client import WsClient, wait_until

from space_teleop.app.errors import AppError
from space_teleop.app.link.live import LinkedLoop
from space_teleop.app.link.model import PRESET_NAMES, LinkSettings, LinkSettingsError
from space_teleop.app.link.predictor import PoseReader, due_tick
from space_teleop.app.sandbox import Sandbox
from space_teleop.app.sandbox.ee_target import EeTarget
from space_teleop.app.sandbox.link_tab import (
    CUSTOM,
    EDIT_GRACE_S,
    check_drop_percent,
    in_flight_text,
    preset_of,
)
from space_teleop.app.sandbox.net import free_port
from space_teleop.app.sandbox.supervisory import pending_text
from space_teleop.planner.errors import InvalidTarget
from space_teleop.planner.model import RobotModel

RATE = 250.0  # [Hz]
UP, DOWN = 0.5, 0.5  # [s]

# ----------------------------------------------------------------------------- the router


class RecordingLoop:
    """A loop that records the targets sent and shows them in its snapshot at once."""

    def __init__(self) -> None:
        self.sent: list[dict] = []
        self.targets = SimpleNamespace(p_world_ee=np.array([0.8, 0.17, 0.66]), R_world_ee=np.eye(3))

    @property
    def snapshot(self) -> SimpleNamespace:
        return SimpleNamespace(targets=self.targets)

    def update_targets(self, **fields) -> None:
        self.sent.append(fields)
        self.targets = SimpleNamespace(**{**vars(self.targets), **fields})


def test_continuous_sends_at_once_supervisory_only_when_sent() -> None:
    loop = RecordingLoop()
    target = EeTarget(loop)
    p1 = np.array([0.9, 0.2, 0.6])
    target.move(p_world_ee=p1)  # continuous: on the uplink now
    assert len(loop.sent) == 1 and np.array_equal(loop.sent[0]["p_world_ee"], p1)
    target.set_supervisory(True)
    for dz in (0.01, 0.02, 0.03):  # a drag: only the pending target moves
        target.move(p_world_ee=p1 + (0.0, 0.0, dz))
    assert len(loop.sent) == 1
    assert np.allclose(target.pending.p_world_ee, p1 + (0.0, 0.0, 0.03))
    assert np.allclose(target.shown().p_world_ee, p1 + (0.0, 0.0, 0.03))  # the gizmo's
    assert np.allclose(target.commanded().p_world_ee, p1)  # the robot's is unchanged
    sent = target.send()
    assert len(loop.sent) == 2
    assert np.array_equal(loop.sent[1]["p_world_ee"], p1 + (0.0, 0.0, 0.03))
    assert np.array_equal(loop.sent[1]["R_world_ee"], np.eye(3))
    assert np.array_equal(sent.pose.p_world_ee, loop.sent[1]["p_world_ee"])
    assert target.pending is None and target.sends == 1
    with pytest.raises(AppError, match="no pending target"):
        target.send()
    assert len(loop.sent) == 2


def test_a_bad_pending_target_is_refused_and_the_pending_one_kept() -> None:
    loop = RecordingLoop()
    target = EeTarget(loop)
    target.set_supervisory(True)
    good = np.array([1.0, 0.0, 0.5])
    target.move(p_world_ee=good)
    for bad in ((math.nan, 0.0, 0.0), (1.0, math.inf, 0.0)):
        with pytest.raises(InvalidTarget):
            target.move(p_world_ee=bad)
    assert np.array_equal(target.pending.p_world_ee, good) and not loop.sent


def test_switching_supervisory_off_discards_the_pending_target_unsent() -> None:
    loop = RecordingLoop()
    target = EeTarget(loop)
    assert target.set_supervisory(True) is None
    target.move(p_world_ee=(1.0, 0.1, 0.5))
    message = target.set_supervisory(False)
    assert message is not None and "(1.000, 0.100, 0.500) m was discarded, not sent" in message
    assert target.pending is None and not target.supervisory and not loop.sent
    with pytest.raises(AppError, match="supervisory mode"):
        target.send()
    target.move(p_world_ee=(1.0, 0.1, 0.5))  # continuous again: sent at once
    assert len(loop.sent) == 1
    assert target.set_supervisory(False) is None  # nothing pending: nothing to say


def test_queue_and_pending_lines() -> None:
    from space_teleop.app.link.live import InFlight

    rows = [InFlight(7, "target_fields", 0.25, 12.5), InFlight(8, "settings", 0.5)]
    text = in_flight_text(rows)
    assert "target_fields (#7, at robot t = 12.50 s, in 0.25 s)" in text
    assert "settings (#8, in 0.50 s)" in text and "(2)" in text
    loop = RecordingLoop()
    target = EeTarget(loop)
    assert "continuous" in pending_text(target, 3.0, 0.5)
    target.set_supervisory(True)
    assert "pending target: none" in pending_text(target, 3.0, 0.5)
    target.move(p_world_ee=loop.targets.p_world_ee + (0.0, 0.0, 0.02))
    line = pending_text(target, 3.0, 0.5)
    assert "20 mm from the commanded one: not sent" in line and "t ≈ 3.50 s" in line


def test_drop_rate_in_percent_is_checked_in_the_fields_unit() -> None:
    assert check_drop_percent(0.0) == 0.0 and check_drop_percent(25.0) == 0.25
    for bad, message in ((100.0, "[0, 100) %, got 100.0"), (-1.0, "got -1.0"), ("x", "number")):
        with pytest.raises(LinkSettingsError, match=None) as info:
            check_drop_percent(bad)
        assert message in str(info.value)


# ----------------------------------------------------------------------------- sandbox


@pytest.fixture(scope="module")
def sandbox(space_robot: RobotModel) -> Iterator[Sandbox]:
    from fake_planner import fake_factory

    link = LinkSettings.from_options(delay_up=UP, delay_down=DOWN)
    sb = Sandbox(space_robot, port=free_port(), rate=RATE, link=link, planner_factory=fake_factory)
    sb.start()
    wait_until(lambda: sb.gui.link.phantom.q is not None, 30.0, "the first phantom frame")
    wait_until(lambda: sb.loop.telemetry is not None, 10.0, "the first telemetry")
    yield sb
    sb.stop()


@pytest.fixture
def client(sandbox: Sandbox) -> Iterator[WsClient]:
    before = set(sandbox.roles.clients)
    ws = WsClient(sandbox.port)
    new = wait_until(lambda: set(sandbox.roles.clients) - before, what="the client")
    ws.client_id = new.pop()  # type: ignore[attr-defined]
    yield ws
    sandbox.gui.ee_target.set_supervisory(False)
    checkbox = sandbox.gui.link.supervisory.checkbox
    wait_until(lambda: checkbox.value is False, 5.0, "the checkbox following")  # 4 Hz refresh
    ws.close()
    wait_until(lambda: ws.client_id not in sandbox.roles.clients, what="the disconnect")


def loop_of(sb: Sandbox) -> LinkedLoop:
    assert isinstance(sb.loop, LinkedLoop)
    return sb.loop


def _set(ws: WsClient, handle, value) -> None:
    ws.send(_messages.GuiUpdateMessage(handle._impl.uuid, {"value": value}))


def _notified(sandbox: Sandbox, client_id: int, text: str) -> bool:
    return any(cid == client_id and text in body for cid, _, body in sandbox.gui.notifications)


def _settle(sb: Sandbox) -> None:
    wait_until(lambda: not loop_of(sb).in_flight(), 10.0, "nothing in flight")


@contextmanager
def _noise_restored(sb: Sandbox) -> Iterator[None]:
    """The link's jitter and drop rate set back to 0 at the end (also on a failure), and
    then, on success, both fields showing it."""
    loop, tab = loop_of(sb), sb.gui.link
    try:
        yield
    finally:
        loop.set_noise(jitter_s=0.0, drop_rate=0.0)
    wait_until(lambda: tab.jitter.value == 0.0 and tab.drop.value == 0.0, 15.0, "back to 0")


def test_a_supervisory_drag_sends_nothing_and_send_sends_exactly_the_pending_target(
    sandbox: Sandbox, client: WsClient
) -> None:
    loop, gui = loop_of(sandbox), sandbox.gui
    target, tab = gui.ee_target, gui.link
    _settle(sandbox)
    _set(client, tab.supervisory.checkbox, True)
    wait_until(lambda: target.supervisory, 5.0, "supervisory mode")
    before = loop.last_sent.id if loop.last_sent else 0
    start = loop.snapshot.targets.p_world_ee.copy()
    p1, p2 = start + (0.0, 0.04, 0.0), start + (0.0, 0.08, -0.03)
    client.drag("/targets/ee", [p1, p2])
    wait_until(
        lambda: target.pending is not None and np.allclose(target.pending.p_world_ee, p2),
        5.0,
        "the pending target",
    )
    # The phantom previews the motion towards it ...
    poses = PoseReader(sandbox.robot)

    def phantom_gap() -> float:  # [m] the phantom's end effector to the pending target
        return float(np.linalg.norm(poses.pose(tab.phantom.q).p_world_ee - p2))

    gap0 = float(np.linalg.norm(poses.pose(loop.snapshot.q).p_world_ee - p2))
    wait_until(lambda: tab.preview.active and phantom_gap() < gap0 - 0.01, 10.0, "the preview")
    # ... while nothing went on the uplink and the robot's target is unchanged
    assert (loop.last_sent.id if loop.last_sent else 0) == before
    assert not loop.in_flight()
    assert np.array_equal(loop.snapshot.targets.p_world_ee, start)
    assert "not sent" in tab.supervisory.text()

    loop.record = True
    loop.received_log.clear()
    sends = target.sends
    try:
        _set(client, tab.supervisory.buttons, "Send")
        wait_until(lambda: target.sends == sends + 1, 5.0, "the Send")
        sent = loop.last_sent
        assert sent.id == before + 1  # exactly one command ...
        assert sent.command.name == "target_fields"
        fields = sent.command.args[0]
        assert np.array_equal(fields["p_world_ee"], p2)  # ... the pending target
        assert np.allclose(fields["R_world_ee"], np.eye(3))  # the drag's identity rotation
        assert target.pending is None
        due = due_tick(sent.t_sent_s + UP, loop.dt)
        rows = [r for r in loop.in_flight() if r.id == sent.id]
        assert rows and rows[0].arrival_s == pytest.approx(due * loop.dt, abs=1e-12)
        wait_until(
            lambda: f"#{sent.id}, at robot t = {due * loop.dt:.2f} s" in tab.flight.content,
            5.0,
            "the queue line",
        )
        wait_until(
            lambda: loop.telemetry is not None and loop.telemetry.last_command_id >= sent.id,
            10.0,
            "the target taken",
        )
    finally:
        loop.record = False
    log = [t for _, t in loop.received_log]
    before_ack = [t for t in log if t.last_command_id < sent.id]
    after_ack = [t for t in log if t.last_command_id >= sent.id]
    # taken at the robot at send time + uplink delay (its due tick), not before
    assert before_ack and before_ack[-1].tick <= due and after_ack[0].tick >= due + 1
    assert after_ack[0].tick - due <= 2 * max(1, round(RATE / loop.snapshot_rate))
    assert np.array_equal(after_ack[0].snapshot.targets.p_world_ee, p2)
    assert all(np.array_equal(t.snapshot.targets.p_world_ee, start) for t in before_ack)


def test_switching_off_ignores_an_ee_drag_in_progress_until_it_ends(
    sandbox: Sandbox, client: WsClient
) -> None:
    """The untick tells the scene (Scene.interrupt_drags): an ee drag still in progress
    — its end not handled yet — is ignored until it ends, so that end cannot send the
    dragged pose in continuous mode (tests/test_scene.py: the callbacks' side)."""
    gui = sandbox.gui
    target, scene = gui.ee_target, gui.scene
    _settle(sandbox)
    _set(client, gui.link.supervisory.checkbox, True)
    wait_until(lambda: target.supervisory, 5.0, "supervisory mode")
    scene.dragging["ee"] = client.client_id  # a drag whose end viser has not run yet
    try:
        _set(client, gui.link.supervisory.checkbox, False)
        wait_until(lambda: not target.supervisory, 5.0, "continuous mode")
        assert "ee" in scene.stale_drags
        assert "base" not in scene.stale_drags and "obstacle" not in scene.stale_drags
    finally:
        scene.dragging.pop("ee", None)
        scene.stale_drags.discard("ee")


def test_switching_off_discards_the_pending_target_and_drags_send_again(
    sandbox: Sandbox, client: WsClient
) -> None:
    loop, gui = loop_of(sandbox), sandbox.gui
    target, tab = gui.ee_target, gui.link
    _settle(sandbox)
    _set(client, tab.supervisory.checkbox, True)
    wait_until(lambda: target.supervisory, 5.0, "supervisory mode")
    before = loop.last_sent.id if loop.last_sent else 0
    start = loop.snapshot.targets.p_world_ee.copy()
    client.drag("/targets/ee", [start + (0.0, 0.0, 0.05)])
    wait_until(lambda: target.pending is not None, 5.0, "the pending target")
    # the drag's end is handled too (its callback, run in viser's thread pool, could come
    # after the box's and send the dragged pose in continuous mode: not what is tested)
    wait_until(lambda: "ee" not in gui.scene.dragging, 5.0, "the drag ended")
    _set(client, tab.supervisory.checkbox, False)
    wait_until(lambda: _notified(sandbox, client.client_id, "was discarded, not sent"), 5.0, "told")
    assert not target.supervisory and target.pending is None
    assert (loop.last_sent.id if loop.last_sent else 0) == before
    goal = start + (0.0, 0.0, 0.02)
    client.drag("/targets/ee", [goal])  # continuous: sent at once

    def goal_sent() -> bool:  # (the drag's start sends the gizmo's pose before the update)
        sent = loop.last_sent
        return (
            sent is not None
            and sent.id > before
            and np.allclose(sent.command.args[0]["p_world_ee"], goal)
        )

    wait_until(goal_sent, 5.0, "the dragged pose sent")
    # the gizmo shows the commanded target while it is in flight (not the old telemetry's)
    wait_until(
        lambda: np.allclose(gui.scene.ee_gizmo.position, start + (0.0, 0.0, 0.02), atol=1e-5),
        5.0,
        "the gizmo on the commanded target",
    )


def test_with_no_delay_the_phantom_shows_only_a_pending_targets_preview(
    sandbox: Sandbox,
) -> None:
    loop, gui = loop_of(sandbox), sandbox.gui
    target, tab = gui.ee_target, gui.link
    _settle(sandbox)
    try:
        loop.set_delays(up_s=0.0, down_s=0.0)
        wait_until(lambda: not tab.phantom.visible, 5.0, "the phantom hidden (no delay)")
        target.set_supervisory(True)
        p = loop.snapshot.targets.p_world_ee + (0.0, -0.05, 0.0)
        target.move(p_world_ee=p)
        wait_until(lambda: tab.phantom.visible and tab.preview.active, 5.0, "the preview")
        wait_until(lambda: "Phantom: preview" in tab.difference.content, 5.0, "the preview line")
        reader = PoseReader(sandbox.robot)
        gap0 = float(np.linalg.norm(reader.pose(loop.snapshot.q).p_world_ee - p))
        wait_until(
            lambda: np.linalg.norm(reader.pose(tab.phantom.q).p_world_ee - p) < gap0 - 0.01,
            10.0,
            "the phantom moving to the pending target",
        )
        assert not np.allclose(loop.snapshot.targets.p_world_ee, p)  # nothing sent
        assert target.discard()
        wait_until(lambda: not tab.phantom.visible and not tab.preview.active, 5.0, "hidden")
    finally:
        target.set_supervisory(False)
        loop.set_delays(up_s=UP, down_s=DOWN)


def test_jitter_and_drop_fields_reach_the_link_and_bad_values_change_nothing(
    sandbox: Sandbox, client: WsClient
) -> None:
    loop, tab = loop_of(sandbox), sandbox.gui.link
    with _noise_restored(sandbox):
        _set(client, tab.jitter, 0.05)
        wait_until(lambda: loop.settings_link.up.jitter_s == 0.05, 15.0, "the jitter")
        assert loop.settings_link.down.jitter_s == 0.05 and loop.predictor.jitter_up_s == 0.05
        _set(client, tab.drop, 20.0)
        wait_until(lambda: loop.settings_link.up.drop_rate == 0.2, 15.0, "the drop rate")
        assert loop.settings_link.down.drop_rate == 0.2
        assert loop.settings_link.up.delay_s == UP and loop.settings_link.down.delay_s == DOWN
        wait_until(lambda: "drops 20.0 %" in tab.status.content, 15.0, "the link's line")
        settings = loop.settings_link
        for handle, value, message in (
            (tab.drop, 100.0, "'Drop rate [%] (both ways)': 100 is outside [0, 99.9]"),
            (tab.drop, -5.0, "'Drop rate [%] (both ways)': -5 is outside"),
            (tab.jitter, 12.0, "'Jitter [s] (both ways)': 12 is outside [0, 10]"),
        ):
            _set(client, handle, value)
            wait_until(
                lambda m=message: _notified(sandbox, client.client_id, m), 15.0, f"{value} refused"
            )
            assert loop.settings_link == settings, value
            wait_until(lambda: tab.drop.value == 20.0 and tab.jitter.value == 0.05, 15.0, "shown")
        with pytest.raises(LinkSettingsError, match="drop rate must be in"):
            loop.set_noise(drop_rate=1.0)
        assert loop.settings_link == settings


def test_an_edit_of_one_noise_field_leaves_the_others_applied_value(
    sandbox: Sandbox, client: WsClient
) -> None:
    """The jitter field still showing a stale value (a refresh racing an edit) when the
    drop rate is edited: only the drop rate changes (CI: the drop callback sent the
    stale jitter back with it, and the jitter was lost)."""
    loop, tab = loop_of(sandbox), sandbox.gui.link
    with _noise_restored(sandbox):
        _set(client, tab.jitter, 0.05)
        wait_until(lambda: loop.settings_link.up.jitter_s == 0.05, 15.0, "the jitter")
        tab.jitter._impl.value = 0.0  # stale, as a refresh's write that is not mended yet
        _set(client, tab.drop, 20.0)
        wait_until(lambda: loop.settings_link.up.drop_rate == 0.2, 15.0, "the drop rate")
        assert loop.settings_link.up.jitter_s == 0.05
        assert loop.settings_link.down.jitter_s == 0.05
        wait_until(lambda: tab.jitter.value == 0.05, 15.0, "the jitter field mended")


def test_an_accepted_edit_redrawing_the_preset_leaves_a_pending_edit_of_another_field(
    sandbox: Sandbox, client: WsClient
) -> None:
    """An accepted jitter edit redraws the preset line; when the dropdown still showed
    another preset (its refresh lagging on a loaded machine), that write's callback ran
    with no client and redrew every field from the link, so a drop-rate edit stored but
    not yet read by its callback was set back to 0 and then applied as 0 (CI under load:
    'timed out waiting for the drop rate')."""
    loop, tab = loop_of(sandbox), sandbox.gui.link
    drop = tab.drop._impl
    name = preset_of(loop.settings_link)
    stale = PRESET_NAMES[0] if name == CUSTOM else CUSTOM
    with _noise_restored(sandbox):
        try:
            tab.preset._impl.value = stale  # the dropdown behind the link
            # an edit whose callback is pending, stamped ahead so that no refresh of
            # this test's length (a loaded machine) takes it for an old one
            drop.value, drop.update_timestamp = 20.0, time.time() + 60.0
            _set(client, tab.jitter, 0.05)
            wait_until(lambda: loop.settings_link.up.jitter_s == 0.05, 15.0, "the jitter")
            wait_until(lambda: tab.preset.value == name, 5.0, "the preset redrawn")
            assert tab.drop.value == 20.0, "the pending drop-rate edit was overwritten"
        finally:
            drop.update_timestamp = 0.0  # no callback comes: the refresh puts the link's back
    assert loop.settings_link.up.drop_rate == 0.0


def test_a_refresh_leaves_a_field_whose_edit_is_not_applied_yet(sandbox: Sandbox) -> None:
    """viser stores a client's value and only then runs the callback (in a thread pool):
    a refresh meanwhile, from settings that predate the edit, must not write it back."""
    loop, gui = loop_of(sandbox), sandbox.gui
    tab, impl = gui.link, gui.link.drop._impl
    assert loop.settings_link.up.drop_rate == 0.0
    try:
        impl.value, impl.update_timestamp = 33.0, time.time()  # an edit, callback pending
        tab.refresh(gui.shown)
        assert tab.drop.value == 33.0
        impl.update_timestamp = time.time() - EDIT_GRACE_S - 0.1  # no callback came
        tab.refresh(gui.shown)
        assert tab.drop.value == 0.0  # the field follows the link again
    finally:
        impl.update_timestamp = 0.0
    wait_until(lambda: tab.drop.value == 0.0, 5.0, "the field on the link's value")
    assert loop.settings_link.up.drop_rate == 0.0


# ----------------------------------------------------------------------------- browser


@pytest.fixture
def link_page(sandbox: Sandbox):
    """A Chromium page on the sandbox with the Link tab open. The page's first seconds
    (meshes, software WebGL on a loaded machine) are spent here."""
    import playwright.sync_api as playwright_sync

    from space_teleop.app.bench.browser import CHROMIUM, CHROMIUM_ARGS

    with playwright_sync.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 700})
            page.goto(sandbox.url)
            page.get_by_text("Role: driver").wait_for(timeout=60_000)
            checkbox = page.get_by_label("Supervisory mode")
            for attempt in range(20):  # a click while the page still lays out can be lost
                page.get_by_role("tab", name="Link").click(no_wait_after=True, timeout=60_000)
                try:
                    checkbox.wait_for(timeout=1_000)
                    break
                except playwright_sync.TimeoutError:
                    if attempt == 19:
                        raise
            yield page
        finally:
            browser.close()


def test_browser_supervisory_send_shows_the_queued_command(sandbox: Sandbox, link_page) -> None:
    """Chromium: tick Supervisory mode in the Link tab, make a pending target, press Send:
    the Link tab lists the command in flight with its arrival on the robot clock."""
    page, loop, target = link_page, loop_of(sandbox), sandbox.gui.ee_target
    _settle(sandbox)
    try:
        loop.set_delays(up_s=4.0)  # the command stays in flight while we look
        page.get_by_label("Supervisory mode").check(no_wait_after=True)
        wait_until(lambda: target.supervisory, 10.0, "supervisory mode")
        p = loop.snapshot.targets.p_world_ee + (0.0, 0.03, 0.0)
        target.move(p_world_ee=p)  # as a drag or a jog does
        page.get_by_text("not sent; Send now").first.wait_for(timeout=10_000)
        sends = target.sends
        page.get_by_role("button", name="Send", exact=True).click(no_wait_after=True)
        wait_until(lambda: target.sends == sends + 1, 10.0, "the Send")
        sent = loop.last_sent
        arrival = due_tick(sent.t_sent_s + 4.0, loop.dt) * loop.dt
        line = f"target_fields (#{sent.id}, at robot t = {arrival:.2f} s"
        page.get_by_text(line).first.wait_for(timeout=10_000)
    finally:
        loop.set_delays(up_s=UP)
        target.set_supervisory(False)

"""Jog controls (app/sandbox/jog.py): the step's maths in world and tool axes, the step
bounds, a refused step, and the buttons moving the end-effector target, through the
websocket (as a browser sends) and in Chromium at a phone's 390×844."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pinocchio as pin
import pytest
from ws_client import WsClient, wait_until

from space_teleop.app.sandbox import Sandbox
from space_teleop.app.sandbox.jog import (
    MINUS,
    STEP_DEFAULT_MM,
    JogError,
    JogTab,
    check_step_mm,
    jog_position,
    parse_button,
)
from space_teleop.app.sandbox.net import free_port
from space_teleop.planner.model import RobotModel

P0 = np.array([0.8, 0.17, 0.66])  # [m, world]


def _rotation(rpy_deg: tuple[float, float, float]) -> np.ndarray:
    return pin.rpy.rpyToMatrix(*np.deg2rad(rpy_deg))


# ----------------------------------------------------------------------------- maths


def test_world_steps_move_along_the_world_axes_whatever_the_tool_orientation() -> None:
    R = _rotation((30.0, -50.0, 120.0))
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = jog_position(P0, R, axis, sign, 10.0, "world")
            expected = P0.copy()
            expected[axis] += sign * 0.010
            assert np.allclose(p, expected, atol=1e-15)


def test_tool_steps_move_along_the_targets_own_axes() -> None:
    # yaw 90°: the tool's x is the world's +y, its y the world's -x, z stays z
    R = _rotation((0.0, 0.0, 90.0))
    assert np.allclose(jog_position(P0, R, 0, 1.0, 10.0, "tool") - P0, (0.0, 0.010, 0.0))
    assert np.allclose(jog_position(P0, R, 1, 1.0, 10.0, "tool") - P0, (-0.010, 0.0, 0.0))
    assert np.allclose(jog_position(P0, R, 2, -1.0, 2.5, "tool") - P0, (0.0, 0.0, -0.0025))
    # any rotation (seeded): the step is R's column, of the step's length, and a +/- pair
    # comes back to the start
    rng = np.random.default_rng(15)
    for _ in range(20):
        quat = rng.normal(size=4)
        R = pin.Quaternion(*(quat / np.linalg.norm(quat))).toRotationMatrix()
        axis, step = int(rng.integers(3)), float(rng.uniform(0.1, 100.0))
        p = jog_position(P0, R, axis, 1.0, step, "tool")
        assert np.allclose(p - P0, 1e-3 * step * R[:, axis], atol=1e-15)
        assert np.linalg.norm(p - P0) == pytest.approx(1e-3 * step, rel=1e-12)
        assert np.allclose(jog_position(p, R, axis, -1.0, step, "tool"), P0, atol=1e-15)


@pytest.mark.parametrize("step", [0.1, 1.0, 10.0, 100.0])
def test_steps_inside_the_bounds_are_accepted(step: float) -> None:
    assert check_step_mm(step) == step


@pytest.mark.parametrize(
    ("step", "message"),
    [
        (0.05, "jog step must be in [0.1, 100] mm, got 0.05"),
        (100.5, "got 100.5"),
        (-10.0, "got -10.0"),
        (float("nan"), "got nan"),
        (float("inf"), "got inf"),
        ("ten", "must be a number of mm, got 'ten'"),
    ],
)
def test_steps_outside_the_bounds_are_refused_by_name(step: object, message: str) -> None:
    with pytest.raises(JogError) as info:
        check_step_mm(step)
    assert message in str(info.value)
    with pytest.raises(JogError):
        jog_position(P0, np.eye(3), 0, 1.0, step, "world")  # type: ignore[arg-type]


def test_buttons_and_frames_are_parsed_and_unknown_ones_refused() -> None:
    assert parse_button("+x") == (0, 1.0)
    assert parse_button(f"{MINUS}z") == (2, -1.0)
    assert parse_button("-y") == (1, -1.0)
    for bad in ("x", "+w", "++", "+xx", ""):
        with pytest.raises(JogError, match="unknown jog button"):
            parse_button(bad)
    with pytest.raises(JogError, match="jog frame must be one of world, tool"):
        jog_position(P0, np.eye(3), 0, 1.0, 10.0, "base")


# ----------------------------------------------------------------------------- sandbox


@pytest.fixture(scope="module")
def sandbox(space_robot: RobotModel) -> Iterator[Sandbox]:
    from fake_planner import fake_factory

    sb = Sandbox(space_robot, port=free_port(), rate=250.0, planner_factory=fake_factory)
    sb.start()
    HOME[:] = sb.loop.snapshot.targets.p_world_ee  # before any command
    yield sb
    sb.stop()


HOME = np.zeros(3)  # [m] the sandbox's initial ee target


@pytest.fixture
def client(sandbox: Sandbox) -> Iterator[WsClient]:
    before = set(sandbox.roles.clients)
    ws = WsClient(sandbox.port)
    new = wait_until(lambda: set(sandbox.roles.clients) - before, what="the client")
    ws.client_id = new.pop()  # type: ignore[attr-defined]
    yield ws
    ws.close()
    wait_until(lambda: ws.client_id not in sandbox.roles.clients, what="the disconnect")


def _set(ws: WsClient, handle, value) -> None:
    from viser import _messages

    ws.send(_messages.GuiUpdateMessage(handle._impl.uuid, {"value": value}))


def _notified(sandbox: Sandbox, client_id: int, text: str) -> bool:
    return any(cid == client_id and text in body for cid, _, body in sandbox.gui.notifications)


def _home(sandbox: Sandbox) -> np.ndarray:
    """Reset (targets back home) and wait for it; the home ee target [m]."""
    loop = sandbox.loop
    home = HOME.copy()
    loop.reset()
    wait_until(lambda: np.array_equal(loop.snapshot.targets.p_world_ee, home), what="reset")
    sandbox.gui.ee_target.forget()
    return home


def test_jog_buttons_step_the_target_in_world_and_tool_axes(
    sandbox: Sandbox, client: WsClient
) -> None:
    loop, jog = sandbox.loop, sandbox.gui.jog
    home = _home(sandbox)
    assert jog.step_mm == STEP_DEFAULT_MM and jog.frame.value == "world"
    for label in ("+x", "+x", f"{MINUS}z"):  # pressed faster than the snapshots come
        _set(client, jog.buttons[label[-1]], label)
    wanted = home + (0.020, 0.0, -0.010)
    wait_until(lambda: np.allclose(loop.snapshot.targets.p_world_ee, wanted), what="3 steps")
    wait_until(
        lambda: np.allclose(sandbox.gui.scene.ee_gizmo.position, wanted, atol=1e-5),
        what="the gizmo following",
    )
    R0 = loop.snapshot.targets.R_world_ee.copy()
    # a rotated target (yaw 90°): "+x" in tool axes is the world's +y; the orientation stays
    R = R0 @ _rotation((0.0, 0.0, 90.0))
    loop.update_targets(R_world_ee=R)
    wait_until(lambda: np.allclose(loop.snapshot.targets.R_world_ee, R), what="the rotation")
    _set(client, jog.frame, "tool")
    wait_until(lambda: jog.frame.value == "tool" and jog._frame_value == "tool", what="tool")
    _set(client, jog.buttons["x"], "+x")
    wanted = wanted + 0.010 * R[:, 0]
    wait_until(lambda: np.allclose(loop.snapshot.targets.p_world_ee, wanted), what="tool step")
    assert np.allclose(loop.snapshot.targets.R_world_ee, R)
    _set(client, jog.frame, "world")
    wait_until(lambda: jog._frame_value == "world", what="world again")


def test_a_bad_step_is_refused_with_a_message_and_nothing_changes(
    sandbox: Sandbox, client: WsClient
) -> None:
    loop, jog = sandbox.loop, sandbox.gui.jog
    home = _home(sandbox)
    _set(client, jog.step.handle, "500")
    wait_until(
        lambda: _notified(sandbox, client.client_id, "jog step must be in [0.1, 100] mm"),
        what="the refusal",
    )
    wait_until(lambda: jog.step.handle.value == "10", what="the field showing 10 again")
    _set(client, jog.step.handle, "abc")
    wait_until(
        lambda: _notified(sandbox, client.client_id, "'Jog step [mm]': 'abc' is not a number"),
        what="the refusal of a text",
    )
    assert jog.step_mm == STEP_DEFAULT_MM
    assert np.array_equal(loop.snapshot.targets.p_world_ee, home)  # no press, no motion
    _set(client, jog.buttons["y"], "+y")  # the step in force is still 10 mm
    wanted = home + (0.0, 0.010, 0.0)
    wait_until(lambda: np.allclose(loop.snapshot.targets.p_world_ee, wanted), what="10 mm")
    _set(client, jog.step.handle, "2.5")  # a good one is taken
    wait_until(lambda: jog.step_mm == 2.5, what="the 2.5 mm step")
    _set(client, jog.buttons["y"], f"{MINUS}y")
    wanted = wanted - (0.0, 0.0025, 0.0)
    wait_until(lambda: np.allclose(loop.snapshot.targets.p_world_ee, wanted), what="2.5 mm")
    jog.step.write([STEP_DEFAULT_MM])


def test_a_spectator_cannot_jog(space_robot: RobotModel) -> None:
    from fake_planner import fake_factory

    sb = Sandbox(space_robot, port=free_port(), view_only=True, planner_factory=fake_factory)
    sb.start()
    try:
        with WsClient(sb.port) as _driver, WsClient(sb.port) as ws:  # the first one drives
            wait_until(lambda: len(sb.roles.clients) == 2, what="the clients")
            before = sb.loop.snapshot.targets.p_world_ee.copy()
            _set(ws, sb.gui.jog.buttons["x"], "+x")
            wait_until(lambda: sb.gui.notifications, what="the spectator told")
            assert "Only the driver" in sb.gui.notifications[-1][2]
            t = sb.loop.snapshot.t
            wait_until(lambda: sb.loop.snapshot.t > t + 0.1, what="ticks")
            assert np.array_equal(sb.loop.snapshot.targets.p_world_ee, before)
            assert sb.gui.jog.presses == 0
    finally:
        sb.stop()


# ----------------------------------------------------------------------------- browser


@pytest.fixture
def phone_page(sandbox: Sandbox):
    """A Chromium page at 390×844 on the sandbox, with the Jog tab open (its buttons
    shown). The page's first seconds (meshes, software WebGL) are spent here."""
    import playwright.sync_api as playwright_sync

    from space_teleop.app.bench.browser import CHROMIUM, CHROMIUM_ARGS

    with playwright_sync.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": PHONE[0], "height": PHONE[1]})
            page.goto(sandbox.url)
            page.get_by_text("Role: driver").wait_for(timeout=30_000)
            plus_x = page.get_by_role("button", name="+x", exact=True)
            for attempt in range(20):  # a tap while the page still lays out can be lost
                tab = page.get_by_role("tab", name="Jog").bounding_box(timeout=60_000)
                assert tab is not None  # the tab strip is one row inside the screen
                page.mouse.click(tab["x"] + tab["width"] / 2, tab["y"] + tab["height"] / 2)
                try:
                    plus_x.wait_for(timeout=1_000)
                    break
                except playwright_sync.TimeoutError:
                    if attempt == 19:
                        raise
            yield page
        finally:
            browser.close()


PHONE = (390, 844)  # [CSS px] an iPhone 12-14's viewport


def test_browser_jog_buttons_move_the_target_on_a_phone(sandbox: Sandbox, phone_page) -> None:
    """Chromium at 390×844: the Jog tab's buttons lie inside the screen as the tab opens,
    a finger's size, and each tap moves the end-effector target by the step (read
    server-side); the gizmo follows."""
    page, (width, height), loop = phone_page, PHONE, sandbox.loop
    home, presses = _home(sandbox), sandbox.gui.jog.presses
    centres = {}
    for label in ("+x", f"{MINUS}z"):
        box = page.get_by_role("button", name=label, exact=True).bounding_box()
        assert box is not None
        assert box["x"] >= 0 and box["x"] + box["width"] <= width, box
        assert box["y"] >= 0 and box["y"] + box["height"] <= height, box
        assert box["height"] >= 32, f"a button {box['height']} px high is hard to tap"
        centres[label] = (box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)

    def tap(label: str) -> None:
        """A press where the button is, as a finger does, at a person's pace (two
        clicks on one button 20 ms apart were seen to count once)."""
        page.mouse.click(*centres[label])
        time.sleep(0.3)

    tap("+x")
    wanted = home + (0.010, 0.0, 0.0)
    wait_until(lambda: np.allclose(loop.snapshot.targets.p_world_ee, wanted), 10.0, "1 step")
    tap("+x")
    tap(f"{MINUS}z")
    wanted = home + (0.020, 0.0, -0.010)
    wait_until(lambda: np.allclose(loop.snapshot.targets.p_world_ee, wanted), 10.0, "3 steps")
    wait_until(
        lambda: np.allclose(sandbox.gui.scene.ee_gizmo.position, wanted, atol=1e-5),
        5.0,
        "the gizmo following",
    )
    assert sandbox.gui.jog.presses == presses + 3
    page.get_by_text(f"Target ({wanted[0]:.3f}, {wanted[1]:.3f}").first.wait_for(timeout=5_000)


def test_two_buttons_pressed_at_once_both_count():
    """viser runs each button's callback in its thread pool: a +x and a −z press handled
    at once must give both steps (a jog reads the target and moves it uninterrupted)."""
    import threading
    from types import SimpleNamespace

    from space_teleop.app.sandbox.ee_target import EeTarget

    p0 = np.array([1.0, 0.0, 0.5])
    loop = SimpleNamespace(snapshot=SimpleNamespace(targets=SimpleNamespace()))
    loop.snapshot.targets.p_world_ee, loop.snapshot.targets.R_world_ee = p0.copy(), np.eye(3)

    def update_targets(p_world_ee, R_world_ee) -> None:  # an instant loop
        loop.snapshot.targets.p_world_ee, loop.snapshot.targets.R_world_ee = p_world_ee, R_world_ee

    loop.update_targets = update_targets
    jog = JogTab.__new__(JogTab)
    jog.target, jog.frame = EeTarget(loop), SimpleNamespace(value="world")
    jog.step = SimpleNamespace(shown=np.array([10.0]))
    jog._base_position, jog._on_jog, jog.presses = (lambda: np.zeros(3)), None, 0
    shown, first_read = jog.target.shown, threading.Event()

    def slow_shown():
        pose = shown()
        if not first_read.is_set():
            first_read.set()
            time.sleep(0.2)  # the GIL lost between reading the target and moving it
        return pose

    jog.target.shown = slow_shown
    a = threading.Thread(target=jog.jog, args=("+x",))
    a.start()
    assert first_read.wait(5.0)
    b = threading.Thread(target=jog.jog, args=(f"{MINUS}z",))
    b.start()
    a.join(5.0)
    b.join(5.0)
    np.testing.assert_allclose(loop.snapshot.targets.p_world_ee, p0 + [0.010, 0.0, -0.010])
    assert jog.presses == 2

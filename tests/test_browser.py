"""Browser tests: real headless Chromium against a sandbox started by the fixture.

Every check reads the effect server-side (the loop's planner and snapshot), so the page
is only the input device, as it is for a person.
"""

from __future__ import annotations

import contextlib
import io
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import playwright.sync_api as playwright_sync
import pytest

from space_teleop.app.bench.browser import CHROMIUM, CHROMIUM_ARGS
from space_teleop.app.sandbox import Sandbox
from space_teleop.app.sandbox.net import free_port
from space_teleop.planner.model import RobotModel

SCREENSHOT = Path(__file__).resolve().parents[1] / "static" / "screenshot.png"


def wait_for(condition: Callable[[], bool], timeout: float = 10.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what or condition}")


@pytest.fixture(scope="module")
def sandbox(space_robot: RobotModel) -> Iterator[Sandbox]:
    # 250 Hz: these tests check function, not timing (bench loop does), and the browser's
    # software renderer needs the CPU more than the loop does here.
    sb = Sandbox(space_robot, port=free_port(), rate=250.0)
    sb.start()
    yield sb
    sb.stop()


@pytest.fixture(scope="module")
def page(sandbox: Sandbox):
    with playwright_sync.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1100, "height": 700})
        page.goto(sandbox.url)
        assert sandbox.server is not None
        wait_for(lambda: len(sandbox.server.get_clients()) >= 1, 30.0, "the websocket client")
        page.get_by_text("Role: driver").wait_for(timeout=30_000)
        yield page
        browser.close()


def open_tab(page, name: str) -> None:
    page.get_by_role("tab", name=name).click()


def input_by_label(page, label: str):
    """The element a viser label belongs to (``<label for=id>``)."""
    element_id = page.locator("label", has_text=label).first.get_attribute("for")
    return page.locator(f"[id='{element_id}']")


def test_page_connects(sandbox: Sandbox, page) -> None:
    assert sandbox.server is not None and len(sandbox.server.get_clients()) == 1
    page.get_by_text("Connected").first.wait_for(timeout=10_000)
    assert page.get_by_text("all clients may drive").count() >= 1


def test_robot_renders(sandbox: Sandbox, page) -> None:
    from PIL import Image, ImageChops

    open_tab(page, "Control")
    dismiss_notifications(page)  # the "software WebGL" notice
    time.sleep(1.5)  # a few frames of the software renderer
    with_robot = page.screenshot()
    SCREENSHOT.parent.mkdir(exist_ok=True)
    SCREENSHOT.write_bytes(with_robot)
    assert sandbox.gui is not None
    sandbox.gui.scene.urdf_vis.show_visual = False
    try:
        time.sleep(1.5)
        without_robot = page.screenshot()
    finally:
        sandbox.gui.scene.urdf_vis.show_visual = True
    a = Image.open(io.BytesIO(with_robot)).convert("RGB")
    b = Image.open(io.BytesIO(without_robot)).convert("RGB")
    diff = np.asarray(ImageChops.difference(a, b)).max(axis=2)
    robot_pixels = int((diff > 40).sum())
    assert robot_pixels > 5000, f"only {robot_pixels} pixels changed when the robot was hidden"
    # and the canvas is not blank: many distinct colours in the scene
    assert len(np.unique(np.asarray(a).reshape(-1, 3), axis=0)) > 500


@pytest.mark.parametrize(("name", "width", "height"), [("desktop", 1280, 720)])
def test_screenshots_frame_the_robot_in_dark_space(
    sandbox: Sandbox, page, name: str, width: int, height: int
) -> None:
    """A fresh page at each viewport: the robot is framed in the part the panel leaves
    free (many lit pixels there, on a dark sky); the screenshot goes to static/. (The
    phone's: test_phone_layout_shows_the_whole_robot_above_a_compact_panel.)"""
    sandbox.loop.reset()
    other = page.context.browser.new_page(viewport={"width": width, "height": height})
    try:
        other.goto(sandbox.url)
        other.get_by_text("Role: driver").wait_for(timeout=60_000)  # 33 s seen at load 9
        dismiss_notifications(other)
        time.sleep(2.5)  # the framing follows the first camera message; a few frames
        png = other.screenshot()
    finally:
        other.close()
    image = _image(png)
    free = image[:, : int(0.6 * width)]  # the free part: left 60 % of a landscape screen
    luminance = free.mean(axis=2)
    lit = (luminance > 70).mean()
    assert np.median(luminance) < 40, "the sky is not dark"
    assert lit > 0.04, f"only {100 * lit:.1f} % lit pixels: the robot is not in the free part"
    left, right = (luminance[:, :20] > 70).mean(), (luminance[:, -20:] > 70).mean()
    assert max(left, right) < 0.3, "the robot runs off the edge of the free part"
    (SCREENSHOT.parent / f"screenshot-{name}.png").write_bytes(png)


PHONE = (390, 844)  # [CSS px] an iPhone 12-14's viewport
HIDE_NOTIFICATIONS = (
    ".mantine-Notifications-root, .mantine-Notification-root { display: none !important; }"
)
SHEET = '.mantine-Paper-root[style*="position: fixed"][style*="bottom: 0"]'  # viser's sheet


def _settled(page, height: int, timeout: float = 30.0) -> bytes:
    """A screenshot once the view above ``height`` px stopped changing (two shots 0.3 s
    apart differ in < 20 pixels): the renderer has drawn what it was sent."""
    deadline = time.monotonic() + timeout
    previous = _image(page.screenshot())
    while True:
        time.sleep(0.3)
        png = page.screenshot()
        current = _image(png)
        changed = int((np.abs(current - previous).max(axis=2)[:height] > 40).sum())
        if changed < 20:
            return png
        if time.monotonic() > deadline:
            raise AssertionError(f"the view still changes in {changed} pixels")
        previous = current


def _robot_pixels(with_robot: np.ndarray, without: np.ndarray, height: int) -> np.ndarray:
    """Pixels above ``height`` where the view with the robot differs (> 40) from every
    pixel within one of it in the view without: the robot, not the whole view shifted by
    a pixel between the two shots (CI under load: the stars and the obstacle's label
    moved 1 px up, and the label at the right edge counted as robot, box (8, 96, 389,
    383); the robot's outline erodes by at most that pixel)."""
    a = with_robot[:height]
    rows, cols = a.shape[:2]
    b = np.pad(without[:height], ((1, 1), (1, 1), (0, 0)), mode="edge")
    nearest = np.full((rows, cols), np.iinfo(np.int64).max)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            shifted = b[dy : dy + rows, dx : dx + cols]
            nearest = np.minimum(nearest, np.abs(a - shifted).max(axis=2))
    return nearest > 40


def test_phone_layout_shows_the_whole_robot_above_a_compact_panel(
    sandbox: Sandbox, page, tmp_path: Path
) -> None:
    """At 390×844 the panel is a bottom sheet at most 36 % of the height, the full width,
    its tabs on one row; the robot's pixels (what changes when its meshes are hidden)
    lie inside the screen, clear of its edges, and above the sheet. The screenshot is
    static/screenshot-phone.png."""
    from space_teleop.app.sandbox.phone import SHEET_FRACTION
    from space_teleop.app.sandbox.viewport import PHONE_VIEW, fit_camera, phone_window

    width, height = PHONE
    sandbox.loop.reset()
    before = set(sandbox.server.get_clients())
    other = page.context.browser.new_page(viewport={"width": width, "height": height})
    urdf = sandbox.gui.scene.urdf_vis
    try:
        other.goto(sandbox.url)
        other.get_by_text("Role: driver").wait_for(timeout=60_000)
        dismiss_notifications(other)
        new = set(sandbox.server.get_clients()) - before
        assert len(new) == 1
        client_id = new.pop()
        framing, client = sandbox.gui.framing, sandbox.server.get_clients()[client_id]

        def framed() -> bool:  # the browser reports the camera the framing sent
            camera = client.camera
            pose = fit_camera(framing.points, PHONE_VIEW, camera.fov, camera.aspect, phone_window())
            return bool(np.linalg.norm(camera.position - pose["position"]) < 0.01)

        wait_for(framed, 30.0, "the phone's camera framed")

        sheet = other.locator(SHEET).first.bounding_box()
        assert sheet is not None
        assert sheet["height"] <= SHEET_FRACTION * height + 1.0, sheet
        assert sheet["height"] <= 0.37 * height and sheet["width"] >= width - 1.0, sheet
        tabs = other.get_by_role("tablist").first.bounding_box()
        tab = other.get_by_role("tab", name="Control").bounding_box()
        assert tabs is not None and tab is not None
        assert tabs["height"] < 1.5 * tab["height"], "the tabs wrap on more than one row"
        assert other.get_by_role("tab", name="Loop").bounding_box()["y"] == tab["y"]

        top = int(sheet["y"])  # the free band above the sheet
        # Only the robot may differ between the two shots: notifications are hidden in
        # this page, and the loop is paused so that nothing moves meanwhile (in CI a
        # running step moved the obstacle's label, at the screen's right edge, between
        # the shots, and counted it as robot pixels: box (3, 1, 389, 524)).
        other.add_style_tag(content=HIDE_NOTIFICATIONS)
        sandbox.loop.pause()
        with_robot = _settled(other, top)
        urdf.show_visual = False
        without_robot = _settled(other, top)
    finally:
        urdf.show_visual = True
        sandbox.loop.resume()
        other.close()
    # Above the sheet (its text changes meanwhile): a robot running under the sheet
    # would reach the band's bottom edge.
    robot = _robot_pixels(_image(with_robot), _image(without_robot), top)
    (tmp_path / "with.png").write_bytes(with_robot)
    (tmp_path / "without.png").write_bytes(without_robot)
    assert robot.sum() > 3000, f"only {robot.sum()} pixels changed when the robot was hidden"
    # the robot's extent: rows and columns with at least 4 changed pixels (isolated
    # pixels, a star's, differed between two shots of the same sky in CI)
    rows, cols = np.nonzero(robot.sum(axis=1) >= 4)[0], np.nonzero(robot.sum(axis=0) >= 4)[0]
    y0, y1, x0, x1 = rows.min(), rows.max(), cols.min(), cols.max()
    box = (int(x0), int(y0), int(x1), int(y1))
    where = f"({tmp_path})"
    assert x0 >= 3 and x1 <= width - 4 and y0 >= 3, f"the robot {box} touches an edge {where}"
    assert y1 < top - 3, f"the robot {box} runs under the panel (top {top} px) {where}"
    assert x1 - x0 >= 0.5 * width, f"the robot {box} is small on the phone"
    sky = _image(with_robot)[:top].mean(axis=2)
    assert np.median(sky) < 40, "the sky is not dark"
    (SCREENSHOT.parent / "screenshot-phone.png").write_bytes(with_robot)


def test_algorithm_dropdown_switches_the_solver(sandbox: Sandbox, page) -> None:
    open_tab(page, "Control")
    input_by_label(page, "Algorithm").click()
    page.get_by_role("option", name="rns-strict", exact=True).click()
    wait_for(lambda: sandbox.loop.snapshot.settings.solver == "rns-strict", 5.0, "solver switch")
    wait_for(lambda: sandbox.loop.snapshot.result.solver == "rns-strict", 5.0, "new solver runs")
    input_by_label(page, "Algorithm").click()
    page.get_by_role("option", name="hybrid", exact=True).click()
    wait_for(lambda: sandbox.loop.snapshot.settings.solver == "hybrid", 5.0, "switch back")


def test_numeric_target_entry_moves_the_arm(sandbox: Sandbox, page) -> None:
    open_tab(page, "Control")
    snap = sandbox.loop.snapshot
    start_target = snap.targets.p_world_ee.copy()
    start_q = snap.q.copy()
    new_z = round(float(start_target[2]) - 0.08, 4)
    _type_component(page, "Position [m]", 2, f"{new_z}")
    wait_for(
        lambda: abs(sandbox.loop.snapshot.targets.p_world_ee[2] - new_z) < 1e-6,
        5.0,
        "the target from the page",
    )
    time.sleep(1.5)
    snap = sandbox.loop.snapshot
    theta_moved = np.abs(snap.q[7:] - start_q[7:]).max()
    assert theta_moved > 1e-3, "the arm did not move"
    assert abs(snap.targets.p_world_ee[0] - start_target[0]) < 1e-9  # x, y untouched
    assert np.linalg.norm(snap.result.ee_position_error) < 0.08  # heading to the target


def _drag_thumb(page, slider, thumb: int, fraction: float) -> None:
    """Drag thumb ``thumb`` (0 lower, 1 upper) of a viser multi-slider to ``fraction``."""
    slider.scroll_into_view_if_needed()
    track = slider.locator(".multi-slider-track").bounding_box()
    box = slider.locator(".multi-slider-thumb").nth(thumb).bounding_box()
    assert track is not None and box is not None
    # the thumb's left part: at the track's right end the panel's scrollbar covers the rest
    x0, y0 = box["x"] + box["width"] / 4, box["y"] + box["height"] / 2
    page.mouse.move(x0, y0)
    page.mouse.down()
    x1 = track["x"] + fraction * track["width"]
    for k in range(1, 11):
        page.mouse.move(x0 + (x1 - x0) * k / 10, y0)
    page.mouse.up()


def test_joint_limit_slider_changes_the_planner_bound(sandbox: Sandbox, page) -> None:
    open_tab(page, "Limits")
    slider = input_by_label(page, "joint1 [°]")
    urdf_lower = sandbox.robot.lower[0]
    _drag_thumb(page, slider, 0, 0.2)  # lower bound from −170° to about −102°
    wait_for(lambda: sandbox.loop.snapshot.lower[0] > urdf_lower + 0.5, 5.0, "a new lower bound")
    lower_deg = np.rad2deg(sandbox.loop.snapshot.lower[0])
    assert -130.0 < lower_deg < -70.0
    assert sandbox.loop.snapshot.upper[0] == pytest.approx(sandbox.robot.upper[0])


def test_joint_pushed_into_its_buffer_is_listed(sandbox: Sandbox, page) -> None:
    # joint4 sits at about +110° in [−10°, 150°]: bring its upper bound next to it.
    theta4 = np.rad2deg(sandbox.robot.theta(sandbox.loop.snapshot.q)[3])
    lo, hi = np.rad2deg(sandbox.robot.lower[3]), np.rad2deg(sandbox.robot.upper[3])
    fraction = (theta4 + 4.0 - lo) / (hi - lo)
    open_tab(page, "Limits")
    _drag_thumb(page, input_by_label(page, "joint4 [°]"), 1, fraction)
    wait_for(lambda: sandbox.loop.snapshot.upper[3] < sandbox.robot.upper[3] - 0.1, 5.0, "bound")
    wait_for(
        lambda: "joint4 upper" in sandbox.loop.snapshot.result.active_constraints, 5.0, "active"
    )
    open_tab(page, "Constraints")
    page.get_by_text("joint4 upper").first.wait_for(timeout=10_000)
    assert page.get_by_text("Active constraints").count() >= 1


def test_view_only_second_browser_is_a_spectator(sandbox: Sandbox, page) -> None:
    sandbox.roles.view_only = True  # as with --view-only: the first client drives
    try:
        sandbox.gui._refresh_roles()
        open_tab(page, "Control")
        page.get_by_text("you are the only driver").wait_for(timeout=10_000)
        other = page.context.browser.new_page(viewport={"width": 640, "height": 480})
        other.goto(sandbox.url)
        other.get_by_text("Role: spectator").wait_for(timeout=30_000)
        page.get_by_text("2 clients connected").first.wait_for(timeout=10_000)
        before = sandbox.loop.snapshot.settings.solver
        input_by_label(other, "Algorithm").click()
        other.get_by_role("option", name="chiaverini", exact=True).click()
        time.sleep(0.5)
        assert sandbox.loop.snapshot.settings.solver == before  # rejected
        other.get_by_text("Only the driver may change").first.wait_for(timeout=10_000)
        other.close()
        wait_for(lambda: len(sandbox.server.get_clients()) == 1, 10.0, "the spectator to leave")
    finally:
        sandbox.roles.view_only = False
        sandbox.gui._refresh_roles()


# ----------------------------------------------------------------------------- visuals


def _image(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def dismiss_notifications(page, timeout_s: float = 10.0) -> None:
    """Close the notifications shown, one at a time from the first: closing one shifts
    the others, and each may close by itself (auto-close) while we aim at it."""
    close = page.locator(".mantine-Notification-closeButton")
    deadline = time.monotonic() + timeout_s
    while close.count() and time.monotonic() < deadline:
        # gone (or leaving) before the click landed: look again
        with contextlib.suppress(playwright_sync.Error):
            close.first.click(timeout=2_000)


def _project(client, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """(k, 2) pixel coordinates of world ``points`` in ``client``'s view (viser's camera:
    OpenCV convention, +z forward, +y down; ``fov`` vertical)."""
    w, x, y, z = client.camera.wxyz
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    local = (np.asarray(points) - client.camera.position) @ R  # R^T (p − c), row-wise
    f = 0.5 * height / np.tan(0.5 * client.camera.fov)
    return np.column_stack(
        (0.5 * width + f * local[:, 0] / local[:, 2], 0.5 * height + f * local[:, 1] / local[:, 2])
    )


def _amber_pixels(image: np.ndarray, box: tuple[int, int, int, int]) -> int:
    """Pixels of the overlay's amber hue (18–36°, saturated, lit or shaded) in ``box``;
    the bus's gold foil (hue ≈ 43°) does not count."""
    x0, y0, x1, y1 = box
    rgb = image[y0:y1, x0:x1].astype(float) / 255.0
    hi, lo = rgb.max(axis=2), rgb.min(axis=2)
    r, g = rgb[..., 0], rgb[..., 1]
    chroma = np.maximum(hi - lo, 1e-9)
    hue = 60.0 * (g - rgb[..., 2]) / chroma  # valid where red is the largest channel
    amber = (r == hi) & (hi > 0.35) & (chroma / np.maximum(hi, 1e-9) > 0.55)
    return int((amber & (hue > 18.0) & (hue < 36.0)).sum())


def test_background_is_dark_space(sandbox: Sandbox, page) -> None:
    open_tab(page, "Control")
    dismiss_notifications(page)
    time.sleep(1.0)
    image = _image(page.screenshot())
    h, w, _ = image.shape
    sky = image[: h // 6, : w // 3]  # top-left corner: sky only, away from robot and panel
    luminance = sky.mean(axis=2)
    assert np.median(luminance) < 40, f"sky median luminance {np.median(luminance):.0f}"
    assert (luminance > 150).mean() < 0.05  # stars are points, not a light background
    assert (luminance > 120).sum() >= 3, "no star in the top-left sky"
    assert not sandbox.gui.scene.space.grid.visible  # no floor grid by default


def test_link_in_its_buffer_is_tinted_on_screen(sandbox: Sandbox, page, tmp_path: Path) -> None:
    """joint4's upper bound just above its angle: link4 shows amber in its screen region
    (and did not before)."""
    robot, loop = sandbox.robot, sandbox.loop
    open_tab(page, "Control")
    dismiss_notifications(page)
    loop.reset()
    for i in range(robot.n):  # the earlier tests narrowed some ranges
        if robot.joints[i].bounded:
            loop.set_joint_range(i, float(robot.lower[i]), float(robot.upper[i]))
    wait_for(lambda: not loop.snapshot.result.active_constraints, 10.0, "no active constraint")
    time.sleep(1.0)
    client = next(iter(sandbox.server.get_clients().values()))
    size = page.viewport_size
    joints = loop.snapshot.result.p_world_joints
    ends = _project(client, joints[3:5], size["width"], size["height"])  # joint4 → joint5
    x0, y0 = np.floor(ends.min(axis=0) - 40).astype(int).clip(0)
    x1, y1 = np.ceil(ends.max(axis=0) + 40).astype(int)
    box = (int(x0), int(y0), min(int(x1), size["width"]), min(int(y1), size["height"]))
    before = page.screenshot()
    free = _amber_pixels(_image(before), box)

    theta4 = robot.theta(loop.snapshot.q)[3]
    loop.set_joint_range(3, float(robot.lower[3]), float(theta4 + np.deg2rad(3.0)))
    wait_for(
        lambda: "joint4 upper" in loop.snapshot.result.active_constraints, 10.0, "joint4 active"
    )
    wait_for(lambda: sandbox.gui.scene.overlay.links["link4"][0].visible, 5.0, "the tint")
    time.sleep(1.5)  # a few frames of the software renderer
    after = page.screenshot()
    tinted = _amber_pixels(_image(after), box)
    (tmp_path / "free.png").write_bytes(before)
    (tmp_path / "tinted.png").write_bytes(after)
    loop.set_joint_range(3, float(robot.lower[3]), float(robot.upper[3]))
    # (the end effector's orange accent may show in the box: a few pixels before)
    assert free < tinted / 5, f"{free} amber pixels around link4 while free ({tmp_path})"
    assert tinted > 400, f"only {tinted} amber pixels around link4, box {box} ({tmp_path})"


def test_why_line_names_the_constraint_holding_the_arm(sandbox: Sandbox, page) -> None:
    """Every joint's range narrowed to ±0.5° around its angle, the target 0.25 m away: the
    Control tab says which constraint holds the arm."""
    robot, loop = sandbox.robot, sandbox.loop
    open_tab(page, "Control")
    loop.reset()
    time.sleep(0.5)
    theta = robot.theta(loop.snapshot.q)
    try:
        for i in range(robot.n):
            if robot.joints[i].bounded:
                lo = max(float(robot.lower[i]), theta[i] - np.deg2rad(0.5))
                hi = min(float(robot.upper[i]), theta[i] + np.deg2rad(0.5))
                loop.set_joint_range(i, lo, hi)
        target = loop.snapshot.targets.p_world_ee + np.array([0.0, 0.0, -0.25])
        loop.update_targets(p_world_ee=target)
        line = page.locator("p", has_text="Why not at the target:").first
        line.wait_for(timeout=15_000)
        seen: list[str] = []
        wait_for(
            lambda: "limited by" in (seen.append(line.inner_text()) or seen[-1]),
            15.0,
            "a 'limited by' reason",
        )
        text = seen[-1]
        assert "narrowed" in text, text
        assert sandbox.gui.publisher.why is not None
    finally:
        loop.reset()
        for i in range(robot.n):
            if robot.joints[i].bounded:
                loop.set_joint_range(i, float(robot.lower[i]), float(robot.upper[i]))


def _number_field(page, label: str):
    """The text input of the numeric field labelled ``label`` (viser's text input has no
    id for its ``<label for>``: the input in the label's row)."""
    label_element = page.locator("label", has_text=label).first
    row = label_element.locator("xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]")
    return row.locator("input").first


def _numbers(field) -> list[float]:
    """The numbers a numeric field shows ("0.8, 0.17, 0.66")."""
    return [float(v) for v in field.input_value().split(",")]


def _type(field, text: str) -> None:
    """Type ``text`` into a field and leave it, as a person does (Enter, Tab)."""
    field.fill(text)
    field.press("Enter")
    field.press("Tab")


def _type_component(page, label: str, index: int, value: str):
    """Retype component ``index`` of the numeric field ``label`` (the others as shown);
    the field."""
    field = _number_field(page, label)
    parts = [v.strip() for v in field.input_value().split(",")]
    parts[index] = value
    _type(field, ", ".join(parts))
    return field


def test_limits_typed_exactly_restored_and_reset(sandbox: Sandbox, page) -> None:
    """Typing 115° gives 115° (the slider's drag gave 102°); the slider's label shows the
    angle; "Restore URDF range" and Reset bring the URDF range back."""
    robot, loop = sandbox.robot, sandbox.loop
    open_tab(page, "Limits")
    _type_component(page, "joint1 lower, upper", 1, "115")
    wait_for(lambda: abs(np.rad2deg(loop.snapshot.upper[0]) - 115.0) < 1e-6, 5.0, "upper = 115°")
    theta1 = np.rad2deg(robot.theta(loop.snapshot.q)[0])
    page.locator("label", has_text="joint1 [°] · now").first.wait_for(timeout=5_000)
    shown = page.locator("label", has_text="joint1 [°] · now").first.inner_text()
    assert abs(float(shown.split("now")[1]) - theta1) < 1.0, shown
    page.get_by_role("button", name="Restore URDF range").first.click()
    wait_for(lambda: loop.snapshot.upper[0] == robot.upper[0], 5.0, "joint1's URDF range")

    loop.set_joint_range(3, float(robot.lower[3]), float(robot.upper[3]) - 0.5)
    wait_for(lambda: loop.snapshot.upper[3] < robot.upper[3] - 0.4, 5.0, "joint4 narrowed")
    open_tab(page, "Control")
    page.get_by_role("button", name="Reset").click()
    wait_for(lambda: loop.snapshot.upper[3] == robot.upper[3], 5.0, "Reset restores joint4")


def test_malformed_limit_is_refused_with_a_message(sandbox: Sandbox, page) -> None:
    """An upper bound beyond the URDF's is refused by name; the field shows the bound."""
    robot, loop = sandbox.robot, sandbox.loop
    open_tab(page, "Limits")
    field = _type_component(page, "joint2 lower, upper", 1, "500")
    page.get_by_text("outside the URDF limits").first.wait_for(timeout=10_000)
    assert loop.snapshot.upper[1] == robot.upper[1]
    hi = np.rad2deg(robot.upper[1])
    wait_for(lambda: abs(_numbers(field)[1] - hi) < 0.01, 5.0, "the field reverted")


def test_far_target_is_refused_with_a_message(sandbox: Sandbox, page) -> None:
    """A 1000 m target typed in the panel is refused by name (the README's limit)."""
    loop = sandbox.loop
    open_tab(page, "Control")
    before = loop.snapshot.targets.p_world_ee.copy()
    field = _type_component(page, "Position [m]", 0, "1000")
    page.get_by_text("targets farther than 10 m are refused").first.wait_for(timeout=10_000)
    time.sleep(0.3)
    assert np.array_equal(loop.snapshot.targets.p_world_ee, before)
    wait_for(lambda: abs(_numbers(field)[0] - before[0]) < 1e-3, 5.0, "reverted")


def test_malformed_number_is_refused_with_a_message(sandbox: Sandbox, page) -> None:
    """ "abc" typed in the end-effector target: a notification says it is not a number,
    the field shows the target again and the loop's target is unchanged (viser's number
    inputs emptied the field and told nobody)."""
    loop = sandbox.loop
    open_tab(page, "Control")
    dismiss_notifications(page)
    field = _number_field(page, "Position [m]")
    wait_for(lambda: len(field.input_value().split(",")) == 3, 5.0, "the target shown")
    shown = field.input_value()
    before = loop.snapshot.targets.p_world_ee.copy()
    _type(field, "abc")
    message = page.get_by_text("'Position [m]': 'abc' is not a number").first
    message.wait_for(timeout=10_000)
    wait_for(lambda: field.input_value() == shown, 5.0, f"the field to show {shown!r} again")
    assert np.allclose(_numbers(field), before, atol=1e-4)
    assert np.array_equal(loop.snapshot.targets.p_world_ee, before)
    # an unfinished text is refused too, once left alone, with what it lacks
    _type(field, "0.5, 0.1")
    page.get_by_text("'Position [m]' needs 3 numbers, got 2").first.wait_for(timeout=10_000)
    wait_for(lambda: field.input_value() == shown, 5.0, "the field shown again")
    assert np.array_equal(loop.snapshot.targets.p_world_ee, before)


def test_teaching_tab_renders_the_running_law_as_maths(sandbox: Sandbox, page) -> None:
    """The law is an image (mathtext), swapped when the solver changes; symbols defined."""
    teaching = sandbox.gui.teaching
    open_tab(page, "Teaching")
    page.get_by_text("Running law: hybrid").first.wait_for(timeout=10_000)
    page.get_by_text("reaction null space").first.wait_for(timeout=5_000)
    widths = (
        "Array.from(document.images).map(i => [i.naturalWidth, i.getBoundingClientRect().width])"
    )
    wait_for(
        lambda: sum(n > 250 and w > 200 for n, w in page.evaluate(widths)) >= 2,
        10.0,
        "the law and DOF images, shown at least 200 px wide",
    )
    hybrid = teaching.law.image.copy()
    sandbox.loop.set_solver("rns-strict")
    try:
        page.get_by_text("Running law: rns-strict").first.wait_for(timeout=10_000)
        assert teaching.law.image.shape != hybrid.shape or not np.array_equal(
            teaching.law.image, hybrid
        )
        assert page.locator("strong", has_text="rns-strict").count() >= 1  # highlighted
    finally:
        sandbox.loop.set_solver("hybrid")


def test_clearance_pair_is_drawn_with_its_distance(sandbox: Sandbox, page) -> None:
    """The obstacle 15 cm above the end effector: the pair in its buffer is a line between
    coal's nearest points, labelled with their distance."""
    loop, overlay = sandbox.loop, sandbox.gui.scene.overlay
    loop.reset()
    wait_for(lambda: loop.snapshot.result is not None, 5.0, "a step")
    ee = loop.snapshot.result.p_world_ee
    radius = float(loop.snapshot.targets.obstacle_radius)
    try:
        loop.update_targets(obstacle_center=ee + np.array([0.0, 0.0, radius + 0.15]))
        wait_for(lambda: overlay.shown_pair is not None, 10.0, "a clearance pair drawn")
        name, distance = overlay.shown_pair
        settings = loop.snapshot.settings
        assert name.endswith("obstacle clearance")
        assert 0.0 < distance < settings.clearance_min + settings.clearance_buffer
        assert overlay.line.visible and overlay.label.visible
        assert overlay.label.text.endswith(" mm") and "–obstacle" in overlay.label.text
        a, b = np.asarray(overlay.line.points)[0]
        assert np.linalg.norm(a - b) == pytest.approx(distance, abs=0.02)  # moving arm
    finally:
        loop.reset()
    wait_for(lambda: overlay.shown_pair is None, 10.0, "the pair gone after the reset")

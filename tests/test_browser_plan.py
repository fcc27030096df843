"""Plan reach in headless Chromium against ``space-teleop serve`` (its own process group).

Target 47 of ``sample_targets(default robot, 100, seed=0)``: with the loop paused at
home, the target (rounded as the field shows it) is typed; at 250 Hz the law alone
would stop 6.7 mm short of it, a reconfigured reach (``search_reach``: candidate 3,
2.3 s of reconfiguration) ends 1.0 mm from it, checked headless. Everything is read
from the page, as a person would.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator

import numpy as np
import playwright.sync_api as playwright_sync
import pytest
from serve_process import serve_process

from space_teleop.app.bench.browser import CHROMIUM, CHROMIUM_ARGS

# Target 47 of sample_targets(default robot, 100, seed=0), as the field shows it (4
# decimals): the point the premise below was checked on, whatever the sampler does later.
GOAL = np.array([2.9414, 0.3606, 0.7506])
EE_ERROR = re.compile(r"ee error ([0-9.]+) mm")


@pytest.fixture(scope="module")
def served() -> Iterator[str]:
    with serve_process(["--rate", "250"], 60.0, 30.0) as url:
        yield url


def ee_error_mm(page) -> float:
    """The end-effector error of the Control tab's status line [mm]."""
    text = page.get_by_text(EE_ERROR).first.inner_text()
    match = EE_ERROR.search(text)
    assert match is not None, text
    return float(match.group(1))


def type_target(page, goal: np.ndarray):
    """Type the end-effector target into the Control tab's field ("x, y, z"); the field."""
    label = page.locator("label", has_text="Position [m]").first
    row = label.locator("xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]")
    field = row.locator("input").first
    field.fill(", ".join(f"{v:.4f}" for v in goal))
    field.press("Enter")
    field.press("Tab")
    return field


def test_plan_reach_reconfigures_then_reaches(served: str) -> None:
    goal = GOAL
    with playwright_sync.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 800, "height": 700})
            page.goto(served)
            page.get_by_text("Role: driver").wait_for(timeout=30_000)
            t0 = time.monotonic()
            page.get_by_role("button", name="Pause").click()  # the whole target at once
            page.get_by_text("⏸ paused").first.wait_for(timeout=10_000)
            print(f"paused {time.monotonic() - t0:.1f} s", flush=True)
            field = type_target(page, goal)
            print(f"typed {time.monotonic() - t0:.1f} s", flush=True)
            time.sleep(1.0)  # the typed target reaches the (paused) loop
            page.get_by_role("button", name="Plan reach").click()
            page.get_by_text("plan found: reconfigure").first.wait_for(timeout=20_000)
            print(f"plan found {time.monotonic() - t0:.1f} s", flush=True)
            found = page.get_by_text("plan found: reconfigure").first.inner_text()
            alone = re.search(r"law alone ([0-9.]+) mm", found)
            assert alone is not None and float(alone.group(1)) > 5.0, found
            page.get_by_text("reconfiguring inside the reaction null space").first.wait_for(
                timeout=5_000
            )
            page.get_by_text("posture task active").first.wait_for(timeout=2_000)
            print(f"reconfiguring {time.monotonic() - t0:.1f} s", flush=True)
            page.get_by_text("planned path: reaching").first.wait_for(timeout=10_000)
            print(f"reaching {time.monotonic() - t0:.1f} s", flush=True)
            # While reaching, the target runs along a line from the end effector: the
            # error that counts is the one once the target is the goal again (plan done).
            page.get_by_text("plan done").first.wait_for(timeout=15_000)
            print(f"plan done {time.monotonic() - t0:.1f} s", flush=True)
            shown = [float(v) for v in field.input_value().split(",")]
            # the target is the goal (the field is rewritten when it moves by > 1 mm)
            np.testing.assert_allclose(shown, goal, atol=1.1e-3)
            error = ee_error_mm(page)
            assert error < 5.0, f"ee error {error} mm after the planned reach"
            page.get_by_role("tab", name="Teaching").click()
            page.get_by_text("Posture task: off").first.wait_for(timeout=5_000)
        finally:
            browser.close()


def test_escape_stalls_plans_by_itself(served: str) -> None:
    """With *Escape stalls* on, the goal typed (paused, so that it arrives whole) and the
    loop resumed: the law stops 6.7 mm short (checked headless in tests/test_escape.py),
    the escape notices the stall and runs a planned reach by itself, ending within 5 mm."""
    goal = GOAL
    with playwright_sync.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 800, "height": 700})
            page.goto(served)
            page.get_by_text("Role: driver").wait_for(timeout=30_000)
            page.get_by_role("button", name="Reset").click()  # home, whatever ran before
            time.sleep(1.0)
            page.get_by_label("Escape stalls").check()
            page.get_by_text("Escape stalls: watching for stalls").first.wait_for(timeout=10_000)
            page.get_by_role("button", name="Pause").click()  # the whole target at once
            page.get_by_text("⏸ paused").first.wait_for(timeout=10_000)
            type_target(page, goal)
            time.sleep(1.0)  # the typed target reaches the (paused) loop
            page.get_by_role("button", name="Resume").click()  # the law alone, from home
            t0 = time.monotonic()
            page.get_by_text("planning a reconfiguration").first.wait_for(timeout=40_000)
            print(f"stall noticed {time.monotonic() - t0:.1f} s", flush=True)
            page.get_by_text("plan found: reconfigure").first.wait_for(timeout=20_000)
            page.get_by_text("planned path: reaching").first.wait_for(timeout=15_000)
            page.get_by_text("plan done").first.wait_for(timeout=20_000)
            print(f"plan done {time.monotonic() - t0:.1f} s", flush=True)
            error = ee_error_mm(page)
            assert error < 5.0, f"ee error {error} mm after the escape"
        finally:
            browser.close()

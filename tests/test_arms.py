"""Real arms through the application: ``--arm panda`` in simulate and serve, scenarios
fitted to any robot, robot-specific scenarios refused on the wrong robot (exit 2).

These tests use the stock example-robot-data descriptions (the ``test`` extra installs
the package; without it they fail, they are not skipped).
"""

from __future__ import annotations

import json
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from serve_process import serve_process
from test_simulate import midpoint_differences

from space_teleop.app.cli import main
from space_teleop.app.headless.trace import read_csv
from space_teleop.app.sandbox.net import free_port
from space_teleop.app.scenarios import (
    BUILTIN,
    ScenarioError,
    check_robot,
    fit_to_robot,
    load_scenario,
)
from space_teleop.app.scenarios.fit import (
    SINGULAR_RATIO_TOL,
    near_body_theta,
    robot_key,
    singular_path_file,
    singular_path_for,
)
from space_teleop.planner import default_robot
from space_teleop.planner.planner import Planner
from space_teleop.planner.robots import mount_arm
from space_teleop.planner.singularity import measures
from space_teleop.planner.tables import arm_reach
from space_teleop.planner.types import PlannerSettings


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """Robots the CLI mounts go to a private cache (not the user's); child processes
    (serve, the loop process) keep this session's compiled kernels."""
    from numba.core import config

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(config.CACHE_DIR))
    cache = tmp_path_factory.getbasetemp() / "arms-cache"
    monkeypatch.setenv("SPACE_TELEOP_CACHE", str(cache))


@pytest.fixture(scope="module")
def xarm7():
    return mount_arm("xarm7")  # joints named joint1 … joint7, like the default robot's


# --- scenarios fitted to a robot ------------------------------------------------------


def test_builtins_fit_the_panda(panda_on_bus, space_robot):
    """Every built-in runs on the Panda: lengths scaled by its reach, the base angle by its
    base coupling, ranges around its home, the start near its body, its own singular path;
    on the default robot nothing changes (scale exactly 1, its own variant)."""
    scale = arm_reach(panda_on_bus) / 3.1
    assert 0.3 < scale < 0.4  # the Panda's 1.09 m against the default robot's 3.1 m
    for name in BUILTIN:
        scenario = load_scenario(name)
        check_robot(scenario, panda_on_bus)
        fitted, same = fit_to_robot(scenario, panda_on_bus), fit_to_robot(scenario, space_robot)
        if fitted is not scenario:  # nothing to fit (singularity): the scenario itself
            assert fitted.robot == "panda" and same.robot == "space_robot"
        assert same.segments is scenario.segments  # the default robot's: unchanged
        for seg, original in zip(fitted.segments, scenario.segments, strict=True):
            if seg.kind == "line":
                np.testing.assert_allclose(seg.params["to"], scale * original.params["to"])
            if seg.kind == "base_rotation":
                coupling = measures(panda_on_bus, panda_on_bus.q_home_theta).sigma_J_b[0]
                assert seg.params["angle"] == pytest.approx(
                    original.params["angle"] * coupling / 0.30628115778975473, rel=1e-12
                )
    limits = load_scenario("joint-limits")
    ranges = fit_to_robot(limits, panda_on_bus).joint_ranges
    assert {c.joint for c in ranges} == set(panda_on_bus.joint_names)
    home = dict(zip(panda_on_bus.joint_names, panda_on_bus.q_home_theta, strict=True))
    for c in ranges:
        if c.range_rad is not None:
            lo, hi = c.range_rad
            assert lo <= home[c.joint] <= hi and hi - lo <= np.radians(50) + 1e-12
    assert fit_to_robot(limits, space_robot).joint_ranges == limits.variants["space_robot"][1]


def test_near_body_start_is_inside_the_clearance_buffer(panda_on_bus):
    theta = near_body_theta(panda_on_bus)
    assert np.all((theta >= panda_on_bus.lower) & (theta <= panda_on_bus.upper))
    assert np.count_nonzero(theta != panda_on_bus.q_home_theta) == 1  # one joint turned
    planner = Planner(panda_on_bus)
    targets = planner.default_targets(panda_on_bus.configuration(theta))
    targets.obstacle_center = np.array([1e3, 0.0, 0.0])
    planner.measure(panda_on_bus.configuration(theta), targets)
    body = planner.pairs.pair_joints[:, 1] == 1
    s = PlannerSettings()
    nearest = planner.arrays["distance"][body].min()
    assert s.clearance_min < nearest < s.clearance_min + s.clearance_buffer


def test_committed_singular_path_belongs_to_its_robot(panda_on_bus, space_robot, tmp_path):
    path = singular_path_for(panda_on_bus)
    m = measures(panda_on_bus, path.theta_singular)
    assert m.sigma_J_gP[2] / m.sigma_J_g[-1] < SINGULAR_RATIO_TOL
    assert m.sigma_J_b[-1] > 0.5 * measures(panda_on_bus, panda_on_bus.q_home_theta).sigma_J_b[-1]
    assert singular_path_file(panda_on_bus).name == "panda.json"
    with pytest.raises(ScenarioError, match="is for joints"):  # the default robot's file
        singular_path_for(panda_on_bus, singular_path_file(space_robot))
    # the same arm on a lighter bus: the configuration is no longer singular there
    light = mount_arm("panda", bus_mass=40.0, out_dir=tmp_path)
    with pytest.raises(ScenarioError, match="is not singular on this robot"):
        singular_path_for(light)


def _scenario_file(tmp_path: Path, **fields) -> Path:
    raw = {
        "name": "named",
        "duration": 0.2,
        "segments": [{"t": [0.0, 0.2], "kind": "hold"}],
        **fields,
    }
    path = tmp_path / "named.json"
    path.write_text(json.dumps(raw))
    return path


def test_robot_specific_scenario_on_the_wrong_robot_is_exit_status_2(tmp_path, capsys, xarm7):
    """A scenario written for the default robot (named ranges) on the xArm7, whose joints
    have the same names: refused by robot, not accepted by name; the singularity scenario
    on an arm without a committed path: refused, with the command that makes one."""
    assert xarm7.joint_names == default_robot().joint_names and robot_key(xarm7) == "xarm7"
    scenario = _scenario_file(
        tmp_path,
        robot="space_robot",
        joint_ranges=[{"t": 0.0, "joint": "joint4", "range_deg": [-10, 125]}],
    )
    out = tmp_path / "out"
    argv = ["simulate", "--scenario", str(scenario), "--out", str(out), "--no-plots"]
    assert main([*argv, "--arm", "xarm7", "--no-recording"]) == 2
    err = capsys.readouterr().err
    assert "is written for robot 'space_robot', not 'xarm7'" in err and "Traceback" not in err
    assert not out.exists()
    argv = ["simulate", "--scenario", "singularity", "--out", str(out), "--no-plots"]
    assert main([*argv, "--arm", "ur5", "--no-recording"]) == 2
    err = capsys.readouterr().err
    assert "robot 'ur5' has no committed algorithmic-singularity path" in err
    assert "space-teleop find-singularity" in err


# --- the Panda through simulate and serve ---------------------------------------------


def test_simulate_arm_panda_conserves_momentum_in_its_trace(tmp_path, panda_on_bus):
    """``simulate --arm panda``: the trace alone gives back the momentum to < 1e-6."""
    out = tmp_path / "run"
    argv = ["simulate", "--arm", "panda", "--scenario", "circle", "--duration", "1.5"]
    assert main([*argv, "--out", str(out), "--no-plots", "--no-recording"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["joint_limit_violations"]["count"] == 0
    cols, rows = read_csv(out / "trace.csv")
    assert [c[2:] for c in cols if c.startswith("q_")] == panda_on_bus.joint_names
    assert midpoint_differences(panda_on_bus, cols, rows).max() < 1e-6


def test_serve_arm_panda(tmp_path):
    """``space-teleop serve --arm panda`` starts (a real process, its own group), serves
    the page on 127.0.0.1 and stops on SIGINT."""
    # the loop process stops first: 60 s to stop on a loaded CI
    with (
        serve_process(["--arm", "panda", "--rate", "250"], 120.0, 60.0) as url,
        urllib.request.urlopen(f"{url}/", timeout=10) as response,
    ):
        assert response.status == 200 and b"<html" in response.read().lower()


def _changed_pixels(png_a: bytes, png_b: bytes, threshold: int = 40) -> int:
    """Pixels of two screenshots whose largest channel difference exceeds ``threshold``."""
    import io

    from PIL import Image, ImageChops

    a = Image.open(io.BytesIO(png_a)).convert("RGB")
    b = Image.open(io.BytesIO(png_b)).convert("RGB")
    return int((np.asarray(ImageChops.difference(a, b)).max(axis=2) > threshold).sum())


def test_browser_renders_the_panda(panda_on_bus):
    """The sandbox with the mounted Panda in headless Chromium: hiding the arm's own meshes
    (not the bus's) changes thousands of pixels: the Panda is drawn. The view is README's
    Panda screenshot."""
    import playwright.sync_api as playwright_sync
    from test_browser import SCREENSHOT, dismiss_notifications, open_tab, wait_for

    from space_teleop.app.bench.browser import CHROMIUM, CHROMIUM_ARGS
    from space_teleop.app.sandbox import Sandbox

    with Sandbox(panda_on_bus, port=free_port(), rate=250.0) as sandbox:
        assert sandbox.url.startswith("http://127.0.0.1:")
        with playwright_sync.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": 1100, "height": 700})
                # a view of the arm (the sandbox's default camera frames the 3 m default arm)
                view = "initialCameraPosition=2.3,-1.5,0.5&initialCameraLookAt=1.05,0,-0.15"
                page.goto(f"{sandbox.url}?{view}&initialCameraUp=0,0,1")
                assert sandbox.server is not None
                wait_for(lambda: len(sandbox.server.get_clients()) >= 1, 30.0, "a client")
                page.get_by_text("Role: driver").wait_for(timeout=30_000)
                open_tab(page, "Control")
                dismiss_notifications(page)
                assert sandbox.gui is not None
                # viser's ViserUrdf keeps its mesh handles in _meshes (a private name of
                # the pinned minor); the arm's are below its links, named panda_*.
                arm = [m for m in sandbox.gui.scene.urdf_vis._meshes if "/panda_" in m.name]
                assert len(arm) >= 10
                # The arm's meshes (~300 k vertices) reach the renderer in seconds, more on
                # a loaded machine: show, shoot, hide, shoot until the two differ (60 s).
                deadline, changed = time.monotonic() + 60.0, 0
                while changed <= 3000 and time.monotonic() < deadline:
                    for mesh in arm:
                        mesh.visible = True
                    time.sleep(2.0)
                    with_robot = page.screenshot()
                    for mesh in arm:
                        mesh.visible = False
                    time.sleep(1.5)
                    changed = _changed_pixels(with_robot, page.screenshot())
            finally:
                browser.close()
    (SCREENSHOT.parent / "screenshot-panda.png").write_bytes(with_robot)
    assert changed > 3000, f"only {changed} pixels changed when the Panda arm was hidden"

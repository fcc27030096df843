"""Bad input from a user, a browser, a file or the command line (issue 6).

Every case: no crash, no NaN in the state, a clear message naming the problem, and the
last valid setting kept. Loop-level cases run the loop synchronously; browser-level
cases send viser's own websocket messages to a real sandbox (no browser needed).
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import subprocess
import sys

import numpy as np
import pytest
from fake_planner import FakePlanner, fake_factory, in_process_sandbox
from serve_process import ctrl_c_default
from viser import _messages
from ws_client import WsClient, wait_until

from space_teleop.app.errors import AppError
from space_teleop.app.loop import SETTING_RANGES, ControlLoop
from space_teleop.app.sandbox import Sandbox
from space_teleop.app.scenarios import ScenarioError, load_scenario
from space_teleop.planner.errors import (
    InvalidJointRange,
    InvalidSetting,
    InvalidTarget,
    UnknownSolver,
)
from space_teleop.planner.model import RobotModel
from space_teleop.planner.planner import SOLVER_NAMES
from space_teleop.planner.types import PlannerSettings


@pytest.fixture
def loop(space_robot: RobotModel) -> ControlLoop:
    return ControlLoop(space_robot, planner_factory=fake_factory)


@pytest.fixture
def real_loop(space_robot: RobotModel) -> ControlLoop:
    return ControlLoop(space_robot, teaching_every=10**9)


def _finite(loop: ControlLoop) -> bool:
    snap = loop.snapshot
    return bool(np.all(np.isfinite(snap.q)) and np.all(np.isfinite(snap.dtheta)))


# ----------------------------------------------------------------------------- targets

ROT_BAD = {"nan": np.full((3, 3), np.nan), "scaled": 2.0 * np.eye(3), "mirror": -np.eye(3)}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("p_world_ee", [np.nan, 0.0, 0.0], "p_world_ee.*NaN or inf"),
        ("p_world_ee", [np.inf, 0.0, 0.0], "p_world_ee.*NaN or inf"),
        ("p_world_ee", [0.0, 0.0], "p_world_ee.*shape"),
        ("p_world_ee", "far", "p_world_ee.*numbers"),
        ("R_world_ee", ROT_BAD["nan"], "R_world_ee.*NaN or inf"),
        ("R_world_ee", ROT_BAD["scaled"], "R_world_ee.*not a rotation"),
        ("R_world_base", ROT_BAD["mirror"], "R_world_base.*not a rotation"),
        ("R_world_base", np.zeros((3, 3)), "R_world_base.*not a rotation"),
        ("obstacle_center", [0.0, -np.inf, 0.0], "obstacle_center.*NaN or inf"),
        ("obstacle_radius", -1.0, "obstacle radius"),
        ("obstacle_radius", np.nan, "obstacle radius"),
    ],
)
def test_bad_target_is_refused_and_the_last_valid_one_kept(loop, field, value, message):
    loop.run_steps(2)
    before = loop.snapshot.targets.copy()
    with pytest.raises(InvalidTarget, match=message):
        loop.update_targets(**{field: value})
    bad = dataclasses.replace(before.copy(), **{field: value})
    with pytest.raises(InvalidTarget):
        loop.set_targets(bad)
    loop.run_steps(5)
    after = loop.snapshot.targets
    for name in ("p_world_ee", "R_world_ee", "R_world_base", "obstacle_center"):
        assert np.array_equal(getattr(after, name), getattr(before, name))
    assert after.obstacle_radius == before.obstacle_radius
    assert _finite(loop)


def test_target_1km_away_is_refused_and_a_far_reachable_one_is_held(real_loop):
    robot = real_loop.robot
    before = real_loop.snapshot.targets.p_world_ee.copy()
    with pytest.raises(InvalidTarget, match="p_world_ee.*1000 m from the origin"):
        real_loop.update_targets(p_world_ee=[1000.0, 0.0, 0.0])
    real_loop.run_steps(2)
    assert np.array_equal(real_loop.snapshot.targets.p_world_ee, before)
    real_loop.update_targets(p_world_ee=[60.0, 0.0, 0.0])  # accepted, far out of reach
    for _ in range(10):
        snap = real_loop.run_steps(20)
        assert _finite(real_loop)
        assert np.all(np.abs(snap.dtheta) <= robot.velocity_limit * (1 + 1e-9))
    assert snap.result.ee_out_of_reach and snap.error is None


# ----------------------------------------------------------------------------- joint ranges


def test_reversed_and_non_finite_ranges_are_refused(loop):
    lower, upper = loop.snapshot.lower.copy(), loop.snapshot.upper.copy()
    with pytest.raises(InvalidJointRange, match="joint2: lower 0.5000 > upper 0.1000"):
        loop.set_joint_range(1, 0.5, 0.1)
    with pytest.raises(InvalidJointRange, match="finite"):
        loop.set_joint_range(1, -np.inf, 0.1)
    with pytest.raises(InvalidJointRange, match="finite"):
        loop.set_joint_range(1, np.nan, np.nan)
    with pytest.raises(InvalidJointRange, match="out of range"):
        loop.set_joint_range(99, 0.0, 0.1)
    with pytest.raises(InvalidJointRange, match="two numbers"):
        loop.set_joint_range(1, "low", 0.1)
    loop.run_steps(3)
    assert np.array_equal(loop.snapshot.lower, lower)
    assert np.array_equal(loop.snapshot.upper, upper)


def test_zero_width_range_locks_the_joint(real_loop):
    robot = real_loop.robot
    theta = robot.theta(real_loop.q)
    real_loop.set_joint_range(3, theta[3], theta[3])
    real_loop.update_targets(p_world_ee=real_loop.snapshot.targets.p_world_ee + [0.0, 0.1, 0.05])
    for _ in range(10):
        real_loop.run_steps(20)
        assert _finite(real_loop)
        assert abs(robot.theta(real_loop.q)[3] - theta[3]) < 1e-9
    assert real_loop.snapshot.lower[3] == real_loop.snapshot.upper[3] == theta[3]


def test_range_excluding_the_current_angle_brings_the_joint_back(real_loop):
    robot = real_loop.robot
    theta = robot.theta(real_loop.q)
    lo, hi = theta[1] + 0.05, theta[1] + 0.3  # the joint is 0.05 rad below the range
    real_loop.set_joint_range(1, lo, hi)
    distance = lo - theta[1]
    for _ in range(30):
        snap = real_loop.run_steps(10)
        assert _finite(real_loop)
        now = lo - robot.theta(snap.q)[1]
        assert now <= distance + 1e-12  # never further out
        distance = now
    assert distance < 0.05 - 0.03  # and it is on its way back (≤ half speed)
    assert snap.error is None


# ----------------------------------------------------------------------------- settings


def test_every_numeric_setting_has_a_range() -> None:
    numeric = {
        f.name
        for f in dataclasses.fields(PlannerSettings)
        if f.type in ("float", float) and f.name != "solver"
    }
    assert numeric == set(SETTING_RANGES)
    defaults = PlannerSettings()
    for name, (lo, hi, lo_ok) in SETTING_RANGES.items():
        value = getattr(defaults, name)
        assert (value >= lo if lo_ok else value > lo) and value <= hi, name


def _bad_values(name: str) -> list[float]:
    lo, hi, lo_ok = SETTING_RANGES[name]
    bad = [-1.0, math.nan, math.inf, -math.inf, hi * 10.0 + 1.0]
    return bad if lo_ok else [*bad, lo]


@pytest.mark.parametrize("name", sorted(SETTING_RANGES))
def test_bad_setting_is_refused_naming_the_field_and_kept(loop, name):
    loop.run_steps(1)
    before = getattr(loop.planner.settings, name)
    for value in _bad_values(name):
        with pytest.raises(InvalidSetting, match=f"setting '{name}' must be in"):
            loop.update_settings(**{name: value})
    with pytest.raises(InvalidSetting, match=f"setting '{name}' needs a number"):
        loop.update_settings(**{name: "fast"})
    loop.run_steps(2)
    assert getattr(loop.planner.settings, name) == before
    lo, hi, _ = SETTING_RANGES[name]
    loop.update_settings(**{name: hi})  # the edges are valid
    loop.run_steps(1)
    assert getattr(loop.planner.settings, name) == hi
    assert _finite(loop)


def test_a_rejected_settings_call_applies_nothing(loop):
    with pytest.raises(InvalidSetting, match="attitude_gain"):
        loop.update_settings(ee_gain=0.5, attitude_gain=-2.0)
    with pytest.raises(InvalidSetting, match="hard_stage.*true or false"):
        loop.update_settings(hard_stage="off")
    loop.run_steps(1)
    assert loop.planner.settings.ee_gain == PlannerSettings().ee_gain
    assert loop.planner.settings.hard_stage is True


@pytest.mark.parametrize("rate", [0.0, -1.0, math.nan, math.inf, 1e5])
def test_bad_loop_rate_is_refused(space_robot, rate):
    with pytest.raises(AppError, match="loop rate must be in"):
        ControlLoop(space_robot, rate=rate, planner_factory=fake_factory)


@pytest.mark.parametrize("rate", [0.0, -5.0, 1000.0])
def test_bad_publish_rate_is_refused(space_robot, rate):
    with pytest.raises(AppError, match="publish rate"):
        Sandbox(space_robot, port=0, publish_rate=rate, planner_factory=fake_factory)


def test_single_step_count_is_bounded(loop):
    with pytest.raises(AppError, match="single_step"):
        loop.single_step(10**9)
    with pytest.raises(AppError, match="single_step"):
        loop.single_step(-3)


# ----------------------------------------------------------------------------- solvers


def test_switching_solver_every_step_stays_finite_and_bounded(real_loop):
    robot = real_loop.robot
    real_loop.update_targets(p_world_ee=real_loop.snapshot.targets.p_world_ee + [0.2, -0.1, 0.1])
    for k in range(120):
        real_loop.set_solver(SOLVER_NAMES[k % len(SOLVER_NAMES)])
        snap = real_loop.run_steps(1)
        assert snap.error is None and snap.notice is None
        assert snap.result.solver == SOLVER_NAMES[k % len(SOLVER_NAMES)]
        assert np.all(np.abs(snap.dtheta) <= robot.velocity_limit * (1 + 1e-9))
    assert _finite(real_loop)


def test_unknown_solver_is_refused_and_the_solver_kept(loop):
    loop.set_solver("chiaverini")
    loop.run_steps(1)
    with pytest.raises(UnknownSolver, match="no-such"):
        loop.set_solver("no-such")
    loop.run_steps(1)
    assert loop.snapshot.settings.solver == "chiaverini"


# ----------------------------------------------------------------------------- notices


class _PickyPlanner(FakePlanner):
    """Refuses ranges narrower than 0.1 (which the loop itself accepts)."""

    def set_joint_range(self, i: int, lower: float, upper: float) -> None:
        if upper - lower < 0.1:
            raise InvalidJointRange(f"joint {i}: range narrower than 0.1 refused by the planner")
        super().set_joint_range(i, lower, upper)


def _picky_factory(robot, settings, h0):
    return _PickyPlanner(robot, settings, h0)


def test_command_rejected_in_the_loop_stays_visible(space_robot):
    """A command the loop accepts but the planner refuses at the tick: the message must
    survive the steps that follow (it used to be overwritten by the next step)."""
    loop = ControlLoop(space_robot, planner_factory=_picky_factory)
    lower = loop.snapshot.lower.copy()
    loop.set_joint_range(2, 0.0, 0.05)
    snap = loop.run_steps(50)
    assert snap.error is None  # the steps themselves succeed
    assert snap.notice is not None and snap.notice.source == "command"
    assert "narrower than 0.1 refused" in snap.notice.text
    assert np.array_equal(snap.lower, lower)  # the last valid range is kept
    first = snap.notice.seq
    loop.set_joint_range(2, 0.0, 0.06)
    assert loop.run_steps(1).notice.seq == first + 1  # a new notice is recognisable
    loop.reset()
    assert loop.run_steps(1).notice is None


def test_failing_motion_is_reported_and_stopped(loop):
    def motion(t, base):
        raise ValueError("broken preset")

    loop.set_motion(motion)
    snap = loop.run_steps(20)
    assert snap.notice.source == "motion" and "broken preset" in snap.notice.text
    assert snap.error is None and _finite(loop)


def test_pause_and_reset_mid_drag(loop):
    q0 = loop.snapshot.q.copy()
    start = loop.snapshot.targets.p_world_ee.copy()
    loop.update_targets(p_world_ee=start + [0.0, 0.05, 0.0])  # the drag
    loop.run_steps(100)
    loop.pause()
    q_paused = loop.run_steps(1).q.copy()
    loop.update_targets(p_world_ee=start + [0.0, 0.08, 0.0])  # still dragging while paused
    snap = loop.run_steps(50)
    assert np.array_equal(snap.q, q_paused) and snap.paused
    assert np.allclose(snap.targets.p_world_ee, start + [0.0, 0.08, 0.0])
    loop.reset()
    snap = loop.run_steps(1)
    assert np.array_equal(snap.targets.p_world_ee, start)
    assert np.array_equal(snap.q, q0) and snap.paused  # reset keeps the pause
    assert _finite(loop)


# ----------------------------------------------------------------------------- browser input


@pytest.fixture(scope="module")
def sandbox(space_robot_module):
    sb = in_process_sandbox(space_robot_module, _picky_factory, publish_rate=30.0)
    yield sb
    sb.stop()


@pytest.fixture(scope="module")
def space_robot_module():
    from space_teleop.planner import default_robot

    return default_robot()


@pytest.fixture
def client(sandbox):
    before = set(sandbox.roles.clients)
    ws = WsClient(sandbox.port)
    new = wait_until(lambda: set(sandbox.roles.clients) - before, what="the client")
    ws.client_id = new.pop()
    yield ws
    ws.close()
    wait_until(lambda: ws.client_id not in sandbox.roles.clients, what="the disconnect")


def _uuid(handle) -> str:
    return handle._impl.uuid


def _gui_update(ws: WsClient, handle, value) -> None:
    ws.send(_messages.GuiUpdateMessage(_uuid(handle), {"value": value}))


def _notified(sandbox, client_id: int, text: str) -> bool:
    return any(cid == client_id and text in body for cid, _, body in sandbox.gui.notifications)


def _handle_labelled(sandbox, label: str):
    for handle in sandbox.server.gui._gui_input_handle_from_uuid.values():
        if getattr(handle._impl.props, "label", None) == label:
            return handle
    raise KeyError(label)


@pytest.mark.parametrize("value", [1e9, -5.0, math.nan])
def test_browser_absurd_gain_is_refused_notified_and_reverted(sandbox, client, value):
    handle = sandbox.gui.gain_handles["ee_gain"]
    before = sandbox.loop.snapshot.settings.ee_gain
    _gui_update(client, handle, value)  # refused by the inbound gate, before viser
    wait_until(
        lambda: _notified(sandbox, client.client_id, "'K_e end-effector gain [1/s]'"),
        what="the rejection notification",
    )
    wait_until(lambda: handle.value == before, what="the slider back at the valid value")
    assert sandbox.loop.snapshot.settings.ee_gain == before
    assert _finite(sandbox.loop)


def test_browser_wrong_types_do_not_break_the_server(sandbox, client):
    handle = sandbox.gui.gain_handles["ee_gain"]
    _gui_update(client, handle, "fast")  # viser's cast fails in its own handler
    client.send_dict({"type": "NoSuchMessage", "x": 1})  # unknown message: client dropped
    client.send_raw(b"\xc1 not msgpack")
    steps = sandbox.loop.stats().steps
    wait_until(lambda: sandbox.loop.stats().steps > steps + 20, what="the loop stepping")
    with WsClient(sandbox.port) as other:  # the server still accepts clients
        wait_until(lambda: len(sandbox.roles.clients) >= 1)
        other.send(_messages.GuiUpdateMessage(_uuid(handle), {"value": 1.25}))
        wait_until(lambda: sandbox.loop.snapshot.settings.ee_gain == 1.25, what="valid update")
    assert _finite(sandbox.loop)


def test_browser_nan_target_fields_are_refused(sandbox, client):
    gui = sandbox.gui
    before = sandbox.loop.snapshot.targets.copy()
    shown = gui.ee_position.value
    _gui_update(client, gui.ee_position, "nan, 0, 0")  # the numeric fields take text
    wait_until(lambda: _notified(sandbox, client.client_id, "'Position [m]' must be finite"))
    wait_until(lambda: gui.ee_position.value == shown, what="the target shown again")
    _gui_update(client, gui.base_rpy, "0, inf, 0")
    wait_until(lambda: _notified(sandbox, client.client_id, "'Attitude rpy [°]' must be finite"))
    _gui_update(client, gui.obstacle_position, (math.nan, 0.0, 0.0))  # not even a text
    wait_until(lambda: _notified(sandbox, client.client_id, "'Centre [m]' takes a text"))
    _gui_update(client, gui.obstacle_radius, -3.0)
    wait_until(lambda: _notified(sandbox, client.client_id, "'Radius [m]': -3 is outside"))
    wait_until(lambda: gui.obstacle_radius.value == before.obstacle_radius)
    for p in [(math.nan, 0.0, 0.0), (1.0, math.inf, 2.0)]:
        client.drag("/targets/ee", [p])
    wait_until(lambda: _notified(sandbox, client.client_id, "'/targets/ee' position must be"))
    client.send(_messages.TransformControlsDragStartMessage(name="/targets/base_attitude"))
    client.send(
        _messages.TransformControlsUpdateMessage(
            name="/targets/base_attitude", wxyz=(0.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 0.0)
        )
    )
    client.send(_messages.TransformControlsDragEndMessage(name="/targets/base_attitude"))
    wait_until(lambda: _notified(sandbox, client.client_id, "has no direction"))
    time = sandbox.loop.snapshot.t
    wait_until(lambda: sandbox.loop.snapshot.t > time + 0.1)
    after = sandbox.loop.snapshot.targets
    assert np.array_equal(after.p_world_ee, before.p_world_ee)
    assert np.array_equal(after.R_world_base, before.R_world_base)
    assert after.obstacle_radius == before.obstacle_radius
    assert _finite(sandbox.loop)


def test_browser_unknown_choices_are_refused(sandbox, client):
    gui = sandbox.gui
    solver = sandbox.loop.snapshot.settings.solver
    _gui_update(client, gui.algorithm, "no-such-solver")
    wait_until(lambda: _notified(sandbox, client.client_id, "no-such-solver is not one of its"))
    wait_until(lambda: gui.algorithm.value == solver, what="the dropdown unchanged")
    _gui_update(client, gui.ghost_solver, "../../etc/passwd")
    wait_until(lambda: _notified(sandbox, client.client_id, "../../etc/passwd is not one of"))
    run = _handle_labelled(sandbox, "Run")
    _gui_update(client, run, "Explode")
    wait_until(lambda: _notified(sandbox, client.client_id, "'Run': Explode is not one of"))
    preset = gui.preset.value
    _gui_update(client, gui.preset, "no such preset")
    wait_until(lambda: _notified(sandbox, client.client_id, "'Motion': no such preset is not"))
    assert gui.preset.value == preset  # the gate refused it before viser stored it
    assert sandbox.loop.snapshot.settings.solver == solver
    assert sandbox.loop.snapshot.ghost is None


def test_browser_reversed_and_out_of_urdf_ranges_are_refused(sandbox, client):
    slider = sandbox.gui.limit_sliders[1]
    lower, upper = sandbox.loop.snapshot.lower.copy(), sandbox.loop.snapshot.upper.copy()
    _gui_update(client, slider, (50.0, -50.0))
    wait_until(lambda: _notified(sandbox, client.client_id, "lower 0.8727 > upper -0.8727"))
    _gui_update(client, slider, (-400.0, 10.0))  # beyond the slider: refused by the gate
    wait_until(lambda: _notified(sandbox, client.client_id, "-400 is outside"))
    wait_until(lambda: abs(slider.value[0] - np.degrees(lower[1])) < 1e-6, what="reverted")
    assert np.array_equal(sandbox.loop.snapshot.lower, lower)
    assert np.array_equal(sandbox.loop.snapshot.upper, upper)


def test_browser_is_told_when_the_loop_rejects_its_command(sandbox, client):
    """The loop accepts a 0.05 rad range, the (picky) planner refuses it at the tick:
    the notification reaches the client that sent it, not the others."""
    with WsClient(sandbox.port):
        wait_until(lambda: len(sandbox.roles.clients) >= 2)
        bystander_id = sandbox.roles.clients[-1]
        slider = sandbox.gui.limit_sliders[2]
        lower = sandbox.loop.snapshot.lower.copy()
        _gui_update(client, slider, (10.0, 12.0))
        wait_until(lambda: _notified(sandbox, client.client_id, "narrower than 0.1 refused"))
        assert not _notified(sandbox, bystander_id, "narrower than 0.1 refused")
        assert "narrower than 0.1" in sandbox.loop.snapshot.notice.text
        assert np.array_equal(sandbox.loop.snapshot.lower, lower)


def test_browser_stale_drag_after_reset_is_ignored(sandbox, client):
    loop, name = sandbox.loop, "/targets/ee"
    initial = loop._initial_targets.p_world_ee.copy()
    _gui_update(client, _handle_labelled(sandbox, "Run"), "Reset")
    wait_until(
        lambda: (
            loop.snapshot.notice is None
            and np.array_equal(loop.snapshot.targets.p_world_ee, initial)
        ),
        what="the first reset",
    )
    p1 = tuple(initial + [0.0, 0.05, 0.0])
    client.drag(name, [p1], end=False)
    wait_until(lambda: np.allclose(loop.snapshot.targets.p_world_ee, p1), what="drag applied")
    _gui_update(client, _handle_labelled(sandbox, "Run"), "Reset")
    wait_until(lambda: np.array_equal(loop.snapshot.targets.p_world_ee, initial), what="reset")
    p2 = tuple(initial + [0.0, 0.1, 0.0])
    client.send(
        _messages.TransformControlsUpdateMessage(name=name, wxyz=(1.0, 0.0, 0.0, 0.0), position=p2)
    )  # in flight when the reset happened: stale
    client.send(_messages.TransformControlsDragEndMessage(name=name))
    t = loop.snapshot.t
    wait_until(lambda: loop.snapshot.t > t + 0.2)
    assert np.array_equal(loop.snapshot.targets.p_world_ee, initial)
    p3 = tuple(initial + [0.0, 0.0, 0.05])
    client.drag(name, [p3])  # a new drag works again
    wait_until(lambda: np.allclose(loop.snapshot.targets.p_world_ee, p3), what="new drag")
    assert _finite(loop)


# ----------------------------------------------------------------------------- files


def test_malformed_scenario_files_are_refused_with_the_reason(tmp_path):
    cases = {
        "truncated.json": ('{"name": 3', "not valid JSON"),
        "binary.json": (b"\xff\xfe\x00{", "not UTF-8"),
        "gain.json": (
            '{"name": "x", "duration": 1, "settings": {"ee_gain": 1e9}, '
            '"segments": [{"t": [0, 1], "kind": "hold"}]}',
            "settings.ee_gain",
        ),
    }
    for name, (content, message) in cases.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        with pytest.raises(ScenarioError, match=message):
            load_scenario(str(path))
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario(str(tmp_path))
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError, match="not a regular file"):  # would block forever
        load_scenario(str(fifo))


# ----------------------------------------------------------------------------- command line


def _cli(*args: str, timeout: float = 120.0) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "space_teleop.app.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=ctrl_c_default,
    )


@pytest.fixture(scope="module")
def cli_results(tmp_path_factory):
    """Every bad command line at once (in parallel: each one imports pinocchio)."""
    tmp = tmp_path_factory.mktemp("cli")
    (tmp / "binary.urdf").write_bytes(b"\xff\xfe<robot>\x80")
    (tmp / "bad.json").write_text('{"name": ')
    os.mkfifo(tmp / "fifo.urdf")
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    port = busy.getsockname()[1]
    commands = {
        "unknown-option": ("serve", "--no-such-option"),
        "bad-number": ("serve", "--port", "eighty"),
        "port-in-use": ("serve", "--port", str(port)),
        "missing-urdf": ("serve", "--robot", "/nonexistent.urdf", "--ee-frame", "ee"),
        "directory-urdf": ("serve", "--robot", str(tmp), "--ee-frame", "ee"),
        "binary-urdf": ("serve", "--robot", str(tmp / "binary.urdf"), "--ee-frame", "ee"),
        "fifo-urdf": ("serve", "--robot", str(tmp / "fifo.urdf"), "--ee-frame", "ee"),
        "bad-scenario": ("simulate", "--scenario", str(tmp / "bad.json"), "--out", str(tmp / "o")),
    }
    procs = {name: _cli(*args) for name, args in commands.items()}
    results = {}
    try:
        for name, proc in procs.items():
            try:
                out, err = proc.communicate(timeout=120)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, err = proc.communicate()
                err += "\n<timed out>"
            results[name] = (proc.returncode, out, err)
    finally:
        busy.close()
    return results


CLI_EXPECT = {
    "unknown-option": (2, "unrecognized arguments: --no-such-option"),
    "bad-number": (2, "invalid int value: 'eighty'"),
    "port-in-use": (2, "already in use"),
    "missing-urdf": (2, "does not exist"),
    "directory-urdf": (2, "is a directory"),
    "binary-urdf": (2, "cannot read URDF file"),
    "fifo-urdf": (2, "not a regular file"),
    "bad-scenario": (2, "not valid JSON"),
}


@pytest.mark.parametrize("case", sorted(CLI_EXPECT))
def test_bad_command_line_is_one_clear_line(cli_results, case):
    code, out, err = cli_results[case]
    expected_code, message = CLI_EXPECT[case]
    assert code == expected_code, err
    assert "Traceback" not in err and "Traceback" not in out
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [line for line in lines if "error:" in line]
    assert len(errors) == 1 and message in errors[0], err
    assert all(line.startswith(("usage:", "  ", "space-teleop")) for line in lines), err

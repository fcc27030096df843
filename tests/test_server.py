"""The sandbox server: address, port handling, command line, roles, publishing."""

from __future__ import annotations

import argparse
import os
import socket
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from fake_planner import fake_factory
from serve_process import ctrl_c_default, dump_stacks

from space_teleop.app.cli import build_parser
from space_teleop.app.errors import AppError, PortInUse
from space_teleop.app.options import add_robot_options, load_robot
from space_teleop.app.sandbox import Sandbox
from space_teleop.app.sandbox.net import check_port_free, free_port
from space_teleop.app.sandbox.roles import Roles
from space_teleop.planner.model import RobotModel


def listening_addresses(port: int) -> set[str]:
    """Local IPv4 addresses listening on ``port`` (from /proc/net/tcp)."""
    out = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(":")
        if int(p, 16) == port and state == "0A":  # LISTEN
            out.add(socket.inet_ntoa(bytes.fromhex(addr)[::-1]))
    return out


@pytest.fixture
def sandbox(space_robot: RobotModel):
    sb = Sandbox(space_robot, port=free_port(), planner_factory=fake_factory)
    sb.start()
    yield sb
    sb.stop()


def test_binds_loopback_by_default(sandbox: Sandbox) -> None:
    assert sandbox.host == "127.0.0.1"
    assert sandbox.url == f"http://127.0.0.1:{sandbox.port}"
    if Path("/proc/net/tcp").exists():
        assert listening_addresses(sandbox.port) == {"127.0.0.1"}
    args = build_parser().parse_args(["serve"])
    assert (args.host, args.port, args.rate, args.algorithm) == (
        "127.0.0.1",
        8080,
        1000.0,
        "hybrid",
    )


def test_stop_frees_the_port(space_robot: RobotModel) -> None:
    port = free_port()
    first = Sandbox(space_robot, port=port, planner_factory=fake_factory).start()
    first.stop()
    with socket.socket() as sock:  # a plain bind succeeds ...
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(("127.0.0.1", port))
    second = Sandbox(space_robot, port=port, planner_factory=fake_factory).start()
    try:  # ... and so does a second sandbox on the very same port
        assert second.port == port
    finally:
        second.stop()
    assert not listening_addresses(port)


def test_port_in_use_is_one_clear_error(sandbox: Sandbox, space_robot: RobotModel) -> None:
    with pytest.raises(PortInUse, match=f"port {sandbox.port} .* already in use"):
        Sandbox(space_robot, port=sandbox.port, planner_factory=fake_factory).start()
    with pytest.raises(PortInUse):
        check_port_free("127.0.0.1", sandbox.port)


def test_loop_runs_and_publishes(sandbox: Sandbox) -> None:
    time.sleep(0.5)
    stats = sandbox.loop.stats()
    assert stats.steps > 100
    assert sandbox.gui is not None and sandbox.gui.publisher.count > 3
    assert "achieved" in sandbox.gui.loop_stats.content
    assert sandbox.gui.status.content.startswith("**t =")


def test_bad_options_are_app_errors(space_robot: RobotModel) -> None:
    with pytest.raises(AppError, match="publish rate"):
        Sandbox(space_robot, publish_rate=0.0, planner_factory=fake_factory)
    with pytest.raises(AppError, match="algorithm"):
        Sandbox(space_robot, algorithm="nope", planner_factory=fake_factory)
    parser = argparse.ArgumentParser()
    add_robot_options(parser)
    with pytest.raises(AppError, match="--ee-frame"):
        load_robot(parser.parse_args(["--robot", "x.urdf"]))
    with pytest.raises(AppError, match="--robot"):
        load_robot(parser.parse_args(["--ee-frame", "tool"]))


def test_roles_all_drive_by_default_or_first_client_in_view_only() -> None:
    everyone = Roles()
    everyone.add(1)
    everyone.add(2)
    assert everyone.may_drive(1) and everyone.may_drive(2)
    one = Roles(view_only=True)
    for cid in (5, 6, 7):
        one.add(cid)
    assert one.may_drive(5) and not one.may_drive(6) and not one.may_drive(7)
    assert "spectator" in one.describe(6) and "driver" in one.describe(5)
    one.remove(5)  # the driver leaves: the next-oldest client drives
    assert one.may_drive(6) and not one.may_drive(7)
    assert one.may_drive(None)  # server-side commands always pass


def test_spectator_input_is_rejected(space_robot: RobotModel) -> None:
    sb = Sandbox(space_robot, port=free_port(), view_only=True, planner_factory=fake_factory)
    sb.start()
    try:
        gui = sb.gui
        assert gui is not None
        sb.roles.add(1)
        sb.roles.add(2)
        before = sb.loop.snapshot.targets.p_world_ee.copy()
        typed = ", ".join(map(repr, (before + [0.0, 0.0, 0.2]).tolist()))  # what was typed
        spectator = SimpleNamespace(client_id=2, client=None, target=gui.ee_position)
        gui.ee_position.value = typed
        gui._on_ee_position(spectator)
        time.sleep(0.05)
        assert np.allclose(sb.loop.snapshot.targets.p_world_ee, before)
        driver = SimpleNamespace(client_id=1, client=None, target=gui.ee_position)
        gui.ee_position.value = typed
        gui._on_ee_position(driver)
        time.sleep(0.05)
        assert np.allclose(sb.loop.snapshot.targets.p_world_ee, before + [0.0, 0.0, 0.2])
    finally:
        sb.stop()


def test_disconnect_mid_drag_leaves_targets_in_place(sandbox: Sandbox) -> None:
    gui = sandbox.gui
    assert gui is not None
    client = SimpleNamespace(client_id=42)
    sandbox.roles.add(42)
    goal = sandbox.loop.snapshot.targets.p_world_ee + [0.0, 0.03, 0.0]
    gui.scene.dragging["ee"] = 42  # drag started ...
    sandbox.loop.update_targets(p_world_ee=goal)  # ... moved the target ...
    gui._on_disconnect(client)  # ... and the browser vanished
    gui.scene.drain_events()
    assert "ee" not in gui.scene.dragging
    assert 42 not in sandbox.roles.clients
    time.sleep(0.3)
    snap = sandbox.loop.snapshot
    assert np.allclose(snap.targets.p_world_ee, goal)  # the target holds
    assert snap.error is None and np.all(np.isfinite(snap.q))


def test_cli_serves_and_stops_cleanly_on_ctrl_c() -> None:
    import signal
    import subprocess
    import sys
    import urllib.request

    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "space_teleop.app.cli", "--port", str(port), "--rate", "200"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        preexec_fn=ctrl_c_default,
    )
    try:
        assert proc.stdout is not None
        for _ in range(50):  # viser's own banner comes first
            line = proc.stdout.readline()
            if "space-teleop: sandbox on" in line or not line:
                break
        assert f"space-teleop: sandbox on http://127.0.0.1:{port}" in line
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5.0) as response:
            assert response.status == 200
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=15.0)
        except subprocess.TimeoutExpired:
            dump_stacks(proc.pid)
            proc.kill()
            out, err = proc.communicate(timeout=10.0)
            hung = f"serve did not stop in 15 s; its threads:\n{err[-12_000:]}"
            raise AssertionError(hung) from None
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert not listening_addresses(port)


def test_cli_port_in_use_is_one_line(sandbox: Sandbox) -> None:
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "space_teleop.app.cli", "serve", "--port", str(sandbox.port)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines[-1].startswith("space-teleop: error: port") and "already in use" in lines[-1]
    assert "Traceback" not in proc.stderr


def test_stopping_the_resource_tracker_with_queues_alive_is_quiet() -> None:
    """``serve`` stops multiprocessing's resource tracker after the sandbox; a loop
    child's queue still referenced then kept its semaphores registered: the tracker
    unlinked them as leaked and their finalizers failed at exit (tracebacks in a CI
    run's SIGTERM-group stop). Forced here: a queue alive across the stop."""
    import subprocess
    import sys

    code = (
        "import multiprocessing as mp\n"
        "from space_teleop.app.sandbox.server import stop_resource_tracker\n"
        "q = mp.get_context('spawn').Queue()\n"
        "stop_resource_tracker()\n"
        "print('stopped')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "stopped", proc.stderr
    assert "Traceback" not in proc.stderr and "leaked" not in proc.stderr, proc.stderr

"""Server lifecycle (issue 12): every stop path leaves no process behind, a dead loop is
noticed and restarted, a cold start answers at once, the publisher is race-free, and
the page says "Server stopped".

The subprocess tests run ``space-teleop serve`` in a session of its own and check
every process of that session (the server, the loop children, the resource tracker),
so an orphan re-parented to PID 1 is still found.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import COLD_CACHE, kernel_folder, kernels_cached
from fake_planner import in_process_sandbox
from serve_process import ctrl_c_default, dump_stacks
from viser import _messages
from ws_client import WsClient, wait_until

from space_teleop.app.bench.browser import CHROMIUM, CHROMIUM_ARGS
from space_teleop.app.loop.control import ControlLoop
from space_teleop.app.sandbox.net import free_port
from space_teleop.planner.model import RobotModel

STOP_WITHIN_S = 2.0  # issue 12: every process gone within 2 s of the stop


# ----------------------------------------------------------------------------- helpers


class Served:
    """``space-teleop serve`` in its own session; its output in a file."""

    def __init__(self, tmp_path: Path, *args: str, env: dict[str, str] | None = None) -> None:
        self.port = free_port()
        self.log_path = tmp_path / f"serve-{self.port}.log"
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "space_teleop.app.cli",
                "serve",
                "--port",
                str(self.port),
                *args,
            ],
            stdout=self.log_path.open("w"),
            stderr=subprocess.STDOUT,
            start_new_session=True,  # session id = its pid: finds re-parented orphans too
            preexec_fn=ctrl_c_default,
            env=env,
        )
        self.sid = self.proc.pid

    @property
    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def answers(self) -> bool:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/", timeout=1.0) as r:
                return r.status == 200
        except OSError:
            return False

    def wait_http(self, timeout: float) -> float:
        """Seconds from the start until the page answered (fails after ``timeout``)."""
        wait_until(self.answers, timeout, what=f"HTTP on {self.port}\n{self.log}")
        return time.monotonic() - self.started

    def processes(self) -> list[tuple[int, str]]:
        """(pid, command) of every live (non-zombie) process of the session."""
        return session_processes(self.sid)

    def loop_child(self) -> int:
        """The pid of the compiled loop process (waits for the handover)."""
        try:
            wait_until(lambda: "compiled planner active" in self.log, 60.0, what="the handover")
        except AssertionError as exc:  # the server's log says where it was
            raise AssertionError(f"{exc}\n{self.log}") from None

        def find() -> int | None:
            for pid, cmd in self.processes():
                if "spawn_main" in cmd and is_compiled_loop(pid):
                    return pid
            return None

        return wait_until(find, 30.0, what=f"the compiled loop child\n{self.log}")

    def kill_all(self) -> None:
        for pid, _ in self.processes():
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(5.0)


def session_processes(sid: int) -> list[tuple[int, str]]:
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        state, session = fields[0], int(fields[3])
        if session == sid and state != "Z":
            out.append((int(entry.name), cmd))
    return out


def is_compiled_loop(pid: int) -> bool:
    try:
        env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    except OSError:
        return False
    return b"NUMBA_DISABLE_JIT=1" not in env


def wait_gone(served: Served, timeout: float) -> float:
    """Seconds until no process of the session is left (fails after ``timeout``)."""
    t0 = time.monotonic()
    try:
        wait_until(lambda: not served.processes(), timeout)
    except AssertionError:
        left = served.processes()
        dump_stacks(served.proc.pid)  # into served.log
        raise AssertionError(
            f"not every process exited within {timeout} s: {left}\n{served.log[-12_000:]}"
        ) from None
    return time.monotonic() - t0


@pytest.fixture
def served(tmp_path: Path) -> Iterator[Callable[..., Served]]:
    """Start ``serve`` (arguments, environment); every session is killed at the end."""
    started: list[Served] = []

    def start(*args: str, env: dict[str, str] | None = None) -> Served:
        s = Served(tmp_path, *args, env=env)
        started.append(s)
        return s

    yield start
    for s in started:  # whatever a failed test left: the whole session goes
        s.kill_all()


# ----------------------------------------------------------------------------- stop paths


@pytest.mark.parametrize(
    ("signum", "group", "reason"),
    [
        (signal.SIGINT, True, "Ctrl-C"),  # a terminal's Ctrl-C reaches the whole group
        (signal.SIGTERM, False, "SIGTERM"),  # kill PID, docker stop, systemd (KillMode=mixed)
        (signal.SIGTERM, True, "SIGTERM"),  # systemd's default: every process of the unit
        (signal.SIGHUP, False, "SIGHUP"),  # the terminal closed
    ],
    ids=["SIGINT-group", "SIGTERM", "SIGTERM-group", "SIGHUP"],
)
def test_every_stop_signal_stops_every_process_with_one_line(served, signum, group, reason):
    s = served()
    s.wait_http(60.0)
    wait_until(lambda: "Ctrl-C to stop" in s.log, 30.0, what="the start line")
    assert len(s.processes()) >= 3  # server, loop child(ren), resource tracker
    if group:
        os.killpg(s.sid, signum)
    else:
        os.kill(s.proc.pid, signum)
    assert wait_gone(s, STOP_WITHIN_S + 1.0) <= STOP_WITHIN_S
    assert s.proc.wait(1.0) == 0
    log = s.log
    assert "Traceback" not in log, log
    assert log.count("space-teleop: stopped") == 1 and f"stopped ({reason})" in log, log


def test_killed_server_takes_its_loop_process_along(served):
    """The parent dies without a word (kill -9): the loop child and the resource tracker
    notice by themselves and exit, the child with one line."""
    s = served()
    s.wait_http(60.0)
    child = s.loop_child()
    os.kill(s.proc.pid, signal.SIGKILL)
    assert wait_gone(s, STOP_WITHIN_S + 1.0) <= STOP_WITHIN_S
    assert not Path(f"/proc/{child}").exists() or child not in dict(session_processes(s.sid))
    log = s.log
    gone = re.findall(
        r"control loop process: (?:the server process went away|the command pipe closed)", log
    )
    assert "Traceback" not in log and len(gone) == 1, log  # whichever it noticed first
    assert len(log) < 20_000


def test_killed_loop_process_is_reported_restarted_then_the_server_gives_up(served):
    s = served("--max-restarts", "1")
    s.wait_http(60.0)
    first = s.loop_child()
    os.kill(first, signal.SIGKILL)
    wait_until(lambda: "restarted" in s.log, 30.0, what=f"the restart\n{s.log}")
    assert "died (killed by signal 9 (SIGKILL))" in s.log
    assert s.answers()  # served throughout
    second = wait_until(
        lambda: next((p for p, c in s.processes() if "spawn_main" in c and p != first), None),
        10.0,
    )
    os.kill(second, signal.SIGKILL)  # one more death than allowed: the server exits 3
    assert s.proc.wait(15.0) == 3
    assert wait_gone(s, STOP_WITHIN_S + 1.0) <= STOP_WITHIN_S
    log = s.log
    assert "after 1 restarts; giving up" in log and "Traceback" not in log, log
    assert len(log) < 20_000  # no per-tick flood


def test_cold_start_answers_at_once_then_the_compiled_path_takes_over(served, tmp_path, request):
    """An empty kernel cache: the page answers within 10 s, the interpreted loop runs,
    the panel says the fast planner is compiling; when the compile is done (30–150 s
    with the machine's load: the one slow test, it is the issue's) the compiled loop
    takes over and publishing goes on, with only it left running.

    The cache is a private empty one, or — when the session started with an empty cache
    (conftest: this test then runs first) — the real one, which it fills for the rest."""
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)
    if request.config.stash.get(COLD_CACHE, False):
        try:
            _cold_start(served, env)
        finally:
            from space_teleop.planner.warmup import warm_up

            warm_up()  # whatever the server left uncompiled, now, not in a later test
        return
    env["SPACE_TELEOP_CACHE"] = str(tmp_path / "cache")
    _cold_start(served, env)


def _cold_start(served, env: dict[str, str]) -> None:
    assert not kernels_cached(env), "the test needs an empty kernel cache"
    s = served(env=env)
    assert s.wait_http(10.0) <= 10.0
    # the page's 10 s is the bar; the compile's log line follows the two
    # children's start (spawned, importing numpy/pinocchio): 30 s on a loaded 2-core box
    wait_until(lambda: "compiling the fast planner" in s.log, 30.0, what=s.log)
    interpreted = [p for p, c in s.processes() if "spawn_main" in c and not is_compiled_loop(p)]
    assert interpreted, s.processes()
    with WsClient(s.port) as watcher:  # frames keep coming: the loop runs and publishes
        wait_until(lambda: watcher.received > 20, 10.0, what="published frames")
    assert kernel_folder(env).is_dir(), "the compile uses that cache"
    wait_until(lambda: "compiled planner active" in s.log, 400.0, what=s.log[-2000:])
    assert kernels_cached(env), "the compile filled that cache"
    wait_until(lambda: not any(p in interpreted for p, _ in s.processes()), 10.0, what="handover")
    with WsClient(s.port) as watcher:  # the compiled loop publishes
        wait_until(lambda: watcher.received > 20, 10.0, what="frames after the handover")
    assert "Traceback" not in s.log
    os.kill(s.proc.pid, signal.SIGTERM)
    assert wait_gone(s, STOP_WITHIN_S + 1.0) <= STOP_WITHIN_S


# ----------------------------------------------------------------------------- in process


def test_restored_loop_makes_the_same_next_step(space_robot: RobotModel):
    """A loop restored from a snapshot (a restart, the switch to the compiled planner)
    makes exactly the step the original would have: no jump in the command."""
    original = ControlLoop(space_robot, rate=1000.0)
    original.update_targets(p_world_ee=original.targets.p_world_ee + [0.05, -0.03, 0.02])
    original.set_ghost_solver("chiaverini")
    original.run_steps(150)
    snap = original.snapshot
    restored = ControlLoop(space_robot, rate=1000.0)
    restored.restore(snap)
    restored._warm_up()  # what run() does first: its throw-away step must not count
    assert restored.snapshot.t == pytest.approx(snap.t)
    a, b = original.run_steps(1), restored.run_steps(1)
    assert np.linalg.norm(a.dtheta) > 1e-3  # moving: a jump would show
    np.testing.assert_allclose(b.dtheta, a.dtheta, atol=1e-12)
    np.testing.assert_allclose(b.q, a.q, atol=1e-12)
    np.testing.assert_allclose(b.ghost.dtheta, a.ghost.dtheta, atol=1e-12)


def test_publishing_survives_ghost_and_reset_toggling(space_robot: RobotModel):
    """Ghost on/off and Reset from a client while the loop runs: no publishing error,
    the plots are non-empty and their time axis increases."""
    sandbox = in_process_sandbox(space_robot, publish_rate=60.0)
    try:
        gui = sandbox.gui
        with WsClient(sandbox.port) as ws:
            wait_until(lambda: sandbox.roles.clients, what="the client")
            reset = next(
                h
                for h in sandbox.server.gui._gui_input_handle_from_uuid.values()
                if getattr(h._impl.props, "label", None) == "Run"
            )
            for k in range(12):
                value = "chiaverini" if k % 2 == 0 else "off"
                ws.send(_messages.GuiUpdateMessage(gui.ghost_solver._impl.uuid, {"value": value}))
                if k % 3 == 2:
                    ws.send(_messages.GuiUpdateMessage(reset._impl.uuid, {"value": "Reset"}))
                time.sleep(0.12)
            time.sleep(0.5)
        assert gui.publisher.errors == 0
        t = np.asarray(gui.plots["attitude"].data[0])
        assert len(t) >= 3 and np.all(np.diff(t) > 0), t
        assert t[-1] <= sandbox.loop.snapshot.t + 1e-9
    finally:
        sandbox.stop()


def test_page_says_server_stopped(space_robot: RobotModel):
    from playwright.sync_api import sync_playwright

    sandbox = in_process_sandbox(space_robot)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            try:
                page = browser.new_page()
                page.goto(sandbox.url)
                page.get_by_text("t = ").first.wait_for(timeout=20_000)
                sandbox.stop()
                page.get_by_text("Server stopped").first.wait_for(timeout=10_000)
            finally:
                browser.close()
    finally:
        sandbox.stop()


def test_a_dead_loop_is_told_to_every_browser_and_continues(space_robot: RobotModel):
    """kill -9 of the loop process: each client is notified with the reason, a new loop
    continues from the last state (simulated time goes on, not from 0)."""
    from fake_planner import fake_factory

    from space_teleop.app.sandbox import Sandbox

    sb = Sandbox(space_robot, port=free_port(), planner_factory=fake_factory, realtime=False)
    sb.start()
    try:
        with WsClient(sb.port) as ws:
            client_id = wait_until(lambda: sb.roles.clients, what="the client")[0]
            wait_until(lambda: sb.loop.snapshot.t > 0.5, what="half a simulated second")
            t_before = sb.loop.snapshot.t
            os.kill(sb.loop._active.process.pid, signal.SIGKILL)

            def told(text: str) -> bool:
                return any(c == client_id and text in b for c, _, b in sb.gui.notifications)

            wait_until(lambda: told("killed by signal 9 (SIGKILL)"), what="the death notice")
            wait_until(lambda: told("restarted from the last state"), 30.0, what="the restart")
            wait_until(lambda: sb.loop.snapshot.t > t_before + 0.2, what="stepping again")
            assert sb.loop.restarts == 1 and sb.loop.failed is None
            assert ws.received > 0
    finally:
        sb.stop()

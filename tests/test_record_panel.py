"""The sandbox's session recording (app/sandbox/record_panel.py): Record and Stop save
what the robot did (trace, command log with the link's delays, scene recording) under
the runs folder, offer it for download, and replay to the same trace.

The sandbox runs the real planner at 250 Hz in its loop process behind a 0.2 s + 0.2 s
link (function, not timing: bench loop times the loop).
"""

from __future__ import annotations

import io
import json
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from test_simulate import midpoint_differences

from space_teleop.app.cli import build_parser, main
from space_teleop.app.errors import AppError
from space_teleop.app.headless.command_log import read_log
from space_teleop.app.headless.trace import read_csv
from space_teleop.app.link.model import LinkSettings
from space_teleop.app.sandbox import Sandbox
from space_teleop.app.sandbox.net import free_port
from space_teleop.planner.model import RobotModel

RATE = 250.0  # [Hz]
FILES = ["commands.json", "recording.viser", "summary.json", "trace.csv"]


def wait_for(condition: Callable[[], bool], timeout: float = 10.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what or condition}")


@pytest.fixture(scope="module")
def sandbox(space_robot: RobotModel, tmp_path_factory) -> Iterator[Sandbox]:
    link = LinkSettings.from_options(delay_up=0.2, delay_down=0.2)
    runs = tmp_path_factory.mktemp("runs")
    sb = Sandbox(space_robot, port=free_port(), rate=RATE, link=link, runs_dir=runs)
    sb.start()
    wait_for(lambda: sb.loop.telemetry is not None, 30.0, "the first telemetry")
    yield sb
    sb.stop()


@pytest.fixture(scope="module")
def recorded(sandbox: Sandbox) -> Path:
    """Record 2.5 s with a target, a gain change and a delay change in it."""
    rec, loop = sandbox.gui.recording, sandbox.loop
    assert rec.start()
    time.sleep(0.3)
    loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + (0.0, 0.05, -0.05))
    time.sleep(0.6)
    loop.set_delays(up_s=0.3)
    loop.update_settings(ee_gain=2.0)
    time.sleep(1.6)
    writer = rec.stop()
    assert writer is not None
    writer.join(60.0)
    assert not writer.is_alive() and len(rec.saved) == 1
    return rec.saved[0]


def test_record_writes_the_session_folder(recorded: Path, sandbox: Sandbox) -> None:
    assert sorted(p.name for p in recorded.iterdir()) == FILES
    assert recorded.parent == sandbox.runs_dir and recorded.name.startswith("session-")
    assert not [p for p in recorded.parent.iterdir() if p.name.startswith(".")]
    assert "saved" in sandbox.gui.recording.status.content
    summary = json.loads((recorded / "summary.json").read_text())
    assert summary["end"] == "stopped" and summary["rate_hz"] == RATE
    assert summary["stopped_by"] == "operator"
    assert 2.0 < summary["duration_s"] < 4.0
    assert summary["joint_limit_violations"]["count"] == 0


def test_trace_has_simulates_columns_and_conserves_momentum(
    recorded: Path, space_robot: RobotModel, tmp_path: Path
) -> None:
    out = tmp_path / "sim"
    args = ["simulate", "--scenario", "reach-return", "--duration", "0.01", "--rate", "250"]
    assert main([*args, "--no-plots", "--no-recording", "--out", str(out)]) == 0
    cols, rows = read_csv(recorded / "trace.csv")
    assert cols == read_csv(out / "trace.csv")[0]
    np.testing.assert_allclose(np.diff(rows[:, 0]), 1.0 / RATE, atol=1e-12)
    theta = rows[:, [cols.index(f"q_{j}") for j in space_robot.joint_names]]
    assert np.abs(np.diff(theta, axis=0)).max() > 1e-5  # the arm moved while recording
    assert midpoint_differences(space_robot, cols, rows).max() < 1e-6


def test_command_log_has_the_link_delays(recorded: Path, sandbox: Sandbox) -> None:
    log = read_log(recorded / "commands.json")
    names = [c.command.name for c in log.commands]
    assert names == ["target_fields", "settings"]
    first, second = log.commands
    assert first.origin.delay_up_s == pytest.approx(0.2)
    assert second.origin.delay_up_s == pytest.approx(0.3)
    dt = sandbox.loop.dt  # [s] the robot clock's tick
    for c in log.commands:  # taken at the first robot tick at or after sent + delay
        late = c.origin.robot_tick * dt - (c.origin.t_sent_s + c.origin.delay_up_s)
        assert -1e-9 <= late < dt + 1e-9
    meta = log.meta
    assert meta["link_at_start"]["up"]["delay_s"] == pytest.approx(0.2)
    assert meta["link_at_stop"]["up"]["delay_s"] == pytest.approx(0.3)
    assert [c["delay_up_s"] for c in meta["delay_changes"]] == [pytest.approx(0.3)]


def test_replay_gives_the_recorded_trace(recorded: Path, tmp_path: Path, capsys) -> None:
    """Exact: the loop process ran the compiled kernels, as the replay does."""
    out = tmp_path / "replay"
    assert main(["simulate", "--replay", str(recorded), "--out", str(out), "--no-plots"]) == 0
    assert "max |replayed − recorded| = 0 over" in capsys.readouterr().out
    cols_a, a = read_csv(recorded / "trace.csv")
    cols_b, b = read_csv(out / "trace.csv")
    assert cols_a == cols_b and np.array_equal(a, b)


def test_only_one_recording_at_a_time_and_stop_needs_one(sandbox: Sandbox) -> None:
    rec = sandbox.gui.recording
    assert rec.stop() is None  # nothing to stop
    assert rec.start()
    try:
        assert not rec.start()
    finally:
        writer = rec.stop()
        writer.join(60.0)


def test_server_stop_while_recording_writes_a_complete_folder(
    space_robot: RobotModel, tmp_path: Path
) -> None:
    sb = Sandbox(space_robot, port=free_port(), rate=RATE, runs_dir=tmp_path)
    sb.start()
    try:
        assert sb.gui.recording.start()
        time.sleep(1.0)
    finally:
        sb.stop()
    (folder,) = list(tmp_path.iterdir())  # no temporary folder left beside it
    assert sorted(p.name for p in folder.iterdir()) == FILES
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["end"] == "stopped" and summary["steps"] > 100
    assert summary["stopped_by"] == "server stopping"


def test_a_recording_stops_itself_at_its_limit_and_is_saved(sandbox: Sandbox) -> None:
    """The rows are held in memory (≈ 48 MB a minute at 1 kHz): at ``--record-limit``
    of robot time the recording stops itself, is saved as if Stop had been pressed, and
    says why (status line, summary)."""
    rec = sandbox.gui.recording
    saved = len(rec.saved)
    rec.limit_s = 1.0
    try:
        assert rec.start()
        wait_for(lambda: not rec.recording, 10.0, "the recording to stop at its limit")
        wait_for(lambda: len(rec.saved) == saved + 1, 60.0, "the session saved")
    finally:
        rec.limit_s = 300.0
        if rec.recording:
            rec.stop().join(60.0)
    summary = json.loads((rec.saved[-1] / "summary.json").read_text())
    assert summary["stopped_by"] == "limit" and summary["end"] == "limit"
    assert summary["steps"] == RATE * 1.0  # the loop counts them: exactly the limit
    assert "1 s limit" in rec.status.content


@pytest.mark.parametrize("limit", [0.0, -5.0, float("nan"), 1e6])
def test_a_record_limit_out_of_range_is_refused(space_robot: RobotModel, limit: float) -> None:
    with pytest.raises(AppError, match="record limit must be in"):
        Sandbox(space_robot, port=free_port(), record_limit_s=limit)


def test_runs_dir_option() -> None:
    args = build_parser().parse_args(["serve", "--runs-dir", "/tmp/somewhere"])
    assert args.runs_dir == Path("/tmp/somewhere")
    assert build_parser().parse_args(["serve"]).runs_dir == Path("runs")
    assert build_parser().parse_args(["serve"]).record_limit == 300.0
    assert build_parser().parse_args(["serve", "--record-limit", "60"]).record_limit == 60.0


def test_browser_record_stop_and_download(sandbox: Sandbox) -> None:
    """Headless Chromium presses Record, then Stop recording, and receives the zip."""
    import playwright.sync_api as playwright_sync
    from test_browser import dismiss_notifications

    from space_teleop.app.bench.browser import CHROMIUM, CHROMIUM_ARGS

    rec = sandbox.gui.recording
    saved = len(rec.saved)
    with playwright_sync.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 700}, accept_downloads=True)
            page.goto(sandbox.url)
            page.get_by_text("Role: driver").wait_for(timeout=30_000)
            dismiss_notifications(page)
            page.get_by_role("button", name="Record", exact=True).click()
            wait_for(lambda: rec.recording, 10.0, "the recording to start")
            page.get_by_text("Session recording: ●").first.wait_for(timeout=10_000)
            time.sleep(1.0)
            with page.expect_download(timeout=30_000) as download_info:
                page.get_by_role("button", name="Stop recording").click()
            download = download_info.value
            data = Path(download.path()).read_bytes()
        finally:
            browser.close()
    assert len(rec.saved) == saved + 1
    folder = rec.saved[-1]
    assert download.suggested_filename == f"{folder.name}.zip"
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        assert sorted(archive.namelist()) == [f"{folder.name}/{name}" for name in FILES]
        trace = archive.read(f"{folder.name}/trace.csv")
    assert trace == (folder / "trace.csv").read_bytes()

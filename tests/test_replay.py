"""``simulate --replay``: a recorded command log gives the recorded trace again; bad files
are one clear error (exit 2) and nothing is written.

Tolerance of the identity: exact (0, every column of trace.csv). The loop is
deterministic given its commands at their ticks, the replay restores the start state
bit for bit (q, the previous command, targets, settings, bounds, the momentum figure, a
preset in progress) and runs the same compiled kernels on the same inputs in the same
order, so nothing may differ, not even in the last bit.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from test_simulate import central_differences, midpoint_differences

from space_teleop.app.cli import main
from space_teleop.app.headless.command_log import FORMAT, read_log
from space_teleop.app.headless.session_files import RecordedSession, write_session
from space_teleop.app.headless.trace import read_csv
from space_teleop.app.loop.control import ControlLoop
from space_teleop.planner.model import RobotModel


def record_session(robot: RobotModel, folder: Path) -> RecordedSession:
    """A headless loop driven through most commands, recorded from mid-preset."""
    loop = ControlLoop(robot, rate=1000.0)
    loop.run_steps(20)
    loop.start_preset("circle", loop.snapshot.result.p_world_ee)
    loop.run_steps(150)
    session = RecordedSession(1)
    loop.start_recording(1, session.add)
    script = [
        (100, lambda: loop.update_settings(ee_gain=2.0, constraint_gain=8.0)),
        (150, lambda: loop.set_ghost_solver("chiaverini")),
        (200, lambda: loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + 0.05)),
        (300, lambda: loop.set_joint_range(3, -0.1, 1.2)),
        (350, lambda: loop.pause()),
        (360, lambda: loop.single_step(5)),
        (370, lambda: loop.resume()),
        (500, lambda: loop.set_solver("rns-strict")),
        (700, lambda: loop.reset()),
        (800, lambda: loop.start_preset("circle", loop.snapshot.result.p_world_ee)),
    ]
    for tick in range(1200):
        for at, action in script:
            if at == tick:
                action()
        loop.run_steps(1)
    loop.stop_recording()
    write_session(folder, robot, session, {"note": "test"}, scene=False)
    return session


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory, space_robot: RobotModel) -> Path:
    folder = tmp_path_factory.mktemp("rec") / "session"
    record_session(space_robot, folder)
    return folder


def test_session_folder(session_dir: Path) -> None:
    assert sorted(p.name for p in session_dir.iterdir()) == [
        "commands.json", "summary.json", "trace.csv"
    ]  # fmt: skip
    assert not list(session_dir.parent.glob(".session.partial-*"))
    log = read_log(session_dir)
    names = [c.command.name for c in log.commands]
    assert names == ["settings", "ghost", "target_fields", "joint_range", "pause",
                     "single_step", "resume", "solver", "reset", "preset"]  # fmt: skip
    assert log.start.motion is not None and log.start.motion[0].name == "preset"
    summary = json.loads((session_dir / "summary.json").read_text())
    assert summary["steps"] == 1200 - 20 + 5 and summary["ticks"] == 1200


def test_replay_gives_the_recorded_trace_exactly(session_dir: Path, tmp_path: Path, capsys):
    out = tmp_path / "replayed"
    assert main(["simulate", "--replay", str(session_dir / "commands.json"), "--out",
                 str(out), "--no-plots"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "max |replayed − recorded| = 0 over 1185 rows" in printed
    cols_a, a = read_csv(session_dir / "trace.csv")
    cols_b, b = read_csv(out / "trace.csv")
    assert cols_a == cols_b and a.shape == b.shape == (1185, len(cols_a))
    assert np.array_equal(a, b)  # exact: see the module docstring
    assert (out / "recording.viser").stat().st_size > 1000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["max_abs_difference_to_recorded"] == 0.0


def test_replay_detects_a_changed_command(session_dir: Path, tmp_path: Path, capsys):
    """The identity has teeth: a command moved by one tick changes the trace."""
    data = json.loads((session_dir / "commands.json").read_text())
    data["commands"][2]["tick"] += 1
    changed = tmp_path / "changed"
    changed.mkdir()
    (changed / "commands.json").write_text(json.dumps(data))
    (changed / "trace.csv").write_bytes((session_dir / "trace.csv").read_bytes())
    args = ["simulate", "--replay", str(changed), "--no-plots", "--no-recording"]
    assert main([*args, "--out", str(tmp_path / "out")]) == 0
    difference = float(re.search(r"recorded\| = (\S+) over", capsys.readouterr().out)[1])
    assert difference > 1e-9


def test_recorded_trace_conserves_momentum(session_dir: Path, space_robot: RobotModel):
    """The independent check of test_simulate on the recorded trace: momentum recomputed
    with pinocchio from t, base pose and joints alone (the reset's jump back is the one
    place the state is not a motion: checked on either side of it)."""
    cols, rows = read_csv(session_dir / "trace.csv")
    t = rows[:, cols.index("t")]
    jump = int(np.argmax(np.diff(t) < 0)) if np.any(np.diff(t) < 0) else None
    q_cols = [cols.index(f"q_{j}") for j in space_robot.joint_names]
    step = np.linalg.norm(np.diff(rows[:, q_cols], axis=0), axis=1)
    cut = int(np.argmax(step)) + 1 if jump is None else jump + 1  # the reset
    assert step.max() > 0.01  # the reset is there
    for part in (rows[:cut], rows[cut:]):
        assert midpoint_differences(space_robot, cols, part).max() < 1e-6
        assert central_differences(space_robot, cols, part).max() < 1e-5


BAD = {
    "missing": None,
    "not json": "this is not json",
    "other json": json.dumps({"hello": 1}),
    "wrong version": json.dumps({"format": FORMAT, "version": 99}),
}


@pytest.mark.parametrize("kind", [*BAD, "unknown command", "bad tick", "wrong robot"])
def test_bad_replay_file_is_one_clear_error_and_writes_nothing(
    kind: str, session_dir: Path, tmp_path: Path, capsys
) -> None:
    path = tmp_path / "commands.json"
    extra: list[str] = []
    if kind in BAD:
        if BAD[kind] is not None:
            path.write_text(BAD[kind])
    else:
        data = json.loads((session_dir / "commands.json").read_text())
        if kind == "unknown command":
            data["commands"][1]["name"] = "self_destruct"
        elif kind == "bad tick":
            data["commands"][1]["tick"] = 10**9
        else:
            data_dir = Path(__file__).parent / "data"
            urdf = data_dir / "six_dof" / "six_dof.urdf"
            extra = ["--robot", str(urdf), "--ee-frame", "tool", "--package-dir", str(data_dir)]
        path.write_text(json.dumps(data))
    out = tmp_path / "out"
    assert main(["simulate", "--replay", str(path), "--out", str(out), *extra]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("space-teleop: error: "), captured.err
    assert "Traceback" not in captured.err
    assert not out.exists() and not list(tmp_path.glob(".out*"))
    expected = {"missing": "does not exist", "not json": "not a JSON command log",
                "other json": "not a space-teleop command log", "wrong version": "version 99",
                "unknown command": "unknown command 'self_destruct'", "bad tick": "command #1",
                "wrong robot": "recorded with joints"}  # fmt: skip
    assert expected[kind] in lines[0]


def test_scenario_or_replay(tmp_path: Path, session_dir: Path, capsys) -> None:
    assert main(["simulate", "--out", str(tmp_path / "o")]) == 2
    assert "needs --scenario" in capsys.readouterr().err
    args = ["simulate", "--scenario", "circle", "--replay", str(session_dir)]
    assert main([*args, "--out", str(tmp_path / "o")]) == 2
    assert "not both" in capsys.readouterr().err

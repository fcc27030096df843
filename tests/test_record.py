"""app/loop/record.py: the loop records its own steps and the commands it took."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from space_teleop.app.headless.command_log import read_log, write_log
from space_teleop.app.headless.replay import replay
from space_teleop.app.headless.session_files import RecordedSession
from space_teleop.app.loop.control import ControlLoop
from space_teleop.app.loop.record import StepChunk
from space_teleop.planner.model import RobotModel


def _drive(loop: ControlLoop, record: list[StepChunk] | None) -> list[np.ndarray]:
    """A fixed session (preset running at the start, settings, a target, pause and
    single steps, a range change, a solver switch); the q after every tick."""
    qs = []

    def run(n: int) -> None:
        for _ in range(n):
            qs.append(loop.run_steps(1).q.copy())

    loop.start_preset("circle", loop.snapshot.result.p_world_ee)
    run(40)
    if record is not None:
        loop.start_recording(3, record.append)
    run(30)
    loop.update_settings(ee_gain=2.5)
    run(60)
    loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + (0.04, 0.0, 0.0))
    run(50)
    loop.pause()
    run(5)
    loop.single_step(4)
    run(3)
    loop.resume()
    loop.set_joint_range(3, -0.1, 1.5)
    loop.set_solver("rns-strict")
    run(80)
    if record is not None:
        loop.stop_recording()
    return qs


@pytest.fixture(scope="module")
def recorded(space_robot: RobotModel):
    loop = ControlLoop(space_robot, rate=1000.0)
    loop.run_steps(1)
    chunks: list[StepChunk] = []
    import space_teleop.app.loop.record as record

    old = record.CHUNK_STEPS
    record.CHUNK_STEPS = 64  # several chunks in a short session
    try:
        qs = _drive(loop, chunks)
    finally:
        record.CHUNK_STEPS = old
    return loop, chunks, qs


def test_recording_does_not_change_the_motion(space_robot: RobotModel, recorded) -> None:
    _, _, qs = recorded
    other = ControlLoop(space_robot, rate=1000.0)
    other.run_steps(1)
    assert np.array_equal(np.array(_drive(other, None)), np.array(qs))


def test_rows_are_the_steps_and_commands_their_ticks(recorded) -> None:
    loop, chunks, qs = recorded
    assert chunks[0].start is not None and chunks[-1].end == "stopped"
    assert all(c.start is None for c in chunks[1:]) and all(c.end is None for c in chunks[:-1])
    assert all(c.recording_id == 3 for c in chunks)
    # Chunk boundaries at tick ends, rows contiguous.
    firsts = [c.first_row for c in chunks]
    sizes = [len(c.rows["t"]) for c in chunks]
    assert firsts == list(np.cumsum([0, *sizes[:-1]]))
    assert len(chunks) >= 3 and all(s == 64 for s in sizes[:-1])
    rows = {k: np.concatenate([c.rows[k] for c in chunks]) for k in chunks[0].rows}
    # 30 + 60 + 50 running ticks, 4 single steps while paused, 80 running: 224 steps.
    assert len(rows["t"]) == 224 and chunks[-1].ticks == 30 + 60 + 50 + 5 + 3 + 80
    np.testing.assert_allclose(np.diff(rows["t"]), 1e-3, atol=1e-12)
    # A row's q is the state before its step: the first is the state after the last tick
    # before the recording; every later tick's state is a row's, in order (a tick of 4
    # single steps adds 3 rows no tick shows); the final state is after the last row.
    assert np.array_equal(rows["q"][0], qs[39])
    row_index = {q.tobytes(): i for i, q in enumerate(rows["q"])}
    seen = [row_index[q.tobytes()] for q in qs[40:-1]]  # KeyError: a state not recorded
    distinct = [i for k, i in enumerate(seen) if k == 0 or i != seen[k - 1]]  # paused: same
    assert len(distinct) == 140 + 1 + 79 and distinct == sorted(set(distinct))
    assert loop.snapshot.q.tobytes() not in row_index
    assert np.array_equal(rows["dq"][-1], loop.snapshot.dtheta)
    # Commands at the tick whose start applied them (in order), with their arguments.
    taken = [c for chunk in chunks for c in chunk.commands]
    assert [(c.tick, c.command.name) for c in taken] == [
        (30, "settings"), (90, "target_fields"), (140, "pause"), (145, "single_step"),
        (148, "resume"), (148, "joint_range"), (148, "solver"),
    ]  # fmt: skip
    assert taken[0].command.args == ({"ee_gain": 2.5},)
    assert all(c.origin is None for c in taken)


def test_start_state_has_the_preset_in_progress(recorded, space_robot: RobotModel) -> None:
    _, chunks, qs = recorded
    start = chunks[0].start
    assert start.motion is not None
    command, start_s, base = start.motion
    assert command.name == "preset" and command.args[0] == "circle"
    assert start_s == pytest.approx(1e-3)  # started at the second tick's start
    assert np.array_equal(start.snapshot.q, qs[39])
    assert start.rate == 1000.0 and len(start.constraint_names) == chunks[0].rows["act"].shape[1]
    assert np.array_equal(start.q0, space_robot.q_home())


def test_a_threaded_loop_records_from_other_threads_and_replays_exactly(
    space_robot: RobotModel, tmp_path: Path
) -> None:
    """The loop thread running (``serve --no-isolate``'s case): start, commands and stop
    come from this thread and take effect at the loop's tick boundaries; the command
    log replays to the same rows."""
    loop = ControlLoop(space_robot, rate=500.0)
    loop.start()
    try:
        time.sleep(0.1)
        session = RecordedSession(5)
        loop.start_recording(5, session.add)
        time.sleep(0.1)
        loop.update_targets(p_world_ee=loop.snapshot.targets.p_world_ee + (0.0, 0.03, 0.0))
        time.sleep(0.2)
        loop.update_settings(ee_gain=2.2)
        time.sleep(0.2)
        loop.stop_recording()
        assert session.done.wait(2.0) and session.end == "stopped"
    finally:
        loop.stop()
    assert [c.command.name for c in session.commands] == ["target_fields", "settings"]
    assert session.row_count > 100
    path = tmp_path / "commands.json"
    write_log(path, session.start, session.commands, session.ticks, session.row_count,
              tuple(space_robot.joint_names), {})  # fmt: skip
    again = replay(space_robot, read_log(path))
    a, b = session.rows(), again.rows()
    assert all(np.array_equal(a[k], b[k]) for k in a)

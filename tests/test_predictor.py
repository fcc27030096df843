"""The predictive display (app/link/predictor.py, app/link/session.py) on the real planner.

The identity of issue #15: with no jitter and no drops, the phantom at operator time t
is the telemetry received at t + round trip. Each test runs a few seconds of simulated
time at 1 kHz on the default robot.
"""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from space_teleop.app.link.model import LinkSettings
from space_teleop.app.link.predictor import (
    PoseReader,
    Predictor,
    SentCommand,
    Telemetry,
    due_tick,
    tick_deadline,
)
from space_teleop.app.link.session import DelayedSession, Frame, ScriptStep
from space_teleop.app.loop.messages import Command
from space_teleop.planner import RobotModel
from space_teleop.planner.types import Targets

UP, DOWN = 0.3, 0.2  # [s]
TOL_M, TOL_RAD = 1e-6, 1e-6


def moves(p0: np.ndarray) -> list[ScriptStep]:
    """Target moves while earlier ones are still in flight, and a settings change."""
    return [
        ScriptStep(0.05, lambda op: op.update_targets(p_world_ee=p0 + [0.0, 0.08, 0.05])),
        ScriptStep(0.25, lambda op: op.update_targets(p_world_ee=p0 + [0.06, 0.08, -0.02])),
        ScriptStep(0.30, lambda op: op.update_settings(ee_max_speed=0.08)),
        ScriptStep(0.90, lambda op: op.update_targets(p_world_ee=p0 + [-0.05, -0.04, 0.0])),
    ]


def by_receipt(session: DelayedSession) -> dict[int, Telemetry]:
    """The newest telemetry the operator holds at each receipt tick."""
    out: dict[int, Telemetry] = {}
    for tick, telemetry in session.received_log:
        if tick not in out or telemetry.snapshot.seq >= out[tick].snapshot.seq:
            out[tick] = telemetry
    return out


def identity_errors(
    robot: RobotModel, session: DelayedSession, frames: list[Frame], later_s: float
) -> np.ndarray:
    """(frames, 4): EE position [m], EE and base attitude [rad], max |Δq| between the
    phantom at each frame and the telemetry received ``later_s`` after it."""
    received = by_receipt(session)
    reader = PoseReader(robot)
    shift = round(later_s / session.dt)
    rows = []
    for frame in frames:
        telemetry = received.get(frame.tick + shift)
        if telemetry is None:
            continue
        d = reader.difference(frame.predicted.q, telemetry.snapshot.q)
        dq = float(np.abs(frame.predicted.q - telemetry.snapshot.q).max())
        rows.append((d.ee_position_m, d.ee_attitude_rad, d.base_attitude_rad, dq))
    return np.array(rows)


def start_session(robot: RobotModel, **kwargs) -> DelayedSession:
    link = kwargs.pop("link", LinkSettings.from_options(delay_up=UP, delay_down=DOWN))
    return DelayedSession(robot, link, record=True, **kwargs)


def test_due_tick_matches_the_deliver_deadline() -> None:
    dt = 1e-3
    for t in (0.0, 0.3, 0.1 + 0.2, 0.3000000001, 0.2999999, 0.5 + 1e-10, 1.2345):
        k = due_tick(t, dt)
        assert t <= tick_deadline(k, dt) and (k == 0 or t > tick_deadline(k - 1, dt))
    assert due_tick(0.1 + 0.2, dt) == 300  # 0.30000000000000004 is on the tick


@pytest.mark.parametrize(
    ("verify", "frame_every_s"),
    [(False, 0.05), (True, 0.01)],
    ids=["restart-every-frame", "check-and-run-on"],
)
def test_phantom_equals_the_telemetry_received_one_round_trip_later(
    space_robot: RobotModel, verify: bool, frame_every_s: float
) -> None:
    session = start_session(space_robot, verify=verify)
    p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()
    frames = session.run(2.2, moves(p0), frame_every_s=frame_every_s)
    errors = identity_errors(space_robot, session, frames, UP + DOWN)
    predictor = session.predictor
    assert len(errors) >= 30
    print(
        f"\nidentity error, max over {len(errors)} frames: EE {errors[:, 0].max():.3g} m, "
        f"EE attitude {errors[:, 1].max():.3g} rad, base {errors[:, 2].max():.3g} rad, "
        f"|Δq| {errors[:, 3].max():.3g}; checks {predictor.checks}, "
        f"restores {predictor.restores}"
    )
    assert errors[:, 0].max() <= TOL_M
    assert errors[:, 1].max() <= TOL_RAD and errors[:, 2].max() <= TOL_RAD
    with_news = sum(f.received is not None and f.received.tick > 0 for f in frames)
    if verify:  # every check found the phantom on track: it never restarted
        assert predictor.checks == with_news and predictor.restores == 0
    else:  # restarted from the newest telemetry every frame, replaying the uplink
        assert predictor.restores == with_news

    # Not a tautology: the phantom is well ahead of what the operator has received...
    reader = PoseReader(space_robot)
    ahead = [
        reader.difference(f.predicted.q, f.received.snapshot.q).ee_position_m
        for f in frames
        if f.received is not None
    ]
    assert max(ahead) > 0.01  # [m] the arm moves ~0.1 m/s for half a second
    # ... and one round trip is the right horizon: 0.1 s off, it no longer matches.
    off = identity_errors(space_robot, session, frames, UP + DOWN - 0.1)
    assert off[:, 0].max() > 1e-3


def test_sparse_telemetry_every_20_ticks(space_robot: RobotModel) -> None:
    """Telemetry at 50 Hz: the phantom checks itself against each one and still matches."""
    session = start_session(space_robot, telemetry_every=20)
    p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()
    frames = session.run(1.5, moves(p0), frame_every_s=0.02)
    assert all(tel.tick % 20 == 0 for _, tel in session.received_log)
    errors = identity_errors(space_robot, session, frames, UP + DOWN)
    assert len(errors) >= 40 and errors[:, 3].max() == 0.0
    assert session.predictor.checks >= 40 and session.predictor.restores == 0


def test_commands_in_flight_decide_the_prediction(space_robot: RobotModel) -> None:
    """A phantom that ignored the uplink would show the received state rolled forward:
    the targets still in flight must move it (and do, by centimetres)."""
    session = start_session(space_robot)
    p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()
    session.run(0.4, moves(p0))  # all four actions sent; none has arrived before 0.35 s
    blind = Predictor(space_robot, delay_up_s=UP)  # same telemetry, no commands
    blind.received(session.predictor.latest)
    reader = PoseReader(space_robot)
    for t in (0.5, 0.7):
        d = reader.difference(session.predictor.predict(t).q, blind.predict(t).q)
        assert d.ee_position_m > 0.005


def test_reset_and_solver_switch_in_flight_arrive_in_order_at_their_time(
    space_robot: RobotModel,
) -> None:
    session = start_session(space_robot)
    p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()
    q0 = session.robot_loop.q0
    script = [
        ScriptStep(0.0, lambda op: op.update_targets(p_world_ee=p0 + [0.0, 0.1, 0.0])),
        ScriptStep(0.40, lambda op: op.set_solver("chiaverini")),
        ScriptStep(0.45, lambda op: op.reset()),
        ScriptStep(0.46, lambda op: op.update_targets(p_world_ee=p0 + [0.0, 0.0, 0.06])),
    ]
    frames = session.run(1.6, script, frame_every_s=0.02)
    taken = [(tick, sent.id, sent.command.name) for tick, sent in session.taken_log]
    assert taken == [
        (300, 1, "target_fields"),
        (700, 2, "solver"),  # sent at 0.40 s, in flight together with the reset
        (750, 3, "reset"),
        (760, 4, "target_fields"),
    ]
    snaps = {tel.snapshot.seq: tel.snapshot for _, tel in session.received_log}
    # the snapshot after tick k shows what tick k took
    assert snaps[700].settings.solver == "hybrid" and snaps[701].settings.solver == "chiaverini"
    assert np.abs(snaps[750].q - q0).max() > 0.01  # moving before the reset
    assert np.abs(snaps[751].q - q0).max() < 1e-6  # one step from q0 after it
    assert snaps[751].settings.solver == "chiaverini"  # a reset keeps the solver
    assert np.abs(snaps[1350].q - q0).max() > 0.01  # the last target taken after the reset
    # the phantom took them at the same ticks
    errors = identity_errors(space_robot, session, frames, UP + DOWN)
    assert len(errors) >= 40 and errors[:, 0].max() <= TOL_M and errors[:, 2].max() <= TOL_RAD


def test_pause_and_single_steps_in_flight(space_robot: RobotModel) -> None:
    """Paused ticks run the robot's clock but not its steps: the phantom keeps both."""
    session = start_session(space_robot)
    p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()
    script = [
        ScriptStep(0.0, lambda op: op.update_targets(p_world_ee=p0 + [0.0, 0.1, 0.0])),
        ScriptStep(0.40, lambda op: op.pause()),
        ScriptStep(0.60, lambda op: op.single_step(25)),
        ScriptStep(0.80, lambda op: op.resume()),
    ]
    frames = session.run(1.8, script, frame_every_s=0.02)
    by_tick = {tel.tick: tel.snapshot for _, tel in session.received_log}
    assert by_tick[701].paused and by_tick[701].seq == 700  # paused at tick 700
    assert by_tick[900].seq == 700 and by_tick[901].seq == 725  # 25 single steps at tick 900
    assert by_tick[1100].seq == 725 and by_tick[1101].seq == 726 and not by_tick[1101].paused
    errors = identity_errors(space_robot, session, frames, UP + DOWN)
    assert len(errors) >= 50 and errors[:, 3].max() == 0.0
    assert any(f.predicted.paused for f in frames)


def test_robot_loop_runs_unaffected_only_later(space_robot: RobotModel) -> None:
    """The robot's law is the same with and without delay: the same commands taken
    ``delay_up`` later give the same trajectory shifted by ``delay_up``."""

    def trajectory(link: LinkSettings) -> dict[int, np.ndarray]:
        session = DelayedSession(space_robot, link, predict=False)
        p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()
        states: dict[int, np.ndarray] = {}
        session.run(1.2, moves(p0), on_tick=lambda tick, snap: states.update({tick + 1: snap.q}))
        return states

    direct = trajectory(LinkSettings())
    delayed = trajectory(LinkSettings.from_options(delay_up=UP))
    shift = round(UP / 1e-3)
    assert np.abs(direct[400] - direct[100]).max() > 0.01  # it moves
    for seq in range(100, 900, 50):
        assert np.abs(delayed[seq + shift] - direct[seq]).max() < 1e-12


def test_preset_motion_in_flight_is_predicted(space_robot: RobotModel) -> None:
    """A running preset is not in a snapshot: the telemetry carries it to the phantom."""
    session = start_session(space_robot, resync_every_s=0.25, verify=False)  # restarts

    def start_circle(op) -> None:
        op.start_preset("circle", session.latest.snapshot.result.p_world_joints[0])

    frames = session.run(2.0, [ScriptStep(0.25, start_circle)], frame_every_s=0.05)
    assert session.taken_log[0][0] == 550 and session.latest.motion is not None
    assert session.latest.motion.command_id == 1
    again = pickle.loads(pickle.dumps(session.latest))  # what a loop process would send
    assert again.tick == session.latest.tick and again.motion.command_id == 1
    assert session.predictor.restores >= 4  # from telemetry taken during the motion
    errors = identity_errors(space_robot, session, frames, UP + DOWN)
    assert len(errors) >= 25 and errors[:, 0].max() <= TOL_M and errors[:, 2].max() <= TOL_RAD
    moved = PoseReader(space_robot).difference(frames[-1].predicted.q, session.robot_loop.q0)
    assert moved.ee_position_m > 0.005


def test_motion_object_in_flight_is_predicted(space_robot: RobotModel) -> None:
    """An in-process motion (a callable) as well; a later target move stops it."""
    session = start_session(space_robot, resync_every_s=0.2, verify=False)
    p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()

    def sweep(t: float, base: Targets) -> Targets:
        return dataclasses.replace(base, p_world_ee=base.p_world_ee + [0.0, 0.1 * min(t, 0.8), 0])

    script = [
        ScriptStep(0.1, lambda op: op.set_motion(sweep)),
        ScriptStep(1.0, lambda op: op.update_targets(p_world_ee=p0 + [0.0, 0.0, 0.05])),
    ]
    frames = session.run(1.8, script, frame_every_s=0.05)
    motions = [tel.motion for _, tel in session.received_log]
    assert any(m is not None and m.command_id == 1 for m in motions)
    assert motions[-1] is None  # stopped by the move
    assert session.predictor.restores >= 4
    errors = identity_errors(space_robot, session, frames, UP + DOWN)
    assert len(errors) >= 20 and errors[:, 0].max() <= TOL_M and errors[:, 2].max() <= TOL_RAD


def test_ghost_commands_are_not_replayed(space_robot: RobotModel) -> None:
    session = start_session(space_robot)
    p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()
    script = [
        ScriptStep(0.0, lambda op: op.set_ghost_solver("rns-strict")),
        ScriptStep(0.05, lambda op: op.update_targets(p_world_ee=p0 + [0.0, 0.08, 0.0])),
    ]
    frames = session.run(1.2, script, frame_every_s=0.05)
    assert session.robot_loop.ghost is not None and session.predictor.phantom.ghost is None
    errors = identity_errors(space_robot, session, frames, UP + DOWN)
    assert len(errors) >= 10 and errors[:, 0].max() <= TOL_M


def test_jitter_and_drops_keep_order_and_the_phantom_recovers(space_robot: RobotModel) -> None:
    link = LinkSettings.from_options(
        delay_up=UP, delay_down=DOWN, jitter=0.05, drop_rate=0.3, seed=4
    )
    session = start_session(space_robot, link=link)
    p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()
    script = [
        ScriptStep(0.02 * i, lambda op, i=i: op.update_targets(p_world_ee=p0 + [0, 0.002 * i, 0]))
        for i in range(30)
    ]
    frames = session.run(2.5, script, frame_every_s=0.05)
    assert session.predictor.restores >= 3  # mispredictions were seen and corrected
    ids = [sent.id for _, sent in session.taken_log]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    assert 0 < 30 - len(ids) == session.link.uplink.dropped  # some lost, the rest in order
    for tick, sent in session.taken_log:  # never early, late by at most the jitter (+1 tick)
        assert (
            due_tick(sent.t_sent_s + UP, 1e-3) <= tick <= due_tick(sent.t_sent_s + UP + 0.05, 1e-3)
        )
    assert session.predictor.in_flight() == []  # all acknowledged (taken or lost)
    # Once nothing is in flight the phantom is the robot's own future again.
    snaps = {tel.tick: tel.snapshot.q for _, tel in session.received_log}
    late = [f for f in frames if f.t_s >= 1.2 and f.predicted_tick in snaps]
    assert len(late) >= 6  # frames whose predicted tick came down (30 % are lost)
    for f in late:
        assert np.abs(f.predicted.q - snaps[f.predicted_tick]).max() < 1e-9


def test_zero_delay_phantom_is_the_latest_telemetry(space_robot: RobotModel) -> None:
    session = start_session(space_robot, link=LinkSettings())
    p0 = session.robot_loop.snapshot.targets.p_world_ee.copy()
    frames = session.run(0.5, moves(p0), frame_every_s=0.05)
    for f in frames:
        assert f.predicted_tick == f.received.tick == f.predicted.seq == f.tick
        assert np.array_equal(f.predicted.q, f.received.snapshot.q)


def test_sent_ids_must_increase(space_robot: RobotModel) -> None:
    p = Predictor(space_robot, delay_up_s=0.1)
    p.sent(SentCommand(2, 0.0, Command("pause")))
    with pytest.raises(ValueError, match="must increase"):
        p.sent(SentCommand(2, 0.1, Command("resume")))

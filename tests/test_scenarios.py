"""Scenario files: the built-ins load, bad fields are named, programs are continuous."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from space_teleop.app.scenarios import (
    BUILTIN,
    ScenarioError,
    TargetProgram,
    check_robot,
    initial_theta,
    load_builtins,
    load_scenario,
    parse_scenario,
)
from space_teleop.planner.errors import SpaceTeleopError
from space_teleop.planner.planner import Planner

GOOD = {
    "name": "t",
    "duration": 4.0,
    "segments": [
        {"t": [0, 1], "kind": "line", "to": [0.05, 0, 0]},
        {"t": [1, 3], "kind": "circle", "radius": 0.05, "period": 4.0, "ramp": 0.5},
        {"t": [3, 4], "kind": "base_rotation", "axis": [0, 1, 0], "angle_deg": 1.0},
    ],
}


def test_builtins_load_and_fit_the_default_robot(space_robot):
    scenarios = load_builtins()
    assert [s.name for s in scenarios] == list(BUILTIN)
    for s in scenarios:
        check_robot(s, space_robot)
        assert s.description
    assert load_scenario("4").name == "singularity"


def test_error_is_a_package_error():
    assert issubclass(ScenarioError, SpaceTeleopError)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda d: d["segments"][2].update(kind="spiral"),
            "segments[2].kind: unknown kind 'spiral'",
        ),
        (lambda d: d.pop("duration"), "duration: missing required field"),
        (lambda d: d.update(duration=-1), "duration: must be > 0"),
        (lambda d: d["segments"][0].update(to=[1, 2]), "segments[0].to: expected a list of 3"),
        (lambda d: d["segments"][1].pop("radius"), "segments[1].radius: missing"),
        (lambda d: d["segments"][1].update(t=[0.5, 3]), "segments[1].t: starts at 0.5 s, before"),
        (lambda d: d.update(settings={"ee_gain": "fast"}), "settings.ee_gain: expected a number"),
        (lambda d: d.update(settings={"solver": "hybrid"}), "settings.solver"),
        (lambda d: d.update(settings={"warp": 1}), "settings.warp: unknown planner setting"),
        (lambda d: d.update(colour="red"), "colour: unknown field"),
        (lambda d: d.update(settings=[1, 2]), "settings: expected an object"),
        (lambda d: d.update(initial_joints_deg="home"), "initial_joints_deg: expected a list"),
        (lambda d: d["segments"][0].pop("t"), "segments[0].t: missing required field"),
        (lambda d: d["segments"][0].update(t=[2, 1]), "segments[0].t: expected [start, end]"),
        (lambda d: d.update(obstacle={"center": [0, 0, 0], "radius": 0}), "obstacle.radius"),
        (
            lambda d: d.update(joint_ranges=[{"t": 1, "joint": "joint4", "range_deg": [5, 1]}]),
            "joint_ranges[0].range_deg: reversed range",
        ),
    ],
)
def test_bad_fields_are_named(edit, message):
    raw = copy.deepcopy(GOOD)
    edit(raw)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(raw, source="x.json")
    assert str(info.value).startswith("scenario 'x.json': ")
    assert message in str(info.value)


def test_robot_dependent_fields(space_robot):
    raw = dict(GOOD, joint_ranges=[{"t": 0, "joint": "elbow", "range_deg": [0, 10]}])
    with pytest.raises(ScenarioError, match=r"joint_ranges\[0\]\.joint: unknown joint 'elbow'"):
        check_robot(parse_scenario(raw, "x.json"), space_robot)
    raw = dict(GOOD, joint_ranges=[{"t": 0, "joint": "joint4", "range_deg": [-90, 10]}])
    with pytest.raises(ScenarioError, match=r"range_deg: .* outside joint4's URDF limits"):
        check_robot(parse_scenario(raw, "x.json"), space_robot)
    raw = dict(GOOD, initial_joints_deg=[0, 0, 0])
    with pytest.raises(ScenarioError, match="initial_joints_deg: 3 angles"):
        check_robot(parse_scenario(raw, "x.json"), space_robot)


def test_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match="no such file, and not a built-in"):
        load_scenario(str(tmp_path / "missing.json"))
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "x",')
    with pytest.raises(ScenarioError, match=r"scenario 'bad.json': not valid JSON \(line 1"):
        load_scenario(str(bad))
    good = tmp_path / "good.json"
    good.write_text(json.dumps(GOOD))
    assert load_scenario(str(good)).name == "t"


@pytest.mark.parametrize("name", BUILTIN)
def test_programs_are_continuous_and_velocity_consistent(space_robot, name):
    """Targets move continuously and v_ref is the derivative of the target position."""
    scenario = load_scenario(name)
    q = space_robot.configuration(initial_theta(scenario, space_robot))
    start = Planner(space_robot).default_targets(q)
    program = TargetProgram(scenario, space_robot)
    h = 1e-4
    ts = np.arange(0.0, scenario.duration, 0.01)
    p = np.array([program(t, start).p_world_ee for t in ts])
    assert np.max(np.linalg.norm(np.diff(p, axis=0), axis=1)) < 0.01 * 0.2  # ≤ 0.2 m/s
    for t in ts[1::37]:
        a, b = program(t - h, start), program(t + h, start)
        fd = (b.p_world_ee - a.p_world_ee) / (2 * h)
        np.testing.assert_allclose(program(t, start).v_ref_world_ee, fd, atol=1e-5)
    end = program(scenario.duration + 1.0, start)
    assert np.all(np.isfinite(end.p_world_ee))


@pytest.mark.parametrize("name", BUILTIN)
def test_program_table_is_pointwise(space_robot, name):
    """The vectorised table at many times equals the program called at each time alone
    (segment boundaries, holds before/after segments and the end included)."""

    scenario = load_scenario(name)
    program = TargetProgram(scenario, space_robot)
    q = space_robot.configuration(initial_theta(scenario, space_robot))
    start = Planner(space_robot).default_targets(q)
    edges = [t for seg in scenario.segments for t in (seg.t0, seg.t1)]
    times = np.unique(np.r_[np.linspace(-0.5, scenario.duration + 1.0, 97), edges])
    p, R, v, w = program.table(times, start)
    for k, t in enumerate(times):
        one = program(float(t), start)
        np.testing.assert_array_equal(one.p_world_ee, p[k])
        np.testing.assert_array_equal(one.R_world_base, R[k])
        np.testing.assert_array_equal(one.v_ref_world_ee, v[k])
        np.testing.assert_array_equal(one.omega_ref_world, w[k])
    np.testing.assert_allclose(
        np.einsum("kji,kjl->kil", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    assert np.all(v[times >= scenario.duration] == 0.0)


def test_tabulated_program_matches_the_program(space_robot):
    """On the grid a lookup, off the grid (or past its end) the program itself."""
    from space_teleop.app.scenarios import TabulatedProgram

    scenario = load_scenario("circle")
    program = TargetProgram(scenario, space_robot)
    start = Planner(space_robot).default_targets(space_robot.q_home())
    table = TabulatedProgram(program, 2000, 1e-3)
    for t in (0.0, 0.5, 1.999, 2.0, 0.0005, 2.5):
        a, b = table(t, start), program(t, start)
        np.testing.assert_array_equal(a.p_world_ee, b.p_world_ee)
        np.testing.assert_array_equal(a.R_world_base, b.R_world_base)
        np.testing.assert_array_equal(a.v_ref_world_ee, b.v_ref_world_ee)

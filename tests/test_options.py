"""The shared command-line options (app/options.py): one definition, one robot loader."""

from __future__ import annotations

import argparse

import pytest
from conftest import SIX_DOF_URDF

from space_teleop.app.cli import build_parser
from space_teleop.app.errors import AppError
from space_teleop.app.options import add_rate_option, add_robot_options, load_robot

# Every subcommand that runs a robot, with the arguments it needs besides the options.
ROBOT_COMMANDS = {
    "serve": [],
    "simulate": ["--scenario", "circle", "--out", "x"],
    "compare": ["--out", "x"],
    "sweep": ["--out", "x"],
    "export-demo": ["--scenario", "circle", "--out", "x"],
    "bench planner": [],
    "bench loop": [],
    "bench simulate": [],
    "bench soak": [],
}


def _parse(command: str, *extra: str) -> argparse.Namespace:
    return build_parser().parse_args([*command.split(), *ROBOT_COMMANDS[command], *extra])


@pytest.mark.parametrize("command", sorted(ROBOT_COMMANDS))
def test_every_robot_command_takes_the_same_robot_options(command):
    args = _parse(command)
    assert (args.robot, args.arm, args.ee_frame, args.package_dir) == (None, None, None, [])
    assert (args.srdf, args.home_state, args.lock) == (None, None, None)
    assert (args.bus_size, args.bus_mass, args.mount_point) == (None, None, None)
    args = _parse(
        command, "--robot", "r.urdf", "--ee-frame", "tool", "--package-dir", "a",
        "--package-dir", "b", "--srdf", "r.srdf", "--home-state", "ready", "--lock", "f1",
        "--lock", "f2",
    )  # fmt: skip
    assert (str(args.robot), args.ee_frame, [str(d) for d in args.package_dir]) == (
        "r.urdf",
        "tool",
        ["a", "b"],
    )
    assert (str(args.srdf), args.home_state, args.lock) == ("r.srdf", "ready", ["f1", "f2"])
    args = _parse(
        command, "--arm", "panda", "--bus-size", "2", "--bus-mass", "800",
        "--mount-point", "1", "0", "0.2",
    )  # fmt: skip
    assert (args.arm, args.bus_size, args.bus_mass, args.mount_point) == (
        "panda",
        2.0,
        800.0,
        [1.0, 0.0, 0.2],
    )


@pytest.mark.parametrize("command", ["simulate", "bench soak"])
def test_arm_and_robot_exclude_each_other_and_bus_sizes_are_positive(command, capsys):
    with pytest.raises(SystemExit):
        _parse(command, "--arm", "panda", "--robot", "r.urdf")
    assert "not allowed with argument" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _parse(command, "--arm", "panda", "--bus-mass", "-1")
    assert "--bus-mass" in capsys.readouterr().err


def test_documented_bus_defaults_are_the_mounting_defaults(capsys):
    from space_teleop.planner.robots import BUS_MASS, BUS_SIZE

    with pytest.raises(SystemExit):
        build_parser().parse_args(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"side of the cubic bus [m] (default {BUS_SIZE:g})" in text
    assert f"[kg] (default {BUS_MASS:g})" in text
    assert "(default: centre of the +X face, (size/2, 0, 0))" in text


@pytest.mark.parametrize("command", sorted(set(ROBOT_COMMANDS) - {"bench planner"}))
def test_rate_is_one_option_with_one_default(command):
    assert _parse(command).rate == 1000.0
    assert _parse(command, "--rate", "250").rate == 250.0


@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf", "fast"])
def test_a_bad_rate_is_refused_by_the_parser(value, capsys):
    parser = argparse.ArgumentParser()
    add_rate_option(parser)
    with pytest.raises(SystemExit):
        parser.parse_args(["--rate", value])
    assert "--rate" in capsys.readouterr().err


def test_algorithm_choices_are_the_solvers():
    from space_teleop.planner.planner import SOLVER_NAMES

    for command in ("serve", "simulate", "export-demo", "bench loop", "bench simulate"):
        assert _parse(command).algorithm == "hybrid"
        assert _parse(command, "--algorithm", SOLVER_NAMES[-1]).algorithm == SOLVER_NAMES[-1]
        with pytest.raises(SystemExit):
            _parse(command, "--algorithm", "nope")


def _robot_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_robot_options(parser)
    return parser.parse_args(list(argv))


def test_one_loader_with_one_set_of_rules(tmp_path):
    assert load_robot(_robot_args()).n == 7  # the embedded robot
    with pytest.raises(AppError, match="--ee-frame: needs --robot or --arm"):
        load_robot(_robot_args("--ee-frame", "tool"))
    with pytest.raises(AppError, match="--lock, --package-dir: needs --robot or --arm"):
        load_robot(_robot_args("--lock", "j", "--package-dir", "x"))
    with pytest.raises(AppError, match="--bus-size: the satellite bus options need --arm"):
        load_robot(_robot_args("--bus-size", "2"))
    with pytest.raises(AppError, match="--robot needs --ee-frame"):
        load_robot(_robot_args("--robot", str(SIX_DOF_URDF)))
    with pytest.raises(AppError, match="--home-state needs --srdf"):
        load_robot(_robot_args("--robot", str(SIX_DOF_URDF), "--ee-frame", "tool",
                               "--home-state", "x"))  # fmt: skip
    with pytest.raises(AppError, match="is a directory"):
        load_robot(_robot_args("--robot", str(tmp_path), "--ee-frame", "tool"))
    # package:// meshes are found through --package-dir (here: the data folder) ...
    data = SIX_DOF_URDF.parents[1]
    robot = load_robot(
        _robot_args("--robot", str(SIX_DOF_URDF), "--ee-frame", "tool", "--package-dir", str(data))
    )
    assert robot.n == 6 and robot.ee_frame == "tool"
    assert robot.package_dirs[0] == data.resolve()
    # ... and the URDF's own folder is always searched too.
    assert robot.package_dirs[-1] == SIX_DOF_URDF.parent.resolve()


def test_arm_options_reach_the_mounting(tmp_path, monkeypatch):
    """--arm panda with bus options builds the mounted Panda those options describe, and
    the stock URDF with --robot, --srdf and --package-dir loads unchanged (needs the
    ``robots``/``test`` extra's example-robot-data: without it this fails)."""
    from space_teleop.planner.robots import BusSpec, bus_properties, robot_data_dir

    monkeypatch.setenv("SPACE_TELEOP_CACHE", str(tmp_path))
    robot = load_robot(
        _robot_args("--arm", "panda", "--bus-size", "1.2", "--bus-mass", "300",
                    "--mount-point", "0.6", "0.1", "0", "--lock", "panda_finger_joint1")
    )  # fmt: skip
    spec = dict(robot.spec.args)
    assert (spec["arm"], spec["bus_size"], spec["bus_mass"]) == ("panda", 1.2, 300.0)
    assert spec["mount_point"] == (0.6, 0.1, 0.0)
    assert robot.n == 7 and robot.ee_frame == "panda_hand_tcp" and robot.home_state == "default"
    bus_mass = bus_properties(BusSpec(1.2, 300.0))[0]  # with its panels
    assert bus_mass > 300.0 and robot.total_mass == pytest.approx(bus_mass + 17.451901, 1e-6)
    # the stock description, unchanged, through the options
    panda = robot_data_dir() / "panda_description"
    stock = load_robot(
        _robot_args("--robot", str(panda / "urdf/panda.urdf"), "--srdf",
                    str(panda / "srdf/panda.srdf"), "--package-dir", str(panda.parents[1]),
                    "--lock", "panda_finger_joint1")
    )  # fmt: skip
    assert stock.ee_frame == "panda_hand_tcp" and stock.n == 7
    with pytest.raises(AppError, match="--srdf 'nope.srdf' does not exist"):
        load_robot(_robot_args("--arm", "panda", "--srdf", "nope.srdf"))

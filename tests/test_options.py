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
    assert (args.robot, args.ee_frame, args.package_dir) == (None, None, [])
    args = _parse(command, "--robot", "r.urdf", "--ee-frame", "tool", "--package-dir", "a")
    assert (str(args.robot), args.ee_frame, [str(d) for d in args.package_dir]) == (
        "r.urdf",
        "tool",
        ["a"],
    )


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
    with pytest.raises(AppError, match="--ee-frame needs --robot"):
        load_robot(_robot_args("--ee-frame", "tool"))
    with pytest.raises(AppError, match="--robot needs --ee-frame"):
        load_robot(_robot_args("--robot", str(SIX_DOF_URDF)))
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

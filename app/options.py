"""Command-line options shared by the subcommands, defined once, and the one robot loader.

:func:`add_subcommands` builds both levels of subcommands (``space-teleop COMMAND`` and
``space-teleop bench TARGET``) from a table of modules.

Every subcommand that runs a robot (``serve``, ``simulate``, ``compare``, ``export-demo``
and each ``bench`` target) calls :func:`add_robot_options` and builds its robot with
:func:`load_robot`; a new robot option (e.g. ``--arm NAME``) is one more line in each of
those two functions. ``--rate``, ``--algorithm`` and ``--duration`` are defined here too.
"""

from __future__ import annotations

import argparse
import importlib
import math
from pathlib import Path

from space_teleop.planner.model import RobotModel, default_robot, from_urdf

from .errors import AppError, check_regular_file


def add_subcommands(
    parser: argparse.ArgumentParser, table: dict[str, tuple[str, str]], dest: str, metavar: str
) -> None:
    """One subparser per ``name -> (module, help)`` of ``table``; each module has
    ``add_arguments(parser)`` and ``run(args) -> int`` (set as ``args._run``)."""
    sub = parser.add_subparsers(dest=dest, metavar=metavar)
    for name, (module_name, help_text) in table.items():
        sub_parser = sub.add_parser(name, help=help_text, description=help_text)
        module = importlib.import_module(module_name)
        module.add_arguments(sub_parser)
        sub_parser.set_defaults(_run=module.run)


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    """``--robot URDF``, ``--ee-frame NAME``, ``--package-dir DIR`` (repeatable)."""
    group = parser.add_argument_group("robot (default: the embedded space robot)")
    group.add_argument("--robot", type=Path, default=None, help="URDF file of another robot")
    group.add_argument("--ee-frame", default=None, help="end-effector frame of --robot")
    group.add_argument(
        "--package-dir",
        type=Path,
        action="append",
        default=[],
        help="folder holding package:// mesh packages (repeatable; the URDF's folder is "
        "always searched)",
    )


def load_robot(args: argparse.Namespace) -> RobotModel:
    """The robot the options of :func:`add_robot_options` name.

    Meshes are looked up in the ``--package-dir`` folders, then in the URDF's own.
    """
    if args.robot is None:
        if args.ee_frame is not None:
            raise AppError("--ee-frame needs --robot")
        return default_robot()
    if args.ee_frame is None:
        raise AppError("--robot needs --ee-frame (the end-effector frame's name)")
    robot_file = check_regular_file(args.robot, "--robot")
    package_dirs = [*args.package_dir, robot_file.resolve().parent]
    return from_urdf(robot_file, args.ee_frame, package_dirs=package_dirs)


def positive(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number: {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def add_rate_option(parser: argparse.ArgumentParser, default: float = 1000.0) -> None:
    parser.add_argument(
        "--rate", type=positive, default=default, help=f"control rate [Hz] (default {default:g})"
    )


def add_algorithm_option(
    parser: argparse.ArgumentParser, default: str = "hybrid", help: str = "solver"
) -> None:
    from space_teleop.planner.planner import SOLVER_NAMES

    parser.add_argument(
        "--algorithm", default=default, choices=SOLVER_NAMES, help=f"{help} (default {default})"
    )


def add_duration_option(parser: argparse.ArgumentParser, help: str) -> None:
    parser.add_argument("--duration", type=positive, default=None, help=help)

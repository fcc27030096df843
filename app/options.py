"""Command-line options shared by the subcommands, defined once, and the one robot loader.

:func:`add_subcommands` builds both levels of subcommands (``space-teleop COMMAND`` and
``space-teleop bench TARGET``) from a table of modules.

Every subcommand that runs a robot (``serve``, ``simulate``, ``compare``, ``sweep``,
``export-demo`` and each ``bench`` target) calls :func:`add_robot_options` and builds its
robot with :func:`load_robot`:

- no option: the embedded space robot (``urdf/space_robot``);
- ``--arm NAME`` (``panda``, ``ur5``, ``iiwa``… whatever the installed
  ``example-robot-data`` ships, see :func:`planner.robots.available_arms`; or the path of
  an arm's URDF): the arm mounted on a generated satellite bus
  (:func:`planner.robots.mount_arm`), sized by ``--bus-size``, ``--bus-mass``,
  ``--mount-point``;
- ``--robot URDF``: a whole free-floating robot from its URDF (:func:`planner.loader.from_urdf`).

``--package-dir``, ``--srdf``, ``--home-state``, ``--lock`` and ``--ee-frame`` apply to
both. ``--rate``, ``--algorithm`` and ``--duration`` are defined here too.
"""

from __future__ import annotations

import argparse
import importlib
import math
from pathlib import Path

from space_teleop.planner.loader import default_robot, from_urdf
from space_teleop.planner.model import RobotModel

from .errors import AppError, check_regular_file


def add_subcommands(
    parser: argparse.ArgumentParser,
    table: dict[str, tuple[str, str]],
    dest: str,
    metavar: str,
    only: str | None = None,
) -> None:
    """One subparser per ``name -> (module, help)`` of ``table``; each module has
    ``add_arguments(parser)`` and ``run(args) -> int`` (set as ``args._run``).

    ``only``: the subcommand the command line names — only its module is imported and
    its options added (the others get their name and help: ``--help`` and a start do
    not import every subcommand's dependencies); None imports them all."""
    sub = parser.add_subparsers(dest=dest, metavar=metavar)
    for name, (module_name, help_text) in table.items():
        sub_parser = sub.add_parser(name, help=help_text, description=help_text)
        if only is not None and name != only:
            continue
        module = importlib.import_module(module_name)
        module.add_arguments(sub_parser)
        sub_parser.set_defaults(_run=module.run)


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    """The robot options (see the module docstring); :func:`load_robot` reads them."""
    from space_teleop.planner.robots import BUS_MASS, BUS_SIZE

    group = parser.add_argument_group(
        "robot (default: the embedded space robot)",
        '--arm mounts an arm of example-robot-data (pip install "space-teleop[robots]") '
        "on a generated satellite bus; --robot loads a whole free-floating robot's URDF.",
    )
    which = group.add_mutually_exclusive_group()
    which.add_argument(
        "--arm",
        default=None,
        metavar="NAME",
        help="arm to mount on a satellite bus: panda, ur5, xarm7, … (what example-robot-data "
        "ships) or an arm's URDF file",
    )
    which.add_argument("--robot", type=Path, default=None, help="URDF file of another robot")
    group.add_argument(
        "--package-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder holding package:// mesh packages (repeatable; the URDF's folder, "
        "ROS_PACKAGE_PATH, AMENT_PREFIX_PATH and installed share folders are searched too)",
    )
    group.add_argument(
        "--srdf", type=Path, default=None, help="SRDF giving the home pose and end effector"
    )
    group.add_argument(
        "--home-state",
        default=None,
        metavar="NAME",
        help="SRDF group state used as the home pose (default: ready, home, default, else "
        "the first)",
    )
    group.add_argument(
        "--lock",
        action="append",
        default=None,
        metavar="JOINT",
        help="joint fixed at its home value, e.g. a gripper finger (repeatable; --arm "
        "default: the arm's gripper joints)",
    )
    group.add_argument(
        "--ee-frame",
        default=None,
        metavar="NAME",
        help="end-effector frame (needed with --robot unless --srdf names one; --arm "
        "default: the arm's description)",
    )
    bus = parser.add_argument_group("satellite bus (with --arm)")
    bus.add_argument(
        "--bus-size",
        type=positive,
        default=None,
        metavar="M",
        help=f"side of the cubic bus [m] (default {BUS_SIZE:g})",
    )
    bus.add_argument(
        "--bus-mass",
        type=positive,
        default=None,
        metavar="KG",
        help=f"mass of the bus without its panels [kg] (default {BUS_MASS:g})",
    )
    bus.add_argument(
        "--mount-point",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="where the arm's root is fixed, bus frame [m] (default: centre of the +X face, "
        "(size/2, 0, 0))",
    )


_BUS_OPTIONS = ("bus_size", "bus_mass", "mount_point")


def load_robot(args: argparse.Namespace) -> RobotModel:
    """The robot the options of :func:`add_robot_options` name (see the module docstring).

    With ``--robot`` meshes are looked up in the ``--package-dir`` folders, then in the
    URDF's own.
    """
    arm = getattr(args, "arm", None)
    srdf = getattr(args, "srdf", None)
    home_state = getattr(args, "home_state", None)
    lock = getattr(args, "lock", None)
    bus_given = [o for o in _BUS_OPTIONS if getattr(args, o, None) is not None]
    if arm is None and bus_given:
        flags = ", ".join("--" + o.replace("_", "-") for o in bus_given)
        raise AppError(f"{flags}: the satellite bus options need --arm")
    if srdf is not None:
        srdf = check_regular_file(srdf, "--srdf")
    if arm is not None:
        from space_teleop.planner.robots import mount_arm

        kwargs = {o: getattr(args, o) for o in bus_given}
        return mount_arm(
            Path(arm) if arm.endswith(".urdf") else arm,
            ee_frame=args.ee_frame,
            srdf=srdf,
            home_state=home_state,
            lock=lock,
            package_dirs=args.package_dir,
            **kwargs,
        )
    if args.robot is None:
        given = [
            flag
            for flag, value in (
                ("--ee-frame", args.ee_frame),
                ("--srdf", srdf),
                ("--home-state", home_state),
                ("--lock", lock),
                ("--package-dir", args.package_dir or None),
            )
            if value is not None
        ]
        if given:
            raise AppError(f"{', '.join(given)}: needs --robot or --arm")
        return default_robot()
    if args.ee_frame is None and srdf is None:
        raise AppError(
            "--robot needs --ee-frame (the end-effector frame's name) or an --srdf naming one"
        )
    if home_state is not None and srdf is None:
        raise AppError("--home-state needs --srdf")
    robot_file = check_regular_file(args.robot, "--robot")
    package_dirs = [*args.package_dir, robot_file.resolve().parent]
    return from_urdf(
        robot_file,
        args.ee_frame,
        package_dirs=package_dirs,
        srdf=srdf,
        home_state=home_state,
        lock=lock or (),
    )


def robot_options_text(args: argparse.Namespace) -> str:
    """The robot options given, as command-line text (for reports), e.g. ``--arm panda``."""
    parts: list[str] = []
    for name in ("arm", "robot", "srdf", "home_state", "ee_frame", "bus_size", "bus_mass"):
        value = getattr(args, name, None)
        if value is not None:
            parts.append(f"--{name.replace('_', '-')} {value}")
    for name in ("package_dir", "lock"):
        parts += [f"--{name.replace('_', '-')} {v}" for v in getattr(args, name, None) or ()]
    point = getattr(args, "mount_point", None)
    if point is not None:
        parts.append("--mount-point " + " ".join(f"{x:g}" for x in point))
    return " ".join(parts)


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

"""``space-teleop`` command line: ``serve`` (default), ``bench``, ``simulate``, ``compare``,
``sweep``, ``export-demo``, ``find-singularity``.

Each subcommand lives in its own module with ``add_arguments(parser)`` and
``run(args) -> int``; the options they share (robot, rate, algorithm) are defined once
in :mod:`.options`. This file only dispatches and turns the package's errors into one
clear line and a non-zero exit status (no traceback).
"""

from __future__ import annotations

import argparse
import sys

from space_teleop.planner.errors import SpaceTeleopError

from .options import add_subcommands

# subcommand -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "serve": ("space_teleop.app.sandbox.server", "start the browser sandbox (default)"),
    "bench": ("space_teleop.app.bench", "benchmarks: planner (default), loop, simulate, soak"),
    "simulate": (
        "space_teleop.app.headless.simulate",
        "run a scenario headless: trace, summary, plots",
    ),
    "compare": ("space_teleop.app.headless.compare", "every solver on every built-in scenario"),
    "sweep": ("space_teleop.app.headless.sweep", "seeded random reaches per solver, in parallel"),
    "export-demo": (
        "space_teleop.app.headless.export_demo",
        "write a self-contained static web demo",
    ),
    "find-singularity": (
        "space_teleop.app.headless.find_singularity",
        "find and commit a robot's algorithmic-singularity path (for the singularity scenario)",
    ),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser; ``command``: build only that subcommand's options
    (see :func:`.options.add_subcommands`), None: all of them."""
    parser = argparse.ArgumentParser(
        prog="space-teleop",
        description=(
            "Interactive hybrid task-priority control of a free-floating space robot. "
            "With no subcommand, starts the sandbox on http://127.0.0.1:8080."
        ),
    )
    add_subcommands(parser, SUBCOMMANDS, "command", "COMMAND", only=command)
    return parser


def main(argv: list[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    if not args_list or args_list[0].startswith("-") and args_list[0] not in ("-h", "--help"):
        args_list.insert(0, "serve")
    if args_list[0] == "bench":
        from .bench import with_default_target

        args_list = with_default_target(args_list)
    # only the named subcommand's module is imported; "" (top-level --help): none
    command = args_list[0] if args_list[0] in SUBCOMMANDS else ""
    parser = build_parser(command)
    args = parser.parse_args(args_list)
    try:
        return int(args._run(args) or 0)
    except SpaceTeleopError as exc:
        print(f"space-teleop: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

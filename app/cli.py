"""``space-teleop`` command line: ``serve`` (default), ``bench``, ``simulate``, ``compare``,
``export-demo``.

Each subcommand lives in its own module with ``add_arguments(parser)`` and
``run(args) -> int``; this file only dispatches and turns the package's errors into
one clear line and a non-zero exit status (no traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from space_teleop.planner.errors import SpaceTeleopError

# subcommand -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "serve": ("space_teleop.app.server", "start the browser sandbox (default)"),
    "bench": ("space_teleop.app.bench", "measure planner step times on the default robot"),
    "simulate": ("space_teleop.app.simulate", "run a scenario headless: trace, summary, plots"),
    "compare": ("space_teleop.app.compare", "every solver on every built-in scenario"),
    "export-demo": ("space_teleop.app.export_demo", "write a self-contained static web demo"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="space-teleop",
        description=(
            "Interactive hybrid task-priority control of a free-floating space robot. "
            "With no subcommand, starts the sandbox on http://127.0.0.1:8080."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        sub_parser = sub.add_parser(name, help=help_text, description=help_text)
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue  # subcommand not built yet
        module.add_arguments(sub_parser)
        sub_parser.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args_list = list(sys.argv[1:] if argv is None else argv)
    if not args_list or args_list[0].startswith("-") and args_list[0] not in ("-h", "--help"):
        args_list.insert(0, "serve")
    args = parser.parse_args(args_list)
    run = getattr(args, "_run", None)
    if run is None:
        parser.error(f"'{args.command}' is not available in this build")
    try:
        return int(run(args) or 0)
    except SpaceTeleopError as exc:
        print(f"space-teleop: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

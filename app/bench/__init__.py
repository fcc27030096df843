"""``space-teleop bench [planner|loop|simulate|soak]``: benchmarks and the soak test.

- ``planner`` (the default): planner step times, every solver (:mod:`.planner`);
- ``loop``: the real-time loop with headless browsers attached (:mod:`.loop`);
- ``simulate``: headless throughput of ``simulate`` on the built-in scenarios
  (:mod:`.simulate`);
- ``soak``: long random runs of the loop, checked at every step (:mod:`.soak`);
- ``server``: ``serve``'s time to the first page (warm or ``--cold`` cache), to the
  compiled planner, a websocket flood and the stop (:mod:`.server`);
- ``paired``: the step against other checkouts' (a ``git worktree`` of an older commit),
  timed in turns so that the host's drift cancels (:mod:`.paired`).

Each target module has ``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse

from ..options import add_subcommands

# target -> (module, one-line help); the first is the default
TARGETS: dict[str, tuple[str, str]] = {
    "planner": ("space_teleop.app.bench.planner", "planner step times, every solver (default)"),
    "loop": ("space_teleop.app.bench.loop", "the real-time loop with headless browsers attached"),
    "simulate": ("space_teleop.app.bench.simulate", "headless throughput of simulate"),
    "soak": ("space_teleop.app.bench.soak", "long random runs of the loop, checked every step"),
    "server": ("space_teleop.app.bench.server", "serve: first page, compiled path, flood, stop"),
    "paired": ("space_teleop.app.bench.paired", "this step against other checkouts', in turns"),
}
DEFAULT_TARGET = "planner"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_subcommands(parser, TARGETS, "bench_target", "TARGET")


def with_default_target(args: list[str]) -> list[str]:
    """``bench ARGS`` → ``bench planner ARGS`` unless ARGS name a target (or ask for help)."""
    rest = args[1:]
    if rest and (rest[0] in TARGETS or rest[0] in ("-h", "--help")):
        return args
    return [args[0], DEFAULT_TARGET, *rest]


def run(args: argparse.Namespace) -> int:  # pragma: no cover - a target always sets _run
    raise SystemExit(
        "space-teleop bench: name a target (planner, loop, simulate, soak, server, paired)"
    )

"""``space-teleop bench paired``: this checkout's step against other checkouts', in turns.

On a shared machine the speed of the host drifts (the same step's median moved between
26 and 50 µs within minutes on the dev VM), so two benchmarks run one after the other
compare two moments, not two programs. Here every checkout runs in its own process and
they take turns: each turn is ``--steps`` closed-loop steps of the bench scene (the
scene of ``bench planner``), and the ratio to the first checkout is taken turn by turn,
so a slow phase of the host slows both sides of a ratio alike.

A checkout is a directory holding ``app/``, ``planner/`` and ``urdf/`` (a ``git
worktree`` of an older commit, say); each child imports ``space_teleop`` from it, with
its own kernel cache (a checkout's first run compiles its kernels, ~2 min; later runs
load them). The current installation is ``now`` (named with ``--against``, it runs as
installed). Printed: per checkout, the median of its turns' medians, their
minimum, and the median and quartiles of the ratios to the first.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

import space_teleop.planner
from space_teleop.planner.cache import cache_dir

# The child's source: written to a file and run with the checkout on PYTHONPATH, so that
# it needs nothing of the checkout it times but Planner, Simulator and the default robot.
CHILD = '''
import sys, time
import numpy as np
try:
    from space_teleop.planner.loader import default_robot
except ImportError:  # the first release had it in planner.model
    from space_teleop.planner.model import default_robot
from space_teleop.planner.planner import Planner
from space_teleop.planner.simulator import Simulator

solver, steps = sys.argv[1], int(sys.argv[2])
robot = default_robot()
sim = Simulator(robot)


def scene():
    """The bench scene: joint4 in its buffer, the obstacle above the wrist, a 10 cm reach."""
    planner = Planner(robot)
    planner.set_solver(solver)
    q0 = robot.q_home()
    theta = robot.theta(q0)
    planner.set_joint_range(3, min(theta[3] - 0.08, robot.upper[3]), robot.upper[3])
    targets = planner.default_targets(q0)
    targets.obstacle_center = targets.p_world_ee + np.array([0.0, 0.0, 0.35])
    targets.p_world_ee = targets.p_world_ee + np.array([0.1, 0.05, 0.0])
    return planner, targets, q0.copy()


planner, targets, q = scene()
for _ in range(100):  # compile or load the kernels, warm the caches
    q = sim.step(q, planner.step(q, targets, 1e-3).dtheta, 1e-3)
planner, targets, q = scene()
k = 0
print("ready", flush=True)
for _ in sys.stdin:
    samples = []
    while len(samples) < steps:
        if k == 3050:  # as bench planner: 3 000 timed steps after 50 of warm-up
            planner, targets, q = scene()
            k = 0
        t0 = time.perf_counter()
        result = planner.step(q, targets, 1e-3)
        t1 = time.perf_counter()
        q = sim.step(q, result.dtheta, 1e-3)
        if k >= 50:
            samples.append((t1 - t0) * 1e6)
        k += 1
    print(f"{np.median(samples):.4f}", flush=True)
'''


class Side(NamedTuple):
    label: str
    checkout: Path | None  # None: the current installation


class Figures(NamedTuple):
    label: str
    median_us: float  # the median of its turns' medians
    min_us: float
    ratio: float  # the median of the turn-by-turn ratios to the first side
    q1: float
    q3: float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--against",
        action="append",
        default=[],
        metavar="LABEL=DIR",
        help="another checkout (a directory with app/, planner/, urdf/); repeatable; "
        "the first one named is the reference",
    )
    parser.add_argument("--solver", default="hybrid", help="the solver timed (default hybrid)")
    parser.add_argument("--turns", type=int, default=300, help="turns per checkout")
    parser.add_argument("--steps", type=int, default=300, help="steps per turn")


def _side(spec: str) -> Side:
    label, sep, folder = spec.partition("=")
    if not sep or not label or not folder:
        raise SystemExit(f"space-teleop bench paired: --against needs LABEL=DIR, got {spec!r}")
    path = Path(folder).expanduser().resolve()
    missing = [d for d in ("app", "planner", "urdf") if not (path / d).is_dir()]
    if missing:
        raise SystemExit(f"space-teleop bench paired: {path} has no {', '.join(missing)}/")
    installed = Path(space_teleop.planner.__file__).resolve().parent
    return Side(label, None if (path / "planner").resolve() == installed else path)


def _package_dir(checkout: Path) -> Path:
    """A folder whose ``space_teleop/`` maps to ``checkout`` (what ``pip install`` does),
    kept under the cache folder: numba's cache is keyed on the source files' paths, so
    the same path next time loads the kernels compiled this time."""
    key = hashlib.sha256(str(checkout).encode()).hexdigest()[:16]
    folder = cache_dir() / "paired" / key
    package = folder / "space_teleop"
    package.mkdir(parents=True, exist_ok=True)
    for name in ("app", "planner", "urdf"):
        link = package / name
        if link.is_symlink() and link.resolve() != (checkout / name).resolve():
            link.unlink()
        if not link.is_symlink():
            link.symlink_to(checkout / name)
    return folder


def compare(sides: list[Side], solver: str, turns: int, steps: int) -> list[Figures]:
    """Run the sides in turns; their figures, ratios to ``sides[0]``."""
    with tempfile.TemporaryDirectory(prefix="space-teleop-paired-") as tmp:
        child = Path(tmp) / "child.py"
        child.write_text(CHILD)
        procs = []
        try:
            for side in sides:
                env = dict(os.environ)
                if side.checkout is not None:
                    env["PYTHONPATH"] = str(_package_dir(side.checkout))
                procs.append(
                    subprocess.Popen(
                        [sys.executable, str(child), solver, str(steps)],
                        cwd=tmp,
                        env=env,
                        stdin=subprocess.PIPE,
                        stdout=subprocess.PIPE,
                        text=True,
                    )  # fmt: skip
                )
            for side, proc in zip(sides, procs, strict=True):
                if proc.stdout is None or proc.stdout.readline().strip() != "ready":
                    raise SystemExit(f"space-teleop bench paired: {side.label} did not start")
            medians: list[list[float]] = [[] for _ in sides]
            for turn in range(turns):
                order = range(len(sides)) if turn % 2 == 0 else reversed(range(len(sides)))
                for i in order:  # alternating order: no side always follows another
                    procs[i].stdin.write("go\n")  # type: ignore[union-attr]
                    procs[i].stdin.flush()  # type: ignore[union-attr]
                    medians[i].append(float(procs[i].stdout.readline()))  # type: ignore[union-attr]
                if (turn + 1) % 50 == 0:
                    print(f"  {turn + 1}/{turns} turns", file=sys.stderr, flush=True)
        finally:
            for proc in procs:
                if proc.stdin is not None:
                    proc.stdin.close()
                proc.wait(30)
    figures = []
    for side, own in zip(sides, medians, strict=True):
        ratios = [a / b for a, b in zip(own, medians[0], strict=True)]
        q1, _, q3 = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else (1.0, 1.0, 1.0)
        figures.append(
            Figures(side.label, statistics.median(own), min(own), statistics.median(ratios), q1, q3)
        )
    return figures


def run(args: argparse.Namespace) -> int:
    if not args.against:
        raise SystemExit("space-teleop bench paired: name a checkout with --against LABEL=DIR")
    if args.turns < 1 or args.steps < 10:
        raise SystemExit("space-teleop bench paired: --turns must be >= 1 and --steps >= 10")
    sides = [_side(spec) for spec in args.against] + [Side("now", None)]
    figures = compare(sides, args.solver, args.turns, args.steps)
    ref = figures[0].label
    print(f"{args.solver} on the bench scene, {args.turns} turns of {args.steps} steps each")
    for f in figures:
        print(
            f"{f.label:12s} turn medians: median {f.median_us:6.1f} µs (min {f.min_us:5.1f}); "
            f"× {ref}: median {f.ratio:.3f} (quartiles {f.q1:.3f}–{f.q3:.3f})"
        )
    return 0

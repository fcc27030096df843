"""``space-teleop bench simulate``: headless throughput of ``simulate``, the six built-in
scenarios with one solver at 1 kHz, on the default robot and a second robot side by side
(``--arm panda`` unless the robot options name another; ``--alone`` for one robot).

Each run is exactly what ``simulate`` does (the chosen engine + trace recording, no plots
or recording); the figure is simulated time / wall time, wall time including the
precomputed target table. Every scenario runs ``--repeat`` times per robot, the two
robots interleaved (a shared machine's load hits both alike); the table gives the
median real-time factor per scenario and robot and their ratio. The target is ≥ 20×
real time at 1 kHz (≤ 50 µs per step) on ``reach-return``. The planner figure is the
median of the steps that ran through ``Planner.step`` and were timed (all steps with the
loop engine; every 50th and the coal steps with the batch engine).
"""

from __future__ import annotations

import argparse
import json
import statistics

from space_teleop.planner.loader import default_robot
from space_teleop.planner.model import RobotModel

from ..headless.simulate import ENGINES, run_scenario
from ..options import (
    add_algorithm_option,
    add_duration_option,
    add_rate_option,
    add_robot_options,
    load_robot,
)
from ..scenarios import BUILTIN, load_scenario
from ..scenarios.fit import robot_key

TARGET = 20.0  # × real time
TARGET_SCENARIO = "reach-return"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_algorithm_option(parser)
    add_rate_option(parser)
    add_duration_option(parser, "[s] per scenario (default: full)")
    parser.add_argument("--engine", default="auto", choices=ENGINES)
    parser.add_argument(
        "--repeat", type=int, default=3, help="runs per scenario and robot (default 3)"
    )
    parser.add_argument(
        "--scenarios", default=",".join(BUILTIN), help="comma-separated scenario names"
    )
    parser.add_argument(
        "--alone", action="store_true", help="only the robot of the options (no side by side)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_robot_options(parser)


def _robots(args: argparse.Namespace) -> list[tuple[str, RobotModel]]:
    given = args.arm is not None or args.robot is not None
    if args.alone:
        robot = load_robot(args)
        return [(robot_key(robot), robot)]
    if not given:
        args.arm = "panda"
    second = load_robot(args)
    first = default_robot()
    return [(robot_key(first), first), (robot_key(second), second)]


def _one(robot: RobotModel, name: str, args: argparse.Namespace) -> dict:
    res = run_scenario(
        robot, load_scenario(name), args.algorithm, rate=args.rate, duration=args.duration,
        engine=args.engine,
    )  # fmt: skip
    s = res.summary
    return {
        "steps": s["steps"],
        "sim_s": s["duration_s"],
        "wall_s": s["wall_time_s"],
        "realtime_factor": s["realtime_factor"],
        "per_step_us": 1e6 * s["wall_time_s"] / s["steps"],
        "planner_median_us": s["planner_step_us"]["median"],
        "engine": s["engine"],
    }


def _median(runs: list[dict]) -> dict:
    """The run with the median real-time factor, and that factor's spread."""
    ordered = sorted(runs, key=lambda r: r["realtime_factor"])
    out = dict(ordered[(len(ordered) - 1) // 2])
    out["realtime_factor_median"] = statistics.median(r["realtime_factor"] for r in runs)
    out["realtime_factor_min_max"] = [ordered[0]["realtime_factor"], ordered[-1]["realtime_factor"]]
    out["repeats"] = len(runs)
    return out


def run(args: argparse.Namespace) -> int:
    if args.repeat < 1:
        raise SystemExit("space-teleop bench simulate: --repeat must be ≥ 1")
    robots = _robots(args)
    names = [n.strip() for n in args.scenarios.split(",") if n.strip()]
    for name in names:
        load_scenario(name)  # a bad name fails before anything runs
    runs: dict[str, dict[str, list[dict]]] = {n: {k: [] for k, _ in robots} for n in names}
    for name in names:
        for _ in range(args.repeat):
            for key, robot in robots:  # interleaved: the machine's load hits both alike
                runs[name][key].append(_one(robot, name, args))
    table = {n: {k: _median(r) for k, r in by.items()} for n, by in runs.items()}
    keys = [k for k, _ in robots]
    total = {}
    for key in keys:
        sim = sum(table[n][key]["sim_s"] for n in names)
        wall = sum(table[n][key]["wall_s"] for n in names)
        total[key] = {"sim_s": sim, "wall_s": wall, "realtime_factor": sim / wall}
    report = {
        "algorithm": args.algorithm,
        "rate_hz": args.rate,
        "robots": keys,
        "repeat": args.repeat,
        "target": {"scenario": TARGET_SCENARIO, "realtime_factor": TARGET},
        "runs": table,
        "total": total,
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    head = f"{'scenario':<20}" + "".join(f"  {k + ' ×RT (µs/step)':>26}" for k in keys)
    if len(keys) == 2:
        head += f"  {'ratio ' + keys[1] + '/' + keys[0]:>20}"
    print(f"bench simulate: {args.algorithm} at {args.rate:g} Hz, median of {args.repeat} runs")
    print(head)
    for name in names:
        cells = [table[name][k] for k in keys]
        line = f"{name:<20}" + "".join(
            f"  {c['realtime_factor_median']:>16.2f}× ({c['per_step_us']:>5.0f})" for c in cells
        )
        if len(keys) == 2:
            ratio = cells[1]["realtime_factor_median"] / cells[0]["realtime_factor_median"]
            line += f"  {ratio:>20.2f}"
        print(line, flush=True)
    line = f"{'total':<20}" + "".join(
        f"  {total[k]['realtime_factor']:>16.2f}× {'':>7}" for k in keys
    )
    print(line)
    if TARGET_SCENARIO in table:
        for key in keys:
            factor = table[TARGET_SCENARIO][key]["realtime_factor_median"]
            verdict = "meets" if factor >= TARGET else "does NOT meet"
            print(
                f"{key}: {TARGET_SCENARIO} {factor:.2f}× real time; {verdict} the "
                f"{TARGET:g}× target"
            )
    return 0

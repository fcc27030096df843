"""``space-teleop bench simulate``: headless throughput of ``simulate``, the six built-in
scenarios with one solver at 1 kHz (``[--duration S] [--algorithm NAME]
[--engine auto|loop|batch]``). Each run is exactly what ``simulate`` does (the chosen
engine + trace recording, no plots or recording); the figure is simulated time / wall
time, wall time including the precomputed target table. The target is ≥ 20× real time
at 1 kHz (≤ 50 µs per step). The planner figure is the median of the steps that ran
through ``Planner.step`` and were timed (all steps with the loop engine; every 50th and
the coal steps with the batch engine).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from ..headless.simulate import ENGINES, run_scenario
from ..options import (
    add_algorithm_option,
    add_duration_option,
    add_rate_option,
    add_robot_options,
    load_robot,
)
from ..scenarios import BUILTIN, load_scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_algorithm_option(parser)
    add_rate_option(parser)
    add_duration_option(parser, "[s] per scenario (default: full)")
    parser.add_argument("--engine", default="auto", choices=ENGINES)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_robot_options(parser)


def run(args: argparse.Namespace) -> int:
    robot = load_robot(args)
    rows = []
    for name in BUILTIN:
        scenario = load_scenario(name)
        res = run_scenario(
            robot, scenario, args.algorithm, rate=args.rate, duration=args.duration,
            engine=args.engine,
        )  # fmt: skip
        s = res.summary
        per_step = 1e6 * s["wall_time_s"] / s["steps"]
        rows.append(
            {
                "scenario": name,
                "steps": s["steps"],
                "sim_s": s["duration_s"],
                "wall_s": s["wall_time_s"],
                "realtime_factor": s["realtime_factor"],
                "per_step_us": per_step,
                "planner_median_us": s["planner_step_us"]["median"],
                "engine": s["engine"],
            }
        )
        if not args.json:
            r = rows[-1]
            print(
                f"{name:<20} {r['steps']} steps in {r['wall_s']:.2f} s wall = "
                f"{r['realtime_factor']:.2f}× real time ({per_step:.0f} µs/step, {r['engine']}; "
                f"planner median {r['planner_median_us']:.0f} µs)",
                flush=True,
            )
    sim = sum(r["sim_s"] for r in rows)
    wall = sum(r["wall_s"] for r in rows)
    total = {"sim_s": sim, "wall_s": wall, "realtime_factor": sim / wall, "target": 20.0}
    total["per_step_us_median"] = float(np.median([r["per_step_us"] for r in rows]))
    if args.json:
        print(
            json.dumps(
                {"algorithm": args.algorithm, "rate_hz": args.rate, "runs": rows, "total": total},
                indent=2,
            )
        )
    else:
        verdict = "meets" if total["realtime_factor"] >= 20 else "does NOT meet"
        print(
            f"total: {sim:.1f} s simulated in {wall:.1f} s wall = {total['realtime_factor']:.2f}× "
            f"real time at {args.rate:g} Hz with {args.algorithm}; {verdict} the 20× target"
        )
    return 0

"""``space-teleop sweep``: many seeded random reaches per solver, as independent episodes.

Each episode starts at the robot's home, moves the end-effector target along a cosine
line for ``--move`` seconds and holds it for ``--hold`` (:func:`planner.reach.episode.
run_reach`, the planner's compiled steps at ``--rate``). Targets are attitude-reachable
(:func:`planner.reach.targets.sample_targets`) unless ``--unfiltered``. Episodes run in
parallel on all local cores (one process each), or on a Ray cluster with ``--ray
ADDRESS`` (``pip install ".[ray]"``). Writes ``sweep.json`` (every episode) and
``sweep.md`` (the table) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from space_teleop.planner import robots
from space_teleop.planner.reach.episode import SUCCESS_RADIUS
from space_teleop.planner.reach.targets import ReachTarget, sample_targets
from space_teleop.planner.solvers import PRIORITISED, SOLVER_NAMES, law_code

from ..errors import AppError
from ..options import add_rate_option, add_robot_options, load_robot, robot_options_text
from .output import Progress, commit, prepare_out

DEFAULT_SOLVERS = ("hybrid", "rns-strict", "chiaverini", "hybrid-uncompensated", "extended-ls")
BANDS = ((0.0, 0.2), (0.2, 0.3), (0.3, 0.4), (0.4, np.inf))  # [m] shares by distance
PLANNED_CANDIDATES = 8  # reconfigurations tried per target in planned mode
CEILING_CANDIDATES = 24  # ... for the ceiling (a generous budget)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--count", type=int, default=100, help="targets (episodes per solver)")
    parser.add_argument("--seed", type=int, default=0, help="target sampling seed")
    parser.add_argument("--radius", type=float, default=0.4, help="max distance [m]")
    parser.add_argument("--min-radius", type=float, default=0.05, help="min distance [m]")
    parser.add_argument("--move", type=float, default=5.0, help="line duration [s]")
    parser.add_argument("--hold", type=float, default=3.0, help="hold duration [s]")
    parser.add_argument(
        "--solvers", default=",".join(DEFAULT_SOLVERS), help="comma-separated solver names"
    )
    parser.add_argument(
        "--unfiltered",
        action="store_true",
        help="targets uniform in the shell, reachable or not (default: attitude-reachable)",
    )
    parser.add_argument(
        "--mode",
        choices=("local", "planned"),
        default="local",
        help="local: the law alone; planned: where the law alone ends more than 5 mm short, "
        "up to 8 reconfigured reaches (planner/reach/search.py, README: Reach)",
    )
    parser.add_argument(
        "--ceiling",
        action="store_true",
        help="also search, with a generous budget, for a path to every target no solver "
        "reached: the share of targets reachable at all with the attitude held",
    )
    parser.add_argument(
        "--ceiling-candidates",
        type=int,
        default=CEILING_CANDIDATES,
        metavar="N",
        help=f"reconfigured reaches the ceiling tries per target (default {CEILING_CANDIDATES}; "
        "the first N of a larger budget are the same draws)",
    )
    parser.add_argument("--workers", type=int, default=0, help="processes (0: all cores)")
    parser.add_argument("--ray", metavar="ADDRESS", help="run episodes on a Ray cluster")
    add_rate_option(parser)
    add_robot_options(parser)


SHAPING_OPTIONS = ("radius", "min_radius", "move", "hold", "solvers", "unfiltered", "mode",
                   "ceiling", "ceiling_candidates", "rate")  # fmt: skip
"""The sweep's options, besides count, seed and the robot, that change its results."""


def command_line(args: argparse.Namespace) -> str:
    """``space-teleop sweep`` with the count, the seed and every option that shaped the
    results and differs from its default, robot options included (a table says what
    made it)."""
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    defaults = vars(parser.parse_args(["--out", "-"]))
    words = ["space-teleop sweep", f"--count {args.count}", f"--seed {args.seed}"]
    for key in SHAPING_OPTIONS:
        value = getattr(args, key, defaults[key])
        if value == defaults[key]:
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            words.append(flag)
        elif isinstance(value, float):
            words.append(f"{flag} {value:g}")
        else:
            words.append(f"{flag} {value}")
    robot = robot_options_text(args)
    return " ".join(words + ([robot] if robot else []))


class Episode(NamedTuple):
    """What a worker needs for one reach (picklable)."""

    robot_spec: Any  # RobotModel.spec: rebuilds the robot in the worker
    solver: str
    target: int
    p_target: tuple[float, float, float]
    move: float
    hold: float
    rate: float
    mode: str = "local"  # "local" | "planned" | "ceiling"
    candidates: int = 0  # reconfigurations to try (planned and ceiling modes)


_CACHE: dict[Any, Any] = {}


def _robot(spec: Any):
    key = repr(spec)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = robots.load(spec)
    return _CACHE[key]


def run_episode(episode: Episode) -> dict[str, Any]:
    """One reach in this process (the planner and simulator are built per episode)."""
    from space_teleop.planner.planner import Planner
    from space_teleop.planner.reach.episode import run_reach
    from space_teleop.planner.reach.search import search_reach
    from space_teleop.planner.simulator import Simulator
    from space_teleop.planner.types import PlannerSettings

    robot = _robot(episode.robot_spec)
    planner = Planner(robot, PlannerSettings(solver=episode.solver))
    sim, q0, p = Simulator(robot), robot.q_home(), np.array(episode.p_target)
    kw = {"move": episode.move, "hold": episode.hold, "rate": episode.rate}
    row: dict[str, Any] = {"solver": episode.solver, "target": episode.target}
    if episode.mode == "local":
        result = run_reach(planner, sim, q0, p, **kw)
        row["mode_used"] = "local"
    else:
        found = search_reach(
            planner, sim, q0, p, **kw, seed=episode.target, candidates=episode.candidates
        )
        result = found.result
        row["mode_used"] = "local" if found.candidate == 0 else "planned"
        row["local_end_error"] = found.law_alone.end_error
        row["candidates_tried"] = found.tried
        row["search_wall_time"] = found.wall_time
    return {**row, **result._asdict()}


def _run_local(episodes: list[Episode], workers: int, progress: Progress) -> list[dict]:
    if workers == 1:
        out = []
        for i, episode in enumerate(episodes):
            out.append(run_episode(episode))
            progress.update(i + 1)
        return out
    with ProcessPoolExecutor(max_workers=workers, initializer=_warm) as pool:
        out = []
        for i, row in enumerate(pool.map(run_episode, episodes, chunksize=1)):
            out.append(row)
            progress.update(i + 1)
    return out


def _warm() -> None:
    from space_teleop.planner.warmup import warm_up

    warm_up()


def _run_ray(episodes: list[Episode], address: str, progress: Progress) -> list[dict]:
    try:
        import ray
    except ImportError:
        raise AppError('--ray needs Ray: pip install ".[ray]"') from None
    started = not ray.is_initialized()
    ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    try:
        remote = ray.remote(run_episode)
        pending = {remote.remote(e): i for i, e in enumerate(episodes)}
        out: list[dict | None] = [None] * len(episodes)
        done = 0
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                out[pending.pop(ref)] = ray.get(ref)
                done += 1
                progress.update(done)
    finally:
        if started:  # a local instance we started, or our connection to a cluster
            ray.shutdown()
    return out  # type: ignore[return-value]


def summarise(rows: Iterable[dict], targets: list[ReachTarget], dt: float) -> dict[str, Any]:
    """Per solver: shares within 5 mm (all, by distance band), end-error median/p90,
    worst attitude error, bound violations, largest per-step change, wall time."""
    by_solver: dict[str, list[dict]] = {}
    for row in rows:
        by_solver.setdefault(row["solver"], []).append(row)
    distance = np.array([t.distance for t in targets])
    out: dict[str, Any] = {}
    for solver, rs in by_solver.items():
        rs = sorted(rs, key=lambda r: r["target"])
        err = np.array([r["end_error"] for r in rs])
        d = distance[[r["target"] for r in rs]]
        ok = err < SUCCESS_RADIUS
        bands = {}
        for lo, hi in BANDS:
            inside = (d >= lo) & (d < hi)
            if inside.any():
                label = f"{lo:.1f}-{hi:.1f} m" if np.isfinite(hi) else f">{lo:.1f} m"
                bands[label] = {"count": int(inside.sum()), "share": float(ok[inside].mean())}
        out[solver] = {
            "episodes": len(rs),
            "share_within_5mm": float(ok.mean()),
            "end_error_mm": {
                "median": float(np.median(err) * 1e3),
                "p90": float(np.percentile(err, 90) * 1e3),
            },
            "max_attitude_error_deg": max(r["max_attitude_error_deg"] for r in rs),
            "position_violations": sum(r["position_violations"] for r in rs),
            "speed_violations": sum(r["speed_violations"] for r in rs),
            "acceleration_violations": sum(r["acceleration_violations"] for r in rs),
            "max_command_change": max(r["max_command_change"] for r in rs),
            "max_command_change_ratio": max(r["max_command_change_ratio"] for r in rs),
            "wall_time_s": sum(r["wall_time"] for r in rs),
            "bands": bands,
        }
    return out


def markdown(summary: dict[str, Any], header: str) -> str:
    lines = [
        header,
        "",
        "| solver | within 5 mm | end error median / p90 [mm] | max attitude error [°] | "
        "violations pos / speed / accel | max Δθ̇ per step [rad/s] (× a_max·dt) | "
        "0.2–0.3 m | 0.3–0.4 m | wall [s] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for solver, s in summary.items():
        b = s["bands"]

        def band(label: str, bands: dict = b) -> str:
            v = bands.get(label)
            return f"{100 * v['share']:.0f} % ({v['count']})" if v else "–"

        e = s["end_error_mm"]
        lines.append(
            f"| `{solver}` | {100 * s['share_within_5mm']:.0f} % | "
            f"{e['median']:.1f} / {e['p90']:.1f} | {s['max_attitude_error_deg']:.2e} | "
            f"{s['position_violations']} / {s['speed_violations']} / "
            f"{s['acceleration_violations']} | {s['max_command_change']:.2e} "
            f"({s['max_command_change_ratio']:.3f}) | {band('0.2-0.3 m')} | "
            f"{band('0.3-0.4 m')} | {s['wall_time_s']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def sweep(
    robot,
    solvers: list[str],
    targets: list[ReachTarget],
    *,
    move: float,
    hold: float,
    rate: float,
    mode: str = "local",
    workers: int = 0,
    ray_address: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    only: list[int] | None = None,
    candidates: int | None = None,
) -> tuple[list[dict], dict[str, Any]]:
    """Every (solver, target) episode; returns the rows and the per-solver summary.

    ``only``: run just these target indices (the ceiling's unreached ones);
    ``candidates``: reconfigurations per target in the planned and ceiling modes (None:
    the mode's default)."""
    if candidates is None:
        candidates = CEILING_CANDIDATES if mode == "ceiling" else PLANNED_CANDIDATES
    which = range(len(targets)) if only is None else only
    episodes = [
        Episode(robot.spec, solver, i, tuple(float(x) for x in targets[i].p_world_ee), move,
                hold, rate, mode, candidates)
        for solver in solvers
        for i in which
    ]  # fmt: skip
    bar = Progress("ceiling search" if mode == "ceiling" else "sweep", len(episodes))
    if progress is not None:
        bar.update = lambda done: progress(done, len(episodes))  # type: ignore[method-assign]
    n = workers or os.cpu_count() or 1
    rows = (
        _run_ray(episodes, ray_address, bar)
        if ray_address
        else _run_local(episodes, min(n, len(episodes)), bar)
    )
    bar.close()
    return rows, summarise(rows, targets, 1.0 / rate)


def _ceiling(robot, targets, rows, args) -> dict[str, Any]:
    """Targets reached within 5 mm by any prioritised solver (attitude held to 1e-3°), then
    the reach planner with a generous budget on the rest."""
    held = [r for r in rows if r["solver"] in PRIORITISED and r["max_attitude_error_deg"] <= 1e-3]
    reached = {r["target"] for r in held if r["end_error"] < SUCCESS_RADIUS}
    rest = [i for i in range(len(targets)) if i not in reached]
    extra, _ = sweep(
        robot, ["hybrid"], targets, move=args.move, hold=args.hold, rate=args.rate,
        mode="ceiling", workers=args.workers, ray_address=args.ray, only=rest,
        candidates=args.ceiling_candidates,
    )  # fmt: skip
    found = {
        r["target"] for r in extra
        if r["end_error"] < SUCCESS_RADIUS and r["max_attitude_error_deg"] <= 1e-3
    }  # fmt: skip
    return {
        "share": (len(reached) + len(found)) / len(targets),
        "by_solvers": sorted(reached),
        "by_planner": sorted(found),
        "searched": len(rest),
        "planner_reached": len(found),
        "episodes": extra,
    }


def run(args: argparse.Namespace) -> int:
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    for name in solvers:
        law_code(name)  # unknown names: one clear error
    if args.count < 1:
        raise AppError("--count must be at least 1")
    if not 0.0 <= args.min_radius < args.radius:
        raise AppError("need 0 ≤ --min-radius < --radius")
    if args.move <= 0 or args.hold < 0:
        raise AppError("--move must be > 0 and --hold ≥ 0")
    if args.ceiling_candidates < 1:
        raise AppError("--ceiling-candidates must be at least 1")
    robot = load_robot(args)
    tmp = prepare_out(args.out)
    t0 = time.perf_counter()
    targets = sample_targets(
        robot,
        args.count,
        args.seed,
        radius=(args.min_radius, args.radius),
        filtered=not args.unfiltered,
    )
    rows, summary = sweep(
        robot,
        solvers,
        targets,
        move=args.move,
        hold=args.hold,
        rate=args.rate,
        mode=args.mode,
        workers=args.workers,
        ray_address=args.ray,
    )
    ceiling = None
    if args.ceiling:
        ceiling = _ceiling(robot, targets, rows, args)
    wall = time.perf_counter() - t0
    kind = "unfiltered" if args.unfiltered else "attitude-reachable"
    header = (
        f"`{command_line(args)}` on "
        f"{Path(robot.urdf_path).name}: {kind} targets {args.min_radius}–{args.radius} m "
        f"(median {np.median([t.distance for t in targets]):.2f} m), {args.move:g} s line "
        f"+ {args.hold:g} s hold at {args.rate:g} Hz; wall {wall:.0f} s"
    )
    record = {
        "robot": str(robot.urdf_path),
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
                 if not k.startswith("_")},
        "targets": [
            {"p_world_ee": t.p_world_ee.tolist(), "distance": t.distance,
             "theta": None if t.theta is None else t.theta.tolist()}
            for t in targets
        ],
        "episodes": rows,
        "summary": summary,
        "ceiling": ceiling,
        "prioritised": sorted(PRIORITISED & set(solvers)),
        "wall_time_s": wall,
    }  # fmt: skip
    (tmp / "sweep.json").write_text(json.dumps(record, indent=1, default=str))  # paths
    text = markdown(summary, header)
    if ceiling is not None:
        text += (
            f"\nCeiling: {100 * ceiling['share']:.0f} % of the targets reached within 5 mm with "
            f"the attitude held throughout, by any prioritised solver above or by the search "
            f"with {args.ceiling_candidates} reconfigurations on the others "
            f"({ceiling['planner_reached']} of {ceiling['searched']} searched).\n"
        )
    (tmp / "sweep.md").write_text(text)
    commit(tmp, args.out)
    print(text)
    print(f"wrote {args.out}/sweep.json and sweep.md")
    return 0


__all__ = ["SOLVER_NAMES", "sweep", "summarise", "markdown"]

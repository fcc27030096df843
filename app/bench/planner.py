"""``space-teleop bench`` (``bench planner``): planner step times, every solver.

All constraint kinds are enabled, with the obstacle and a narrowed joint range placed
so that some constraints are active. Medians and p99 are in µs; the reference is the
bare pinocchio kinematics (centroidal map + frame Jacobian) measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin

from space_teleop.planner.model import RobotModel
from space_teleop.planner.planner import SOLVER_NAMES, Planner
from space_teleop.planner.simulator import Simulator

from ..options import add_robot_options, load_robot
from ..warmup import prepare_kernels

BUFFER_JOINT = 3  # narrowed so that this joint sits in its buffer (joint4 of the default robot)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=3000, help="timed steps per solver")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_robot_options(parser)
    parser.add_argument("--interpreted-only", action="store_true", help=argparse.SUPPRESS)


def _stats(samples_s: list[float]) -> dict[str, float]:
    us = np.array(samples_s) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99))}


def _time(fn, steps: int) -> dict[str, float]:
    samples = []
    for _ in range(steps):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return _stats(samples)


def run(args: argparse.Namespace) -> int:
    if args.steps < 10:
        raise SystemExit("space-teleop bench: --steps must be at least 10")
    robot = load_robot(args)
    if args.interpreted_only:  # the child of _time_interpreted: NUMBA_DISABLE_JIT is set
        print(json.dumps(_time_solver(robot, Simulator(robot), "hybrid", args.steps, 1.0)))
        return 0
    prepare_kernels()
    model, data = robot.model, robot.model.createData()
    q0 = robot.q_home()
    fid = robot.ee_frame_id

    def bare() -> None:
        pin.computeCentroidalMap(model, data, q0)
        pin.computeFrameJacobian(model, data, q0, fid, pin.LOCAL_WORLD_ALIGNED)

    results: dict[str, object] = {"robot": robot.urdf_path.name, "steps": args.steps}
    results["bare_kinematics"] = _time(bare, args.steps)
    sim = Simulator(robot)
    bare_us = results["bare_kinematics"]["median_us"]
    solvers = {name: _time_solver(robot, sim, name, args.steps, bare_us) for name in SOLVER_NAMES}
    reference = {"hybrid": _time_interpreted(args.steps, bare_us)}
    results["solvers"] = solvers
    results["interpreted"] = reference  # the same law run as Python (NUMBA_DISABLE_JIT)
    results["simulator_step"] = _time(lambda: sim.step(q0, np.full(robot.n, 0.1), 1e-3), args.steps)
    results["pink"] = _pink_reference(robot, args.steps)
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    b = results["bare_kinematics"]
    print(f"robot {results['robot']}, {args.steps} steps each, all constraint kinds enabled")
    label = "bare pinocchio kinematics"
    print(f"{label:34s} median {b['median_us']:6.1f} µs  p99 {b['p99_us']:6.1f} µs")
    rows = [(f"{name} [{e['path']}]", e) for name, e in solvers.items()]
    rows += [(f"{name} [interpreted]", e) for name, e in reference.items()]
    for label, e in rows:
        print(
            f"{label:34s} median {e['median_us']:6.1f} µs  p99 {e['p99_us']:6.1f} µs"
            f"  ×{e['ratio_to_bare']:5.1f} bare  ({e['mean_active_constraints']:.1f} active)"
        )
    s = results["simulator_step"]
    print(
        f"{'simulator RKMK4 step':34s} median {s['median_us']:6.1f} µs  p99 {s['p99_us']:6.1f} µs"
    )
    pink = results["pink"]
    if isinstance(pink, dict):
        med, p99 = pink["median_us"], pink["p99_us"]
        print(f"{'pink solve_ik (peer)':34s} median {med:6.1f} µs  p99 {p99:6.1f} µs")
    else:
        print(f"{'pink solve_ik (peer)':34s} {pink}")
    return 0


def _time_solver(
    robot: RobotModel,
    sim: Simulator,
    name: str,
    steps: int,
    bare_us: float,
) -> dict[str, object]:
    """Closed-loop steps in the bench scene: joint4 in its buffer, the obstacle near the
    end effector, a 10 cm reach; the first 50 steps are warm-up."""
    planner = Planner(robot)
    planner.set_solver(name)
    q0 = robot.q_home()
    theta = robot.theta(q0)
    j = BUFFER_JOINT
    if j < robot.n and robot.joints[j].bounded:  # joint4 in its buffer
        planner.set_joint_range(j, min(theta[j] - 0.08, robot.upper[j]), robot.upper[j])
    targets = planner.default_targets(q0)
    targets.obstacle_center = targets.p_world_ee + np.array([0.0, 0.0, 0.35])
    targets.p_world_ee = targets.p_world_ee + np.array([0.1, 0.05, 0.0])
    q = q0.copy()
    samples, active = [], []
    for k in range(steps + 50):
        t0 = time.perf_counter()
        result = planner.step(q, targets, 1e-3)
        if k >= 50:
            samples.append(time.perf_counter() - t0)
            active.append(len(result.active_constraints))
        q = sim.step(q, result.dtheta, 1e-3)
    entry: dict[str, object] = dict(_stats(samples))
    entry["ratio_to_bare"] = entry["median_us"] / bare_us
    entry["mean_active_constraints"] = float(np.mean(active))
    from space_teleop.planner.kernels import INTERPRETED

    entry["path"] = "interpreted" if INTERPRETED else "compiled"
    return entry


def _time_interpreted(steps: int, bare_us: float) -> dict[str, object]:
    """``hybrid`` timed in a child process with numba's JIT disabled (the same law as
    Python on numpy, pinocchio and coal: what runs while the kernels compile)."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    cmd = [sys.executable, "-m", "space_teleop.app.cli", "bench", "--interpreted-only"]
    out = subprocess.run(
        [*cmd, "--steps", str(max(10, steps // 10))], env=env, capture_output=True, text=True
    )
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1:]}
    entry = json.loads(out.stdout.strip().splitlines()[-1])
    entry["ratio_to_bare"] = entry["median_us"] / bare_us
    return entry


def _pink_reference(robot: RobotModel, steps: int) -> dict[str, float] | str:
    """pink's ``solve_ik`` on the same arm (fixed base): frame + posture task, if installed."""
    try:
        import pink
        from pink.tasks import FrameTask, PostureTask
    except ImportError:
        return "not installed (pip install pin-pink to compare)"
    fixed = pin.buildModelFromUrdf(str(robot.urdf_path))
    config = pink.Configuration(fixed, fixed.createData(), pin.neutral(fixed) + 0.3)
    ee = FrameTask(robot.ee_frame, position_cost=1.0, orientation_cost=0.1)
    ee.set_target(config.get_transform_frame_to_world(robot.ee_frame))
    posture = PostureTask(cost=1e-3)
    posture.set_target(config.q)
    try:
        import qpsolvers

        solver = (
            "proxqp" if "proxqp" in qpsolvers.available_solvers else qpsolvers.available_solvers[0]
        )
    except (ImportError, IndexError):
        return "no QP solver available for pink"
    return _time(lambda: pink.solve_ik(config, [ee, posture], 1e-3, solver=solver), steps)

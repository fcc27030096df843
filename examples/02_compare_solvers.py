"""Two solvers, same reach: hybrid keeps the base attitude strictly, extended-ls trades it."""

from __future__ import annotations

import argparse

import numpy as np

from space_teleop.planner import Planner, PlannerSettings, Simulator, StepResult, default_robot

DT = 1e-3  # [s]
REACH = np.array([0.15, -0.1, 0.1])  # [m] end-effector target offset from home


def run(solver: str, seconds: float) -> list[StepResult]:
    """Closed-loop steps of ``solver`` toward the same target; every step's result."""
    robot = default_robot()
    planner = Planner(robot, PlannerSettings(solver=solver))
    sim = Simulator(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + REACH
    results = []
    for _ in range(int(seconds / DT)):
        result = planner.step(q, targets, DT)
        q = sim.step(q, result.dtheta, DT)
        results.append(result)
    return results


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated time [s]")
    parser.add_argument("--solvers", nargs=2, default=["hybrid", "extended-ls"])
    args = parser.parse_args(argv)

    print(f"{'solver':<14} {'final ee error [mm]':>20} {'max attitude error [°]':>23}")
    for solver in args.solvers:
        results = run(solver, args.seconds)
        ee = 1e3 * np.linalg.norm(results[-1].ee_position_error)
        att = max(np.degrees(np.linalg.norm(r.attitude_error)) for r in results)
        print(f"{solver:<14} {ee:>20.2f} {att:>23.2e}")


if __name__ == "__main__":
    main()

"""Load your own URDF as a free-floating robot, list its joints and hold its pose."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from space_teleop.planner import Planner, RobotModel, Simulator, default_robot, from_urdf


def describe(robot: RobotModel) -> None:
    print(f"{robot.urdf_path.name}: {robot.n} joints, end effector '{robot.ee_frame}'")
    for joint, lo, hi in zip(robot.joints, robot.lower, robot.upper, strict=True):
        limits = "continuous" if not joint.bounded else f"[{lo:+.3f}, {hi:+.3f}]"
        print(f"  {joint.name:<10} {joint.kind:<11} {limits}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("urdf", nargs="?", type=Path, help="URDF file (default: the built-in)")
    parser.add_argument("--ee-frame", default="ee", help="end-effector frame of the URDF")
    parser.add_argument(
        "--package-dir", type=Path, action="append", default=[], help="package:// root"
    )
    args = parser.parse_args(argv)

    # The built-in robot is a URDF too: from_urdf(default_robot().urdf_path, "ee").
    path = args.urdf if args.urdf is not None else default_robot().urdf_path
    robot = from_urdf(path, args.ee_frame, package_dirs=args.package_dir)
    describe(robot)

    planner, sim = Planner(robot), Simulator(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + np.array([0.0, 0.0, 0.05])  # 5 cm up
    for _ in range(2000):  # 2 s at 1 kHz
        result = planner.step(q, targets, 1e-3)
        q = sim.step(q, result.dtheta, 1e-3)
    error_mm = 1e3 * np.linalg.norm(result.ee_position_error)
    print(f"after 2 s: end-effector error {error_mm:.2f} mm, solver {result.solver}")


if __name__ == "__main__":
    main()

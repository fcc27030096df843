"""Headless reach: the end effector moves 10 cm while the base attitude is held; plot saved."""

from __future__ import annotations

import argparse

import numpy as np

from space_teleop.planner import Planner, Simulator, default_robot

DT = 1e-3  # [s] control period (1 kHz)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated time [s]")
    parser.add_argument("--out", default="reach.png", help="where to save the plot")
    args = parser.parse_args(argv)

    robot = default_robot()
    planner, sim = Planner(robot), Simulator(robot)  # the hybrid law by default
    q = robot.q_home()
    targets = planner.default_targets(q)  # hold the current end-effector pose and attitude
    targets.p_world_ee = targets.p_world_ee + np.array([0.1, 0.0, 0.0])  # [m]

    t, ee_mm, att_deg = [], [], []
    for k in range(int(args.seconds / DT)):
        result = planner.step(q, targets, DT)  # a StepResult: θ̇ and what it achieves
        q = sim.step(q, result.dtheta, DT)  # momentum-conserving integration
        t.append(k * DT)
        ee_mm.append(1e3 * np.linalg.norm(result.ee_position_error))
        att_deg.append(np.degrees(np.linalg.norm(result.attitude_error)))
    print(f"end-effector error {ee_mm[0]:.1f} mm → {ee_mm[-1]:.2f} mm in {args.seconds:g} s")
    print(f"largest base attitude error {max(att_deg):.2e}°")

    import matplotlib

    matplotlib.use("Agg")  # no display needed
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5), layout="constrained")
    top.plot(t, ee_mm)
    top.set_ylabel("end-effector error [mm]")
    bottom.plot(t, att_deg, color="C3")
    bottom.set_ylabel("base attitude error [°]")
    bottom.set_xlabel("t [s]")
    fig.suptitle("hybrid task-priority reach, 10 cm")
    fig.savefig(args.out, dpi=80)
    print(f"plot saved to {args.out}")


if __name__ == "__main__":
    main()

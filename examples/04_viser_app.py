"""A minimal viser app on the public API: drag the gizmo, the end effector follows."""

from __future__ import annotations

import argparse
import time

import numpy as np
import viser
from viser.extras import ViserUrdf

from space_teleop.planner import Planner, Simulator, default_robot

DT = 1.0 / 200.0  # [s] control period of this simple loop


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--port", type=int, default=8080, help="0: any free port")
    parser.add_argument(
        "--headless-steps", type=int, default=0, help="run N steps without waiting, then stop"
    )
    args = parser.parse_args(argv)
    headless = args.headless_steps > 0

    robot = default_robot()
    planner, sim = Planner(robot), Simulator(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)

    server = viser.ViserServer(host="127.0.0.1", port=0 if headless else args.port)
    base = server.scene.add_frame("/base", show_axes=False)
    urdf = ViserUrdf(server, robot.urdf_path, root_node_name="/base")
    gizmo = server.scene.add_transform_controls(
        "/target", scale=0.3, disable_rotations=True, position=targets.p_world_ee
    )
    print(f"open http://127.0.0.1:{server.get_port()} and drag the gizmo (Ctrl-C to stop)")
    if headless:  # stand for a user's drag: 10 cm along x
        gizmo.position = targets.p_world_ee + np.array([0.1, 0.0, 0.0])

    step, result = 0, None
    try:
        while not headless or step < args.headless_steps:
            targets.p_world_ee = np.asarray(gizmo.position, dtype=float)
            result = planner.step(q, targets, DT)
            q = sim.step(q, result.dtheta, DT)
            base.position, base.wxyz = q[0:3], (q[6], q[3], q[4], q[5])  # pinocchio: xyzw
            urdf.update_cfg(robot.theta(q))  # the default URDF lists its joints in order
            step += 1
            if not headless:
                time.sleep(DT)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    if result is not None:
        error_mm = 1e3 * np.linalg.norm(result.ee_position_error)
        print(f"{step} steps: end-effector error {error_mm:.1f} mm")


if __name__ == "__main__":
    main()

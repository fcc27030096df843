"""The predictive display's phantom robot in the scene: a second, translucent URDF
posed at the :class:`~..link.predictor.Predictor`'s predicted state (issue #15).

The arm only (as the comparison ghost): the satellite body would sit on the real one
whenever the prediction agrees with the telemetry and flicker (z-fighting); a frame
marks the predicted base pose instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from space_teleop.planner.model import RobotModel

from .scene import Shown, UrdfPoser, arm_only_urdf, base_wxyz

PHANTOM_COLOR = (0.3, 1.0, 0.55, 0.55)  # translucent green (the ghost is blue)


class Phantom:
    """The phantom robot: :meth:`pose` it from a predicted ``q``, :meth:`show` or hide it."""

    def __init__(self, server: Any, robot: RobotModel) -> None:
        from viser.extras import ViserUrdf

        self.robot = robot
        self.frame = server.scene.add_frame(
            "/phantom_base", axes_length=0.35, axes_radius=0.006, visible=False
        )
        self.vis = ViserUrdf(
            server,
            arm_only_urdf(robot),
            root_node_name="/phantom_base",
            mesh_color_override=PHANTOM_COLOR,
        )
        self.poser = UrdfPoser(self.vis, robot)
        self.q: np.ndarray | None = None  # the pose drawn last
        self.visible = False

    def pose(self, q: np.ndarray) -> None:
        self.frame.position = q[0:3]
        self.frame.wxyz = base_wxyz(q)
        self.poser.update(self.robot.theta(q))
        self.q = np.array(q, dtype=float)

    def show(self, visible: bool, shown: Shown) -> None:
        shown.set("phantom_visible", self.frame, "visible", bool(visible))
        self.visible = bool(visible)

"""A viser scene recording (``.viser``) of a headless run, played back by the viser client.

The scene is built like the GUI's (the space dressing, a ``/base`` frame whose pose
is set each frame, the URDF under it through :class:`viser.extras.ViserUrdf`, the
end-effector target, its recent path as a trail, and the obstacle), on a viser
server used only for serialization: it binds 127.0.0.1 on a free port, no client ever
connects, and it is stopped at the end.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pinocchio as pin
import viser
from viser.extras import ViserUrdf

from space_teleop.planner.lie import quat_wxyz_from_matrix
from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import Targets

from ..sandbox.net import free_port
from ..sandbox.scene import base_wxyz, load_urdf
from ..sandbox.space import SpaceDressing

TRAIL_POINTS = 240  # end-effector positions drawn behind it (the motion's shape)
TRAIL_COLOR = (255, 200, 0)


class SceneRecorder:
    """Build the scene once, then :meth:`frame` per recorded instant; :meth:`finish`."""

    def __init__(self, robot: RobotModel, targets: Targets, fps: float = 30.0) -> None:
        self.robot = robot
        self.period = 1.0 / float(fps)  # [s] of simulated time between frames
        self._last_t: float | None = None
        self._frames = 0
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner regardless
            self.server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
        try:
            self._build(targets)
        except Exception:
            self.close()
            raise

    def _build(self, targets: Targets) -> None:
        s = self.server.scene
        s.set_up_direction("+z")
        self.serializer = self.server.get_scene_serializer()
        SpaceDressing(self.server, self.robot, "/base")  # stars, sunlight, solar cells
        s.add_frame("/world_axes", axes_length=0.3, axes_radius=0.01)
        self.base = s.add_frame("/base", axes_length=0.5, axes_radius=0.012)
        self.urdf = load_urdf(self.robot)
        self.vis = ViserUrdf(self.server, self.urdf, root_node_name="/base")
        names = list(self.urdf.actuated_joint_names)
        self._order = [self.robot.joint_names.index(n) for n in names]
        self.target = s.add_icosphere(
            "/targets/ee", radius=0.04, color=(255, 140, 0), position=targets.p_world_ee
        )
        self.desired = s.add_frame(
            "/targets/base_desired",
            axes_length=0.7,
            axes_radius=0.006,
            wxyz=quat_wxyz_from_matrix(targets.R_world_base),
        )
        self.obstacle = s.add_icosphere(
            "/obstacle",
            radius=float(targets.obstacle_radius),
            color=(200, 60, 200),
            opacity=0.35,
            position=targets.obstacle_center,
        )
        self._data = self.robot.model.createData()
        self._trail: list[np.ndarray] = []
        self.trail = s.add_line_segments(
            "/trail", points=np.zeros((1, 2, 3), np.float32), colors=TRAIL_COLOR,
            thickness=5.0, thickness_units="screen",
        )  # fmt: skip

    def due(self, t: float) -> bool:
        return self._last_t is None or t >= self._last_t + self.period - 1e-12

    def frame(self, t: float, q: np.ndarray, targets: Targets) -> None:
        """Pose the scene at simulated time ``t`` [s] (call when :meth:`due`)."""
        if self._last_t is not None:
            self.serializer.insert_sleep(max(t - self._last_t, 0.0))
        self._last_t = t
        self._frames += 1
        self.base.position = q[0:3]
        self.base.wxyz = base_wxyz(q)
        self.vis.update_cfg(self.robot.theta(q)[self._order])
        self.target.position = targets.p_world_ee
        self.desired.position = q[0:3]
        self.desired.wxyz = quat_wxyz_from_matrix(targets.R_world_base)
        self.obstacle.position = targets.obstacle_center
        pin.forwardKinematics(self.robot.model, self._data, q)
        ee = pin.updateFramePlacement(self.robot.model, self._data, self.robot.ee_frame_id)
        self._trail = [*self._trail[-(TRAIL_POINTS - 1) :], ee.translation.copy()]
        if len(self._trail) >= 2:
            points = np.asarray(self._trail, dtype=np.float32)
            self.trail.points = np.stack((points[:-1], points[1:]), axis=1)

    @property
    def frames(self) -> int:
        return self._frames

    def finish(self, path: Path) -> int:
        """Serialize to ``path``; stop the server. Returns the file size [bytes]."""
        try:
            data = self.serializer.serialize()
            Path(path).write_bytes(data)
            return len(data)
        finally:
            self.close()

    def close(self) -> None:
        server, self.server = getattr(self, "server", None), None
        if server is not None:
            with contextlib.redirect_stdout(io.StringIO()):
                server.stop()

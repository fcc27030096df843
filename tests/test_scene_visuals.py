"""The scene's pieces that need no browser: the ghost without a bus, the star field,
the solar cells, the camera framing and the constraint activities."""

from __future__ import annotations

import math

import numpy as np

from space_teleop.app.sandbox.overlay import activities
from space_teleop.app.sandbox.scene import arm_only_urdf, load_urdf
from space_teleop.app.sandbox.space import STAR_RADIUS, cell_lines, panel_boxes, star_field
from space_teleop.app.sandbox.viewport import ROBOT_CENTER, camera_pose
from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import ConstraintReport


def test_ghost_urdf_has_the_arm_but_not_the_satellite_body(space_robot: RobotModel) -> None:
    full = set(load_urdf(space_robot).scene.geometry)
    ghost = set(arm_only_urdf(space_robot).scene.geometry)
    assert {"base.stl", "panel_left.stl", "panel_right.stl"} <= full - ghost
    assert {"link1.stl", "link7.stl", "ee.stl"} <= ghost


def test_star_field_is_mostly_faint_points_on_the_sky_sphere() -> None:
    points, colors = star_field(np.random.default_rng(0), 1000)
    assert np.allclose(np.linalg.norm(points, axis=1), STAR_RADIUS, rtol=1e-5)
    brightness = colors.max(axis=1)
    assert np.median(brightness) < 140 and brightness.max() > 200


def test_solar_cells_cover_both_panels(space_robot: RobotModel) -> None:
    boxes = panel_boxes(space_robot)
    assert len(boxes) == 2
    R, p, half = boxes[0]
    lines = cell_lines(R, p, half)
    assert lines.shape[1:] == (2, 3) and len(lines) > 40
    assert np.allclose(np.abs(lines[..., 2]).max(), half[2] + 0.002)  # on the faces


def _pixel(pose: dict, aspect: float, fov: float, point: np.ndarray) -> tuple[float, float]:
    """Normalised screen coordinates (−1..1, y up) of ``point`` for a look-at camera."""
    eye, target = np.array(pose["position"]), np.array(pose["look_at"])
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = point - eye
    z = d @ forward
    t = math.tan(0.5 * fov)
    return (d @ right) / (z * t * aspect), (d @ up) / (z * t)


def test_camera_frames_the_robot_in_the_free_part() -> None:
    fov = math.radians(75.0)
    landscape = camera_pose(16 / 9, fov, 0.32, 0.0)
    x, y = _pixel(landscape, 16 / 9, fov, ROBOT_CENTER)
    assert -0.5 < x < -0.2 and abs(y) < 0.1  # centred in the left 68 %
    portrait = camera_pose(390 / 844, fov, 0.0, 0.58)
    x, y = _pixel(portrait, 390 / 844, fov, ROBOT_CENTER)
    assert abs(x) < 0.1 and 0.4 < y < 0.7  # centred in the top 42 %


def test_a_joint_constraint_marks_the_joint_and_the_link_it_moves() -> None:
    report = ConstraintReport(
        names=("joint4 upper", "joint4 lower", "link5–obstacle clearance"),
        kinds=("joint_position", "joint_position", "clearance"),
        margin=np.array([0.05, 2.0, -0.01]),
        activation=np.array([0.3, 0.0, 1.0]),
    )
    acts = activities(report, {"joint4": "link4", "joint5": "link5"})
    assert acts["joint4"].level == 1 and acts["link4"].name == "joint4 upper"
    assert acts["link5"].level == 2 and acts["obstacle"].level == 2
    assert "joint5" not in acts

"""The scene's surroundings: a dark sky with stars, sunlight, solar-cell panels, and the
lab aids (floor grid, shadows) that are off by default.

Nothing here moves with the robot except the solar-cell lines, which are children of
the base frame; everything is built once.
"""

from __future__ import annotations

import numpy as np
import viser

from space_teleop.planner.model import RobotModel

STAR_COUNT = 1200
STAR_RADIUS = 80.0  # [m] the sky sphere the stars sit on (inside the camera's far plane)
SUN_DIRECTION = np.array([-0.45, 0.55, -0.70])  # world, the way the light travels
CELL_SIZE = 0.15  # [m] solar-cell pitch drawn on the panels
CELL_COLOR = (150, 165, 190)  # the cells' silver interconnects
FRAME_COLOR = (205, 205, 215)  # the panel's edge frame


def star_field(rng: np.random.Generator, count: int = STAR_COUNT) -> tuple[np.ndarray, np.ndarray]:
    """(count, 3) star positions on a sphere of :data:`STAR_RADIUS` [m] and their
    (count, 3) uint8 colours (white to pale blue/yellow, most of them faint)."""
    v = rng.normal(size=(count, 3))
    points = STAR_RADIUS * v / np.linalg.norm(v, axis=1, keepdims=True)
    brightness = 0.3 + 0.7 * rng.random(count) ** 3  # most faint, a few bright
    tint = rng.uniform(-1.0, 1.0, size=count)
    warm, cool = np.maximum(tint, 0.0), np.maximum(-tint, 0.0)
    rgb = np.stack((1.0 - 0.12 * warm, np.full(count, 0.96), 1.0 - 0.2 * cool), axis=1)
    colors = np.clip(255.0 * rgb * brightness[:, None], 0, 255).astype(np.uint8)
    return points.astype(np.float32), colors


def _wxyz_from_direction(direction: np.ndarray) -> np.ndarray:
    """The (w, x, y, z) rotation taking −z onto ``direction`` (a light's "forward")."""
    d = direction / np.linalg.norm(direction)
    a = np.array([0.0, 0.0, -1.0])
    axis = np.cross(a, d)
    s, c = np.linalg.norm(axis), float(a @ d)
    if s < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    angle = np.arctan2(s, c)
    return np.concatenate(([np.cos(angle / 2)], np.sin(angle / 2) * axis / s))


def panel_boxes(robot: RobotModel) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(R, p, half_sides)`` in the base frame of each solar-panel box of the robot
    (the base's box proxies named ``panel…``)."""
    out = []
    for proxy in robot.collision_proxies:
        if proxy.parent_joint == 1 and proxy.kind == "box" and "panel" in proxy.name:
            M = proxy.placement
            out.append((np.asarray(M.rotation), np.asarray(M.translation), np.asarray(proxy.size)))
    return out


def cell_lines(R: np.ndarray, p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(k, 2, 3) segments of a solar-cell grid on both faces of a thin box (base frame)."""
    thin = int(np.argmin(half))
    u, v = [k for k in range(3) if k != thin]
    segments = []
    for face in (-1.0, 1.0):
        offset = face * (half[thin] + 0.002)
        for axis, other in ((u, v), (v, u)):
            n = max(1, int(round(2 * half[axis] / CELL_SIZE)))
            for s in np.linspace(-half[axis], half[axis], n + 1):
                a, b = np.zeros(3), np.zeros(3)
                a[thin] = b[thin] = offset
                a[axis] = b[axis] = s
                a[other], b[other] = -half[other], half[other]
                segments.append((R @ a + p, R @ b + p))
    return np.asarray(segments, dtype=np.float32)


def frame_lines(R: np.ndarray, p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(4 k, 2, 3) segments of the box's outline on both faces (the array's frame)."""
    thin = int(np.argmin(half))
    u, v = [k for k in range(3) if k != thin]
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    segments = []
    for face in (-1.0, 1.0):
        pts = []
        for cu, cv in corners:
            x = np.zeros(3)
            x[thin], x[u], x[v] = face * (half[thin] + 0.003), cu * half[u], cv * half[v]
            pts.append(R @ x + p)
        segments.extend((pts[k], pts[(k + 1) % 4]) for k in range(4))
    return np.asarray(segments, dtype=np.float32)


class SpaceDressing:
    """Sky, lights, solar-cell lines and the (hidden) lab aids of one server's scene."""

    def __init__(self, server: viser.ViserServer, robot: RobotModel, base_node: str) -> None:
        s = server.scene
        points, colors = star_field(np.random.default_rng(14))
        self.stars = s.add_point_cloud(
            "/space/stars", points, colors, point_size=0.16, point_shape="circle",
            precision="float32",
        )  # fmt: skip
        # Sunlight from one side (no shadows: nothing in orbit receives them here),
        # a faint blue "earthshine" from below and a little ambient so the shadowed
        # side of the arm keeps its shape.
        s.configure_default_lights(enabled=False, cast_shadow=False)
        s.configure_environment_map("night", background=False, environment_intensity=0.35)
        self.sun = s.add_light_directional(
            "/space/sun", color=(255, 248, 235), intensity=2.6,
            wxyz=_wxyz_from_direction(SUN_DIRECTION), position=tuple(-6.0 * SUN_DIRECTION),
        )  # fmt: skip
        s.add_light_directional(
            "/space/earthshine", color=(120, 160, 255), intensity=0.6,
            wxyz=_wxyz_from_direction(np.array([0.3, -0.2, 1.0])), position=(0.0, 0.0, -6.0),
        )  # fmt: skip
        s.add_light_ambient("/space/ambient", color=(200, 210, 255), intensity=0.35)
        self.grid = s.add_grid(
            "/grid", width=8.0, height=8.0, position=(1.0, 0.0, -1.0), visible=False,
            cell_color=(90, 90, 110), section_color=(130, 130, 160), shadow_opacity=0.0,
        )  # fmt: skip
        cells, frames = [], []
        for R, p, half in panel_boxes(robot):
            cells.append(cell_lines(R, p, half))
            frames.append(frame_lines(R, p, half))
        if cells:
            s.add_line_segments(
                f"{base_node}/solar_cells", points=np.concatenate(cells), colors=CELL_COLOR,
                thickness=1.0, thickness_units="screen",
            )  # fmt: skip
            s.add_line_segments(
                f"{base_node}/solar_frames", points=np.concatenate(frames), colors=FRAME_COLOR,
                thickness=2.5, thickness_units="screen",
            )  # fmt: skip

    def show_grid(self, visible: bool) -> None:
        """The lab floor grid (8 m, 1 m below the base), off by default."""
        self.grid.visible = visible

    def show_shadows(self, enabled: bool) -> None:
        """The sun casts shadows (onto the grid's shadow plane too), off by default."""
        self.sun.cast_shadow = enabled
        self.grid.shadow_opacity = 0.25 if enabled else 0.0

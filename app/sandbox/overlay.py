"""Constraint state drawn on the robot itself: each arm link and joint tinted by its most
active constraint, and the most active clearance pair as a line with its distance.

A link's tint is a translucent capsule slightly larger than the link (the planner's own
capsule proxy, grown by :data:`LINK_GROWTH`) and a joint's is a ring around its axis,
both children of the link's frame, so they move with the arm at no publishing cost.
They are hidden while the link or joint is free: only a constraint in its buffer zone
(amber) or at its limit (red) shows. The clearance line joins coal's witness points,
computed here from the snapshot's ``q`` and obstacle (one pair, at 10 Hz).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
import trimesh
import viser

from space_teleop.planner.constraints.clearance import ClearancePairs
from space_teleop.planner.lie import quat_wxyz_from_matrix
from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import ConstraintReport

from ..loop.messages import Snapshot

AMBER = (255, 140, 0)  # in its buffer zone (an orange apart from the bus's gold foil)
RED = (230, 30, 30)  # at (or past) the limit
LEVEL_COLORS = {1: AMBER, 2: RED}
LEVEL_OPACITY = {1: 0.7, 2: 0.8}
LINK_GROWTH = 0.03  # [m] added to a link's capsule radius: the tint shows around the link
RING_GAP = 0.045  # [m] a joint ring's radius beyond the link's capsule
RING_TUBE = 0.02  # [m] the ring's tube radius
BASE_JOINT = 1  # pinocchio's free-flyer joint (the satellite body)


class Activity(NamedTuple):
    """The most active constraint acting on one link or joint."""

    level: int  # 0 free, 1 in its buffer zone, 2 at (or past) the limit
    activation: float  # h ∈ [0, 1]
    name: str  # the constraint's name ("joint4 upper", "link5–obstacle clearance")


def level_of(h: float, margin: float) -> int:
    """0 free, 1 in the buffer zone, 2 at (or past) the limit."""
    return 2 if (h >= 1.0 or margin <= 0.0) else (1 if h > 0.0 else 0)


def link_of_geometry(geometry_name: str) -> str:
    """The link a collision geometry belongs to (``link4_0`` → ``link4``)."""
    stem, _, suffix = geometry_name.rpartition("_")
    return stem if suffix.isdigit() else geometry_name


def clearance_links(name: str) -> tuple[str, ...]:
    """The two bodies of a clearance constraint (``link5–obstacle clearance``)."""
    return tuple(name.split(" ")[0].split("–"))


def activities(report: ConstraintReport, child_link: dict[str, str]) -> dict[str, Activity]:
    """Most active constraint per joint name and per link name (free ones left out).

    A joint constraint (position or speed) marks the joint and the link it moves
    (``child_link``: joint name → link name); a clearance constraint marks its links.
    """
    out: dict[str, Activity] = {}

    def mark(key: str, activity: Activity) -> None:
        old = out.get(key)
        if old is None or (activity.level, activity.activation) > (old.level, old.activation):
            out[key] = activity

    for name, kind, margin, h in zip(
        report.names, report.kinds, report.margin, report.activation, strict=True
    ):
        level = level_of(float(h), float(margin))
        if level == 0:
            continue
        activity = Activity(level, float(h), name)
        if kind == "clearance":
            for link in clearance_links(name):
                mark(link, activity)
        else:
            joint = name.split(" ")[0]
            mark(joint, activity)
            if joint in child_link:
                mark(child_link[joint], activity)
    return out


def _wxyz_z_to(axis: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a rotation taking z onto ``axis``."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return quat_wxyz_from_matrix(np.column_stack((x, np.cross(z, x), z)))


class ConstraintOverlay:
    """The tints, rings and clearance line of one scene; :meth:`update` colours them."""

    def __init__(
        self,
        server: viser.ViserServer,
        robot: RobotModel,
        frames: dict[str, tuple[str, np.ndarray, str]],
        axes: dict[str, np.ndarray],
    ) -> None:
        """``frames``: joint name → (its child link's scene node, offset, child link);
        ``axes``: joint name → its axis in that frame."""
        s = server.scene
        self.robot = robot
        self.child_link = {joint: link for joint, (_, _, link) in frames.items()}
        self.links: dict[str, list[Any]] = {}  # link name -> its tint meshes
        self.rings: dict[str, Any] = {}  # joint name -> ring mesh
        ring_radius: dict[str, float] = {}
        for proxy in robot.collision_proxies:
            if proxy.parent_joint <= BASE_JOINT or proxy.kind != "capsule":
                continue
            joint = robot.model.names[proxy.parent_joint]
            if joint not in frames:
                continue
            node, _, _ = frames[joint]
            link = link_of_geometry(proxy.name)
            radius, half_length = float(proxy.size[0]), float(proxy.size[1])
            mesh = trimesh.creation.capsule(
                height=2.0 * half_length, radius=radius + LINK_GROWTH, count=(16, 12)
            )
            M = proxy.placement
            handle = s.add_mesh_simple(
                f"{node}/tint_{link}_{proxy.index}", mesh.vertices, mesh.faces, color=AMBER,
                opacity=LEVEL_OPACITY[1], position=np.asarray(M.translation),
                wxyz=quat_wxyz_from_matrix(np.asarray(M.rotation)), cast_shadow=False,
                receive_shadow=False, visible=False,
            )  # fmt: skip
            self.links.setdefault(link, []).append(handle)
            ring_radius[joint] = max(ring_radius.get(joint, 0.0), radius)
        for joint, (node, _, _) in frames.items():
            if joint not in axes:
                continue
            major = ring_radius.get(joint, 0.05) + RING_GAP
            ring = trimesh.creation.torus(major, RING_TUBE, major_sections=32, minor_sections=10)
            self.rings[joint] = s.add_mesh_simple(
                f"{node}/ring", ring.vertices, ring.faces, color=AMBER, opacity=0.9,
                wxyz=_wxyz_z_to(axes[joint]), cast_shadow=False, receive_shadow=False,
                visible=False,
            )  # fmt: skip
        self.pairs = ClearancePairs(robot)
        self._data = robot.model.createData()
        self.line = s.add_line_segments(
            "/clearance/line", points=np.zeros((1, 2, 3), np.float32), colors=AMBER,
            thickness=4.0, thickness_units="screen", visible=False,
        )  # fmt: skip
        self.label = s.add_label(
            "/clearance/label", "", font_screen_scale=0.9, anchor="bottom-center", visible=False
        )
        self.shown_pair: tuple[str, float] | None = None  # (name, distance [m]) drawn now

    def update(self, snap: Snapshot, shown: Any) -> dict[str, Activity]:
        """Tint links and joints from the snapshot's constraints; draw the clearance pair."""
        acts: dict[str, Activity] = {}
        if snap.result is not None:
            acts = activities(snap.result.constraints, self.child_link)
        for key, handles in (*self.links.items(), *((j, [r]) for j, r in self.rings.items())):
            activity = acts.get(key)
            level = 0 if activity is None else activity.level
            for k, handle in enumerate(handles):
                tag = f"tint:{key}:{k}"
                shown.set(f"{tag}:visible", handle, "visible", level > 0)
                if level > 0:
                    shown.set(f"{tag}:color", handle, "color", LEVEL_COLORS[level])
                    if key in self.links:
                        shown.set(f"{tag}:opacity", handle, "opacity", LEVEL_OPACITY[level])
        self._draw_pair(snap, shown)
        return acts

    def _draw_pair(self, snap: Snapshot, shown: Any) -> None:
        """The most active clearance pair as a line between its witness points."""
        candidates: list[tuple[int, float, float, str]] = []  # (level, h, −margin, name)
        if snap.result is not None:
            c = snap.result.constraints
            for name, kind, margin, h in zip(c.names, c.kinds, c.margin, c.activation, strict=True):
                if kind == "clearance" and h > 0.0:
                    candidates.append((level_of(float(h), float(margin)), float(h), -margin, name))
        best = max(candidates) if candidates else None
        visible = best is not None and best[3] in self.pairs.names
        if visible:
            assert best is not None
            level, _, _, name = best
            i = self.pairs.names.index(name)
            distance = np.zeros(len(self.pairs.pairs))
            witness = np.zeros((len(self.pairs.pairs), 9))
            pin.forwardKinematics(self.robot.model, self._data, snap.q)
            t = snap.targets
            self.pairs.exact(
                self._data, t.obstacle_center, float(t.obstacle_radius), distance, witness,
                np.array([i]),
            )  # fmt: skip
            a, b = witness[i, 0:3], witness[i, 3:6]
            self.line.points = np.array([[a, b]], dtype=np.float32)
            self.line.colors = np.array([[LEVEL_COLORS[level]] * 2], dtype=np.uint8)
            self.label.position = 0.5 * (a + b)
            pair = clearance_links(name)
            text = f"{pair[0]}–{pair[1]}: {1e3 * distance[i]:.0f} mm"
            shown.set("clearance:text", self.label, "text", text)
            self.shown_pair = (name, float(distance[i]))
        else:
            self.shown_pair = None
        shown.set("clearance:line", self.line, "visible", visible)
        shown.set("clearance:label", self.label, "visible", visible)
